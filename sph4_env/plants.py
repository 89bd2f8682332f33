"""Plants other than the design: ranges to draw them from (domain randomisation) and named sets to evaluate on.

A *plant* is a MuJoCo arm whose physics departs from the design its controller was made for, in the plant fields
of :class:`~sph4_env.backends.mujoco.params.MujocoParams` (``plant_mass_scale``, ``payload_mass``,
``plant_damping_scale``, ``plant_frictionloss``, ``plant_lag_scale``, ``encoder_noise_deg``, ``encoder_noise_mm``,
``observation_delay``): the servos stay tuned to the design and the design's gravity-sag model is what a
controller knows.

* :class:`PlantDistribution` — uniform ranges of plant fields, the env's ``plant_distribution`` option: the single
  env draws a plant at every reset (from its own RNG); the native vector env draws a fixed pool of ``pool`` plants
  once (from ``seed``) and each sub-env takes one of them, again from the env's RNG, at every episode start.

Named plant sets to evaluate on are :mod:`agents.evaluation.plants`'s.

Units: the fields' own (kg, factors, fractions, degrees, mm, steps).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

__all__ = ["MODEL_PLANT_FIELDS", "PLANT_FIELDS", "PlantDistribution", "check_plant_field", "checked_ranges"]

#: The MuJoCo parameters a plant may depart from its design in (``MujocoParams``' plant fields), and the value
#: of each on the design.
PLANT_FIELDS: Mapping[str, float] = MappingProxyType({
    "plant_mass_scale": 1.0, "payload_mass": 0.0, "plant_damping_scale": 1.0, "plant_frictionloss": 0.0,
    "plant_lag_scale": 1.0, "encoder_noise_deg": 0.0, "encoder_noise_mm": 0.0, "observation_delay": 0})
#: The plant fields that change the MuJoCo model (the others change what the encoders report).
MODEL_PLANT_FIELDS = ("plant_mass_scale", "payload_mass", "plant_damping_scale", "plant_frictionloss", "plant_lag_scale")


#: What each plant field allows (beside being a finite number): its lower bound, whether the bound is included,
#: and an exclusive upper bound (None: none); ``observation_delay`` is a whole number of steps.
_ALLOWED = {"plant_mass_scale": (0.0, False, None), "payload_mass": (0.0, True, None),
            "plant_damping_scale": (0.0, False, None), "plant_frictionloss": (0.0, True, 1.0),
            "plant_lag_scale": (0.0, False, None), "encoder_noise_deg": (0.0, True, None),
            "encoder_noise_mm": (0.0, True, None), "observation_delay": (0, True, 2)}


def check_plant_field(name: str, value, where: str = "MujocoParams") -> None:
    """``ValueError`` naming ``where``, the field and its range unless ``value`` is allowed for the plant field
    ``name`` (the one definition: :class:`~sph4_env.backends.mujoco.params.MujocoParams` reads it too)."""
    if name not in PLANT_FIELDS:
        raise ValueError(f"{where}: {name!r} is not a plant field; plant fields are {list(PLANT_FIELDS)}")
    low, inclusive, high = _ALLOWED[name]
    if name == "observation_delay":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value not in (0, 1):
            raise ValueError(f"{where}.{name} = {value!r} must be 0 or 1 (env steps)")
        return
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value):
        raise ValueError(f"{where}.{name} = {value!r} must be a finite number")
    if value < low or (value == low and not inclusive):
        raise ValueError(f"{where}.{name} = {value!r} must be {'>=' if inclusive else '>'} {low:g}")
    if high is not None and value >= high:
        raise ValueError(f"{where}.{name} = {value!r} must be < {high:g}")


def checked_ranges(where: str, ranges, known, kind: str, kinds: str, *, positive: bool = False) -> dict:
    """``ranges`` (``{field: (low, high)}``) as ``{field: (float, float)}``, each field one of ``known`` and each range
    two finite numbers ``low <= high`` (``positive``: ``0 < low``); else a ``ValueError`` naming ``where``, the field
    and the value (``kind``/``kinds``: what a field is called, "a plant field" / "plant fields"). The one check of a
    box of fields: :class:`PlantDistribution`'s, ``agents.trackers.design_domain.DesignDistribution``'s."""
    if not isinstance(ranges, Mapping) or not ranges:
        raise ValueError(f"{where} ranges = {ranges!r} must map {kinds} to [low, high]")
    checked = {}
    for name, bounds in ranges.items():
        if name not in known:
            raise ValueError(f"{where}: {name!r} is not {kind}; {kinds} are {list(known)}")
        try:
            low, high = (float(v) for v in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"{where} {name} = {bounds!r} must be [low, high]") from None
        if not (math.isfinite(low) and math.isfinite(high) and low <= high and (low > 0 or not positive)):
            rule = "0 < low <= high" if positive else "low <= high"
            raise ValueError(f"{where} {name} = {bounds!r} must be two finite numbers, {rule}")
        checked[name] = (low, high)
    return checked


@dataclass(frozen=True)
class PlantDistribution:
    """Uniform ranges of plant fields; the fields not named keep the design's value.

    Args:
        ranges: ``{field: (low, high)}`` (``observation_delay``: whole steps, drawn as an integer in [low, high]).
        pool: The native vector env's number of plants, drawn once (>= 1); the single env draws afresh each reset.
        seed: Seed of the vector env's pool (>= 0).
        design_probability: The chance that a field keeps the design's value instead of a draw from its range, each
            field on its own (in [0, 1]; 0: every field drawn). A uniform box rarely comes near its corners, and a
            real arm often departs from its design in one or two ways only: plants with no payload, no friction
            or the tuned lag are then common.

    Raises:
        ValueError: an unknown field, a range that is not two finite numbers with low <= high, or a bad pool or
            seed (each message names the value).
    """

    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    pool: int = 32
    seed: int = 0
    design_probability: float = 0.0

    def __post_init__(self) -> None:
        checked = checked_ranges("plant_distribution", self.ranges, PLANT_FIELDS, "a plant field", "plant fields")
        for name, (low, high) in checked.items():
            for end in (low, high):  # every plant of the box must be valid
                check_plant_field(name, round(end) if name == "observation_delay" else end, "plant_distribution")
        object.__setattr__(self, "ranges", MappingProxyType(checked))
        for name, value, low in (("pool", self.pool, 1), ("seed", self.seed, 0)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"plant_distribution {name} = {value!r} must be an integer >= {low}")
        p = self.design_probability
        if isinstance(p, bool) or not isinstance(p, (int, float, np.floating)) or not 0.0 <= p <= 1.0:
            raise ValueError(f"plant_distribution design_probability = {p!r} must be a number in [0, 1]")
        object.__setattr__(self, "design_probability", float(p))

    @classmethod
    def from_option(cls, option) -> PlantDistribution | None:
        """The env's ``plant_distribution`` option: ``None``, a :class:`PlantDistribution`, or a mapping
        ``{"ranges": {...}, "pool": K, "seed": s, "design_probability": p}`` (or just the ranges,
        ``{field: [low, high], ...}``)."""
        if option is None or isinstance(option, PlantDistribution):
            return option
        if not isinstance(option, Mapping):
            raise ValueError(f"plant_distribution = {option!r} must be a mapping of plant fields to [low, high]")  # noqa: TRY004 - a config value
        if "ranges" in option:
            valid = ["ranges", "pool", "seed", "design_probability"]
            extra = sorted(set(option) - set(valid))
            if extra:
                raise ValueError(f"plant_distribution has unknown keys {extra}; valid: {valid}")
            return cls(**option)
        return cls(dict(option))

    def as_option(self) -> dict:
        """The mapping :meth:`from_option` reads back (for configs and reports)."""
        return {"ranges": {k: list(v) for k, v in self.ranges.items()}, "pool": self.pool, "seed": self.seed,
                "design_probability": self.design_probability}

    @property
    def has_payload(self) -> bool:
        """Whether a drawn plant can carry a payload (its models then all get the payload geom)."""
        return self.ranges.get("payload_mass", (0.0, 0.0))[1] > 0.0

    def draw(self, rng: np.random.Generator, n: int | None = None) -> dict | list[dict]:
        """One plant's fields (``n`` None) or a list of ``n``, drawn with ``rng``, as ``mujoco_options`` keys."""
        count = 1 if n is None else int(n)
        columns = {}
        for name, (low, high) in self.ranges.items():
            if name == "observation_delay":
                values = rng.integers(round(low), round(high) + 1, size=count).tolist()
            else:
                values = rng.uniform(low, high, size=count).tolist()
            if self.design_probability > 0.0:  # drawn apart from the values, so p = 0 keeps the old stream
                kept = rng.random(count) < self.design_probability
                values = [PLANT_FIELDS[name] if k else v for k, v in zip(kept, values)]
            columns[name] = values
        plants = [{name: values[k] for name, values in columns.items()} for k in range(count)]
        return plants[0] if n is None else plants

    def corners(self) -> list[dict]:
        """The box's two extreme plants, every field at its low end and every field at its high end: where a rule
        that bounds a field on one side (the servos' lag, their damping) fails first, so a box whose corners build
        builds everywhere."""
        whole = {"observation_delay"}  # drawn as whole steps
        return [{name: round(bounds[end]) if name in whole else bounds[end] for name, bounds in self.ranges.items()}
                for end in (0, 1)]

    def pool_plants(self) -> list[dict]:
        """The vector env's pool: :attr:`pool` plants drawn with :attr:`seed`."""
        return self.draw(np.random.default_rng(self.seed), self.pool)
