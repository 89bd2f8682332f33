"""A config from a mapping, a YAML file or the command line, and written back.

:func:`config_from_dict` merges a (partial) mapping of sections into the defaults or a base, reading each value as
its field's type (YAML's ``1e6`` as a number, ``8.0`` as an int where an int is meant) and checking the result
(:func:`~agents.training.config.checks.check`); :func:`load_config` is defaults <- a YAML file (or a recipe's name)
<- overrides; :func:`save_config` writes a config that :func:`load_config` reads back equal. :func:`parse_set` and
:func:`overrides_from_cli` turn ``--set SECTION.KEY=VALUE`` and ``sph4-train``'s flags into overrides, and
:func:`scale_to_budget` scales what goes with a recipe's PPO steps when fewer are asked for.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import asdict, replace
from typing import Any

import yaml

from agents.support.errors import ConfigError
from agents.support.shipped import recipe_path, resolve_recipe
from agents.training.config.checks import check
from agents.training.config.schema import Config
from sph4_env.files import atomic_write_text
from sph4_env.reward import RewardWeights
from sph4_env.tasks import TaskDistribution

__all__ = ["BUDGET_SCALED", "DEFAULT_CONFIG", "MIN_FINAL_TASKS", "MIN_IMITATION_EPISODES", "config_from_dict",
           "load_config", "overrides_from_cli", "parse_set", "read_yaml", "save_config", "scale_to_budget"]

#: The default config file (``sph4-train`` with no ``--config``): the recipe ``ppo`` (``configs/ppo.yaml``; its
#: values are the schema's defaults, so ``config_from_dict({})`` equals it).
DEFAULT_CONFIG = recipe_path("ppo")

_NESTED = {"env.reward_weights": RewardWeights, "env.task_distribution": TaskDistribution}


def _coerce(value: Any, hint: Any, key: str) -> Any:
    """``value`` as type ``hint`` (YAML reads 1e6 as a string, ints where floats are meant, ...)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], key)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"config key {key!r} = {value!r} must be true or false")
    if hint in (int, float):
        if isinstance(value, bool):
            raise ConfigError(f"config key {key!r} = {value!r} must be a number")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"config key {key!r} = {value!r} must be a number") from None
        if hint is int:
            if not number.is_integer():
                raise ConfigError(f"config key {key!r} = {value!r} must be an integer")
            return int(number)
        return number
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {key!r} = {value!r} must be a string")
        return value
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key {key!r} = {value!r} must be a list")
        return [_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value)] if args else list(value)
    if hint is dict or origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config key {key!r} = {value!r} must be a mapping")
        allowed = [f.name for f in dataclasses.fields(_NESTED[key])] if key in _NESTED else None
        if allowed is not None:
            unknown = sorted(set(value) - set(allowed))
            if unknown:
                raise ConfigError(f"unknown config key {key}.{unknown[0]!s} (valid keys of {key}: {allowed})")
        return dict(value)
    return value


def config_from_dict(data: Mapping | None, base: Config | None = None) -> Config:
    """Merge a (partial) mapping of sections into ``base`` (default: the defaults), checking every key and value."""
    cfg = copy.deepcopy(base) if base is not None else Config()
    data = data or {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"a config must be a mapping of sections, got {type(data).__name__}")
    sections = {f.name: f for f in dataclasses.fields(Config)}
    for name, values in data.items():
        if name not in sections:
            raise ConfigError(f"unknown config section {name!r} (valid sections: {list(sections)})")
        if values is None:
            continue
        if not isinstance(values, Mapping):
            raise ConfigError(f"config section {name!r} must be a mapping, got {values!r}")
        section = getattr(cfg, name)
        hints = typing.get_type_hints(type(section))
        valid = [f.name for f in dataclasses.fields(section)]
        for key, value in values.items():
            if key not in valid:
                raise ConfigError(f"unknown config key {name}.{key} (valid keys of {name}: {valid})")
            value = _coerce(value, hints[key], f"{name}.{key}")
            if isinstance(value, dict) and isinstance(getattr(section, key), dict):  # a mapping key is merged:
                value = {**getattr(section, key), **value}  # the fields left out keep their values
            setattr(section, key, value)
    check(cfg)
    return cfg


def read_yaml(path: str | os.PathLike, kind: str, error: type[Exception] = ConfigError) -> Any:
    """The YAML document at ``path``; a missing file or bad YAML raises ``error`` naming the ``kind`` of file."""
    try:
        with open(path) as f:
            return yaml.safe_load(f)
    except FileNotFoundError:
        raise error(f"{kind} {path} does not exist") from None
    except yaml.YAMLError as err:
        raise error(f"{kind} {path} is not valid YAML: {str(err).splitlines()[0]}") from None


def load_config(path: str | os.PathLike | None = None, overrides: Mapping | None = None) -> Config:
    """Defaults <- the YAML file at ``path`` <- ``overrides`` (same shape).

    ``path`` is a file, or a shipped recipe's name (``"ppo_mujoco"``, ``"sac_her"``:
    :func:`agents.support.shipped.recipes` lists them; they work from an installed wheel as from a checkout); default
    the recipe ``ppo``.

    Raises:
        ConfigError: a file that is missing (and no recipe of that name) or not YAML, and every error of
            :func:`config_from_dict`.
    """
    try:
        path = resolve_recipe(path) if path is not None else DEFAULT_CONFIG
    except FileNotFoundError as err:
        raise ConfigError(f"config file {err}") from None
    data = read_yaml(path, "config file", ConfigError)
    try:
        cfg = config_from_dict(data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return config_from_dict(overrides, base=cfg) if overrides else cfg


def save_config(cfg: Config, path: str | os.PathLike) -> None:
    """Write the resolved config as YAML (atomically): :func:`load_config` reads it back equal."""
    atomic_write_text(path, yaml.safe_dump(asdict(cfg), sort_keys=False))


# ============================================================================= overrides
def parse_set(items: Sequence[str]) -> dict:
    """``SECTION.KEY=VALUE`` strings (VALUE parsed as YAML; ``SECTION.KEY.FIELD=VALUE`` for one field of a
    mapping key) as an override mapping of sections."""
    out: dict[str, dict] = {}
    for item in items:
        name, sep, value = item.partition("=")
        section, dot, key = name.partition(".")
        if not sep or not dot or not key:
            raise ConfigError(f"--set {item!r} must look like SECTION.KEY=VALUE (or SECTION.KEY.FIELD=VALUE)")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ConfigError(f"--set {item!r}: the value {value!r} is not valid YAML") from None
        key, _, sub = key.partition(".")
        if sub:  # one field of a mapping key (env.reward_weights.deviation=0.5): merged by config_from_dict
            out.setdefault(section, {}).setdefault(key, {})[sub] = parsed
        else:
            out.setdefault(section, {})[key] = parsed
    return out


def overrides_from_cli(set_items: Sequence[str] = (), *, total_timesteps: float | None = None,
                       seed: int | None = None, n_envs: int | None = None, device: str | None = None,
                       backend: str | None = None, bc: bool = False, dagger: bool = False, expert: str | None = None,
                       no_imitation: bool = False) -> dict:
    """The override mapping of ``scripts/train.py``'s flags (each flag is a shorthand for a config key)."""
    o = parse_set(set_items)

    def put(section: str, key: str, value: Any) -> None:
        o.setdefault(section, {})[key] = value

    for section, key, value in (("train", "total_timesteps", total_timesteps), ("train", "seed", seed),
                                ("train", "n_envs", n_envs), ("train", "device", device),
                                ("env", "backend", backend), ("bc", "expert", expert)):
        if value is not None:
            put(section, key, value)
    if bc or dagger:
        put("bc", "enabled", True)
        put("dagger", "enabled", bool(dagger))  # --bc alone: behaviour cloning only
    if no_imitation:
        if bc or dagger:
            raise ConfigError("--no-imitation contradicts --bc / --dagger")
        put("bc", "enabled", False)
        put("dagger", "enabled", False)
    return o


#: The fewest expert episodes a scaled imitation keeps: below it the warm start is dropped (a clone of a handful of
#: episodes is no warm start, and its cost is then most of a small run's).
MIN_IMITATION_EPISODES = 32
#: The fewest sampled tasks of a scaled run's final report (the paper's two cases come on top).
MIN_FINAL_TASKS = 5
#: The keys :func:`scale_to_budget` scales with the PPO steps (the rest of a recipe is the recipe).
BUDGET_SCALED = ("bc.n_episodes", "dagger.episodes_per_iteration", "eval.final_n_tasks")


def scale_to_budget(cfg: Config, recipe_timesteps: int, fixed: Mapping | None = None) -> tuple[Config, str | None]:
    """``cfg`` asked for fewer PPO steps than its recipe's: what goes with the steps scaled in proportion.

    A run asked for ``cfg.train.total_timesteps`` = ``s × recipe_timesteps`` (``s < 1``, ``--total-timesteps``)
    collects ``s ×`` the recipe's expert episodes (``bc.n_episodes``, ``dagger.episodes_per_iteration``; none, and no
    imitation, below :data:`MIN_IMITATION_EPISODES`) and writes its final report on ``s ×`` the tasks (at least
    :data:`MIN_FINAL_TASKS`), so that a smoke run of 4,096 steps takes seconds, not the recipe's minutes of
    imitation and report. A key named in ``fixed`` (the overrides, ``--set bc.n_episodes=...``) is left as given;
    ``s >= 1`` changes nothing.

    Returns:
        The config, and a line saying what was scaled (``None`` if nothing was).
    """
    fixed = fixed or {}
    share = cfg.train.total_timesteps / recipe_timesteps
    if share >= 1:
        return cfg, None

    def given(dotted: str) -> bool:
        section, key = dotted.split(".")
        return key in (fixed.get(section) or {})

    said = []
    bc, dagger, ev = cfg.bc, cfg.dagger, cfg.eval
    if bc.enabled and not given("bc.n_episodes"):
        episodes = round(bc.n_episodes * share)
        if episodes < MIN_IMITATION_EPISODES and not given("bc.enabled"):
            bc, dagger = replace(bc, enabled=False), replace(dagger, enabled=False)
            said.append(f"no imitation (it would be {episodes} of the recipe's {cfg.bc.n_episodes} expert "
                        f"episodes, under {MIN_IMITATION_EPISODES})")
        else:
            bc = replace(bc, n_episodes=max(episodes, 1))
            said.append(f"bc.n_episodes {cfg.bc.n_episodes} -> {bc.n_episodes}")
    if bc.enabled and dagger.enabled and not given("dagger.episodes_per_iteration"):
        dagger = replace(dagger, episodes_per_iteration=max(round(dagger.episodes_per_iteration * share), 1))
        said.append(f"dagger.episodes_per_iteration {cfg.dagger.episodes_per_iteration} -> "
                    f"{dagger.episodes_per_iteration}")
    if ev.final and not given("eval.final_n_tasks") and ev.final_n_tasks > MIN_FINAL_TASKS:
        ev = replace(ev, final_n_tasks=max(round(ev.final_n_tasks * share), MIN_FINAL_TASKS))
        if ev.final_n_tasks != cfg.eval.final_n_tasks:
            said.append(f"eval.final_n_tasks {cfg.eval.final_n_tasks} -> {ev.final_n_tasks}")
    if not said:
        return cfg, None
    line = (f"train.total_timesteps {cfg.train.total_timesteps} is {100 * share:.3g} % of the recipe's "
            f"{recipe_timesteps}, so is what goes with it: {'; '.join(said)} (--set a key to choose it)")
    return replace(cfg, bc=bc, dagger=dagger, eval=ev), line
