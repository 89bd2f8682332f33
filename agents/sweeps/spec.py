"""The sweep file: which configurations and seeds a sweep trains, checked before any trial starts.

A sweep file is YAML with these keys (only ``base`` is required)::

    base: configs/ppo.yaml          # a training config, relative to the sweep file (or absolute)
    set:                            # overrides of every trial, config keys as --set names them
      train.total_timesteps: 2000000
    variants:                       # optional: named sets of overrides, a grid axis of its own ("variant")
      dagger-of-clik: {}
      from-scratch: {bc.enabled: false, dagger.enabled: false}
    grid:                           # config key -> list of values; the Cartesian product (with the variants)
      policy.residual_scale: [0.1, 0.25]   # is the set of configurations (neither: one configuration)
      env.reward_weights.deviation: [1.0, 4.0]
    seeds: [0, 1, 2, 3, 4]          # train.seed of the trials of every configuration (default [0])
    search:                         # optional: config key -> distribution, sampled by Tune's Optuna search
      ppo.learning_rate: {loguniform: [1.0e-5, 1.0e-3]}
    num_samples: 8                  # with search: sampled configurations
    metric: mean_deviation_mm       # with search: the final evaluation's metric to optimise ...
    mode: min                       # ... and whether lower (min) or higher (max) is better

A search samples its own configurations: it excludes ``grid`` and ``variants``. Every trial's config must keep
``eval.final`` on: its final evaluation is what the sweep reports.

Config keys are ``SECTION.KEY`` (``SECTION.KEY.FIELD`` for one field of ``env.reward_weights`` or
``env.task_distribution``), exactly as ``scripts/train.py --set`` takes them. Unknown keys, unknown config
keys and values the config refuses are one :class:`SweepError` line each, naming the key and the
configuration: :func:`load_sweep` builds every grid configuration's full config to check it.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.support.errors import ConfigError, UserError
from agents.support.shipped import resolve_recipe
from agents.training.config import Config, load_config
from agents.training.config.loading import read_yaml

__all__ = ["DISTRIBUTIONS", "METRICS", "VARIANT", "SweepError", "SweepSpec", "configuration_label", "load_sweep", "nested_overrides",
           "parse_sweep"]

#: The search distributions and their arguments: ``{name: [args]}`` in the sweep file.
DISTRIBUTIONS = {"uniform": 2, "loguniform": 2, "randint": 2, "choice": None}
#: The final evaluation's metrics a trial reports and a search can optimise (agents.evaluation's, the model's row).
METRICS = ("success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm", "episode_length", "mean_return",
           "min_singular_distance", "median_min_singular_distance", "episodes_inside_margin", "inside_margin_fraction",
           "singular_penalty", "normalized_score")
_KEYS = ("base", "set", "variants", "grid", "seeds", "search", "num_samples", "metric", "mode")
#: The pseudo-key of a configuration that names its variant (config keys have a dot; this has none).
VARIANT = "variant"


class SweepError(UserError, ValueError):
    """A sweep file that cannot be run: the message names the key and what is allowed."""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes:
        path: The sweep file.
        base: The training config every trial starts from.
        set: ``{config key: value}`` for every trial.
        variants: ``{name: {config key: value}}``; the configurations' ``"variant"`` axis, before the grid.
        grid: ``{config key: [values]}``; :meth:`configurations` is their Cartesian product.
        seeds: ``train.seed`` of each configuration's trials.
        search: ``{config key: {distribution: args}}`` (empty: no search).
        num_samples: Configurations the search samples (1 without search).
        metric, mode: What the search optimises (``None`` without search).
    """

    path: Path
    base: Path
    set: dict[str, Any] = field(default_factory=dict)
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)
    grid: dict[str, list] = field(default_factory=dict)
    seeds: list[int] = field(default_factory=lambda: [0])
    search: dict[str, dict[str, list]] = field(default_factory=dict)
    num_samples: int = 1
    metric: str | None = None
    mode: str | None = None

    def configurations(self) -> list[dict[str, Any]]:
        """The configurations, ``[{"variant": name, config key: value}]``: the variants (if any) crossed with the
        grid, in the file's order (one empty dict with neither); the ``set`` keys are not repeated in them."""
        axes = ({VARIANT: list(self.variants)} if self.variants else {}) | self.grid
        return [dict(zip(axes, values)) for values in itertools.product(*axes.values())]

    def flat_overrides(self, configuration: Mapping[str, Any], seed: int) -> dict[str, Any]:
        """``{config key: value}`` of one trial: ``set``, then its variant's overrides, then its grid values, then
        ``train.seed``."""
        grid = {k: v for k, v in configuration.items() if k != VARIANT}
        variant = self.variants[configuration[VARIANT]] if VARIANT in configuration else {}
        return {**self.set, **variant, **grid, "train.seed": seed}

    def overrides(self, configuration: Mapping[str, Any], seed: int) -> dict:
        """The override mapping of one trial (:meth:`flat_overrides`) in the shape :func:`agents.training.load_config`
        takes."""
        return nested_overrides(self.flat_overrides(configuration, seed))

    def config(self, configuration: Mapping[str, Any], seed: int) -> Config:
        """One trial's full training config."""
        return load_config(self.base, self.overrides(configuration, seed))


def nested_overrides(flat: Mapping[str, Any]) -> dict:
    """``{"SECTION.KEY": v, "SECTION.KEY.FIELD": w}`` as ``{SECTION: {KEY: v, KEY: {FIELD: w}}}``.

    Raises:
        SweepError: a key that is not ``SECTION.KEY`` or ``SECTION.KEY.FIELD``.
    """
    out: dict[str, dict] = {}
    for name, value in flat.items():
        parts = str(name).split(".")
        if len(parts) not in (2, 3) or not all(parts):
            raise SweepError(f"config key {name!r} must look like SECTION.KEY (or SECTION.KEY.FIELD)")
        if len(parts) == 3:
            out.setdefault(parts[0], {}).setdefault(parts[1], {})[parts[2]] = value
        else:
            out.setdefault(parts[0], {})[parts[1]] = value
    return out


def load_sweep(path: str | os.PathLike) -> SweepSpec:
    """Read and check a sweep file (see the module docstring): a file, or a shipped one by its recipe name
    (``"sweeps/singular_weight"``: :func:`agents.support.shipped.recipes`).

    Raises:
        SweepError: a missing file, one that is not YAML or not a mapping, and every error of :func:`parse_sweep`.
    """
    try:
        path = resolve_recipe(path)
    except FileNotFoundError as err:
        raise SweepError(f"sweep file {err}") from None
    return parse_sweep(read_yaml(path, "sweep file", SweepError), path)


def parse_sweep(data: Any, path: str | os.PathLike) -> SweepSpec:
    """Check a sweep file's content (``path``: where it was read; ``base`` is relative to its folder).

    Every grid configuration is built as a full config (with the first seed), so a bad key or value of any
    of them fails here, before a trial starts; a search key is checked with each distribution's bounds.

    Raises:
        SweepError: naming the key and what is allowed.
    """
    path = Path(path)
    if not isinstance(data, Mapping):
        raise SweepError(f"sweep file {path}: expected a mapping with keys {list(_KEYS)}, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise SweepError(f"sweep file {path}: unknown key {unknown[0]!r} (valid: {list(_KEYS)})")
    if "base" not in data or not isinstance(data["base"], str):
        raise SweepError(f"sweep file {path}: 'base' must name a training config file, e.g. base: configs/ppo.yaml")
    base = Path(data["base"])
    if not base.is_absolute():
        base = (path.parent / base) if (path.parent / base).is_file() else base  # beside the file, else the cwd
    set_ = _mapping(data, "set", path)
    variants = _mapping(data, "variants", path)
    for name, overrides in variants.items():
        if not isinstance(name, str) or not name or not isinstance(overrides or {}, Mapping):
            raise SweepError(f"sweep file {path}: variants must map a name to a mapping of config keys, got "
                             f"{name!r}: {overrides!r}")
    variants = {name: dict(overrides or {}) for name, overrides in variants.items()}
    grid = _mapping(data, "grid", path)
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"sweep file {path}: grid.{key} must be a non-empty list of values, got {values!r}")
    seeds = data.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) and not isinstance(s, bool)
                                                           and s >= 0 for s in seeds):
        raise SweepError(f"sweep file {path}: seeds must be a non-empty list of integers >= 0, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"sweep file {path}: seeds {seeds} repeat a seed")
    search = {key: _distribution(key, spec, path) for key, spec in _mapping(data, "search", path).items()}
    if search and (grid or variants):
        raise SweepError(f"sweep file {path}: search samples its own configurations: drop grid and variants, or "
                         "the search")
    variant_keys = {k for overrides in variants.values() for k in overrides}
    groups = [set(set_), variant_keys, set(grid), set(search)]
    both = sorted({k for i, a in enumerate(groups) for b in groups[i + 1:] for k in a & b})
    if both:
        raise SweepError(f"sweep file {path}: config key {both[0]} is given twice (set, variants, grid and search "
                         "exclude each other)")
    if "train.seed" in {*set_, *variant_keys, *grid, *search}:
        raise SweepError(f"sweep file {path}: train.seed is the sweep's own (use seeds: [...])")
    num_samples, metric, mode = data.get("num_samples"), data.get("metric"), data.get("mode")
    if search:
        if not isinstance(num_samples, int) or isinstance(num_samples, bool) or num_samples < 1:
            raise SweepError(f"sweep file {path}: search needs num_samples, an integer >= 1, got {num_samples!r}")
        if metric not in METRICS:
            raise SweepError(f"sweep file {path}: search needs metric, one of {list(METRICS)}, got {metric!r}")
        if mode not in ("min", "max"):
            raise SweepError(f"sweep file {path}: search needs mode: min or max, got {mode!r}")
    elif any(v is not None for v in (num_samples, metric, mode)):
        raise SweepError(f"sweep file {path}: num_samples, metric and mode belong to a search; there is none")
    spec = SweepSpec(path=path, base=base, set=dict(set_), variants=variants, grid={k: list(v) for k, v in grid.items()},
                     seeds=list(seeds), search=search, num_samples=num_samples if search else 1,
                     metric=metric, mode=mode)
    _check_configs(spec)
    return spec


def _mapping(data: Mapping, key: str, path: Path) -> dict:
    value = data.get(key) or {}
    if not isinstance(value, Mapping):
        raise SweepError(f"sweep file {path}: {key} must be a mapping of config keys, got {value!r}")
    return dict(value)


def _distribution(key: str, spec: Any, path: Path) -> dict[str, list]:
    """One search entry ``{name: args}``, checked (bounds ordered, loguniform positive, choice non-empty)."""
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise SweepError(f"sweep file {path}: search.{key} must be one of {{{', '.join(DISTRIBUTIONS)}: [...]}}, "
                         f"got {spec!r}")
    (name, args), = spec.items()
    if not isinstance(args, list) or not args:
        raise SweepError(f"sweep file {path}: search.{key}.{name} needs a list of arguments, got {args!r}")
    if DISTRIBUTIONS[name] is not None:
        numeric = all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in args)
        if len(args) != 2 or not numeric or not args[0] < args[1]:
            raise SweepError(f"sweep file {path}: search.{key}.{name} needs [low, high] with low < high, got {args!r}")
        if name == "loguniform" and args[0] <= 0:
            raise SweepError(f"sweep file {path}: search.{key}.loguniform needs low > 0, got {args!r}")
    return {name: list(args)}


def _check_configs(spec: SweepSpec) -> None:
    """Build every grid configuration's config (and the search's bounds) so a mistake fails before any trial."""
    samples: list[Mapping[str, Any]] = [{}]
    if spec.search:  # each distribution's ends (and every choice) must be valid values of their key
        samples = [{k: v for k, v in zip(spec.search, ends)}
                   for ends in itertools.product(*(next(iter(d.values())) for d in spec.search.values()))]
    for configuration in spec.configurations():
        for sample in samples:
            where = f" (configuration {_label({**configuration, **sample})})" if configuration or sample else ""
            try:
                cfg = spec.config({**configuration, **sample}, spec.seeds[0])
            except ConfigError as err:
                raise SweepError(f"sweep file {spec.path}{where}: {err}") from None
            if not cfg.eval.final:
                raise SweepError(f"sweep file {spec.path}{where}: eval.final is off, but a trial reports its final "
                                 "evaluation (set eval.final: true)")


def _label(configuration: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in configuration.items())


def configuration_label(configuration: Mapping[str, Any]) -> str:
    """A configuration as text, ``"policy.residual_scale=0.1, env.reward_weights.deviation=4.0"`` ("base" if empty)."""
    return _label(configuration) or "base"

