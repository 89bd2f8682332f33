"""What the package ships beside its code: the training recipes and the trained models, by name.

In a checkout they are the folders ``configs/`` and ``models/``; in the wheel they are the packages
``agents.configs`` and ``agents.models`` (``[tool.setuptools.package-dir]`` maps the folders into them), so the same
names work from either::

    recipe_path("ppo_mujoco")               # .../configs/ppo_mujoco.yaml
    recipe_path("sweeps/singular_weight")   # a sweep file (or "adaptation/mujoco", "plants/evaluation")
    shipped_model("ppo_analytic")           # .../models/ppo_analytic/ppo_analytic.zip (vecnormalize.pkl beside it)

:func:`resolve_recipe` and :func:`resolve_model` take what a user types on a command line: an existing file wins;
otherwise a recipe's or a model's name; anything else is an error that lists the names. The folders are read with
:mod:`importlib.resources` and must be on a file system (a normal install, editable or not), since SB3 and the
sweep runner open them by path.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

__all__ = ["models_dir", "recipe_path", "recipes", "recipes_dir", "resolve_model", "resolve_recipe", "shipped_model",
           "shipped_models"]


def recipes_dir() -> Path:
    """The folder of the recipes (``configs/`` in a checkout, ``agents/configs/`` in an installed wheel)."""
    return Path(str(files("agents.configs")))


def models_dir() -> Path:
    """The folder of the shipped models (``models/`` in a checkout, ``agents/models/`` in an installed wheel)."""
    return Path(str(files("agents.models")))


def recipes() -> list[str]:
    """The recipes' names (sorted), e.g. ``["adaptation/mujoco", ..., "ppo", "ppo_mujoco", ..., "sweeps/..."]``."""
    root = recipes_dir()
    return sorted(p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*.yaml"))


def shipped_models() -> list[str]:
    """The shipped models' names (sorted): the folders of ``models/`` that hold a ``<name>.zip``."""
    return sorted(p.name for p in models_dir().iterdir() if (p / f"{p.name}.zip").is_file())


def recipe_path(name: str) -> Path:
    """The recipe ``name`` (``"ppo"``, ``"sweeps/singular_weight"``; a trailing ``.yaml`` is allowed).

    Raises:
        FileNotFoundError: no such recipe (the message lists them).
    """
    stem = name.removesuffix(".yaml")
    path = recipes_dir() / f"{stem}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no recipe named {name!r}; the recipes are: {', '.join(recipes())}")
    return path


def shipped_model(name: str) -> Path:
    """The zip of the shipped model ``name`` (``"ppo_analytic"``, ``"ppo_mujoco"``).

    Raises:
        FileNotFoundError: no such model (the message lists them).
    """
    path = models_dir() / name / f"{name}.zip"
    if not path.is_file():
        raise FileNotFoundError(f"no shipped model named {name!r}; the shipped models are: "
                                f"{', '.join(shipped_models())}")
    return path


def resolve_recipe(value: str | os.PathLike) -> Path:
    """A config file a user named: ``value`` itself if it is a file, else the recipe of that name.

    Raises:
        FileNotFoundError: neither (the message names the value and lists the recipes).
    """
    path = Path(value)
    if path.is_file():
        return path
    try:
        return recipe_path(str(value))
    except FileNotFoundError:
        hint = f" (the recipe {path.stem!r}?)" if (recipes_dir() / f"{path.stem}.yaml").is_file() else ""
        raise FileNotFoundError(f"{value} does not exist and is not a recipe's name{hint}; the recipes are: "
                                f"{', '.join(recipes())}") from None


def resolve_model(value: str | os.PathLike) -> Path:
    """A model a user named: ``value`` itself if it is a file, else the shipped model of that name.

    Raises:
        FileNotFoundError: neither (the message names the value and lists the shipped models).
    """
    path = Path(value)
    if path.is_file():
        return path
    try:
        return shipped_model(str(value))
    except FileNotFoundError:
        raise FileNotFoundError(f"{value} does not exist and is not a shipped model's name; the shipped models "
                                f"are: {', '.join(shipped_models())}") from None
