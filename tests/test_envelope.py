"""The reach-envelope paper's envelope: its worked sweep example, the shipped symbolic part, and the 7-DOF and
9-DOF envelopes against Monte-Carlo clouds (at a size that fits CI; the script runs the full size).

The sweep example (section 5). The paper prints the patch Φ(u, v) = [35 cos u cos v, 35 cos u sin v, 35 sin v]
with −θ ≤ v ≤ π/2, and beside it a Jacobian ∂Γ/∂p that is that patch's Jacobian (row 2 =
[0, 1, −35 sin u sin v, 35 cos u cos v]). With that patch the rank-deficiency analysis cannot give
ζ4 = {u = 3π/2, q2 = −1.5} or ζ5 = {u = π/2, q2 = 1.5}: with q2 at a limit its reduced Jacobian's only
minor is −35² sin u sin v cos v, zero at u ∈ {0, π, 2π}, not at π/2 or 3π/2. The patch the geometry
describes — a boundary patch of the envelope, a hemisphere of radius 35 — is
Φ(u, v) = [35 cos u cos v, 35 sin u cos v, 35 sin v]: y's u and v exchanged in the printed patch, and
with them the u and v entries of row 2 of the printed Jacobian. Its q2 minor is 35² cos u cos² v (ζ4, ζ5), its q1 minor
35² sin u cos² v (ζ2, ζ3), rank < 3 with nothing at a limit needs cos v = 0 (v = π/2: ζ1, with u at its
limit 0), and v = 0 can only be a limit (cos v ≠ 0 there), so −θ is 0 (ζ6 = {v = 0, q2 = −1.5}: both at
limits). :func:`test_sweep_example_reproduces_zetas` runs both readings.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from sph4_env.analysis import envelope as E
from sph4_env.analysis.catalogue import find_singular_sets

#: With pytest-xdist: one worker runs every test of the 7-DOF analysis (conftest's session fixture, ~40 s).
pytestmark = pytest.mark.xdist_group("fingertip")

q1, q2, u, v = sp.symbols("q1 q2 u v", real=True)
PI = sp.pi
ZETAS = {  # the paper's ζ1 … ζ6
    "zeta1": {u: 0, v: PI / 2},
    "zeta2": {u: PI, q1: -1.5},
    "zeta3": {u: 0, q1: 1.5},
    "zeta4": {u: 3 * PI / 2, q2: -1.5},
    "zeta5": {u: PI / 2, q2: 1.5},
    "zeta6": {v: 0, q2: -1.5},
}


def _gamma(reconstructed: bool):
    y = 35 * sp.sin(u) * sp.cos(v) if reconstructed else 35 * sp.cos(u) * sp.sin(v)
    return [q1 + 35 * sp.cos(u) * sp.cos(v), q2 + y, 35 * sp.sin(v)]


def _found(sets, wanted) -> bool:
    want = {str(k): float(x) for k, x in wanted.items()}
    return any(not s.relations and {str(k): float(x) for k, x in s.fixed.items()}.keys() == want.keys()
               and all(abs(float(s.fixed[k]) - want[str(k)]) < 1e-9 for k in s.fixed) for s in sets)


def test_printed_jacobian_is_the_printed_patchs():
    printed = sp.Matrix([[1, 0, -35 * sp.cos(v) * sp.sin(u), -35 * sp.cos(u) * sp.sin(v)],
                         [0, 1, -35 * sp.sin(u) * sp.sin(v), 35 * sp.cos(u) * sp.cos(v)],
                         [0, 0, 0, 35 * sp.cos(v)]])
    p = [q1, q2, u, v]
    assert sp.simplify(sp.Matrix(_gamma(False)).jacobian(p) - printed) == sp.zeros(3, 4)
    rec = sp.Matrix(_gamma(True)).jacobian(p)
    assert sp.simplify(rec.row(0) - printed.row(0)) == sp.zeros(1, 4)
    assert sp.simplify(rec.row(2) - printed.row(2)) == sp.zeros(1, 4)
    swapped = printed.row(1)[:, [0, 1, 3, 2]]  # row 2 with its u and v columns exchanged
    assert sp.simplify(rec.row(1) - swapped) == sp.zeros(1, 4)


def test_sweep_example_reproduces_zetas():
    limits = {q1: (-1.5, 1.5), q2: (-1.5, 1.5), u: (0, 2 * PI), v: (0, PI / 2)}
    sets = find_singular_sets(_gamma(True), [q1, q2, u, v], limits)
    for name, zeta in ZETAS.items():
        assert _found(sets, zeta), name
    # Read as printed (any v range containing 0), ζ4 and ζ5 cannot come out; ζ6 does, from the q2 minor.
    printed = find_singular_sets(_gamma(False), [q1, q2, u, v], {**limits, v: (-PI / 2, PI / 2)})
    assert [name for name, zeta in ZETAS.items() if not _found(printed, zeta)] == ["zeta4", "zeta5"]


def test_sweep_example_envelope_holds_its_cloud():
    """The generic sampling and boundary on the swept hemisphere: no Monte-Carlo point beyond it, and its
    boundary patches are the sets the paper lists (corners, edges, top) — not interior ones."""
    joints = [q1, q2, u, v]
    limits = {q1: (-1.5, 1.5), q2: (-1.5, 1.5), u: (0, 2 * math.pi), v: (0, math.pi / 2)}
    gamma = _gamma(True)
    f = sp.lambdify(joints, gamma, "numpy")
    pmap = E.PositionMap(("q1", "q2", "u", "v"), np.array([lo for lo, _ in limits.values()]),
                         np.array([hi for _, hi in limits.values()]),
                         lambda q: np.stack(np.broadcast_arrays(*f(*q.T)), axis=-1),
                         lambda q: 35 * np.sin(q[:, 3]))
    sets = [E.SurfaceSet.from_singular_set(i, s, pmap.names)
            for i, s in enumerate(find_singular_sets(gamma, joints, limits))]
    minimal = [s for s in sets if s.implied_by is None]
    samples = E.sample_sets(pmap, minimal)
    boundary = E.outer_boundary(samples)
    cloud = E.monte_carlo(pmap, 300_000, np.random.default_rng(0))
    assert boundary.excess(cloud).max() <= 1e-3 * boundary.reach
    assert boundary.reach == pytest.approx(35 + 1.5 * math.sqrt(2), rel=1e-4)  # on a corner sphere
    corner = {"q1", "q2"}
    assert {tuple(sorted(p.set.fixed)) for p in boundary.patches[:4]} == {tuple(sorted(corner))}


def test_shipped_data_matches_a_fresh_derivation(fingertip_analysis):
    """sph4_env/data/envelope_7dof.json is what the analysis gives now (regenerate: scripts/generate_catalogue.py)."""
    shipped = E.envelope_data()
    fresh = E.derive_envelope_data(analysis=fingertip_analysis)

    def comparable(data):
        d = data.to_json()
        d.pop("seconds")
        for s in d["sets"] + [x for v in d["sweep"].values() for x in v]:
            s.pop("numpy")  # generated source: checked below against the relations themselves
        return json.loads(json.dumps(d))

    assert comparable(shipped) == comparable(fresh)
    assert len(shipped.sets) == len(fingertip_analysis.sets) and shipped.patches


def test_shipped_numpy_source_evaluates_the_relations():
    rng = np.random.default_rng(3)
    data = E.envelope_data()
    pmap = E.fingertip_map()
    checked = 0
    for s in [s for s in data.sets if s.relations][::10]:
        cols = [pmap.column(n) for n in s.free]
        x = pmap.lower[cols] + (pmap.upper[cols] - pmap.lower[cols]) * rng.random((5, len(cols)))
        exprs = [sp.sympify(r) for r in s.relations]  # independent of the shipped source: sympy evaluates

        def at(e, row, free=s.free):
            return float(e.subs({sym: row[free.index(str(sym))] for sym in e.free_symbols}))

        want = np.array([[at(e, row) for e in exprs] for row in x])
        np.testing.assert_allclose(E._relation_function(s.numpy)(x), want, rtol=1e-9, atol=1e-9)
        checked += 1
    assert checked >= 10


def test_sweep_of_a_relation_set_is_refused():
    data = E.envelope_data()
    with_relation = next(s for s in data.sets if s.relations)
    with pytest.raises(ValueError, match="relations among its free joints"):
        E.sweep_sets(with_relation)


def test_direction_bins_cover_the_sphere():
    bins = E.DirectionBins(24)
    assert np.array_equal(bins.index(bins.centres), np.arange(bins.size))
    nb = bins.neighbours
    assert (nb == np.arange(bins.size)[:, None]).any(axis=1).all()
    cos = np.einsum("ij,ikj->ik", bins.centres, bins.centres[nb])
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 2.1 * np.degrees(bins.width)


def test_ray_profile_of_a_circle():
    angles = np.linspace(0, 2 * np.pi, 20_000, endpoint=False)
    circle = 7.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    np.testing.assert_allclose(E.ray_profile(circle, rays=36, half_width=0.05), 7.0, atol=1e-3)
    assert np.isnan(E.ray_profile(circle[angles < 1.0], rays=36, half_width=0.05)[18])  # nothing at 180°


@pytest.fixture(scope="module")
def small():
    return E.EnvelopeOptions(cloud=200_000, plane_cloud=2_000_000, rays=72, coarse=0.25, fine=0.7)


@pytest.fixture(scope="module")
def small_envelopes(small) -> dict:
    """Each model's envelope at ``small`` and its Monte-Carlo validation, computed once (~8 s each) for the test of
    their accuracy and the test of the report drawn from them."""
    out = {}
    for name, build in (("7-DOF", E.seven_dof_envelope), ("9-DOF", E.nine_dof_envelope)):
        env = build(opts=small)
        out[name] = (env, E.validate(env, small))
    return out


@pytest.mark.parametrize("which", ["7-DOF", "9-DOF"])
def test_envelope_against_monte_carlo(which, small, small_envelopes):
    env, val = small_envelopes[which]
    reach = 45.0 if which == "7-DOF" else 45.0 + 1.5 * math.sqrt(2)
    assert env.boundary.reach == pytest.approx(reach, rel=1e-4)
    assert val.outside == 0 and val.largest_excess <= val.tolerance
    for plane in val.planes:
        # Every cloud point lies inside: along no ray does the slab reach beyond the boundary by more than
        # the slab's own thickness allows (its points are up to ±0.25 off the plane).
        assert plane.raw.cloud_beyond_rel < 0.005, plane.z
        # The cloud's best points, pushed outwards along each ray in joint space, meet the boundary.
        assert plane.searched.within == small.rays, plane.z
        assert plane.searched.cloud_beyond_rel < 1e-3, plane.z
    if which == "7-DOF":
        # The fully stretched arm (s1 = {q6 = q7 = q8 = 0}) bounds most directions: a sphere of radius 45.
        top = env.boundary.patches[0].set
        assert top.fixed == {"q6": 0.0, "q7": 0.0, "q8": 0.0} and env.boundary.patches[0].solid_angle_fraction > 0.5
        np.testing.assert_allclose(val.planes[0].envelope, 45.0, atol=0.05)
        np.testing.assert_allclose(val.planes[1].envelope, math.sqrt(45**2 - 20**2), atol=0.05)


def test_plot_envelope_writes_images_and_report(tmp_path, small, small_envelopes, monkeypatch):
    """The report's files and contents; the envelopes and their validation are the ones the test above checks
    (the same functions at the same options, computed once: ``plot_envelope``'s own calls are handed them)."""
    from sph4_env.plots import envelope as plots
    from sph4_env.plots.envelope import EnvelopePlotOptions, plot_envelope

    def cached(name):
        return lambda data=None, opts=None: small_envelopes[name][0] if opts == small else pytest.fail(str(opts))

    validations = {id(env): val for env, val in small_envelopes.values()}
    monkeypatch.setattr(plots, "seven_dof_envelope", cached("7-DOF"))
    monkeypatch.setattr(plots, "nine_dof_envelope", cached("9-DOF"))
    monkeypatch.setattr(plots, "validate", lambda env, opts: validations[id(env)])
    report = plot_envelope(tmp_path / "out", small, EnvelopePlotOptions(dpi=40, boundary_points=3000, slab_points=3000))
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["envelope.json", "envelope.md", "envelope_7dof.png", "envelope_7dof_surfaces.png",
                     "envelope_9dof.png"]  # and no temporary file left behind
    for name in names[2:]:
        assert (tmp_path / "out" / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert json.loads((tmp_path / "out" / "envelope.json").read_text()) == json.loads(json.dumps(report))
    seven = report["models"]["7-DOF"]
    assert seven["patches"][0]["label"] == "q6 = 0, q7 = 0, q8 = 0" and seven["outside"] == 0
    assert [p["z"] for p in seven["planes"]] == [0.0, 20.0]
    assert "| z = 20 |" in (tmp_path / "out" / "envelope.md").read_text()


@pytest.mark.parametrize("args, message", [
    (["--cloud", "0"], "positive whole count"),
    (["--plane-cloud", "lots"], "expected a count"),
    (["--planes", "0", "0"], "distinct heights"),
])
def test_plot_envelope_cli_refuses_bad_input(tmp_path, args, message):
    script = Path(__file__).resolve().parents[1] / "scripts" / "plot_envelope.py"
    proc = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "out"), *args], capture_output=True,
                          text=True, timeout=60, check=False)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
