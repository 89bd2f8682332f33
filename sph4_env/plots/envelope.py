"""Draw and report the reach-envelope paper's envelope (its Figures 6, 7–8 and 11) from :mod:`sph4_env.analysis.envelope`.

:func:`plot_envelope` computes the 7-DOF and 9-DOF envelopes, checks both against Monte-Carlo clouds, and
writes into one folder:

* ``envelope_7dof_surfaces.png`` — the singular surfaces (each non-implied set substituted into eq. 26,
  its free joints sampled), one 3-D panel per type, a shade per set (the paper's Figure 6);
* ``envelope_7dof.png`` — the outer boundary in 3-D, coloured by the patch that forms it, and the
  cross-sections at z = 0 and z = 20: every surface's trace, the boundary, the cloud's slab (Figures 7–8);
* ``envelope_9dof.png`` — the same for the 9-DOF envelope swept along ψ(q1, q2) (Figure 11), with the
  7-DOF boundary dashed in the sections;
* ``envelope.md`` and ``envelope.json`` — the figures: sets, patches, validation, timings.

``scripts/plot_envelope.py`` is the command line.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: headless

import matplotlib.pyplot as plt
import numpy as np

from sph4_env.analysis.envelope import (
    Envelope,
    EnvelopeOptions,
    Validation,
    envelope_data,
    nine_dof_envelope,
    seven_dof_envelope,
    validate,
)
from sph4_env.files import atomic_path, atomic_write_text, output_folder

__all__ = ["EnvelopePlotOptions", "plot_envelope"]

TYPE_COLORMAPS = {1: "autumn", 2: "plasma", 3: "viridis"}
TYPE_TITLES = {1: "type 1: rank Φ_q < 3, no joint at a limit", 2: "type 2: joints at limits, reduced Φ_q* rank < 3",
               3: "type 3: so many joints at limits that 2 free joints remain"}
PATCH_COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink",
                "tab:olive", "tab:cyan"]


@dataclass(frozen=True)
class EnvelopePlotOptions:
    """The drawing's sizes on top of the computation's (:class:`~sph4_env.analysis.envelope.EnvelopeOptions`)."""

    dpi: int = 80
    boundary_points: int = 15_000  # boundary samples drawn in a 3-D envelope panel
    slab_points: int = 20_000  # cloud points drawn per cross-section
    trace_points: int = 25_000  # trace points drawn per cross-section and singularity type
    elev: float = 22.0
    azim: float = -58.0

    def __post_init__(self) -> None:
        for name in ("dpi", "boundary_points", "slab_points", "trace_points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} = {value!r} must be an integer >= 1")
        for name in ("elev", "azim"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)!r} must be finite (degrees)")


#: What :func:`plot_envelope` writes into its folder (and ``force`` replaces).
ENVELOPE_FILES = ("envelope_7dof_surfaces.png", "envelope_7dof.png", "envelope_9dof.png", "envelope.md",
                  "envelope.json")


def _styled_3d(ax, points: np.ndarray, elev: float, azim: float) -> None:
    span = np.ptp(points, axis=0) if len(points) else np.ones(3)
    ax.set_box_aspect(np.maximum(span, 0.05 * span.max()))
    ax.set_xlabel("x", labelpad=1)
    ax.set_ylabel("y", labelpad=1)
    ax.set_zlabel("z", labelpad=1)
    ax.tick_params(labelsize=7, pad=0)
    ax.view_init(elev=elev, azim=azim)


def _subsample(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    return np.arange(n) if n <= k else np.sort(rng.choice(n, k, replace=False))


def _closed(profile: np.ndarray, z: float | None = None) -> np.ndarray:
    """(rays + 1, 2 or 3) the profile's points as a closed polyline (NaN rays dropped)."""
    angles = np.arange(len(profile)) * 2 * math.pi / len(profile)
    ok = np.isfinite(profile)
    xy = np.stack([profile[ok] * np.cos(angles[ok]), profile[ok] * np.sin(angles[ok])], axis=1)
    xy = np.vstack([xy, xy[:1]])
    return xy if z is None else np.column_stack([xy, np.full(len(xy), z)])


# ============================================================================================ figures
def surface_families(env: Envelope, count: int = 8) -> list[list[int]]:
    """The largest families of 2-parameter constant-coordinate sets (same fixed joints, same joints at limits).

    A family is what the paper's Figure 6 draws in one panel (γ41–γ56: one structure, every combination of
    limits). Returns lists of positions in ``env.samples.sets``: the types in turn (1, 2, 3, 1, …), the
    largest family of each type first.
    """
    families: dict[tuple, list[int]] = {}
    for i, s in enumerate(env.samples.sets):
        if s.constant and len(s.free) == 2 and len(env.samples.joints[i]):
            families.setdefault((env.samples.sets[i].type, tuple(s.fixed), s.at_limit), []).append(i)
    by_type: dict[int, list[list[int]]] = {}
    for key, members in sorted(families.items(), key=lambda kv: (-len(kv[1]), kv[1][0])):
        by_type.setdefault(key[0], []).append(members)
    chosen = []
    while len(chosen) < count and any(by_type.values()):
        for t in sorted(by_type):
            if by_type[t] and len(chosen) < count:
                chosen.append(by_type[t].pop(0))
    return chosen


def _grid_of(env: Envelope, i: int) -> np.ndarray | None:
    """A 2-free set's samples as an (n1, n2, 3) grid (they are a meshgrid in 'ij' order), else None."""
    s, q, p = env.samples.sets[i], env.samples.joints[i], env.samples.positions[i]
    cols = [env.samples.pmap.column(n) for n in s.free]
    n1, n2 = (len(np.unique(q[:, c])) for c in cols)
    return p.reshape(n1, n2, 3) if n1 * n2 == len(p) else None


def draw_surfaces(env: Envelope, path: Path, opts: EnvelopePlotOptions, rng: np.random.Generator) -> None:
    """Eight panels, one family of singular surfaces each (each set substituted into Φ, free joints swept)."""
    families = surface_families(env)
    cols = 4
    rows = math.ceil(len(families) / cols)
    fig = plt.figure(figsize=(5.2 * cols, 5.0 * rows))
    everything = np.concatenate([p for p in env.samples.positions if len(p)])
    for k, members in enumerate(families):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        first = env.samples.sets[members[0]]
        cmap = plt.get_cmap(TYPE_COLORMAPS.get(first.type, "viridis"))
        for rank, i in enumerate(members):
            grid = _grid_of(env, i)
            color = cmap(0.85 * rank / max(len(members) - 1, 1))
            if grid is None:
                p = env.samples.positions[i]
                ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=0.5, color=color, rasterized=True)
            else:
                ax.plot_surface(grid[..., 0], grid[..., 1], grid[..., 2], color=color, alpha=0.55, linewidth=0,
                                antialiased=False, shade=True, rcount=24, ccount=24)
        _styled_3d(ax, everything, opts.elev, opts.azim)
        fixed = ", ".join(first.fixed)
        at = f"; {', '.join(first.at_limit)} at limits" if first.at_limit else ""
        ax.set_title(f"type {first.type}: {fixed} fixed{at}\nfree {', '.join(first.free)}; {len(members)} sets "
                     f"(#{env.samples.sets[members[0]].index}…)", fontsize=9)
    sets = env.samples.sets
    counts = Counter(s.type for s in sets)
    fig.suptitle(f"Singular surfaces of the 7-DOF fingertip model (the reach-envelope paper, eq. 26; its Figure 6): the "
                 f"{len(families)} largest families (by type) of its {len(sets)} non-implied sets "
                 f"({', '.join(f'type {t}: {n}' for t, n in sorted(counts.items()))}), each set substituted into Φ",
                 fontsize=12)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    _save(fig, path, opts.dpi)


def draw_envelope(env: Envelope, val: Validation, path: Path, opts: EnvelopePlotOptions,
                  rng: np.random.Generator, reference: Envelope | None = None) -> None:
    """3-D outer boundary by patch (left) and the cross-sections with traces, boundary and cloud (right)."""
    fig = plt.figure(figsize=(17, 7.6))
    grid = fig.add_gridspec(1, 1 + len(env.sections), width_ratios=[1.35] + [1.0] * len(env.sections),
                            left=0.02, right=0.99, top=0.86, bottom=0.08, wspace=0.12)
    ax = fig.add_subplot(grid[0, 0], projection="3d")
    b = env.boundary
    pick = _subsample(len(b.points), opts.boundary_points, rng)
    pts, own = b.points[pick], b.owners[pick]
    top = [p.position for p in b.patches[: len(PATCH_COLORS)]]
    colors = np.array(["0.7"] * len(pts), dtype=object)
    for k, position in enumerate(top):
        colors[own == position] = PATCH_COLORS[k]
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.7, c=list(colors), alpha=0.55, depthshade=False,
               rasterized=True)
    for z, profile in env.profiles.items():
        line = _closed(profile, z)
        ax.plot(line[:, 0], line[:, 1], line[:, 2], color="k", lw=1.4)
    _styled_3d(ax, pts, opts.elev, opts.azim)
    handles = [plt.Line2D([], [], ls="", marker="o", ms=5, color=PATCH_COLORS[k]) for k in range(len(top))]
    labels = [_patch_label(env, p) for p in b.patches[: len(top)]]
    handles.append(plt.Line2D([], [], ls="", marker="o", ms=5, color="0.7"))
    labels.append(f"{max(len(b.patches) - len(top), 0)} more patches")
    ax.legend(handles, labels, loc="upper left", fontsize=6.5, bbox_to_anchor=(-0.02, 1.0), framealpha=0.8)
    ax.set_title(f"{env.name} envelope: outer boundary by patch\n(black: the boundary in the planes "
                 f"z = {', '.join(f'{z:g}' for z in env.sections)})", fontsize=10)

    for col, (z, section) in enumerate(env.sections.items(), start=1):
        ax = fig.add_subplot(grid[0, col])
        check = next(p for p in val.planes if p.z == z)
        xy = check.slab[_subsample(len(check.slab), opts.slab_points, rng)]
        ax.scatter(xy[:, 0], xy[:, 1], s=0.3, c="0.75", alpha=0.5, rasterized=True, label="Monte-Carlo slab")
        types = np.array([env.samples.sets[o].type for o in section.owners])
        for t in sorted(set(types)):
            sel = types == t
            tr = section.points[sel][_subsample(int(sel.sum()), opts.trace_points, rng)]
            ax.scatter(tr[:, 0], tr[:, 1], s=0.25, color=plt.get_cmap(TYPE_COLORMAPS.get(t, "viridis"))(0.35),
                       alpha=0.6, rasterized=True, label=f"traces of type-{t} surfaces")
        line = _closed(env.profiles[z])
        ax.plot(line[:, 0], line[:, 1], color="k", lw=1.3, label=f"{env.name} outer boundary")
        if reference is not None and z in reference.profiles:
            ref = _closed(reference.profiles[z])
            ax.plot(ref[:, 0], ref[:, 1], color="k", lw=0.9, ls="--", label=f"{reference.name} outer boundary")
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_title(f"z = {z:g}: {check.raw.within}/{len(check.envelope)} rays within 1 % of reach of the "
                     f"cloud,\n{check.searched.within}/{len(check.envelope)} of the cloud's searched farthest "
                     f"points", fontsize=9.5)
        leg = ax.legend(loc="lower left", fontsize=6.5, markerscale=12, framealpha=0.8)
        for h in leg.legend_handles:
            h.set_alpha(1)
    fig.suptitle(f"{env.name} reach envelope (the reach-envelope paper, {_figure_names(env)}): {len(env.boundary.patches)} "
                 f"boundary patches; {val.cloud:,} Monte-Carlo fingertips, the farthest "
                 f"{val.largest_excess:+.3f} from the boundary", fontsize=12)
    _save(fig, path, opts.dpi)


def _figure_names(env: Envelope) -> str:
    return "Figures 7–8" if env.name == "7-DOF" else "section 5, Figure 11"


def _patch_label(env: Envelope, patch) -> str:
    s = patch.set
    text = s.label()
    if env.patch_of[patch.position] is not None:
        text = f"#{env.patch_of[patch.position]} swept: {text}"
    else:
        text = f"#{s.index}: {text}"
    return f"{text} ({100 * patch.solid_angle_fraction:.1f} %)"


def _save(fig, path: Path, dpi: int) -> None:
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        plt.close(fig)


# ============================================================================================ report
def _summary(env: Envelope, val: Validation) -> dict:
    sets = env.samples.sets
    return {
        "sets": len(sets),
        "sets_by_type": dict(sorted(Counter(s.type for s in sets).items())),
        "surface_samples": int(sum(len(p) for p in env.samples.positions)),
        "refined_sets": int(env.samples.refined.sum()),
        "reach": env.boundary.reach,
        "patches": [{"set": env.patch_of[p.position] if env.patch_of[p.position] is not None else p.set.index,
                     "sweep_set": p.set.index if env.patch_of[p.position] is not None else None,
                     "label": p.set.label(), "bins": p.bins, "solid_angle_fraction": p.solid_angle_fraction}
                    for p in env.boundary.patches],
        "bins_not_covered_by_patches": env.boundary.uncovered,
        "cloud": val.cloud, "largest_excess": val.largest_excess, "outside": val.outside,
        "tolerance": val.tolerance, "plane_cloud": val.plane_cloud,
        "planes": [{"z": p.z, "slab_points": len(p.slab), "rays": len(p.envelope),
                    "envelope_max": float(np.nanmax(p.envelope)), "envelope_min": float(np.nanmin(p.envelope)),
                    "raw": {"largest_gap_rel": p.raw.largest_gap_rel, "within_1pct": p.raw.within,
                            "cloud_beyond_rel": p.raw.cloud_beyond_rel},
                    "searched": {"largest_gap_rel": p.searched.largest_gap_rel, "within_1pct": p.searched.within,
                                 "cloud_beyond_rel": p.searched.cloud_beyond_rel}} for p in val.planes],
        "seconds": {**{k: round(v, 2) for k, v in env.seconds.items()}, "validate": round(val.seconds, 2)},
    }


def _markdown(report: dict) -> str:
    opts = report["options"]
    symbolic = report["symbolic_seconds"]
    out = ["# The reach-envelope paper's envelope (scripts/plot_envelope.py)", ""]
    out.append(f"Joint ranges of eq. 26 (section 4); shoulder translations q1, q2 ∈ ±{report['sweep_limit']:g} (the "
               f"worked example of section 5). Lengths in the units of eq. 26. Cloud: {opts['cloud']:,} joint vectors "
               f"uniform in the ranges (3-D check); {opts['plane_cloud']:,} more, whose points within ±{opts['slab']:g} "
               f"of a plane make its slab. A ray's strip: ±{opts['ray_half_width']:g} of its line. Tolerance of the "
               f"3-D check: {opts['tolerance_rel']:.1%} of reach.")
    out.append("")
    for name, r in report["models"].items():
        by_type = ", ".join(f"type {t}: {n}" for t, n in r["sets_by_type"].items())
        out += [f"## {name}", ""]
        out.append(f"{r['sets']} singular sets sampled ({by_type}), {r['surface_samples']:,} surface samples "
                   f"({r['refined_sets']} sets resampled densely near the boundary); reach {r['reach']:.4f}.")
        out += ["", (f"**Outer boundary**: {len(r['patches'])} patches (a greedy cover of the direction bins by "
                     f"constant-coordinate sets; boundary bins whose maximum no patch attains in the bin or a "
                     f"neighbour: {r['bins_not_covered_by_patches']}):"), ""]
        out.append("| patch | set | share of the direction bins in which it attains the boundary (patches "
                   "meeting at an edge share bins) |")
        out.append("|---|---|---|")
        for p in r["patches"][:12]:
            ident = f"#{p['set']}" + (f" × sweep set #{p['sweep_set']}" if p["sweep_set"] is not None else "")
            out.append(f"| {ident} | {p['label']} | {100 * p['solid_angle_fraction']:.2f} % |")
        if len(r["patches"]) > 12:
            rest = sum(p["solid_angle_fraction"] for p in r["patches"][12:])
            out.append(f"| {len(r['patches']) - 12} more | | {100 * rest:.2f} % |")
        out += ["", (f"**Monte Carlo, 3-D**: the farthest of {r['cloud']:,} cloud points lies "
                     f"{r['largest_excess']:+.4f} from the boundary ({100 * r['largest_excess'] / r['reach']:+.3f} % "
                     f"of reach); points beyond the tolerance {r['tolerance']:.3f}: {r['outside']}."), ""]
        out.append("| plane | slab points | boundary radius (min–max) | cloud: rays within 1 % | largest gap "
                   "| cloud beyond | searched: rays within 1 % | largest gap | beyond |")
        out.append("|---|---|---|---|---|---|---|---|---|")
        for p in r["planes"]:
            raw, searched = p["raw"], p["searched"]
            out.append(f"| z = {p['z']:g} | {p['slab_points']:,} | {p['envelope_min']:.2f}–{p['envelope_max']:.2f} "
                       f"| {raw['within_1pct']}/{p['rays']} | {100 * raw['largest_gap_rel']:.2f} % "
                       f"| {100 * raw['cloud_beyond_rel']:+.2f} % | {searched['within_1pct']}/{p['rays']} "
                       f"| {100 * searched['largest_gap_rel']:.2f} % | {100 * searched['cloud_beyond_rel']:+.3f} % |")
        out += ["", "Seconds: " + ", ".join(f"{k} {v:g}" for k, v in r["seconds"].items()), ""]
    out.append(f"Total {report['seconds']:.1f} s. The symbolic part is the shipped sph4_env/data/envelope_7dof.json "
               f"(derived in {symbolic.get('fingertip_analysis', 0):g} s for the 7-DOF analysis and "
               f"{symbolic.get('sweep_analyses', 0):g} s for the sweeps).")
    out.append("")
    return "\n".join(out)


def plot_envelope(out_dir: str | Path, opts: EnvelopeOptions | None = None,
                  plot: EnvelopePlotOptions | None = None, *, force: bool = False) -> dict:
    """Compute, check, draw and report both envelopes into ``out_dir``; returns the report (also envelope.json).

    Raises:
        OutputError: before anything is computed, if ``out_dir`` cannot be written or already holds a report
            (:data:`ENVELOPE_FILES`) and not ``force``.
    """
    start = time.perf_counter()
    opts, plot = opts or EnvelopeOptions(), plot or EnvelopePlotOptions()
    out = output_folder(out_dir, holds=ENVELOPE_FILES, force=force, what="an envelope report")
    out.mkdir(parents=True, exist_ok=True)
    data = envelope_data()
    rng = np.random.default_rng(opts.seed + 1)
    seven = seven_dof_envelope(data, opts)
    nine = nine_dof_envelope(data, opts)
    report = {"options": asdict(opts), "sweep_limit": data.sweep_limit, "symbolic_seconds": dict(data.seconds),
              "models": {}}
    for env, figure in ((seven, "envelope_7dof.png"), (nine, "envelope_9dof.png")):
        val = validate(env, opts)
        draw_envelope(env, val, out / figure, plot, rng, reference=seven if env is nine else None)
        report["models"][env.name] = _summary(env, val)
        print(f"{env.name}: {len(env.boundary.patches)} boundary patches; cloud of {val.cloud:,}: farthest "
              f"{val.largest_excess:+.4f} from the boundary, {val.outside} beyond {val.tolerance:.3f}; "
              + "; ".join(f"z = {p.z:g}: {p.raw.within}/{len(p.envelope)} rays within 1 % (searched "
                          f"{p.searched.within})" for p in val.planes), flush=True)
    draw_surfaces(seven, out / "envelope_7dof_surfaces.png", plot, rng)
    report["seconds"] = time.perf_counter() - start
    atomic_write_text(out / "envelope.json", json.dumps(report, indent=1) + "\n")
    atomic_write_text(out / "envelope.md", _markdown(report))
    print(f"wrote {out}/envelope_7dof_surfaces.png, envelope_7dof.png, envelope_9dof.png, envelope.md, "
          f"envelope.json ({report['seconds']:.1f} s)")
    return report
