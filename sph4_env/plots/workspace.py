"""Plot the arm's workspace and its singular surfaces Ψ_i (the paper's Fig. 2 and Fig. 3 in one PNG).

Left panel: the section of the workspace by the x–z plane (y = 0), i.e. the half-planes q1 = 0 (x > 0 on the
front branch) and q1 = 180° (x < 0 on the front branch); the back branch (q3 > 90°, arm folded over the
z-axis) of each half-plane lands on the other side, so the picture is the full plane and symmetric in x.
The reachable region is a 2-D histogram of random joint vectors pushed through the forward kinematics, and
each minimal singular set of the catalogue is drawn as its trace in the plane: q1 fixed to the section,
the set's fixed joints at their values and its free joints swept over their ranges (Φ(u, p_i) of eq. 18–19).

Right panel: the surfaces Ψ_i in 3-D for q1 swept over a quarter turn (as the paper's Fig. 2), so that
the inside is visible, over a faint point cloud of the workspace for the same q1 range.

Colours encode the type (1: Jacobian singular with no joint at a limit; 2: joints at limits with a
rank-deficient reduced Jacobian; 3: two joints at limits); within a type each set has its own shade and
line style. Implied sets (contained in a minimal one) are not drawn. All numbers come from the ArmSpec and
its catalogue; axes are in mm.

``scripts/plot_workspace.py`` is the command line over :func:`plot_workspace`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: headless, no display needed

import matplotlib.patches
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.lines import Line2D

from sph4_env.arm import JOINT_NAMES, N_JOINTS, PAPER_ARM, REVOLUTE, ArmSpec
from sph4_env.files import atomic_path
from sph4_env.kinematics import forward
from sph4_env.singular import CatalogueSet, catalogue

__all__ = ["WorkspacePlotOptions", "plot_workspace"]

# Colour family per singularity type (a colormap sampled per set) and a short description for the legend.
TYPE_COLORMAPS = {1: "autumn", 2: "Oranges", 3: "viridis"}
TYPE_CMAP_RANGE = {1: (0.0, 0.0), 2: (0.55, 0.85), 3: (0.0, 0.8)}
TYPE_TITLES = {
    1: "Type 1: rank J < 3, no joint at a limit",
    2: "Type 2: joint(s) at a limit, reduced J rank-deficient",
    3: "Type 3: two joints at their limits",
}
LINE_STYLES = ("-", "--", "-.", ":")
REACHABLE_COLOR = "0.86"



@dataclass(frozen=True)
class WorkspacePlotOptions:
    """Sizes and the view of :func:`plot_workspace` (the command line's flags)."""

    dpi: int = 110  # resolution of the PNG
    samples: int = 2_000_000  # random joint vectors for the workspace section (left panel)
    face_fraction: float = 0.4  # fraction of the section's samples with one joint pinned at a limit (fills the rim)
    cloud: int = 6_000  # points of the faint 3-D workspace cloud
    bins: int = 0  # histogram bins per axis for the section (0: chosen from samples)
    grid: int = 41  # points per free joint on each singular surface
    sweep_deg: float = 90.0  # q1 range of the 3-D view, degrees from the lower q1 limit (90: a quarter turn)
    elev: float = 24.0  # 3-D view elevation, degrees
    azim: float = -50.0  # 3-D view azimuth, degrees
    seed: int = 0  # seed of the joint sampling

    def __post_init__(self) -> None:
        """Every field checked before anything is sampled: ``ValueError`` naming it and its range."""
        for name, low in (("dpi", 1), ("samples", 1), ("cloud", 1), ("bins", 0), ("grid", 2), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} = {value!r} must be an integer >= {low}")
        if not (0.0 <= self.face_fraction < 1.0):
            raise ValueError(f"face_fraction = {self.face_fraction!r} must be in [0, 1)")
        if not (0.0 < self.sweep_deg <= 360.0):
            raise ValueError(f"sweep_deg = {self.sweep_deg!r} must be in (0, 360] degrees")
        for name in ("elev", "azim"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)!r} must be finite (degrees)")


# ---------------------------------------------------------------------------------------------- geometry
def sample_joints(spec: ArmSpec, n: int, rng: np.random.Generator, *, q1_values: np.ndarray | None = None,
                  q1_range: tuple[float, float] | None = None, face_fraction: float = 0.0) -> np.ndarray:
    """Random joint vectors (n, 4) [rad, mm, rad, mm] in the spec's (closed) joint box.

    Uniform inside the box, except that a fraction ``face_fraction`` of the vectors has one limited joint,
    chosen at random, pinned to one of its two limits: the workspace's boundary is the image of the box's
    faces (and of the singular sets), where uniform samples of the box are thin. q1 is drawn from
    ``q1_values`` (a discrete set, rad) if given, else uniformly from ``q1_range`` (rad), else from its
    full range.
    """
    q = spec.lower_array + rng.random((n, N_JOINTS)) * spec.range_array
    limited = np.flatnonzero(spec.limited_mask)
    on_face = np.flatnonzero(rng.random(n) < face_fraction)
    if limited.size and on_face.size:
        joint = rng.choice(limited, size=on_face.size)
        at_upper = rng.random(on_face.size) < 0.5
        q[on_face, joint] = np.where(at_upper, spec.upper_array[joint], spec.lower_array[joint])
    if q1_values is not None:
        q[:, 0] = rng.choice(np.asarray(q1_values, dtype=np.float64), size=n)
    elif q1_range is not None:
        q[:, 0] = rng.uniform(*q1_range, size=n)
    return q


def joint_ranges(s: CatalogueSet, spec: ArmSpec, n: int, q1_values: np.ndarray) -> list[np.ndarray]:
    """Per joint, the values the trace of set ``s`` takes: its fixed value, ``q1_values`` for q1, or a sweep.

    Returns four 1-D arrays (rad or mm). A set that fixes q1 keeps its own q1 (the caller checks whether
    it meets the section).
    """
    values = []
    for j in range(N_JOINTS):
        if j in s.fixed:
            values.append(np.array([s.fixed[j]]))
        elif j == 0:
            values.append(np.asarray(q1_values, dtype=np.float64))
        else:
            values.append(np.linspace(spec.lower[j], spec.upper[j], n))
    return values


def trace_polylines(s: CatalogueSet, spec: ArmSpec, q1_values: np.ndarray, n_line: int,
                    n_across: int = 5) -> list[np.ndarray]:
    """Polylines (each (n_line, 3), mm) tracing the image of set ``s`` under the forward kinematics.

    The joints that vary (free joints, and q1 where ``q1_values`` has more than one value) are each swept
    over ``n_line`` points while the other varying joints take ``n_across`` values across their range
    (a wireframe of the image). A set with no varying joint gives one point.
    """
    values = joint_ranges(s, spec, n_line, q1_values)
    varying = [j for j in range(N_JOINTS) if len(values[j]) > 1]
    if not varying:
        return [forward(np.array([[v[0] for v in values]]), spec=spec)]
    lines = []
    for j in varying:
        others = [k for k in range(N_JOINTS) if k != j]
        across = [_subsample(values[k], n_across) for k in others]
        for combo in np.stack(np.meshgrid(*across, indexing="ij"), axis=-1).reshape(-1, len(others)):
            q = np.empty((len(values[j]), N_JOINTS))
            q[:, j] = values[j]
            q[:, others] = combo
            lines.append(forward(q, spec=spec))
    return lines


def _subsample(values: np.ndarray, n: int) -> np.ndarray:
    """``n`` evenly spaced entries of ``values`` (first and last included), or all of them if fewer."""
    if len(values) <= n:
        return values
    return values[np.linspace(0, len(values) - 1, n).round().astype(int)]


def surface_grid(s: CatalogueSet, spec: ArmSpec, q1_sweep: np.ndarray, n: int) -> np.ndarray | None:
    """The surface Ψ of set ``s`` as a grid of points (n1, n2, 3) in mm, or ``None`` if not 2-parametric.

    q1 sweeps ``q1_sweep`` unless the set fixes it; the set's free joints sweep their ranges. Only sets with
    exactly two varying joints give a surface (type 3 sets and the arm's type 2 sets); others are drawn as
    polylines by :func:`trace_polylines`.
    """
    values = joint_ranges(s, spec, n, q1_sweep)
    varying = [j for j in range(N_JOINTS) if len(values[j]) > 1]
    if len(varying) != 2:
        return None
    grids = np.meshgrid(*values, indexing="ij")  # each (n1?, n2?, n3?, n4?) with singleton fixed axes
    q = np.stack(grids, axis=-1).reshape(len(values[varying[0]]), len(values[varying[1]]), N_JOINTS)
    return forward(q, spec=spec)


def set_label(s: CatalogueSet) -> str:
    """``'p3: q2 = 0 mm, q3 = -75°'`` or ``'new: q3 = 0°, q4 = 0 mm'`` (paper units)."""
    fixed = ", ".join(f"{name} = {value:g}{_unit(name)}" for name, value in s.fixed_paper_units().items())
    return f"{s.paper or 'new'}: {fixed}"


def _unit(joint_name: str) -> str:
    """The paper's unit of a joint, as a suffix: ``'°'`` for revolute joints, ``' mm'`` for prismatic ones."""
    return "°" if REVOLUTE[JOINT_NAMES.index(joint_name)] else " mm"


def set_styles(sets: Sequence[CatalogueSet]) -> list[dict]:
    """One matplotlib style (color, linestyle) per set: a colour family per type, a shade per set."""
    styles = []
    for t in sorted({s.type for s in sets}):
        members = [i for i, s in enumerate(sets) if s.type == t]
        lo, hi = TYPE_CMAP_RANGE.get(t, (0.2, 0.8))
        cmap = plt.get_cmap(TYPE_COLORMAPS.get(t, "Greys"))
        for rank, i in enumerate(members):
            frac = lo if len(members) == 1 else lo + (hi - lo) * rank / (len(members) - 1)
            styles.append((i, {"color": cmap(frac), "linestyle": LINE_STYLES[rank % len(LINE_STYLES)]}))
    return [style for _, style in sorted(styles, key=lambda item: item[0])]


# ---------------------------------------------------------------------------------------------- panels
def section_points(spec: ArmSpec, x: np.ndarray, q1_plane: float) -> tuple[np.ndarray, np.ndarray]:
    """Cartesian points (..., 3) mm of the plane through the z-axis at base angle ``q1_plane`` -> (u, z) in mm.

    ``u`` is the signed distance from the z-axis, positive towards ``q1_plane``.
    """
    return x[..., 0] * math.cos(q1_plane) + x[..., 1] * math.sin(q1_plane), x[..., 2]


def draw_section(ax, zoom_ax, spec: ArmSpec, sets: Sequence[CatalogueSet], styles: Sequence[dict],
                 opts: WorkspacePlotOptions, rng: np.random.Generator) -> None:
    """Left panel (``ax``) and its zoom near the z-axis (``zoom_ax``): the workspace and the singular traces
    in the x–z plane (q1 = lower limit for x > 0 and lower limit + 180° for x < 0)."""
    section_q1 = spec.wrap(np.array([[spec.lower[0], 0, 0, 0], [spec.lower[0] + math.pi, 0, 0, 0]]))[:, 0]
    q = sample_joints(spec, opts.samples, rng, q1_values=section_q1, face_fraction=opts.face_fraction)
    u, z = section_points(spec, forward(q, spec=spec), section_q1[0])

    traces = []  # (style, type, [(u, z) per polyline]) per set
    for s, style in zip(sets, styles):
        lines = []
        for q1 in section_q1:
            if 0 in s.fixed and not np.isclose(spec.wrap(np.array([s.fixed[0], 0, 0, 0]))[0], q1):
                continue  # a set at another base angle does not meet this section
            lines += [section_points(spec, line, section_q1[0])
                      for line in trace_polylines(s, spec, np.array([q1]), n_line=max(opts.grid * 3, 50))]
        traces.append((style, s.type, lines))

    margin = 0.04 * (np.ptp(u) + np.ptp(z))
    full = ((u.min() - margin, u.max() + margin), (z.min() - margin, z.max() + margin))
    bins = opts.bins or int(np.clip(np.sqrt(opts.samples / 40.0), 40, 260))  # ~40 samples per bin
    # The zoom: the slide's column, where the sets at the smallest reach crowd the z-axis.
    inner = spec.d4 + spec.lower[3] or 0.05 * spec.max_reach
    zoom = ((-1.6 * inner, 1.6 * inner),
            (spec.d1 + spec.lower[1] - 1.6 * inner, spec.d1 + spec.upper[1] + 1.6 * inner))
    zoom_bins = (max(20, bins // 6), bins)
    for axis, window, n_bins, aspect in ((ax, full, bins, "equal"), (zoom_ax, zoom, zoom_bins, "auto")):
        counts, ue, ze = np.histogram2d(u, z, bins=n_bins, range=window)
        reached = np.where(counts > 0, 1.0, np.nan)  # flat fill: the sample density means nothing here
        axis.imshow(reached.T, origin="lower", extent=(ue[0], ue[-1], ze[0], ze[-1]), aspect=aspect,
                    cmap=ListedColormap([REACHABLE_COLOR]), interpolation="nearest", zorder=0)
        for style, kind, lines in traces:
            for lu, lz in lines:
                if len(lu) == 1:
                    axis.plot(lu, lz, "o", color=style["color"], ms=4, zorder=3)
                else:
                    axis.plot(lu, lz, lw=2.6 if kind == 1 else 1.8, zorder=3 if kind == 3 else 2, **style)
        axis.axvline(0.0, color="0.5", lw=0.6, zorder=1)
        axis.set_xlim(*window[0])
        axis.set_ylim(*window[1])
        axis.grid(True, lw=0.3, alpha=0.5)
    ax.add_patch(matplotlib.patches.Rectangle((zoom[0][0], zoom[1][0]), np.ptp(zoom[0]), np.ptp(zoom[1]),
                                              fill=False, lw=0.8, ls=":", color="0.2", zorder=4))

    a, b = (f"{math.degrees(v):g}°" for v in section_q1)
    for side, (front, back) in ((1, (a, b)), (-1, (b, a))):
        ax.text(0.5 + side * 0.48, 0.99, f"x {'>' if side > 0 else '<'} 0: q1 = {front} with q3 ≤ 90°\n"
                f"or q1 = {back} with q3 ≥ 90° (back branch)", transform=ax.transAxes, fontsize=7.5,
                ha="right" if side > 0 else "left", va="top", color="0.3")
    ax.set_xlabel(f"x (mm)  (plane y = 0: the half-planes q1 = {a} and q1 = {b})")
    ax.set_ylabel("z (mm)")
    ax.set_title(f"Workspace section y = 0 (grey: reached by {opts.samples:,} random configurations)\n"
                 "and the traces of the singular sets (q1 in the plane, the free joints swept)", fontsize=10)
    zoom_ax.set_title("zoom: dotted box\n(x stretched)", fontsize=9)
    zoom_ax.set_xlabel("x (mm)")
    zoom_ax.tick_params(labelsize=8)


def draw_surfaces(ax, spec: ArmSpec, sets: Sequence[CatalogueSet], styles: Sequence[dict],
                  opts: WorkspacePlotOptions, rng: np.random.Generator) -> None:
    """Right panel: Ψ_i in 3-D for q1 over ``--sweep-deg`` from its lower limit, over a workspace cloud."""
    q1_range = (spec.lower[0], spec.lower[0] + math.radians(opts.sweep_deg))
    q1_sweep = np.linspace(*q1_range, opts.grid)
    cloud = forward(sample_joints(spec, opts.cloud, rng, q1_range=q1_range), spec=spec)
    ax.scatter(cloud[:, 0], cloud[:, 1], cloud[:, 2], s=0.4, c="0.45", alpha=0.12, depthshade=False,
               rasterized=True)
    for s, style in zip(sets, styles):
        grid = surface_grid(s, spec, q1_sweep, opts.grid)
        if grid is not None:
            ax.plot_surface(grid[..., 0], grid[..., 1], grid[..., 2], color=style["color"], alpha=0.45,
                            linewidth=0, antialiased=False, shade=True, rcount=opts.grid, ccount=opts.grid)
            continue
        for line in trace_polylines(s, spec, q1_sweep, n_line=opts.grid):
            ax.plot(line[:, 0], line[:, 1], line[:, 2], color=style["color"], lw=2.5)
    span = np.ptp(cloud, axis=0)
    ax.set_box_aspect(np.maximum(span, 0.05 * span.max()))
    ax.set_xlabel("x (mm)", labelpad=2)
    ax.set_ylabel("y (mm)", labelpad=2)
    ax.set_zlabel("z (mm)", labelpad=2)
    ax.tick_params(labelsize=7, pad=0)
    ax.view_init(elev=opts.elev, azim=opts.azim)
    ax.set_title(f"Singular surfaces Ψ_i = Φ(u, p_i), q1 ∈ [{math.degrees(q1_range[0]):g}°, "
                 f"{math.degrees(q1_range[1]):g}°]\nover the workspace for the same q1", fontsize=10)


def draw_legends(fig, slots, sets: Sequence[CatalogueSet], styles: Sequence[dict]) -> None:
    """One legend per type, each in its own (axis-less) slot of the bottom row; ``slots`` is a GridSpec row."""
    for t, slot in zip(sorted({s.type for s in sets}), slots):
        ax = fig.add_subplot(slot)
        ax.axis("off")
        members = [(s, style) for s, style in zip(sets, styles) if s.type == t]
        handles = [Line2D([], [], lw=2.2, **style) for _, style in members]
        ax.legend(handles, [set_label(s) for s, _ in members], title=TYPE_TITLES.get(t, f"Type {t}"),
                  loc="upper center", ncol=math.ceil(len(members) / 4), fontsize=8.5, title_fontsize=9,
                  handlelength=2.8, columnspacing=1.4, borderaxespad=0.0)


# ---------------------------------------------------------------------------------------------- figure
def plot_workspace(out: str | Path, opts: WorkspacePlotOptions = WorkspacePlotOptions(),
                   spec: ArmSpec = PAPER_ARM) -> Path:
    """Draw the workspace section and the singular surfaces of ``spec``'s arm into the PNG ``out`` (atomically)."""
    start = time.perf_counter()
    sets = catalogue(spec).minimal_sets()  # in catalogue order: by type, then by the number of constraints
    styles = set_styles(sets)
    rng = np.random.default_rng(opts.seed)

    fig = plt.figure(figsize=(16, 10))
    n_types = len({s.type for s in sets})
    rows = fig.add_gridspec(2, 1, height_ratios=(1.0, 0.2), left=0.05, right=0.99, top=0.91, bottom=0.01,
                            hspace=0.12)
    panels = rows[0].subgridspec(1, 3, width_ratios=(1.0, 0.22, 1.15), wspace=0.12)
    # Legend slots sized by the number of sets of each type (type 3 has the most).
    counts = [sum(s.type == t for s in sets) for t in sorted({s.type for s in sets})]
    legends = rows[1].subgridspec(1, n_types, width_ratios=[1.0 + math.ceil(c / 4) for c in counts], wspace=0.02)
    draw_section(fig.add_subplot(panels[0, 0]), fig.add_subplot(panels[0, 1]), spec, sets, styles, opts, rng)
    draw_surfaces(fig.add_subplot(panels[0, 2], projection="3d"), spec, sets, styles, opts, rng)
    draw_legends(fig, [legends[0, i] for i in range(n_types)], sets, styles)
    lower, upper = spec.paper_limits()
    limits = ", ".join(f"{name} ∈ [{lo:g}, {hi:g}]{_unit(name)}"
                       for name, lo, hi in zip(JOINT_NAMES, lower, upper))
    fig.suptitle(f"4-DOF spherical arm: workspace and the {len(sets)} minimal singular sets "
                 f"(d1 = {spec.d1:g} mm, d4 = {spec.d4:g} mm; {limits})", fontsize=12)

    out = Path(out)
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format="png", dpi=opts.dpi)
    finally:
        plt.close(fig)
    print(f"wrote {out} ({time.perf_counter() - start:.1f} s)")
    return out
