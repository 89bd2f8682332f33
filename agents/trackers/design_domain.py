"""The designs a learned module is trained over, and what it is told of the one it runs on.

A *design* is what a controller knows of its arm (:meth:`~sph4_env.params.EnvParams.design`): on MuJoCo the servos'
tuned lag, the parts' masses, the force margin, the timestep, beside the arm and the speeds. A module trained on one
design is valid on that design only (``paper_ik_learned`` hands any other to the adaptive loop); one trained over a
:class:`DesignDistribution` — a box of the fields in :data:`DESIGN_FIELDS`, drawn as ``designs`` points once — takes
the design as an input (:func:`design_vector`) beside the history, and is valid on any design inside the box
(:meth:`DesignDistribution.outside`): servos re-tuned for another lag, lighter or heavier parts, another margin.

The timestep follows from the servo lag (:func:`design_timestep`: the coarsest of 10, 5, 2.5 ms at which every plant of
the training box still obeys MuJoCo's servo rule ``lag >= 2 x timestep``), so a design is its ranged fields.

Units: s, kg.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from sph4_env.plants import checked_ranges

__all__ = ["DESIGN_FIELDS", "TIMESTEPS", "DesignDistribution", "design_timestep", "design_vector", "slowest_lag_fraction"]

#: The design fields a distribution may range over (``MujocoParams`` fields a controller knows).
DESIGN_FIELDS = ("servo_lag", "turret_mass", "carriage_mass", "arm_mass", "rod_mass", "force_margin")
#: The timesteps a drawn design may take, coarsest first, s (each divides the 50 ms control period).
TIMESTEPS = (0.01, 0.005, 0.0025)


def _defaults() -> dict[str, float]:
    from sph4_env.backends.mujoco import DEFAULT_PARAMS, DEFAULT_TIMESTEP

    return {**{f: float(getattr(DEFAULT_PARAMS, f)) for f in DESIGN_FIELDS}, "timestep": DEFAULT_TIMESTEP}


def design_vector(design: Mapping) -> np.ndarray:
    """The design as a module's input (7,): the fields of :data:`DESIGN_FIELDS` and the timestep, each over the
    default design's (1.0 everywhere on the default); ``design`` is :meth:`~sph4_env.params.EnvParams.design`."""
    defaults = _defaults()
    return np.array([float(design[f]) / defaults[f] for f in (*DESIGN_FIELDS, "timestep")])


def design_timestep(servo_lag: float, slowest_fraction: float = 1.0, control_period: float = 0.05) -> float:
    """The coarsest of :data:`TIMESTEPS` dividing ``control_period`` at which servos of ``servo_lag`` s, and plants of
    them ``slowest_fraction`` as slow (the training box's least ``plant_lag_scale``, if below 1), keep MuJoCo's
    rule ``lag >= 2 x timestep``.

    Raises:
        ValueError: no timestep of :data:`TIMESTEPS` will do (naming the lag).
    """
    lag = servo_lag * min(1.0, slowest_fraction)
    for timestep in TIMESTEPS:
        steps = round(control_period / timestep)
        if lag >= 2.0 * timestep - 1e-12 and abs(steps * timestep - control_period) < 1e-9:
            return timestep
    raise ValueError(f"servo_lag = {servo_lag!r} s (x {slowest_fraction!r}) needs a timestep below {TIMESTEPS[-1]} s")


def slowest_lag_fraction(env: Mapping) -> float:
    """The least ``plant_lag_scale`` of a training env's plant ranges (its keywords' ``plant_distribution``), 1 if
    it draws none below 1: the fastest plant servos must keep the timestep rule too."""
    option = env.get("plant_distribution") or {}
    ranges = option.get("ranges", option)
    return min(1.0, float((ranges.get("plant_lag_scale") or (1.0, 1.0))[0]))


@dataclass(frozen=True)
class DesignDistribution:
    """A box of design fields, drawn once into ``designs`` designs (each a ``mujoco_options`` dict with its timestep).

    Args:
        ranges: ``{field: (low, high)}`` of fields of :data:`DESIGN_FIELDS` (s, kg, a factor).
        designs: Designs drawn (>= 1).
        seed: Seed of the draw (>= 0).
        design_probability: The chance that a field keeps the default design's value (each field on its own).
    """

    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    designs: int = 32
    seed: int = 0
    design_probability: float = 0.2

    def __post_init__(self) -> None:
        checked = checked_ranges("design_distribution", self.ranges, DESIGN_FIELDS,
                                 "a design field a distribution can range over", "those", positive=True)
        object.__setattr__(self, "ranges", checked)
        for name, value, low in (("designs", self.designs, 1), ("seed", self.seed, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"design_distribution {name} = {value!r} must be an integer >= {low}")
        p = self.design_probability
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
            raise ValueError(f"design_distribution design_probability = {p!r} must be in [0, 1]")

    @classmethod
    def from_option(cls, option: Mapping | None) -> DesignDistribution | None:
        """From a config's ``design_distribution`` mapping (None: none)."""
        if option is None:
            return None
        if not isinstance(option, Mapping):
            raise TypeError(f"design_distribution = {option!r} must be a mapping (ranges, designs, seed, "
                             "design_probability)")
        unknown = sorted(set(option) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"design_distribution has unknown keys {unknown}; valid: {[f.name for f in fields(cls)]}")
        return cls(**option)

    def draw(self, slowest_fraction: float = 1.0, buildable=None) -> list[dict]:
        """The designs, ``mujoco_options`` dicts of the ranged fields and the timestep (:func:`design_timestep` with
        ``slowest_fraction``); a draw that ``buildable(options)`` (a callable, optional) rejects is drawn again (at
        most 100 times a design)."""
        rng = np.random.default_rng(self.seed)
        defaults, out = _defaults(), []
        for _ in range(self.designs):
            for _try in range(100):
                options = {name: (defaults[name] if rng.random() < self.design_probability
                                  else float(rng.uniform(low, high))) for name, (low, high) in self.ranges.items()}
                options["timestep"] = design_timestep(options.get("servo_lag", defaults["servo_lag"]), slowest_fraction)
                if buildable is None or buildable(options):
                    break
            else:
                raise ValueError(f"design_distribution: no buildable design in 100 draws ({options} the last)")
            out.append(options)
        return out

    def outside(self, design: Mapping, trained: Mapping, slowest_fraction: float = 1.0) -> str:
        """Where ``design`` (:meth:`~sph4_env.params.EnvParams.design`) lies outside what a module trained over this
        box on the design ``trained`` knows: a ranged field outside its range, the timestep not the one its lag
        takes, any other field unlike ``trained``'s (``"servo_lag 0.1 (trained: 0.0125-0.0625)"``); ``""`` inside."""
        problems = []
        for name in sorted(set(design) | set(trained)):
            value = design.get(name)
            if name in self.ranges:
                low, high = self.ranges[name]
                if not (isinstance(value, (int, float)) and low - 1e-12 <= value <= high + 1e-12):
                    problems.append(f"{name} {value!r} (trained: {low:g}-{high:g})")
            elif name == "timestep" and "servo_lag" in self.ranges:
                try:
                    expected = design_timestep(float(design["servo_lag"]), slowest_fraction)
                except (KeyError, TypeError, ValueError):
                    continue  # the lag itself is outside, and said so
                if value != expected:
                    problems.append(f"timestep {value!r} (trained: {expected!r} at servo_lag {design.get('servo_lag')!r})")
            elif value != trained.get(name):
                problems.append(f"{name} {value!r} (trained: {trained.get(name)!r})")
        return ", ".join(problems)
