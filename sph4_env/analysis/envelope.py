"""The reach-envelope paper's envelope: the 7-DOF fingertip model's singular surfaces, its outer boundary,
cross-sections, the 9-DOF sweep along the shoulder's two translations, and their Monte-Carlo check.

The pipeline (the reach-envelope paper, sections 4–5):

1. **Singular sets of Φ** (eq. 26, :func:`sph4_env.analysis.reference_models.fingertip_7dof`) from the generic
   rank-deficiency analysis (:func:`sph4_env.analysis.rank_deficiency.analyse`). It takes ~40 s of sympy, so the
   sets are shipped in ``sph4_env/data/envelope_7dof.json`` (written by ``scripts/generate_catalogue.py``,
   checked against a fresh derivation by ``tests/test_envelope.py``), as the spherical arm's catalogue is.
2. **Singular surfaces**: each non-implied set substituted into Φ (eq. 13), its free joints sampled over
   their ranges — on a grid for sets of constant coordinates, by Gauss–Newton projection of random joint
   vectors onto the set's relations otherwise (:func:`sample_set`).
3. **Outer boundary**: the workspace boundary lies on the singular surfaces and every surface point is
   reachable, so the farthest surface point along a ray from the shoulder centre *is* the envelope's
   outer boundary in that direction (the boundary of the envelope's star hull seen from the shoulder;
   inner voids and barriers are drawn, not bounded). Directions are binned on an equi-angular cube map
   (:class:`DirectionBins`, ~1° bins, no pole crowding). The boundary's patches are a greedy cover of
   the bins by the constant-coordinate sets whose samples attain the bins' maxima (:func:`outer_boundary`),
   each listed with the share of directions it bounds; the sets with relations only ever attain a
   maximum where a constant set does too, in the bin or a neighbour (``Boundary.uncovered`` counts the
   exceptions).
4. **Cross-sections** at z = z0: every surface sample near the plane is projected onto it (the plane
   equation added to the set's relations), giving the surfaces' traces (:func:`cross_section`); the
   outer boundary in the plane is the farthest trace point along each of 360 rays from (0, 0, z0).
5. **The 9-DOF sweep** (eq. 27): for each constant-coordinate outer patch Φ_i(û), Γ(p) = Φ_i(û) +
   [q1, q2, 0] with p = [q1, q2, û], handed to the same generic analysis (:func:`sweep_sets`; shipped in
   the same JSON); the sweep's singular sets substituted into Γ are the 9-DOF envelope's candidate
   surfaces, and its outer boundary is found as in 3.
6. **Validation** (:func:`validate`): a Monte-Carlo cloud of fingertip positions from joint vectors drawn
   uniformly in the ranges of motion must not lie beyond the outer boundary (by more than a stated
   tolerance); along 360 rays in each cross-section plane the boundary is compared with the farthest
   point of the cloud's slab at that plane, as drawn and after a constrained ascent in joint space from
   the slab's best points per ray (:func:`search_along_rays`) — uniform sampling reaches the 9-DOF
   boundary slowly (q1 and q2 must both be near a limit while the arm is stretched), the ascent does not
   depend on luck. Neither uses the singular sets.

Lengths are in the units of eq. 26 (the paper names none; upper arm 20, forearm 15, hand 10), angles in
radians unless a name says degrees. ``scripts/plot_envelope.py`` draws all of it.

Reconstructed from the OCR'd seed (each checked in ``tests/test_envelope.py``):

* eq. 26's first row: the sign inside its s8 term (see :func:`~sph4_env.analysis.reference_models.fingertip_7dof`);
* the worked sweep of section 5: the printed patch [35 cos u cos v, 35 cos u sin v, 35 sin v] and the
  Jacobian printed beside it agree with each other, but from them the rank condition cannot give ζ4 or ζ5;
  the patch is the hemisphere [35 cos u cos v, 35 sin u cos v, 35 sin v] (y's u and v exchanged, and with
  them row 2's u and v entries of the Jacobian), and its "−θ ≤ v" is 0 ≤ v (v = 0 in ζ6 can only be a
  limit): with both, the analysis gives ζ1 … ζ6;
* the translations' range: the paper gives none for the 9-DOF model but its example's ±1.5
  (``SWEEP_LIMIT``).
"""

from __future__ import annotations

import functools
import json
import math
import numbers
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from sph4_env.files import atomic_write_text

__all__ = [
    "ENVELOPE_FILE",
    "SWEEP_LIMIT",
    "Boundary",
    "DirectionBins",
    "Envelope",
    "EnvelopeData",
    "EnvelopeOptions",
    "PlaneCheck",
    "PositionMap",
    "RayComparison",
    "Section",
    "SetSamples",
    "SurfaceSet",
    "Validation",
    "cross_section",
    "derive_envelope_data",
    "envelope_data",
    "fingertip_map",
    "monte_carlo",
    "nine_dof_envelope",
    "outer_boundary",
    "plane_clouds",
    "ray_profile",
    "sample_set",
    "sample_sets",
    "search_along_rays",
    "seven_dof_envelope",
    "sweep_map",
    "sweep_sets",
    "validate",
    "write_shipped_envelope_data",
]

ENVELOPE_FILE = "envelope_7dof.json"
#: The shoulder translations' range, ±1.5 length units: the paper's worked example of the sweep (section 5)
#: is the only place that gives one.
SWEEP_LIMIT = 1.5
SWEEP_JOINTS = ("q1", "q2")
#: A set's sample within this fraction of the reach of its bin's maximum "attains" the outer boundary.
ON_BOUNDARY_REL = 1e-3
#: A patch must attain the boundary in this many direction bins to count as one of its patches
#: (fewer: it only touches the boundary along another patch's edge).
MIN_PATCH_BINS = 10


# ============================================================================================ data
@dataclass(frozen=True)
class SurfaceSet:
    """One singular set in the form the geometry needs: floats, joint names, relations as sympy text.

    Attributes:
        index: Position in the analysis' list of sets (what ``implied_by`` refers to).
        type: 1, 2 or 3 (:class:`sph4_env.analysis.rank_deficiency.SingularSet`).
        fixed: Joint name -> value (rad or length units) for every joint constant on the set.
        exact: Joint name -> the value as sympy text (``-11*pi/18``), for labels and closed forms.
        at_limit: The joints held at a limit.
        free: The joints left free, in the map's joint order.
        relations: Expressions (sympy text) in the free joints that vanish on the set.
        numpy: The same expressions as the source of a numpy function of the free joints returning them
            (sympy's lambdify with common subexpressions): what sampling evaluates, generated once with
            the sets, so that loading them needs no sympy (lambdifying 200 sets takes seconds).
        implied_by: Index of a set with fewer constraints that contains this one, or ``None``.
        complete: ``False`` where the analysis left unsolved minors as relations.
    """

    index: int
    type: int
    fixed: Mapping[str, float]
    exact: Mapping[str, str]
    at_limit: tuple[str, ...]
    free: tuple[str, ...]
    relations: tuple[str, ...] = ()
    numpy: str = ""
    implied_by: int | None = None
    complete: bool = True

    @classmethod
    def from_singular_set(cls, index: int, s, joint_order: Sequence[str]) -> SurfaceSet:
        import inspect

        from ._sympy import sympy as sp

        free = tuple(j for j in joint_order if j in {str(f) for f in s.free})
        source = ""
        if s.relations:
            symbols = [sp.Symbol(n, real=True) for n in free]
            source = inspect.getsource(sp.lambdify(symbols, list(s.relations), "numpy", cse=True))
        return cls(index=index, type=s.type, fixed={str(k): float(v) for k, v in s.fixed.items()},
                   exact={str(k): str(sp.nsimplify(v)) if isinstance(v, float) else str(v)
                          for k, v in s.fixed.items()},
                   at_limit=tuple(str(j) for j in s.at_limit), free=free,
                   relations=tuple(str(r) for r in s.relations),
                   numpy=source, implied_by=s.implied_by,
                   complete=s.complete)

    def to_json(self) -> dict:
        return {"index": self.index, "type": self.type, "fixed": dict(self.fixed), "exact": dict(self.exact),
                "at_limit": list(self.at_limit), "free": list(self.free), "relations": list(self.relations),
                "numpy": self.numpy, "implied_by": self.implied_by, "complete": self.complete}

    @classmethod
    def from_json(cls, d: Mapping) -> SurfaceSet:
        return cls(index=d["index"], type=d["type"], fixed=dict(d["fixed"]), exact=dict(d["exact"]),
                   at_limit=tuple(d["at_limit"]), free=tuple(d["free"]), relations=tuple(d["relations"]),
                   numpy=d["numpy"], implied_by=d["implied_by"], complete=d["complete"])

    @property
    def constant(self) -> bool:
        """True when the set is joints at constants and free joints only (no relations among them)."""
        return not self.relations

    def label(self) -> str:
        """``q4 = -11*pi/18, q5 = 0 [q4 at limit]`` plus ``+ k relations`` where there are any."""
        text = ", ".join(f"{j} = {v}" for j, v in self.exact.items()) or "everywhere"
        if self.relations:
            text += f" + {len(self.relations)} relation{'s' * (len(self.relations) > 1)}"
        if self.at_limit:
            text += " [" + ", ".join(self.at_limit) + " at limit]"
        return text


@dataclass(frozen=True)
class EnvelopeData:
    """The cached symbolic part: the 7-DOF model's sets and, per swept patch, the sweep's sets."""

    sets: tuple[SurfaceSet, ...]
    patches: tuple[int, ...]  # indices (into sets) of the constant-coordinate outer patches that are swept
    sweep: Mapping[int, tuple[SurfaceSet, ...]]  # patch index -> singular sets of Γ over (q1, q2, free)
    sweep_limit: float = SWEEP_LIMIT
    seconds: Mapping[str, float] = field(default_factory=dict)

    def minimal(self) -> list[SurfaceSet]:
        """The sets not implied by another (their union is every singular configuration)."""
        return [s for s in self.sets if s.implied_by is None]

    def to_json(self) -> dict:
        return {"model": "fingertip_7dof (the reach-envelope paper, eq. 26)", "sweep_limit": self.sweep_limit,
                "seconds": dict(self.seconds), "sets": [s.to_json() for s in self.sets],
                "patches": list(self.patches),
                "sweep": {str(k): [s.to_json() for s in v] for k, v in self.sweep.items()}}

    @classmethod
    def from_json(cls, d: Mapping) -> EnvelopeData:
        return cls(sets=tuple(SurfaceSet.from_json(s) for s in d["sets"]), patches=tuple(d["patches"]),
                   sweep={int(k): tuple(SurfaceSet.from_json(s) for s in v) for k, v in d["sweep"].items()},
                   sweep_limit=d["sweep_limit"], seconds=dict(d.get("seconds", {})))


# ============================================================================================ position maps
@dataclass
class PositionMap:
    """A fingertip position map in numpy form over a box of joints.

    Attributes:
        names: Joint names, in the order of the columns of a joint array.
        lower, upper: (n,) joint ranges (rad or length units).
        position: Joint array (N, n) -> fingertip positions (N, 3).
        height: Joint array (N, n) -> z (N,) alone, cheaper than ``position`` (used to pick the samples
            near a cross-section plane before computing their x and y).
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    position: object
    height: object

    def column(self, name: str) -> int:
        return self.names.index(name)


@functools.cache
def fingertip_map() -> PositionMap:
    """Eq. 26 as numpy, over q3…q8 (q9 does not move the fingertip), with the paper's ranges of motion."""
    from sph4_env.analysis.reference_models import fingertip_7dof

    from ._sympy import sympy as sp

    phi, joints, limits = fingertip_7dof()
    active = [j for j in joints if any(e.has(j) for e in phi)]
    f = sp.lambdify(active, phi, "numpy", cse=True)
    z_joints = [k for k, j in enumerate(active) if phi[2].has(j)]
    f_z = sp.lambdify([active[k] for k in z_joints], phi[2], "numpy", cse=True)

    def position(q: np.ndarray) -> np.ndarray:
        xyz = f(*q.T)
        return np.stack(np.broadcast_arrays(*xyz), axis=-1)

    def height(q: np.ndarray) -> np.ndarray:
        return np.broadcast_to(f_z(*q[:, z_joints].T), q.shape[:1])

    return PositionMap(tuple(map(str, active)), np.array([float(limits[j][0]) for j in active]),
                       np.array([float(limits[j][1]) for j in active]), position, height)


@functools.cache
def sweep_map(limit: float = SWEEP_LIMIT) -> PositionMap:
    """The 9-DOF fingertip over (q1, q2, q3…q8): eq. 26 plus ψ(q1, q2) = [q1, q2, 0] (eq. 27, R = I)."""
    seven = fingertip_map()

    def position(q: np.ndarray) -> np.ndarray:
        p = seven.position(q[:, 2:])
        p[:, 0] += q[:, 0]
        p[:, 1] += q[:, 1]
        return p

    return PositionMap(SWEEP_JOINTS + seven.names, np.r_[-limit, -limit, seven.lower],
                       np.r_[limit, limit, seven.upper], position, lambda q: seven.height(q[:, 2:]))


# ============================================================================================ symbolic part
def _analyse_fingertip():
    from sph4_env.analysis.rank_deficiency import analyse
    from sph4_env.analysis.reference_models import fingertip_7dof

    return analyse(*fingertip_7dof())


def sweep_sets(patch: SurfaceSet, limit: float = SWEEP_LIMIT) -> list[SurfaceSet]:
    """The singular sets of the sweep Γ(p) = Φ_i(û) + [q1, q2, 0] of one constant-coordinate patch.

    Φ_i is eq. 26 with the patch's fixed joints substituted (exactly), û its free joints with their
    ranges, q1, q2 in ± ``limit``; Γ goes to the generic :func:`sph4_env.analysis.catalogue.find_singular_sets`.
    The returned sets are over the joints ``(q1, q2, *û)``; their ``fixed`` does not repeat the patch's.
    """
    from sph4_env.analysis.catalogue import find_singular_sets
    from sph4_env.analysis.reference_models import fingertip_7dof

    from ._sympy import sympy as sp

    if not patch.constant:
        raise ValueError(f"set #{patch.index} has relations among its free joints; only a patch Φ_i(û) "
                         "with constant coordinates can be swept")
    phi, joints, limits = fingertip_7dof()
    by_name = {str(j): j for j in joints}
    subs = {by_name[k]: sp.sympify(v) for k, v in patch.exact.items()}
    q1, q2 = sp.symbols("q1 q2", real=True)
    gamma = [sp.expand(phi[0].subs(subs)) + q1, sp.expand(phi[1].subs(subs)) + q2, sp.expand(phi[2].subs(subs))]
    free = [by_name[n] for n in patch.free]
    lim = sp.nsimplify(limit, rational=True)
    sweep_limits = {q1: (-lim, lim), q2: (-lim, lim), **{j: limits[j] for j in free}}
    order = [str(q1), str(q2), *patch.free]
    return [SurfaceSet.from_singular_set(i, s, order)
            for i, s in enumerate(find_singular_sets(gamma, [q1, q2, *free], sweep_limits))]


def derive_envelope_data(sweep_limit: float = SWEEP_LIMIT, analysis=None) -> EnvelopeData:
    """Run the symbolic part afresh: the 7-DOF analysis, its outer patches, and each patch's sweep (~80 s).

    ``analysis``: a :class:`~sph4_env.analysis.rank_deficiency.Analysis` of ``fingertip_7dof()`` already at hand
    (the tests share one), else it is run here (~45 s).
    """
    start = time.perf_counter()
    analysis = analysis or _analyse_fingertip()
    order = fingertip_map().names
    sets = tuple(SurfaceSet.from_singular_set(i, s, order) for i, s in enumerate(analysis.sets))
    t_sets = time.perf_counter() - start
    boundary = outer_boundary(sample_sets(fingertip_map(), [s for s in sets if s.implied_by is None]))
    patches = tuple(sorted(p.set.index for p in boundary.patches))
    start = time.perf_counter()
    sweep = {i: tuple(sweep_sets(sets[i], sweep_limit)) for i in patches}
    return EnvelopeData(sets=sets, patches=patches, sweep=sweep, sweep_limit=sweep_limit,
                        seconds={"fingertip_analysis": round(t_sets, 1),
                                 "sweep_analyses": round(time.perf_counter() - start, 1)})


@functools.cache
def envelope_data() -> EnvelopeData:
    """The shipped symbolic part (``sph4_env/data/envelope_7dof.json``); derived afresh if it is missing."""
    path = resources.files("sph4_env") / "data" / ENVELOPE_FILE
    if path.is_file():
        return EnvelopeData.from_json(json.loads(path.read_text()))
    return derive_envelope_data()


def write_shipped_envelope_data(path: Path | None = None) -> Path:
    """Derive the envelope's symbolic part and write it (atomically) where the package reads it."""
    path = path or Path(__file__).parents[1] / "data" / ENVELOPE_FILE
    return atomic_write_text(path, json.dumps(derive_envelope_data().to_json(), indent=1) + "\n")


# ============================================================================================ sampling
#: Grid points per free joint for a constant-coordinate set with 1, 2 or 3 free joints.
#: Grid spacing of a constant-coordinate set at density 1, length units at the fingertip: each free joint
#: gets range × (fingertip speed per unit of it) / spacing points, so a shoulder slide of ±1.5 gets a few
#: and a shoulder rotation of 180° (lever ~45) some 180.
GRID_SPACING = 0.8
GRID_MAX_POINTS = 200_000  # at density 1; a set's grid is shrunk evenly to stay under it (× density²)
GRID_MAX_PER_JOINT = 600


@functools.cache
def _relation_function(source: str):
    """The relations' residual (N, k) -> (N, r), compiled from their shipped numpy source (no sympy)."""
    namespace = dict(vars(np))
    exec(compile(source, "<singular set relations>", "exec"), namespace)  # noqa: S102 -- sympy-written, shipped
    f = namespace["_lambdifygenerated"]

    def residual(x: np.ndarray) -> np.ndarray:
        out = f(*x.T)
        return np.stack([np.broadcast_to(o, x.shape[:1]) for o in out], axis=-1)

    return residual


def _gauss_newton(residual, x: np.ndarray, lower: np.ndarray, upper: np.ndarray, iterations: int = 10,
                  tol: float = 1e-9) -> np.ndarray:
    """Project the rows of x (N, k) onto {residual = 0} by Gauss–Newton; returns the rows that landed in the box.

    Minimum-norm steps when there are at most k equations, least squares otherwise; the Jacobian by forward
    differences (the relations are short trigonometric polynomials: cheaper than lambdifying derivatives).
    """
    k = x.shape[1]
    eye = np.eye(k)
    for _ in range(iterations):
        r = residual(x)
        jac = np.stack([(residual(x + 1e-7 * eye[i]) - r) / 1e-7 for i in range(k)], axis=-1)  # (N, r, k)
        jt = np.swapaxes(jac, 1, 2)
        if r.shape[1] <= k:
            a = jac @ jt
            a += (1e-10 * np.trace(a, axis1=1, axis2=2)[:, None, None] + 1e-14) * np.eye(r.shape[1])
            x = x - (jt @ np.linalg.solve(a, r[..., None]))[..., 0]
        else:
            a = jt @ jac
            a += (1e-10 * np.trace(a, axis1=1, axis2=2)[:, None, None] + 1e-14) * eye
            x = x - np.linalg.solve(a, jt @ r[..., None])[..., 0]
    with np.errstate(invalid="ignore"):
        ok = np.all(np.isfinite(x), axis=1) & (np.abs(residual(x)).max(axis=1) < tol)
    ok &= np.all((x >= lower - 1e-9) & (x <= upper + 1e-9), axis=1)
    return np.clip(x[ok], lower, upper)


def _template(pmap: PositionMap, fixed: Mapping[str, float], cols: list[int], lo: np.ndarray,
              hi: np.ndarray) -> np.ndarray:
    """A joint vector with the fixed joints set and the free ones at mid-range (NaN: neither)."""
    q = np.full(len(pmap.names), np.nan)
    for name, value in fixed.items():
        q[pmap.column(name)] = value
    q[cols] = (lo + hi) / 2
    return q


def _grid_sizes(pmap: PositionMap, template: np.ndarray, cols: list[int], density: float,
                rng: np.random.Generator) -> list[int]:
    """Grid points per free joint: its range times the fingertip's speed per unit of it, over the spacing.

    The speed is the largest, over 16 random vectors of the free box, of |∂Φ/∂q_i| (central differences):
    the grid is fine enough where the joint moves the fingertip fastest; a prismatic joint with a short
    range gets few points and a long lever many.
    """
    lo, hi = pmap.lower[cols], pmap.upper[cols]
    q = np.repeat(template[None], 16, axis=0)
    q[:, cols] = lo + (hi - lo) * rng.random((16, len(cols)))
    sizes = []
    for k, c in enumerate(cols):
        h = 1e-6 * (hi[k] - lo[k])
        up, down = q.copy(), q.copy()
        up[:, c] += h
        down[:, c] -= h
        speed = np.max(np.linalg.norm(pmap.position(up) - pmap.position(down), axis=1)) / (2 * h)
        sizes.append((hi[k] - lo[k]) * speed * density / GRID_SPACING)
    sizes = np.clip(np.asarray(sizes), 2, GRID_MAX_PER_JOINT)
    cap = GRID_MAX_POINTS * density**2
    if np.prod(sizes) > cap:
        sizes = np.maximum(sizes * (cap / np.prod(sizes)) ** (1 / len(sizes)), 2)
    return [math.ceil(n) for n in sizes]


def sample_set(pmap: PositionMap, s: SurfaceSet, *, base: Mapping[str, float] | None = None,
               density: float = 1.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Joint vectors (N, n) on a singular set: its fixed joints at their values, its free joints sampled.

    Constant-coordinate sets: a grid over the free joints' ranges with a spacing of about
    ``GRID_SPACING / density`` at the fingertip (:func:`_grid_sizes`). Sets with relations: random vectors
    in the free box projected onto the relations (:func:`_gauss_newton`), ~4000 × density per free
    dimension left. ``base`` fixes further joints (the patch's, for a sweep set) before the set's own.
    """
    rng = rng or np.random.default_rng(s.index)
    cols = [pmap.column(n) for n in s.free]
    lo, hi = pmap.lower[cols], pmap.upper[cols]
    template = _template(pmap, {**(base or {}), **s.fixed}, cols, lo, hi)
    missing = [n for n, v in zip(pmap.names, template) if np.isnan(v)]
    if missing:
        raise ValueError(f"set #{s.index}: joints {missing} are neither fixed nor free")
    k = len(cols)
    if s.constant:
        if k:
            sizes = _grid_sizes(pmap, template, cols, density, rng)
            axes = [np.linspace(a, b, n) for a, b, n in zip(lo, hi, sizes)]
            x = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, k)
        else:
            x = np.zeros((1, 0))
    else:
        dim = max(k - len(s.relations), 1)
        m = round(min(4000 * dim, 12_000) * density)
        x = _gauss_newton(_relation_function(s.numpy), lo + (hi - lo) * rng.random((m, k)), lo, hi)
    q = np.repeat(template[None], len(x), axis=0)
    q[:, cols] = x
    return q


# ============================================================================================ directions
class DirectionBins:
    """Equi-angular cube-map bins of directions: 6·n² bins of about 90°/n, no crowding at the poles.

    :meth:`index` maps points (N, 3) to bin numbers (N,); :attr:`neighbours` lists, per bin, the bins around
    it, across cube faces too (about 9, centres within 2 bin widths; used to compare a point with its bin's
    surroundings).
    """

    def __init__(self, n: int = 96):
        self.n = n
        self.size = 6 * n * n
        c = (np.arange(n) + 0.5) / n * 2 - 1
        a, b = np.meshgrid(np.tan(c * math.pi / 4), np.tan(c * math.pi / 4), indexing="ij")
        one = np.ones_like(a)
        faces = []
        for axis in range(3):
            for sign in (1.0, -1.0):
                v = [None, None, None]
                others = [i for i in range(3) if i != axis]
                v[axis], v[others[0]], v[others[1]] = sign * one, a, b
                faces.append(np.stack(v, axis=-1).reshape(-1, 3))
        centres = np.concatenate(faces)
        self.centres = centres / np.linalg.norm(centres, axis=1, keepdims=True)
        self.width = math.pi / 2 / n  # rad, at a face's centre

    def index(self, p: np.ndarray) -> np.ndarray:
        mag = np.abs(p)
        axis = np.argmax(mag, axis=1)
        rows = np.arange(len(p))
        major = p[rows, axis]
        face = 2 * axis + (major < 0)
        others = np.array([[1, 2], [0, 2], [0, 1]])[axis]
        with np.errstate(invalid="ignore", divide="ignore"):
            a = p[rows, others[:, 0]] / np.abs(major)
            b = p[rows, others[:, 1]] / np.abs(major)
        ia = np.clip(((np.arctan(a) / (math.pi / 4) + 1) / 2 * self.n).astype(int), 0, self.n - 1)
        ib = np.clip(((np.arctan(b) / (math.pi / 4) + 1) / 2 * self.n).astype(int), 0, self.n - 1)
        return (face * self.n + ia) * self.n + ib

    @functools.cached_property
    def neighbours(self) -> np.ndarray:
        """(size, k) per bin, the bins around it (padded with the bin itself), across cube faces too.

        Found by probing: each bin's centre direction is moved by up to one bin width along two tangent
        directions (a 5 × 5 pattern) and the probes are binned; whatever bins they land in are the bin's
        neighbours.
        """
        c = self.centres
        helper = np.where(np.abs(c[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        t1 = np.cross(c, helper)
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = np.cross(c, t1)
        steps = np.array([-1.0, -0.5, 0.0, 0.5, 1.0]) * self.width
        probes = [self.index(c + a * t1 + b * t2) for a in steps for b in steps]
        found = np.sort(np.stack(probes, axis=1), axis=1)
        found = np.where(np.diff(found, axis=1, prepend=-1) == 0, np.arange(self.size)[:, None], found)
        return found

    def dilate(self, values: np.ndarray) -> np.ndarray:
        """Per bin, the largest value over the bin and its neighbours (-inf stays where all are -inf)."""
        return values[self.neighbours].max(axis=1)


# ============================================================================================ samples
@dataclass
class SetSamples:
    """Joint vectors and fingertip positions on each of a list of sets.

    Attributes:
        pmap: The position map the sets belong to.
        sets: The sets.
        base: Per set (by position in ``sets``), joints fixed before the set's own (a swept patch's).
        joints: Per set, its joint vectors (N_i, n).
        positions: Per set, the fingertip positions (N_i, 3).
        refined: Per set, whether it was resampled densely (it comes near the outer boundary).
        seconds: Time taken.
    """

    pmap: PositionMap
    sets: list[SurfaceSet]
    base: Mapping[int, Mapping[str, float]]
    joints: list[np.ndarray]
    positions: list[np.ndarray]
    refined: np.ndarray
    seconds: float

    def stacked(self, only: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """All positions (M, 3) and the index of the set of each (M,), optionally of some sets only."""
        keep = range(len(self.sets)) if only is None else np.flatnonzero(only)
        pts = [self.positions[i] for i in keep if len(self.positions[i])]
        own = [np.full(len(self.positions[i]), i) for i in keep if len(self.positions[i])]
        return (np.concatenate(pts), np.concatenate(own)) if pts else (np.zeros((0, 3)), np.zeros(0, int))


def _bin_maxima(size: int, bins_of: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(size,) the largest of ``radii`` per bin number in ``bins_of`` (-inf where a bin has none)."""
    radius = np.full(size, -np.inf)
    np.maximum.at(radius, bins_of, radii)
    return radius


def sample_sets(pmap: PositionMap, sets: Sequence[SurfaceSet], *, base: Mapping[int, Mapping[str, float]] | None = None,
                bins: DirectionBins | None = None, coarse: float = 0.3, fine: float = 1.0,
                margin: float = 0.03) -> SetSamples:
    """Sample every set coarsely, then resample densely the sets that come near the outer boundary.

    A set is resampled (density ``fine``) when one of its coarse samples lies within ``margin`` × reach of
    the coarse boundary's radius around its direction (the bin and its neighbours); the others keep their
    coarse samples: they are inside, and only drawn.
    """
    start = time.perf_counter()
    bins = bins or DirectionBins()
    base = dict(base or {})
    joints = [sample_set(pmap, s, base=base.get(i), density=coarse) for i, s in enumerate(sets)]
    positions = [pmap.position(q) if len(q) else np.zeros((0, 3)) for q in joints]
    all_points = np.concatenate([p for p in positions if len(p)])
    radius = bins.dilate(_bin_maxima(bins.size, bins.index(all_points), np.linalg.norm(all_points, axis=1)))
    reach = float(np.linalg.norm(all_points, axis=1).max())
    refined = np.zeros(len(sets), dtype=bool)
    for i, p in enumerate(positions):
        if len(p) and (np.linalg.norm(p, axis=1) - radius[bins.index(p)]).max() > -margin * reach:
            refined[i] = fine != coarse
            if refined[i]:
                joints[i] = sample_set(pmap, sets[i], base=base.get(i), density=fine)
                positions[i] = pmap.position(joints[i]) if len(joints[i]) else np.zeros((0, 3))
    return SetSamples(pmap, list(sets), base, joints, positions, refined, time.perf_counter() - start)


# ============================================================================================ outer boundary
@dataclass(frozen=True)
class Patch:
    """One set's share of the outer boundary: the set, its position in the sampled list, its bins."""

    set: SurfaceSet
    position: int
    bins: int
    solid_angle_fraction: float


@dataclass
class Boundary:
    """The outer boundary of an envelope: the farthest singular-surface sample per direction bin.

    Attributes:
        bins: The direction binning.
        radius: (bins.size,) farthest sample distance from the origin per bin (-inf: no sample).
        points: (M, 3) the samples that attain their bin's maximum (within ``ON_BOUNDARY_REL`` of reach).
        owners: (M,) position (in the sampled list) of the set each of those points belongs to.
        patches: The constant-coordinate sets that make up the boundary: a greedy cover of the boundary
            bins (each patch attains the maximum in at least ``MIN_PATCH_BINS`` bins not covered yet).
        uncovered: Boundary bins whose maximum no patch attains, in the bin or a neighbour.
        reach: The largest distance of any sample from the origin.
    """

    bins: DirectionBins
    radius: np.ndarray
    points: np.ndarray
    owners: np.ndarray
    patches: list[Patch]
    uncovered: int
    reach: float

    @functools.cached_property
    def radius_dilated(self) -> np.ndarray:
        return self.bins.dilate(self.radius)

    def excess(self, p: np.ndarray) -> np.ndarray:
        """(N,) how far each point lies beyond the boundary (length units; ≤ 0 inside).

        Measured against the largest boundary radius over the point's bin and its neighbours: a bin's
        maximum is that of its samples, and the surface can rise between samples within a bin.
        """
        return np.linalg.norm(p, axis=1) - self.radius_dilated[self.bins.index(p)]


def outer_boundary(samples: SetSamples, bins: DirectionBins | None = None) -> Boundary:
    """The farthest sample per direction bin, and the patches (a greedy cover by constant sets) that form it."""
    bins = bins or DirectionBins()
    points, owners = samples.stacked()
    r = np.linalg.norm(points, axis=1)
    b = bins.index(points)
    radius = _bin_maxima(bins.size, b, r)
    reach = float(r.max())
    on = r >= radius[b] - ON_BOUNDARY_REL * reach
    # Which (set, bin) pairs attain the maximum, as one sorted array of unique pairs per set.
    pairs = np.unique(owners[on].astype(np.int64) * bins.size + b[on])
    pair_set, pair_bin = pairs // bins.size, pairs % bins.size
    starts = np.searchsorted(pair_set, np.arange(len(samples.sets) + 1))
    constant = np.array([s.constant for s in samples.sets])
    left = np.zeros(bins.size, dtype=bool)
    left[pair_bin] = True
    boundary_bins = int(left.sum())
    patches, covered = [], np.zeros(bins.size, dtype=bool)
    while True:  # greedy cover: the constant set that attains the most bins not yet covered
        hits = left[pair_bin].astype(np.int64)
        gain = np.add.reduceat(np.r_[hits, 0], starts[:-1])[: len(samples.sets)] * (np.diff(starts) > 0) * constant
        best = int(np.argmax(gain))
        if gain[best] < MIN_PATCH_BINS:
            break
        own = pair_bin[starts[best]:starts[best + 1]]
        patches.append(Patch(samples.sets[best], best, len(own), len(own) / boundary_bins))
        left[own] = False
        covered[own] = True
    near = np.zeros(bins.size, dtype=bool)
    near[bins.neighbours[covered].ravel()] = True
    attained = np.zeros(bins.size, dtype=bool)
    attained[pair_bin] = True
    uncovered = int((attained & ~near).sum())
    return Boundary(bins, radius, points[on], owners[on], patches, uncovered, reach)


# ============================================================================================ sections
@dataclass
class Section:
    """Traces of the singular surfaces in the plane z = z0.

    Attributes:
        z: The plane's height.
        points: (M, 2) trace points (x, y).
        owners: (M,) position in the sampled list of the set each point lies on.
    """

    z: float
    points: np.ndarray
    owners: np.ndarray


def cross_section(samples: SetSamples, z: float, band: float = 0.5, per_set: int = 4000) -> Section:
    """Every set's trace in z = z0: its samples within ``band`` of the plane, projected onto it.

    The projection is Gauss–Newton on the set's relations plus z(q) − z0 = 0 over its free joints, so the
    trace points are points of the set exactly in the plane (to 1e-9), not a slab of it. At most
    ``per_set`` samples per set are projected (evenly spaced in the set's sample order).
    """
    pmap = samples.pmap
    pts, owners = [], []
    for i, s in enumerate(samples.sets):
        q, p = samples.joints[i], samples.positions[i]
        if not len(q) or not s.free:
            continue
        q = q[np.abs(p[:, 2] - z) < band]
        if not len(q):
            continue
        q = q[:: -(-len(q) // per_set)]
        cols = [pmap.column(n) for n in s.free]
        rel = _relation_function(s.numpy) if s.relations else None
        template = q[:1]

        def full(x, template=template, cols=cols):
            out = np.repeat(template, len(x), axis=0)
            out[:, cols] = x
            return out

        def residual(x, rel=rel, full=full):
            dz = (pmap.position(full(x))[:, 2] - z)[:, None]
            return dz if rel is None else np.concatenate([rel(x), dz], axis=1)

        x = _gauss_newton(residual, q[:, cols], pmap.lower[cols], pmap.upper[cols], iterations=5)
        if len(x):
            pts.append(pmap.position(full(x))[:, :2])
            owners.append(np.full(len(x), i))
    return Section(z, np.concatenate(pts), np.concatenate(owners))


def _rays_best(points: np.ndarray, rays: int, half_width: float, k: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per ray, the farthest distance along it of the points in its strip, and the indices of the k farthest.

    Returns ``(farthest (rays,), best (rays, k))``: -inf and index -1 where a ray's strip has fewer points.
    Rays are handled 24 at a time, so memory is (M, 24) whatever the number of rays.
    """
    farthest = np.full(rays, -np.inf)
    best = np.full((rays, k), -1)
    cos, sin = _ray_frames(rays)
    for k0 in range(0, rays, 24):
        c, s_ = cos[k0:k0 + 24], sin[k0:k0 + 24]
        along = points[:, :1] * c + points[:, 1:2] * s_
        across = -points[:, :1] * s_ + points[:, 1:2] * c
        masked = np.where((along > 0) & (np.abs(across) <= half_width), along, -np.inf)
        if not len(points):
            continue
        farthest[k0:k0 + 24] = masked.max(axis=0)
        if k:
            kk = min(k, len(points))
            idx = np.argpartition(-masked, kk - 1, axis=0)[:kk]  # (kk, 24)
            ok = np.isfinite(np.take_along_axis(masked, idx, axis=0))
            best[k0:k0 + 24, :kk] = np.where(ok, idx, -1).T
    return farthest, best


def ray_profile(points: np.ndarray, rays: int = 360, half_width: float = 0.25) -> np.ndarray:
    """(rays,) the farthest of the (M, 2) points along each ray from the origin (NaN: none near it).

    Ray k points at k·360°/rays; a point counts for a ray when it lies ahead of the origin and within
    ``half_width`` (length units) of the ray's line; its distance along the ray is what is maximised.
    """
    farthest, _ = _rays_best(points, rays, half_width)
    return np.where(np.isfinite(farthest), farthest, np.nan)


# ============================================================================================ Monte Carlo
def _uniform_joints(pmap: PositionMap, n: int, rng: np.random.Generator) -> np.ndarray:
    return pmap.lower + (pmap.upper - pmap.lower) * rng.random((n, len(pmap.names)))


def monte_carlo(pmap: PositionMap, n: int, rng: np.random.Generator, chunk: int = 500_000) -> np.ndarray:
    """Fingertip positions (n, 3) of n joint vectors drawn uniformly in the map's ranges, in batches."""
    out = np.empty((n, 3))
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        out[start:start + m] = pmap.position(_uniform_joints(pmap, m, rng))
    return out


def plane_clouds(pmap: PositionMap, heights: Sequence[float], n: int, half_thickness: float,
                 rng: np.random.Generator, chunk: int = 1_000_000) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """Per plane z = z0, the joint vectors (M, n) and (x, y) (M, 2) of an n-sample uniform cloud's slab.

    The same cloud as :func:`monte_carlo` (joint vectors uniform in the ranges), of which only the
    points within ``half_thickness`` of a plane are kept: z is computed for every sample, x and y only for
    those near a plane.
    """
    kept: dict[float, list] = {z: [] for z in heights}
    for start in range(0, n, chunk):
        q = _uniform_joints(pmap, min(chunk, n - start), rng)
        z = pmap.height(q)
        for z0 in heights:
            near = np.abs(z - z0) < half_thickness
            if near.any():
                kept[z0].append((q[near], pmap.position(q[near])[:, :2]))
    return {z0: (np.concatenate([a for a, _ in v]), np.concatenate([b for _, b in v])) if v
            else (np.zeros((0, len(pmap.names))), np.zeros((0, 2))) for z0, v in kept.items()}


def _ray_frames(rays: int) -> tuple[np.ndarray, np.ndarray]:
    angles = np.arange(rays) * 2 * math.pi / rays
    return np.cos(angles), np.sin(angles)


def search_along_rays(pmap: PositionMap, q: np.ndarray, xy: np.ndarray, z: float, rays: int, half_width: float,
                      *, starts: int = 8, iterations: int = 150, tol: float = 1e-6) -> np.ndarray:
    """(rays,) the farthest reachable point along each ray, by constrained ascent from a cloud's best points.

    For each ray the ``starts`` cloud points (joint vectors ``q``, positions ``xy``) farthest along it within
    ``half_width`` of its line seed a projected-gradient ascent in joint space: maximise the distance along
    the ray subject to z(q) = z0 and distance across the ray = 0, within the joint ranges (a Newton step
    back onto the constraints plus a step along the objective's gradient projected onto their tangent space;
    joints at a range's end that the step would push out are held). Jacobians by forward differences.
    Only points on the constraints (to ``tol``) count. Every point is a forward-kinematics image of
    in-range joints: nothing here uses the singular sets. NaN where no cloud point is near a ray.
    """
    k = starts
    _, seeds = _rays_best(xy, rays, half_width, k)
    valid = (seeds >= 0).ravel()
    if not valid.any():
        return np.full(rays, np.nan)
    cos, sin = _ray_frames(rays)
    ray_of = np.repeat(np.arange(rays), k)
    x = q[np.maximum(seeds.ravel(), 0)].copy()
    c, s_ = cos[ray_of], sin[ray_of]
    n = x.shape[1]
    eye = np.eye(n)
    span = pmap.upper - pmap.lower

    def measures(x):  # (N, 3): along, z − z0, across
        p = pmap.position(x)
        return np.stack([p[:, 0] * c + p[:, 1] * s_, p[:, 2] - z, -p[:, 0] * s_ + p[:, 1] * c], axis=1)

    best = np.full(len(x), -np.inf)
    for step in np.geomspace(0.05, 2e-4, iterations):  # step length in units of the joint ranges
        m = measures(x)
        feasible = (np.abs(m[:, 1]) < tol) & (np.abs(m[:, 2]) < tol)
        best = np.where(feasible, np.maximum(best, m[:, 0]), best)
        jac = np.stack([(measures(x + 1e-7 * span * eye[i]) - m) / (1e-7 * span[i]) for i in range(n)], axis=2)
        hold = np.zeros_like(x, dtype=bool)
        for _ in range(2):  # the second pass holds the joints the first one pushed out of range
            g = np.where(hold, 0.0, jac[:, 0, :])
            a = np.where(hold[:, None, :], 0.0, jac[:, 1:, :])  # (N, 2, n)
            aat = a @ np.swapaxes(a, 1, 2) + 1e-12 * np.eye(2)
            pinv = np.swapaxes(a, 1, 2) @ np.linalg.inv(aat)  # (N, n, 2)
            tangent = g - (pinv @ (a @ g[..., None]))[..., 0]
            norm = np.linalg.norm(tangent / span, axis=1, keepdims=True) + 1e-300
            delta = -(pinv @ m[:, 1:, None])[..., 0] + step * tangent / norm
            hold |= ((x <= pmap.lower) & (delta < 0)) | ((x >= pmap.upper) & (delta > 0))
        x = np.clip(x + delta, pmap.lower, pmap.upper)
    m = measures(x)
    feasible = (np.abs(m[:, 1]) < tol) & (np.abs(m[:, 2]) < tol)
    best = np.where(feasible, np.maximum(best, m[:, 0]), best)
    best = np.where(valid, best, -np.inf).reshape(rays, k).max(axis=1)
    return np.where(np.isfinite(best), best, np.nan)


# ============================================================================================ the pipeline
@dataclass(frozen=True)
class EnvelopeOptions:
    """Sizes of the computation and of its check (the command line's flags)."""

    planes: tuple[float, ...] = (0.0, 20.0)  # cross-section heights (the paper's Figures 7–8)
    rays: int = 360  # rays per cross-section plane
    ray_half_width: float = 1.0  # length units: a point counts for a ray within this of its line (both sides)
    cloud: int = 1_000_000  # joint samples of the cloud checked against the 3-D outer boundary
    plane_cloud: int = 10_000_000  # joint samples whose slabs at the planes are checked along the rays
    slab: float = 0.25  # half-thickness of a plane's slab of the cloud, length units
    tolerance_rel: float = 1e-3  # a cloud point farther out than the boundary by this × reach is "outside"
    coarse: float = 0.3  # sampling density of every set (grid spacing GRID_SPACING / density)
    fine: float = 1.0  # sampling density of the sets that come near the outer boundary
    search_steps: int = 150  # iterations of the constrained ascent from the cloud's best points per ray
    search_starts: int = 8  # the cloud's best points per ray that seed it
    seed: int = 0

    def __post_init__(self) -> None:
        """Every size checked before anything is computed: ``ValueError`` naming the field and its range."""
        for name in ("rays", "cloud", "plane_cloud", "search_steps", "search_starts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
                raise ValueError(f"{name} = {value!r} must be an integer >= 1")
        for name in ("ray_half_width", "slab", "tolerance_rel", "coarse", "fine"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value!r} must be finite and > 0")
        if not self.planes or not all(isinstance(z, numbers.Real) and math.isfinite(z) for z in self.planes):
            raise ValueError(f"planes = {self.planes!r} must be one or more finite heights")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise ValueError(f"seed = {self.seed!r} must be an integer >= 0")


@dataclass
class Envelope:
    """One model's envelope: its singular sets' samples, outer boundary, and cross-sections.

    Attributes:
        name: ``"7-DOF"`` or ``"9-DOF"``.
        samples: The sets and their samples (for the 9-DOF model: every swept patch's sweep sets).
        patch_of: Per sampled set, the 7-DOF set it sweeps (9-DOF) or ``None`` (7-DOF).
        boundary: The outer boundary.
        sections: Height -> the sets' traces in that plane.
        profiles: Height -> (rays,) the traces' farthest point along each ray from (0, 0, z).
        seconds: Time to compute, by step.
    """

    name: str
    samples: SetSamples
    patch_of: list[int | None]
    boundary: Boundary
    sections: dict[float, Section]
    profiles: dict[float, np.ndarray]
    seconds: dict[str, float]


def _envelope(name: str, pmap: PositionMap, sets: list[SurfaceSet], base: dict, patch_of: list,
              opts: EnvelopeOptions) -> Envelope:
    t0 = time.perf_counter()
    samples = sample_sets(pmap, sets, base=base, coarse=opts.coarse, fine=opts.fine)
    t1 = time.perf_counter()
    boundary = outer_boundary(samples)
    t2 = time.perf_counter()
    sections = {z: cross_section(samples, z) for z in opts.planes}
    profiles = {z: ray_profile(sec.points, opts.rays, opts.ray_half_width) for z, sec in sections.items()}
    t3 = time.perf_counter()
    return Envelope(name, samples, patch_of, boundary, sections, profiles,
                    {"sample": t1 - t0, "boundary": t2 - t1, "sections": t3 - t2})


def seven_dof_envelope(data: EnvelopeData | None = None, opts: EnvelopeOptions = EnvelopeOptions()) -> Envelope:
    """The 7-DOF model's envelope from its non-implied singular sets (the paper's section 4)."""
    sets = (data or envelope_data()).minimal()
    return _envelope("7-DOF", fingertip_map(), sets, {}, [None] * len(sets), opts)


def nine_dof_envelope(data: EnvelopeData | None = None, opts: EnvelopeOptions = EnvelopeOptions()) -> Envelope:
    """The 9-DOF envelope: every outer patch swept along ψ(q1, q2), the sweep's non-implied sets (section 5)."""
    data = data or envelope_data()
    sets, base, patch_of = [], {}, []
    for index in data.patches:
        for s in data.sweep[index]:
            if s.implied_by is None:
                base[len(sets)] = data.sets[index].fixed
                sets.append(s)
                patch_of.append(index)
    return _envelope("9-DOF", sweep_map(data.sweep_limit), sets, base, patch_of, opts)


@dataclass(frozen=True)
class RayComparison:
    """The envelope's boundary against a cloud's farthest points along the rays of one plane.

    Attributes:
        cloud: (rays,) the cloud's farthest point along each ray (length units).
        largest_gap_rel: max over rays of ``|envelope − cloud|`` / reach.
        within: Rays where ``|envelope − cloud|`` ≤ 1 % of reach.
        cloud_beyond_rel: max over rays of (cloud − envelope) / reach (> 0: the cloud reaches farther).
    """

    cloud: np.ndarray
    largest_gap_rel: float
    within: int
    cloud_beyond_rel: float

    @classmethod
    def of(cls, envelope: np.ndarray, cloud: np.ndarray, reach: float) -> RayComparison:
        gap = (envelope - cloud) / reach
        gap = np.where(np.isnan(gap), np.inf, gap)  # a ray without cloud points is a miss, not a pass
        return cls(cloud, float(np.max(np.abs(gap))), int(np.sum(np.abs(gap) <= 0.01)), float(np.max(-gap)))


@dataclass(frozen=True)
class PlaneCheck:
    """The envelope against the Monte-Carlo cloud in one cross-section plane.

    Attributes:
        z: The plane.
        envelope: (rays,) the envelope's farthest trace point along each ray from (0, 0, z).
        slab: (M, 2) the (x, y) of the cloud's points in the plane's slab.
        raw: The slab's farthest points per ray, as drawn.
        searched: The same after :func:`search_along_rays` from the slab's best points per ray.
    """

    z: float
    envelope: np.ndarray
    slab: np.ndarray
    raw: RayComparison
    searched: RayComparison


@dataclass(frozen=True)
class Validation:
    """A Monte-Carlo cloud against one envelope.

    Attributes:
        cloud: Joint vectors of the 3-D check.
        largest_excess: Largest distance of a cloud point beyond the outer boundary (length units; < 0:
            every point is inside by at least that much).
        outside: Cloud points beyond the boundary by more than ``tolerance``.
        tolerance: ``tolerance_rel`` × reach, length units.
        plane_cloud: Joint vectors whose slabs make the plane checks.
        planes: One :class:`PlaneCheck` per plane.
        seconds: Time taken.
    """

    cloud: int
    largest_excess: float
    outside: int
    tolerance: float
    plane_cloud: int
    planes: list[PlaneCheck]
    seconds: float


def validate(env: Envelope, opts: EnvelopeOptions = EnvelopeOptions()) -> Validation:
    """Check ``env`` against uniform Monte-Carlo clouds of its model (see the module docstring, step 6)."""
    start = time.perf_counter()
    pmap, reach = env.samples.pmap, env.boundary.reach
    rng = np.random.default_rng(opts.seed)
    excess = env.boundary.excess(monte_carlo(pmap, opts.cloud, rng))
    tolerance = opts.tolerance_rel * reach
    slabs = plane_clouds(pmap, opts.planes, opts.plane_cloud, opts.slab, rng)
    planes = []
    for z in opts.planes:
        q, xy = slabs[z]
        raw = ray_profile(xy, opts.rays, opts.ray_half_width)
        searched = search_along_rays(pmap, q, xy, z, opts.rays, opts.ray_half_width, starts=opts.search_starts,
                                     iterations=opts.search_steps)
        planes.append(PlaneCheck(z, env.profiles[z], xy, RayComparison.of(env.profiles[z], raw, reach),
                                 RayComparison.of(env.profiles[z], searched, reach)))
    return Validation(opts.cloud, float(excess.max()), int(np.sum(excess > tolerance)), tolerance,
                      opts.plane_cloud, planes, time.perf_counter() - start)
