"""The arm's singular sets at run time: the catalogue and the proximity measure the env's reward reads.

1. :class:`Catalogue` — the exact rank-deficiency analysis (Abdel-Malek's method, the reach-envelope paper;
   :mod:`sph4_env.analysis`) applied to the arm of an :class:`~sph4_env.arm.ArmSpec`. For the paper's arm it
   is shipped as data (``sph4_env/data/singular_catalogue.json``, written by ``scripts/generate_catalogue.py``
   and checked by a test that regenerates it), so nothing at run time needs sympy; any other spec is analysed
   on first use (:func:`derive_catalogue`, which needs sympy) and cached.
2. :meth:`Catalogue.distance` — a vectorized, normalized distance from joint vectors to the nearest
   catalogued set, cheap enough for ``env.step``.

The proximity metric. Every set of the arm's catalogue fixes some joints to constants and leaves the
others free, so the joint-space distance from ``q`` to the set involves only the fixed joints — the free
ones can always be matched — and is exact and closed form (no projection or optimisation)::

    d_s(q) = sqrt( sum_{j fixed in s} ((q_j - v_j) / range_j)^2 ),   distance(q) = min_s d_s(q)

Each joint's offset is divided by the width of its range (255° for q3, 400 mm for q2 and q4; 360° for
the continuous q1, whose offsets are wrapped), so radians and millimetres become commensurate and the
result is dimensionless: 0 on a singular set, about 0.65 at most for the paper's arm. A Cartesian
distance to the singular surfaces Ψ_i would need a nearest-point search per step, and the manipulability
measure (:func:`~sph4_env.kinematics.manipulability`) mixes units and does not say which set is near;
the joint-space distance says both and costs a few microseconds.

Command line: ``python -m sph4_env.singular`` prints the arm's catalogue as a table, ``--json`` as
``{"sets": [{"type", "fixed", "paper", "implied_by"}, ...]}`` with revolute values in degrees and
prismatic in mm; ``--derive`` recomputes it with sympy instead of reading the shipped file.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from .arm import JOINT_NAMES, N_JOINTS, PAPER_ARM, REVOLUTE, ArmSpec, short_way
from .cli import ArgumentParser
from .files import atomic_write_text

__all__ = [
    "PAPER_SETS",
    "Catalogue",
    "CatalogueSet",
    "catalogue",
    "derive_catalogue",
]

CATALOGUE_FILE = "singular_catalogue.json"

#: The singular sets the paper reports (section "Verification"), in paper units: S(1) = ∅,
#: S(2) = {p1, p2}, S(3) = {p3 … p14}. Used only to label and compare, never to build the catalogue.
PAPER_SETS: dict[str, dict[str, float]] = {
    "p1": {"q3": 90.0, "q4": 0.0},
    "p2": {"q3": 90.0, "q4": 400.0},
    "p3": {"q2": 0.0, "q3": -75.0},
    "p4": {"q2": 0.0, "q3": 180.0},
    "p5": {"q2": 0.0, "q4": 0.0},
    "p6": {"q2": 0.0, "q4": 400.0},
    "p7": {"q2": 400.0, "q3": -75.0},
    "p8": {"q2": 400.0, "q3": 180.0},
    "p9": {"q2": 400.0, "q4": 0.0},
    "p10": {"q2": 400.0, "q4": 400.0},
    "p11": {"q3": -75.0, "q4": 0.0},
    "p12": {"q3": -75.0, "q4": 400.0},
    "p13": {"q3": 180.0, "q4": 0.0},
    "p14": {"q3": 180.0, "q4": 400.0},
}
#: The paper's type for each of its sets.
PAPER_TYPES: dict[str, int] = {"p1": 2, "p2": 2, **{f"p{i}": 3 for i in range(3, 15)}}


# ============================================================================================ the arm's sets
@dataclass(frozen=True)
class CatalogueSet:
    """One singular set of the arm, in internal units.

    Attributes:
        type: 1, 2 or 3 (see :mod:`sph4_env.analysis.rank_deficiency`).
        fixed: Joint index (0-based) -> value, rad for revolute joints and mm for prismatic ones.
        exact: Joint name -> exact value as sympy prints it (``'pi/2'``, ``'400'``), for provenance.
        paper: The paper's label (``'p1'`` … ``'p14'``) when the set is one the paper lists, else ``None``.
        implied_by: Index of a catalogued set with fewer constraints that contains this one, else ``None``.
        at_limit: Joint indices held at a limit in the analysis that found the set (their Jacobian
            columns removed); empty for type 1.
    """

    type: int
    fixed: Mapping[int, float]
    exact: Mapping[str, str]
    paper: str | None
    implied_by: int | None
    at_limit: tuple[int, ...] = ()

    def fixed_paper_units(self) -> dict[str, float]:
        """``{"q3": 90.0, "q4": 0.0}``: joint name -> value in degrees (revolute) or mm (prismatic)."""
        return {JOINT_NAMES[j]: _to_paper(j, v) for j, v in self.fixed.items()}

    def to_json(self) -> dict:
        return {"type": self.type, "fixed": self.fixed_paper_units(), "paper": self.paper,
                "implied_by": self.implied_by}


class Catalogue:
    """The singular sets of one arm spec, with a vectorized proximity measure.

    Build it with :func:`catalogue` (shipped data or a cached derivation) rather than directly.
    """

    def __init__(self, spec: ArmSpec, sets: Sequence[CatalogueSet]):
        self.spec = spec
        self.sets: tuple[CatalogueSet, ...] = tuple(sets)
        minimal = [s for s in self.sets if s.implied_by is None]
        self._scale = np.asarray(spec.range_array)
        self._continuous = np.asarray(spec.continuous)
        # Batched path: the sets share few distinct (joint, value) pairs, so the squared normalized
        # offsets are computed once per pair (P columns) and summed per set by a 0/1 incidence matrix
        # (P x S) — one small matmul instead of an (N, S, 4) temporary.
        pairs = sorted({(j, float(v)) for s in minimal for j, v in s.fixed.items()})
        self._pair_joint = np.array([j for j, _ in pairs], dtype=np.intp)
        self._pair_value = np.array([v for _, v in pairs])
        self._pair_inv_scale = 1.0 / self._scale[self._pair_joint]
        self._pair_wrap = np.array([spec.continuous[j] for j, _ in pairs], dtype=bool)
        self._incidence = np.zeros((len(pairs), len(minimal)))
        for col, s in enumerate(minimal):
            for j, v in s.fixed.items():
                self._incidence[pairs.index((j, float(v))), col] = 1.0
        # Plain-float copies of the same for the single-configuration path (a numpy call costs ~1 µs).
        self._pair_list = [(int(j), float(v), float(inv), bool(w)) for j, v, inv, w in
                           zip(self._pair_joint, self._pair_value, self._pair_inv_scale, self._pair_wrap)]
        self._set_pairs = [tuple(np.flatnonzero(self._incidence[:, col]).tolist()) for col in range(len(minimal))]
        self._squared_min = _straight_line_min(self._pair_list, self._set_pairs)

    def __len__(self) -> int:
        return len(self.sets)

    def minimal_sets(self) -> list[CatalogueSet]:
        """The sets whose union is the whole singular locus (those not implied by another)."""
        return [s for s in self.sets if s.implied_by is None]

    def distance(self, q: np.ndarray) -> np.ndarray:
        """Normalized joint-space distance from ``q`` (..., 4) [rad, mm, rad, mm] to the nearest set.

        Returns an array of shape (...) (dimensionless; 0 on a set; see the module docstring). Inside
        the joint box it is ≤ about 0.65 for the paper's arm. Raises ``ValueError`` for non-finite
        values, a wrong shape or joints outside their limits (the catalogue describes the joint box only).
        """
        return np.sqrt(np.min(self._squared_distances(self.spec.validate_joints(q)), axis=-1))

    def _squared_distances(self, q: np.ndarray) -> np.ndarray:
        """Squared normalized distance to each minimal set, shape (..., S); ``q`` already validated."""
        offsets = q[..., self._pair_joint] - self._pair_value
        if self._pair_wrap.any():
            offsets = np.where(self._pair_wrap, short_way(offsets), offsets)
        offsets *= self._pair_inv_scale
        return np.square(offsets, out=offsets) @ self._incidence

    def distance_single(self, q: Sequence[float], *, check: bool = True) -> float:
        """:meth:`distance` for one configuration (4 floats), in plain Python: ~15× faster per call.

        For the env's hot path: it does not range-check (the env keeps q inside the box); with
        ``check`` (default) it rejects a wrong length or non-finite values, and ``check=False`` skips even
        that for callers that guarantee finite input.
        """
        if isinstance(q, np.ndarray):
            q = q.tolist()  # arithmetic on numpy scalars is ~3x slower than on floats
        if check and (len(q) != N_JOINTS or not all(math.isfinite(v) for v in q)):
            self.spec.validate_joints(np.asarray(q, dtype=np.float64), check_limits=False)
        return math.sqrt(self._squared_min(q))

    def distance_rows(self, rows: Sequence[np.ndarray]) -> np.ndarray:
        """:meth:`distance` for joints given as rows (structure of arrays): ``rows`` (4, N) -> (N,).

        The native vector env's per-step path: the env keeps its joints as (4, N) rows and inside the
        box, so nothing is validated, and one row operation per (joint, value) pair of the catalogue
        replaces the (N, P) temporaries of :meth:`distance` (the same sets and pairs, the same values).
        """
        squared = [np.square((rows[j] - v) * inv) if not wrap else
                   np.square(short_way(rows[j] - v) * inv)
                   for j, v, inv, wrap in self._pair_list]
        best = None
        for members in self._set_pairs:
            total = squared[members[0]]
            for k in members[1:]:
                total = total + squared[k]
            best = total if best is None else np.minimum(best, total)
        if best is None:  # an arm without singular sets
            return np.full(np.shape(rows[0]), np.inf)
        return np.sqrt(best)

    def nearest(self, q: np.ndarray) -> np.ndarray:
        """Index (into :attr:`sets`) of the nearest minimal set for each configuration, shape (...)."""
        row = np.argmin(self._squared_distances(self.spec.validate_joints(q)), axis=-1)
        minimal_index = np.array([i for i, s in enumerate(self.sets) if s.implied_by is None])
        return minimal_index[row]

    # ------------------------------------------------------------------ (de)serialisation
    def to_json(self) -> dict:
        return {"spec": _spec_json(self.spec), "sets": [s.to_json() for s in self.sets],
                "exact": [dict(s.exact) for s in self.sets],
                "at_limit": [[JOINT_NAMES[j] for j in s.at_limit] for s in self.sets]}

    @classmethod
    def from_json(cls, data: Mapping, spec: ArmSpec) -> Catalogue:
        if data.get("spec") != _spec_json(spec):
            raise ValueError("catalogue file was generated for another arm spec")
        sets = []
        for s, exact, at_limit in zip(data["sets"], data["exact"], data["at_limit"]):
            fixed = {JOINT_NAMES.index(name): _from_paper(JOINT_NAMES.index(name), v)
                     for name, v in s["fixed"].items()}
            sets.append(CatalogueSet(s["type"], fixed, exact, s["paper"], s["implied_by"],
                                     tuple(JOINT_NAMES.index(name) for name in at_limit)))
        return cls(spec, sets)


def _straight_line_min(pairs: Sequence[tuple[int, float, float, bool]], set_pairs: Sequence[tuple[int, ...]]):
    """Compile ``q -> min over sets of the squared normalized distance`` as straight-line Python.

    Why generated code: on one configuration a loop over sets and pairs costs ~2 µs in the interpreter;
    the same arithmetic unrolled (one local per (joint, value) pair, one sum per set) costs well under
    1 µs, and this runs in every ``env.step``. The source is built only from the catalogue's floats.
    """
    lines = ["def squared_min(q):"]
    for k, (j, v, inv, wrap) in enumerate(pairs):
        if wrap:
            lines.append(f"    d = (q[{j}] - {v!r} + {math.pi!r}) % {2 * math.pi!r} - {math.pi!r}")
        else:
            lines.append(f"    d = q[{j}] - {v!r}")
        lines.append(f"    s{k} = d * d * {inv * inv!r}")
    if not set_pairs:
        lines.append("    return math.inf")
    else:
        lines.append("    return min(" + ", ".join(" + ".join(f"s{k}" for k in members) for members in set_pairs) + ")")
    namespace: dict = {"math": math}
    exec("\n".join(lines), namespace)  # noqa: S102 - source built above from numbers only
    return namespace["squared_min"]


def derive_catalogue(spec: ArmSpec = PAPER_ARM) -> Catalogue:
    """Run the exact analysis on the arm of ``spec`` (needs sympy; about a tenth of a
    second): :func:`sph4_env.analysis.catalogue.arm_singular_sets` as a :class:`Catalogue`."""
    from .analysis.catalogue import arm_singular_sets  # sympy only when an analysis is actually run

    sets = [CatalogueSet(s.type, s.fixed, s.exact, _paper_label(s.fixed), s.implied_by, s.at_limit)
            for s in arm_singular_sets(spec)]
    return Catalogue(spec, sets)


@lru_cache(maxsize=8)
def catalogue(spec: ArmSpec = PAPER_ARM) -> Catalogue:
    """The arm's catalogue: the shipped file for the paper's arm, else derived once and cached."""
    if spec == PAPER_ARM:
        text = resources.files("sph4_env").joinpath("data", CATALOGUE_FILE).read_text()
        return Catalogue.from_json(json.loads(text), spec)
    return derive_catalogue(spec)


def _paper_label(fixed: Mapping[int, float]) -> str | None:
    paper = {JOINT_NAMES[j]: _to_paper(j, v) for j, v in fixed.items()}
    for label, values in PAPER_SETS.items():
        if values.keys() == paper.keys() and all(abs(values[k] - paper[k]) < 1e-9 for k in values):
            return label
    return None


def _to_paper(joint: int, value: float) -> float:
    return round(math.degrees(value), 10) + 0.0 if REVOLUTE[joint] else round(float(value), 10) + 0.0


def _from_paper(joint: int, value: float) -> float:
    return math.radians(value) if REVOLUTE[joint] else float(value)


def _spec_json(spec: ArmSpec) -> dict:
    lower, upper = spec.paper_limits()
    return {"d1": float(spec.d1), "d4": float(spec.d4), "lower": [round(float(v), 10) for v in lower],
            "upper": [round(float(v), 10) for v in upper], "continuous": list(spec.continuous)}


def write_shipped_catalogue(path: Path | None = None) -> Path:
    """Derive the paper arm's catalogue and write it (atomically) where the package reads it."""
    path = path or Path(__file__).with_name("data") / CATALOGUE_FILE
    return atomic_write_text(path, json.dumps(derive_catalogue(PAPER_ARM).to_json(), indent=1) + "\n")


# ============================================================================================ CLI
def _table(cat: Catalogue) -> str:
    lines = [(f"Singular sets of the spherical arm (d1 = {cat.spec.d1:g} mm, d4 = {cat.spec.d4:g} mm); "
              "degrees for q1, q3, mm for q2, q4"),
             f"{'#':>3}  {'type':>4}  {'fixed joints':<28}  {'paper':<5}  {'implied by':>10}",
             "-" * 60]
    for i, s in enumerate(cat.sets):
        fixed = ", ".join(f"{k} = {v:g}" for k, v in s.fixed_paper_units().items())
        implied = "" if s.implied_by is None else f"#{s.implied_by}"
        lines.append(f"{i:>3}  {s.type:>4}  {fixed:<28}  {s.paper or '-':<5}  {implied:>10}")
    n_min = len(cat.minimal_sets())
    lines.append(f"{len(cat.sets)} sets, {n_min} not implied by another")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m sph4_env.singular", description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print the catalogue as JSON")
    parser.add_argument("--derive", action="store_true", help="derive with sympy instead of reading the shipped file")
    args = parser.parse_args(argv)
    cat = derive_catalogue(PAPER_ARM) if args.derive else catalogue(PAPER_ARM)
    if args.json:
        json.dump({"sets": [s.to_json() for s in cat.sets]}, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(_table(cat))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
