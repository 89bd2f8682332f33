"""CLIK trackers against independent truth: the laws' defining equations evaluated with numpy's own linear
algebra, the null space checked by J m = 0 and against I − J⁺J, the reference against finite differences,
the deviation against a brute-force nearest point, and rollouts on random feasible lines and through the
z-axis (the arm's type-1 singular set) with the rate and joint limits checked at every step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.trackers.clik import (
    COINCIDENT_TOL,
    METHODS,
    ClikBatch,
    ClikConfig,
    ClikController,
    SegmentReference,
    segment_deviation,
    track,
)
from sph4_env import kinematics as kin
from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.kinematics import null_direction
from sph4_env.singular import catalogue

DEG = math.pi / 180
SPEC = PAPER_ARM
LIMIT = np.array(ClikConfig().max_joint_speed)
RNG_SEED = 20261212
N_LINES = 20

# Tracking figures on the N_LINES random feasible lines of RNG_SEED with the default config (dt = 0.05 s,
# K = 10 1/s), measured: max over lines of the max deviation / mean over lines of the mean deviation (mm),
# and the lines that reach the goal:
#   pinv 2.6 / 0.25, 20 of 20;  dls 3.5 / 0.33, 20 of 20;  transpose 134 / 11.2, 19 of 20.
# The ≈0.5 mm median of pinv and dls is the Euler discretization at 20 Hz (the chord error of a joint step,
# divided by K dt); the larger values come from lines passing near the z-axis. The transpose's miss is a goal
# 5.7 mm from the axis: it crawls there (its step scales with σ², and σ_min ≈ ρ · 1 rad/s). Thresholds carry
# margin; on 200 lines of another seed pinv and dls reach 199 (the miss needs foresight: the arm has to
# point up before the segment comes within 30 mm of the axis) and the transpose 196.
MAX_DEVIATION = {"pinv": 5.0, "dls": 6.0, "transpose": 180.0}
MEAN_DEVIATION = {"pinv": 0.5, "dls": 0.6, "transpose": 15.0}
MIN_SUCCESSES = {"pinv": N_LINES, "dls": N_LINES, "transpose": N_LINES - 2}


def paper(*values: float) -> np.ndarray:
    """Joints in the paper's units [deg, mm, deg, mm] -> internal [rad, mm, rad, mm]."""
    return SPEC.from_paper_joints(np.array(values, dtype=np.float64))


# ---------------------------------------------------------------------------------------------- feasible lines
def segment_feasible(q0: np.ndarray, q1: np.ndarray, n_s: int = 201, n_q2: int = 81) -> bool:
    """Whether a continuous joint path can keep the tip on the segment FK(q0) -> FK(q1).

    Independent of the trackers: a grid over (segment parameter s, slide q2) marks the cells whose point is
    reachable by :func:`kinematics.inverse_position` on the branch of ``q0`` (the sign of cos q3 can change only
    where the tip crosses the z-axis, which these random segments almost surely do not), and a flood fill from
    ``(s = 0, q2 ≈ q0[1])`` must reach ``s = 1``. Pointwise reachability alone would admit segments whose start
    and end need different branches, or different components of the q2 range.
    """
    x0, x1 = kin.forward(q0), kin.forward(q1)
    points = x0 + np.linspace(0.0, 1.0, n_s)[:, None] * (x1 - x0)
    branch = "front" if math.cos(q0[2]) >= 0.0 else "back"
    q2 = np.linspace(SPEC.lower[1], SPEC.upper[1], n_q2)
    ok = kin.inverse_position(points[:, None, :], q2[None, :], branch=branch).reachable
    j0 = int(np.argmin(np.abs(q2 - q0[1])))
    start = [j for j in (j0, j0 - 1, j0 + 1) if 0 <= j < n_q2 and ok[0, j]]
    if not start:
        return False
    reach = np.zeros_like(ok)
    reach[0, start[0]] = True
    while True:
        grown = reach.copy()
        grown[1:] |= reach[:-1]
        grown[:-1] |= reach[1:]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= ok
        if (grown == reach).all():
            return bool(reach[-1].any())
        reach = grown


def random_lines(seed: int, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` feasible (q_initial, q_goal) pairs with q3 in [-60°, 150°] and q4 in [20, 380] mm."""
    rng = np.random.default_rng(seed)
    lo, hi = paper(0, 0, -60, 20), paper(360, 400, 150, 380)
    lines = []
    while len(lines) < n:
        a, b = lo + rng.random(4) * (hi - lo), lo + rng.random(4) * (hi - lo)
        if segment_feasible(a, b):
            lines.append((a, b))
    return lines


@pytest.fixture(scope="module")
def lines():
    return random_lines(RNG_SEED, N_LINES)


@pytest.fixture(scope="module")
def runs(lines):
    return {m: [track(a, b, ClikConfig(method=m)) for a, b in lines] for m in METHODS}


def test_feasibility_check_rejects_a_branch_change_the_segment_cannot_make():
    """Back branch (q3 > 90°) start, goal below the pivot: every point is reachable by *some* configuration,
    but not on the back branch (q3 <= 180° keeps the tip above the pivot) and the segment never meets the
    axis, so no continuous path exists."""
    a, b = paper(0, 300, 120, 200), paper(180, 0, -40, 300)
    x0, x1 = kin.forward(a), kin.forward(b)
    pts = x0 + np.linspace(0, 1, 101)[:, None] * (x1 - x0)
    q2 = np.linspace(0, 400, 81)
    pointwise = np.zeros(len(pts), bool)
    for branch in ("front", "back"):
        pointwise |= kin.inverse_position(pts[:, None, :], q2[None, :], branch=branch).reachable.any(axis=1)
    assert pointwise.all()
    assert np.hypot(pts[:, 0], pts[:, 1]).min() > 10.0
    assert not segment_feasible(a, b)
    assert segment_feasible(paper(0, 300, 120, 200), paper(0, 50, 30, 300))  # through the axis: allowed


# ---------------------------------------------------------------------------------------------- random lines
@pytest.mark.parametrize("method", METHODS)
def test_random_lines_reach_goal_and_track(runs, method):
    summaries = [r.summary for r in runs[method]]
    assert sum(s.success for s in summaries) >= MIN_SUCCESSES[method], [s for s in summaries if not s.success]
    assert max(s.max_deviation for s in summaries) < MAX_DEVIATION[method]
    assert np.mean([s.mean_deviation for s in summaries]) < MEAN_DEVIATION[method]


@pytest.mark.parametrize("method", METHODS)
def test_random_lines_respect_rate_and_joint_limits(runs, method):
    for r in runs[method]:
        for a in (r.t, r.q, r.x, r.x_desired, r.deviation, r.error, r.joint_rates, r.singular_distance):
            assert np.isfinite(a).all()
        assert np.all(np.abs(r.joint_rates) <= LIMIT + 1e-9)
        limited = SPEC.limited_mask
        assert np.all(r.q[:, limited] >= SPEC.lower_array[limited] - 1e-9)
        assert np.all(r.q[:, limited] <= SPEC.upper_array[limited] + 1e-9)
        assert np.all((r.q[:, 0] >= 0.0) & (r.q[:, 0] <= 2 * math.pi))  # q1 wrapped


def test_result_arrays_are_consistent(runs):
    """Recorded arrays against recomputation: FK, Euler integration, the reference and the catalogue."""
    r = runs["dls"][0]
    n = len(r.t)
    assert r.q.shape == (n, 4) and r.x.shape == (n, 3) and r.x_desired.shape == (n, 3)
    assert r.joint_rates.shape == (n - 1, 4) and r.deviation.shape == r.error.shape == (n,)
    np.testing.assert_allclose(r.t, np.arange(n) * r.config.dt)
    np.testing.assert_allclose(r.x, kin.forward(r.q), atol=1e-9)
    np.testing.assert_allclose(r.q[1:], SPEC.wrap(r.q[:-1] + r.config.dt * r.joint_rates), atol=1e-9)
    np.testing.assert_allclose(r.error, np.linalg.norm(r.x - r.x_desired, axis=1))
    np.testing.assert_allclose(r.singular_distance, catalogue(SPEC).distance(r.q))
    np.testing.assert_allclose(r.x_desired[0], r.x[0], atol=1e-9)
    s = r.summary
    assert s.steps == n - 1 and s.max_deviation == r.deviation.max() and 0.0 < s.max_rate_ratio <= 1.0 + 1e-12
    assert s.as_dict()["method"] == "dls" and r.t[-1] >= r.duration


# ---------------------------------------------------------------------------------------------- the z-axis
CROSSINGS = {
    # The brief's line: x from +65 to -65 mm at y = 0, through the axis (q1 = 180° gives y = 1e-14 mm).
    "through_axis_x": (paper(0, 100, 60, 100), paper(180, 100, 60, 100)),
    # Tips at azimuth 30° and 210°: the segment passes through x = y = 0 in a generic direction.
    "through_axis_generic": (paper(30, 150, 40, 200), paper(210, 50, 70, 150)),
    # Passing the axis at ≈2.8 mm: q1 would need ≈ v/2.8 rad/s.
    "near_miss": (paper(0, 100, 60, 100), paper(175, 100, 60, 100)),
    # The whole segment on the axis, i.e. inside the singular set q3 = 90°.
    "along_axis": (paper(0, 100, 90, 100), paper(0, 300, 90, 100)),
    # From the back branch through the axis to the front branch and away.
    "back_to_front": (paper(0, 300, 120, 200), paper(0, 50, 30, 300)),
}
# Measured max deviation (mm) per case for pinv / dls / transpose with the defaults:
#   through_axis_x 0.50 / 0.50 / 3.4, through_axis_generic 0.49 / 0.49 / 7.5, near_miss 1.2 / 6.0 / 5.8,
#   along_axis 0.50 / 0.50 / 0.50, back_to_front 0.48 / 0.48 / 4.4.
CROSSING_MAX_DEVIATION = {"pinv": 2.0, "dls": 10.0, "transpose": 15.0}


@pytest.mark.parametrize("case", sorted(CROSSINGS))
@pytest.mark.parametrize("method", METHODS)
def test_crossing_the_axis_is_finite_within_limits_and_arrives(case, method):
    a, b = CROSSINGS[case]
    r = track(a, b, ClikConfig(method=method))
    for arr in (r.q, r.x, r.joint_rates, r.deviation, r.singular_distance):
        assert np.isfinite(arr).all()
    assert np.all(np.abs(r.joint_rates) <= LIMIT + 1e-9)
    assert np.all(r.q[:, 1:] >= SPEC.lower_array[1:] - 1e-9) and np.all(r.q[:, 1:] <= SPEC.upper_array[1:] + 1e-9)
    assert r.success, r.summary
    assert r.summary.max_deviation < CROSSING_MAX_DEVIATION[method]
    if case != "near_miss":
        assert r.summary.min_singular_distance < 0.01  # it really went (close to) through q3 = 90°


def test_exact_crossings_track_like_pinv_and_q3_passes_90():
    a, b = CROSSINGS["through_axis_x"]
    for method in ("pinv", "dls"):
        r = track(a, b, ClikConfig(method=method))
        assert r.summary.max_deviation < 1.0
        assert r.q[0, 2] < math.pi / 2 < r.q[-1, 2]  # front branch -> back branch through the singular set


def test_near_miss_pinv_stays_on_the_line_dls_cuts_across():
    """Past the axis at δ ≈ 2.8 mm, q1 must turn 175°: pinv keeps the line and saturates q1 for ≈3 s; DLS
    lets the tip cut across the axis (deviation ≈ 2δ), arrives sooner and ends on the other branch."""
    a, b = CROSSINGS["near_miss"]
    rp, rd = track(a, b, ClikConfig(method="pinv")), track(a, b, ClikConfig(method="dls"))
    assert rp.summary.max_deviation < 2.0 and rd.summary.max_deviation > rp.summary.max_deviation
    assert rp.summary.steps > rd.summary.steps
    assert np.isclose(rp.rate_ratio[:, 0].max(), 1.0)  # q1 at its speed limit
    assert rp.q[-1, 2] < math.pi / 2 < rd.q[-1, 2]


def test_leaving_the_axis_sideways_pinv_stalls_on_the_singular_set():
    """Start on the axis with q1 = 0 and head along +y, the direction q1 no longer moves: the truncated
    pseudo-inverse ignores it and the arm stays on q3 = 90° (the lecture's "stuck"), finite and inside its
    limits. DLS and the transpose must at least stay finite and within limits here."""
    a, b = paper(0, 100, 90, 100), paper(90, 100, 30, 200)
    r = track(a, b, ClikConfig(method="pinv"), max_steps=200)
    assert not r.success and np.all(np.abs(r.q[:, 2] - math.pi / 2) < 1e-9)
    for method in METHODS:
        r = track(a, b, ClikConfig(method=method), max_steps=200)
        assert np.isfinite(r.q).all() and np.all(np.abs(r.joint_rates) <= LIMIT + 1e-9)


def test_own_speed_limits_are_respected():
    limits = (0.4, 50.0, 0.3, 80.0)
    a, b = CROSSINGS["near_miss"]
    for method in METHODS:
        r = track(a, b, ClikConfig(method=method, max_joint_speed=limits))
        assert r.success and np.all(np.abs(r.joint_rates) <= np.array(limits) + 1e-9)
        assert r.summary.max_rate_ratio == pytest.approx(1.0)


# ---------------------------------------------------------------------------------------------- the laws
def _controller_at(method: str, q_ref: np.ndarray, q_goal: np.ndarray, **kw) -> ClikController:
    ctrl = ClikController(ClikConfig(method=method, **kw))
    ctrl.reset(q_ref, q_goal)
    return ctrl


def _desired_velocity(ctrl: ClikController, q: np.ndarray, t: float) -> np.ndarray:
    x_d, v_d = ctrl.reference.sample(t)
    return v_d + ctrl.config.gain * (x_d - kin.forward(q))


@pytest.mark.parametrize("q3", [30.0, 85.0, 120.0])
def test_pinv_solves_the_differential_kinematics(q3):
    """Unsaturated pinv: J q̇ = ẋ_d + K e exactly (the null-space part adds nothing at the tip)."""
    a = paper(20, 150, q3, 150)
    ctrl = _controller_at("pinv", a, paper(60, 200, q3 - 20, 200), gain=2.0, cartesian_speed=10.0,
                          cartesian_accel=1e4)
    q = a + np.array([0.0005, 0.5, -0.003, 0.4])  # off the reference: nonzero error
    for _ in range(3):
        t = ctrl.time
        qdot = ctrl.act(q)
        assert ctrl.last_step.task_scale == 1.0 and not ctrl.last_step.limit_locked.any()
        np.testing.assert_allclose(kin.jacobian(q) @ qdot, _desired_velocity(ctrl, q, t), atol=1e-9)


def test_dls_equals_the_normal_equations_with_variable_damping():
    """Near the axis: u = J̃ᵀ(J̃J̃ᵀ + λ²I)⁻¹ v with λ² = λ_max²(1 − (σ_min/ε)²), solved without the SVD."""
    cfg = ClikConfig(method="dls", null_gain=0.0, gain=1.0, cartesian_speed=5.0, cartesian_accel=1e4)
    a = paper(20, 150, 88, 150)  # ρ ≈ 6.3 mm: σ_min ≈ 6.3 mm/s < ε = 10 mm/s
    ctrl = ClikController(cfg)
    ctrl.reset(a, paper(20, 150, 80, 150))
    q = a + np.array([0.0, 0.3, 0.0, -0.2])
    t = ctrl.time
    u = ctrl.act(q) / LIMIT
    Jw = kin.jacobian(q) * LIMIT
    sigma_min = np.linalg.svd(Jw, compute_uv=False)[-1]
    assert sigma_min < cfg.damping_threshold
    lam2 = cfg.damping**2 * (1 - (sigma_min / cfg.damping_threshold) ** 2)
    expected = Jw.T @ np.linalg.solve(Jw @ Jw.T + lam2 * np.eye(3), _desired_velocity(ctrl, q, t))
    assert ctrl.last_step.task_scale == 1.0
    np.testing.assert_allclose(u, expected, atol=1e-12)
    assert ctrl.last_step.damping == pytest.approx(math.sqrt(lam2))


def test_transpose_step_is_the_best_multiple_of_jjt_v():
    """u = α J̃ᵀ v with J̃u the orthogonal projection of v onto the line of A v (A = J̃J̃ᵀ)."""
    cfg = ClikConfig(method="transpose", null_gain=0.0, cartesian_speed=20.0, cartesian_accel=1e4)
    a = paper(40, 120, 30, 250)
    ctrl = ClikController(cfg)
    ctrl.reset(a, paper(80, 220, 10, 150))
    q = a + np.array([0.01, 1.0, -0.01, 2.0])
    t = ctrl.time
    u = ctrl.act(q) / LIMIT
    v = _desired_velocity(ctrl, q, t)
    Jw = kin.jacobian(q) * LIMIT
    g = Jw.T @ v
    np.testing.assert_allclose(u - (u @ g) / (g @ g) * g, 0.0, atol=1e-12)  # u is a multiple of J̃ᵀ v
    tip = Jw @ u
    assert abs((v - tip) @ tip) < 1e-9 * (v @ v)


@pytest.mark.parametrize("q3", [-70.0, 0.0, 45.0, 90.0, 135.0, 179.0])
def test_null_direction_spans_the_null_space(q3):
    rng = np.random.default_rng(int(q3) + 100)
    q = SPEC.lower_array + rng.random((50, 4)) * SPEC.range_array
    q[:, 2] = q3 * DEG
    m = null_direction(q)
    assert np.all(np.linalg.norm(m, axis=1) >= SPEC.d4)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", kin.jacobian(q), m), 0.0, atol=1e-9)
    if q3 != 90.0:  # full rank: the weighted projector I − J̃⁺J̃ is m̃ m̃ᵀ / |m̃|²
        Jw = kin.jacobian(q) * LIMIT
        projector = np.eye(4) - np.linalg.pinv(Jw) @ Jw
        mw = m / LIMIT
        np.testing.assert_allclose(projector, np.einsum("ni,nj->nij", mw, mw) / (mw * mw).sum(1)[:, None, None],
                                   atol=1e-9)


def test_null_space_motion_keeps_the_tip_and_increases_the_objective():
    """At rest on the reference (t = 0, e = 0) the command is pure null-space motion: it ascends w and the
    tip moves only to second order in dt."""
    a = paper(10, 350, 20, 60)  # q2 near its top, q4 low: the centering term has work to do
    ctrl = _controller_at("dls", a, paper(40, 300, 10, 200))
    qdot = ctrl.act(a)
    assert np.abs(qdot).max() > 0 and qdot[0] == 0.0
    np.testing.assert_allclose(kin.jacobian(a) @ qdot, 0.0, atol=1e-9)
    dt = 1e-3
    assert ctrl.objective(a + dt * qdot) > ctrl.objective(a)
    assert np.linalg.norm(kin.forward(a + dt * qdot) - kin.forward(a)) < 1e-2 * dt * np.abs(qdot).max()


def test_objective_gradient_against_hand_derivative():
    """Where q3 = 90° is the nearest set, d = |q3 − 90°| / range(q3); plus the centering term."""
    ctrl = ClikController(ClikConfig())
    q = paper(10, 200, 70, 200)
    assert catalogue(SPEC).nearest(q) == 0 and catalogue(SPEC).sets[0].fixed_paper_units() == {"q3": 90.0}
    rng = SPEC.range_array
    mid = 0.5 * (SPEC.lower_array + SPEC.upper_array)
    expected = -2 * (q - mid) / rng**2
    expected[0] = 0.0
    expected[2] += -1.0 / rng[2]  # q3 below 90°: the distance grows as q3 decreases
    np.testing.assert_allclose(ctrl._objective_gradient(q), expected, rtol=1e-6, atol=1e-9)


def test_joint_limit_is_locked_and_the_task_re_solved():
    """q4 on its lower stop and the tip asked to come closer to the pivot: q4 stays on the stop, the task is
    re-solved with q1-q3, and the step ends exactly on the limit."""
    a = paper(0, 200, 20, 0.5)
    ctrl = _controller_at("pinv", a, paper(0, 200, 60, 0.0), cartesian_speed=50.0, cartesian_accel=1e4)
    for _ in range(10):
        qdot = ctrl.act(a)
        a = a + ctrl.config.dt * qdot
        assert a[3] >= -1e-12
    assert ctrl.last_step.limit_locked[3] and a[3] == pytest.approx(0.0, abs=1e-12)
    assert np.abs(qdot).max() > 0.0


# ---------------------------------------------------------------------------------------------- reference
def test_reference_trapezoid_against_finite_differences():
    x0, x1 = np.array([100.0, 0.0, 200.0]), np.array([-50.0, 80.0, 260.0])
    ref = SegmentReference(x0, x1, speed=100.0, accel=200.0)
    L = np.linalg.norm(x1 - x0)
    assert ref.duration == pytest.approx(L / 100.0 + 100.0 / 200.0)
    t = np.linspace(-0.5, ref.duration + 0.5, 4001)
    x, v = ref.sample(t)
    s, sdot = ref.progress(t)
    np.testing.assert_allclose(x[0], x0)
    np.testing.assert_allclose(x[-1], x1)
    np.testing.assert_allclose(v[[0, -1]], 0.0)
    assert np.all(sdot <= 100.0 + 1e-12) and np.all(np.diff(s) >= -1e-12)
    np.testing.assert_allclose(np.gradient(s, t)[1:-1], sdot[1:-1], atol=0.2)  # kinks at the ramp ends
    assert np.abs(np.diff(sdot) / np.diff(t)).max() <= 200.0 + 1e-6
    np.testing.assert_allclose(segment_deviation(x, x0, x1), 0.0, atol=1e-9)
    for tk in (0.0, 0.2, 0.5, 1.3, ref.duration - 0.1, ref.duration + 1.0):
        xa, va = ref.at(tk)
        xs, vs = ref.sample(tk)
        np.testing.assert_allclose(xa, xs, atol=1e-12)
        np.testing.assert_allclose(va, vs, atol=1e-12)


def test_reference_short_segment_is_triangular():
    ref = SegmentReference([0, 0, 0], [10.0, 0, 0], speed=100.0, accel=200.0)
    assert ref.peak_speed == pytest.approx(math.sqrt(10.0 * 200.0))
    assert ref.peak_speed < 100.0
    assert ref.duration == pytest.approx(2 * math.sqrt(10.0 / 200.0))
    np.testing.assert_allclose(ref.sample(ref.duration / 2)[0], [5.0, 0, 0])


def test_segment_deviation_against_brute_force():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-200, 200, 3), rng.uniform(-200, 200, 3)
    x = rng.uniform(-400, 400, (100, 3))
    dense = a + np.linspace(0, 1, 20001)[:, None] * (b - a)  # spacing < 0.04 mm
    brute = np.array([np.linalg.norm(dense - p, axis=1).min() for p in x])
    np.testing.assert_allclose(segment_deviation(x, a, b), brute, atol=1e-2)


# ---------------------------------------------------------------------------------------------- policy API
def test_controller_drives_like_track_and_normalized_action():
    a, b = CROSSINGS["through_axis_generic"]
    r = track(a, b, ClikConfig(method="dls"))
    ctrl, normalized = ClikController(ClikConfig(method="dls")), ClikController(ClikConfig(method="dls"))
    ctrl.reset(a, b)
    normalized.reset(a, b)
    q = a.copy()
    for k in range(len(r.joint_rates)):
        qdot, u = ctrl.act(q), normalized.act_normalized(q)
        np.testing.assert_array_equal(qdot, r.joint_rates[k])
        np.testing.assert_array_equal(u, qdot / LIMIT)
        assert np.all(np.abs(u) <= 1.0 + 1e-12)
        q = SPEC.wrap(q + ctrl.config.dt * qdot)
    assert ctrl.time == pytest.approx(len(r.joint_rates) * ctrl.config.dt)


# ---------------------------------------------------------------------------------------------- projection reference
def test_projection_reference_tracks_the_random_lines(lines):
    """The clock-free reference tracks the same lines at least as well as the clock's (figures of dls)."""
    runs = [track(a, b, ClikConfig(method="dls", reference="projection")) for a, b in lines]
    summaries = [r.summary for r in runs]
    assert sum(s.success for s in summaries) == N_LINES, [s for s in summaries if not s.success]
    assert max(s.max_deviation for s in summaries) < MAX_DEVIATION["dls"]
    assert np.mean([s.mean_deviation for s in summaries]) < MEAN_DEVIATION["dls"]
    for r in runs:  # its desired point is the tip's projection: the error is the deviation inside the segment
        np.testing.assert_allclose(r.error, r.deviation, atol=1e-9)


def test_projection_reference_is_a_function_of_the_joints_only(lines):
    """Same joints, same action, whatever the clock says (what DAgger labels need); the clock's differs."""
    a, b = lines[1]
    q = track(a, b, ClikConfig(method="dls", reference="projection")).q[5]
    for reference, same in (("projection", True), ("clock", False)):
        ctrl = ClikController(ClikConfig(method="dls", reference=reference))
        ctrl.reset(a, b)
        first = ctrl.act(q)
        for _ in range(7):
            later = ctrl.act(q)
        assert np.array_equal(first, later) is same, reference


def test_projection_reference_speed_brakes_to_the_goal():
    """Desired speed min(v, sqrt(2 a left), K left) along the line, at the tip's projection (hand values)."""
    a, b = paper(0, 100, 0, 100), paper(0, 100, 0, 300)  # along +x at the height of the pivot: a 200 mm segment
    ctrl = ClikController(ClikConfig(method="dls", reference="projection", cartesian_speed=100.0,
                                     cartesian_accel=200.0, gain=10.0))
    ref = ctrl.reset(a, b)
    for s, off, speed in ((0.0, 3.0, 100.0), (150.0, -2.0, 100.0), (195.0, 1.0, math.sqrt(2 * 200 * 5.0)),
                          (199.0, 0.0, 10.0), (230.0, 0.0, 0.0)):
        x = ref.x_start + s * ref.direction + np.array([0.0, off, 0.0])
        x_d, v_d = ctrl.projected_reference(x)
        np.testing.assert_allclose(x_d, ref.x_start + min(s, ref.length) * ref.direction, atol=1e-12)
        np.testing.assert_allclose(v_d, speed * ref.direction, atol=1e-12)


def test_determinism(lines):
    a, b = lines[0]
    for method in METHODS:
        r1, r2 = track(a, b, ClikConfig(method=method)), track(a, b, ClikConfig(method=method))
        for name in ("t", "q", "x", "x_desired", "deviation", "error", "joint_rates", "singular_distance"):
            np.testing.assert_array_equal(getattr(r1, name), getattr(r2, name))
        assert r1.summary == r2.summary


def test_other_spec_is_read_not_the_paper_numbers():
    spec = ArmSpec(d1=50.0, d4=60.0)
    a, b = paper(0, 100, 30, 100), paper(60, 150, 20, 200)
    r = track(a, b, ClikConfig(), spec=spec)
    assert r.success
    np.testing.assert_allclose(r.x[0], kin.forward(a, spec=spec))
    np.testing.assert_allclose(r.x_goal, kin.forward(b, spec=spec))


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("q_initial", "q_goal", "message"),
    [
        (paper(0, 500, 30, 100), paper(10, 100, 30, 100), r"q_initial: joint q2 = 500 mm is outside"),
        (paper(0, 100, 30, 100), paper(10, 100, -80, 100), r"q_goal: joint q3 = -80° is outside"),
        (paper(0, 100, 30, 100), paper(10, 100, 30, 401), r"q_goal: joint q4 = 401 mm"),
        (np.array([0.0, np.nan, 0.5, 100.0]), paper(10, 100, 30, 100), r"q_initial: joint q2 = nan is not finite"),
        (paper(0, 100, 30, 100), np.array([np.inf, 100.0, 0.5, 100.0]), r"q_goal: joint q1 = inf"),
        (paper(0, 100, 30, 100), paper(0, 100, 30, 100), r"0 mm apart"),
        (paper(0, 100, 90, 100), paper(123, 100, 90, 100), r"mm apart"),  # same tip on the axis
        (np.zeros(3), paper(0, 100, 30, 100), r"q_initial must have shape \(4,\)"),
    ],
)
def test_bad_configurations_raise(q_initial, q_goal, message):
    with pytest.raises(ValueError, match=message):
        track(q_initial, q_goal)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"method": "newton"}, r"method = 'newton' is not one of \['pinv', 'transpose', 'dls'\]"),
        ({"gain": 0.0}, r"gain = 0.0 1/s is outside the allowed range \(0, inf\)"),
        ({"gain": -1.0}, r"gain = -1.0"),
        ({"dt": 0.0}, r"dt = 0.0 s is outside the allowed range \(0, inf\)"),
        ({"dt": float("nan")}, r"dt = nan"),
        ({"max_joint_speed": (1.0, 0.0, 1.0, 200.0)}, r"max_joint_speed\[q2\] = 0.0 mm/s is outside"),
        ({"max_joint_speed": (1.0, 200.0)}, r"max_joint_speed must have 4 entries"),
        ({"damping": -2.0}, r"damping = -2.0 mm/s"),
        ({"damping_threshold": 0.0}, r"damping_threshold = 0.0 mm/s"),
        ({"null_gain": -0.1}, r"null_gain = -0.1 is outside the allowed range \[0, inf\)"),
        ({"cartesian_speed": 0.0}, r"cartesian_speed = 0.0 mm/s"),
        ({"goal_tolerance": float("inf")}, r"goal_tolerance = inf mm"),
        ({"reference": "time"}, r"reference = 'time' is not one of \['clock', 'projection'\]"),
    ],
)
def test_bad_config_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ClikConfig(**kwargs)


def test_bad_calls_raise():
    a, b = paper(0, 100, 30, 100), paper(10, 100, 30, 100)
    with pytest.raises(ValueError, match=r"max_steps = 0 must be an integer in \[1, inf\)"):
        track(a, b, max_steps=0)
    ctrl = ClikController()
    with pytest.raises(RuntimeError, match="reset"):
        ctrl.act(a)
    ctrl.reset(a, b)
    with pytest.raises(ValueError, match=r"q must have shape \(4,\)"):
        ctrl.act(np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"joint q3 = nan is not finite"):
        ctrl.act(np.array([0.0, 100.0, np.nan, 100.0]))
    assert COINCIDENT_TOL == 1e-9


# ============================================================================= the batched law
def _random_states(seed: int, n: int):
    """Tasks and joints in the box, a sixth of the joints on their stops (where locks and headroom act)."""
    rng = np.random.default_rng(seed)
    lo, hi = PAPER_ARM.lower_array, PAPER_ARM.upper_array
    q0, q1, q = (rng.uniform(lo, hi, (n, 4)) for _ in range(3))
    on_stop = rng.random((n, 4)) < 0.15
    return q0, q1, np.where(on_stop, np.where(rng.random((n, 4)) < 0.5, lo, hi), q)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("options", [{}, {"null_gain": 2.0, "limit_weight": 5.0}, {"null_gain": 0.0}],
                         ids=["default", "strong-null", "no-null"])
def test_the_batched_law_equals_the_controller(method, options):
    """ClikBatch on 600 random (task, joints) pairs gives each single ClikController's command (projection)."""
    q0, q1, q = _random_states(7, 600)
    cfg = ClikConfig(method=method, reference="projection", **options)
    batch = ClikBatch(cfg, len(q))
    batch.reset(np.arange(len(q)), q0, q1)
    got = batch.act_normalized(q)
    for k in range(len(q)):
        single = ClikController(cfg)
        single.reset(q0[k], q1[k])
        np.testing.assert_allclose(got[k], single.act_normalized(q[k]), rtol=0, atol=1e-9, err_msg=str(k))
    # a reset of some arms leaves the others' segments alone
    batch.reset([3], q1[3:4], q0[3:4])
    again = batch.act_normalized(q)
    np.testing.assert_array_equal(np.delete(again, 3, axis=0), np.delete(got, 3, axis=0))
    with pytest.raises(ValueError, match="reference='projection'"):
        ClikBatch(ClikConfig(reference="clock"), 2)
    with pytest.raises(ValueError, match=r"shape \(600, 4\)"):
        batch.act(q[:5])
