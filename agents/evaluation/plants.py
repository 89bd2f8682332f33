"""Named plant sets: the plants ``evaluate.py --plants FILE`` runs every agent on (a YAML list of ``{name,
mujoco_options}``; the design is ``mujoco_options: {}``; a name is a plain name, :data:`PLANT_NAME`). What a plant
field is: :mod:`sph4_env.plants`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from agents.support.errors import UserError

__all__ = ["PLANT_NAME", "Plant", "PlantFileError", "check_plant_name", "load_plants", "plant_options"]

#: What a plant's name may be: it names the folder of the plant's report (``plants/<name>/``), so a plain name of
#: letters, digits, ``-``, ``_``, ``.`` and ``+``, not starting with ``.`` (no path, no hidden folder, never empty).
PLANT_NAME = re.compile(r"[A-Za-z0-9_+-][A-Za-z0-9._+-]*")


class PlantFileError(UserError, ValueError):
    """A plant file that is not a list of named plants with valid ``mujoco_options``."""


@dataclass(frozen=True)
class Plant:
    """A named plant: its ``mujoco_options`` overrides (plant fields, or any ``MujocoParams`` field)."""

    name: str
    mujoco_options: Mapping

    def __post_init__(self) -> None:
        check_plant_name(self.name)  # it becomes a folder name: a path is refused however the plant was made
        object.__setattr__(self, "mujoco_options", MappingProxyType(dict(self.mujoco_options)))


def check_plant_name(name, where: str = "plant") -> str:
    """``name`` if it is a plain name (:data:`PLANT_NAME`), else a :class:`PlantFileError` saying what a name may be."""
    if isinstance(name, bool) or not isinstance(name, (str, int, float)) or not PLANT_NAME.fullmatch(str(name)):
        raise PlantFileError(f"{where}: the plant name {name!r} is not a plain name (letters, digits, '-', '_', '.' "
                             "and '+', not starting with '.'): it names the folder plants/<name>/ of its report")
    return str(name)


def plant_options(options: Mapping, where: str = "plant") -> dict:
    """``options`` checked as ``mujoco_options`` (``timestep`` and ``MujocoParams`` fields, every value valid)."""
    from sph4_env.backends.mujoco import MujocoParams

    options = dict(options)
    params = {k: v for k, v in options.items() if k != "timestep"}
    try:
        MujocoParams(**params)
    except TypeError:
        valid = ["timestep", *MujocoParams.__dataclass_fields__]
        unknown = sorted(set(params) - set(MujocoParams.__dataclass_fields__))
        raise PlantFileError(f"{where}: unknown mujoco_options {unknown}; valid: {valid}") from None
    except ValueError as err:
        raise PlantFileError(f"{where}: {err}") from None
    return options


def load_plants(path: str | os.PathLike) -> list[Plant]:
    """A named plant set: a YAML list of ``{name: ..., mujoco_options: {...}}`` (the design: ``mujoco_options: {}``).

    Raises:
        PlantFileError: a file that is not such a list, a repeated name, or an invalid option (naming the plant).
    """
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise PlantFileError(f"plant file {path} cannot be read ({err.strerror})") from None
    except yaml.YAMLError as err:
        raise PlantFileError(f"plant file {path} is not YAML ({str(err).splitlines()[0]})") from None
    if isinstance(data, Mapping) and "plants" in data:
        data = data["plants"]
    if not isinstance(data, list) or not data:
        raise PlantFileError(f"plant file {path} must hold a non-empty list of {{name, mujoco_options}}")
    plants, names = [], set()
    for i, entry in enumerate(data):
        if not isinstance(entry, Mapping) or set(entry) - {"name", "mujoco_options"} or "name" not in entry:
            raise PlantFileError(f"plant file {path}: entry {i} must be {{name: ..., mujoco_options: {{...}}}}, "
                             f"got {entry!r}")
        name = check_plant_name(entry["name"], f"plant file {path}: entry {i}")
        if name in names:
            raise PlantFileError(f"plant file {path}: the name {name!r} is given twice")
        names.add(name)
        options = entry.get("mujoco_options") or {}
        if not isinstance(options, Mapping):
            raise PlantFileError(f"plant file {path}: plant {name!r} mujoco_options = {options!r} must be a mapping")
        plants.append(Plant(name, plant_options(options, f"plant file {path}: plant {name!r}")))
    return plants
