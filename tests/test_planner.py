"""The paper's geometric generator: the printed cases, FK of every row, re-planning, bad input, the CLI
schema, the report, and the expert labels built on it."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from agents.trackers.plan import GeometricExpert
from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.kinematics import forward
from sph4_env.planner import plan, plan_batch, plan_report

P = ArmSpec.from_paper_joints

# The paper's first printed case (Table 2, first block): x_p, y_p, z_p, q1, q2, q3, q4 as printed.
CASE_A = ([100, 120, 110, 30], [10, 40, -15, 120], [
    (3.5635, -20.2094, 206.3816, 100.0000, 120, 110.0000, 30.0000),
    (17.4759, -15.6725, 188.8611, 318.1140, 112, 63.3923, 22.4118),
    (31.3883, -11.1356, 171.3407, 340.4669, 104, 48.2694, 20.0355),
    (45.3007, -6.5987, 153.8202, 351.7123, 96, 31.2875, 23.5693),
    (59.2132, -2.0618, 136.2998, 358.0058, 88, 17.1639, 32.0107),
    (73.1256, 2.4751, 118.7794, 1.9386, 80, 6.8422, 43.6923),
    (87.0380, 7.0120, 101.2589, 4.6060, 72, -0.4863, 57.3231),
    (100.9504, 11.5489, 83.7385, 6.5264, 64, -5.7668, 72.1257),
    (114.8628, 16.0859, 66.2180, 7.9721, 56, -9.6791, 87.6586),
    (128.7753, 20.6228, 48.6976, 9.0984, 48, -12.6631, 103.6675),
    (142.6877, 25.1597, 31.1771, 10.0000, 40, -15.0000, 120.0000),
])
# The second printed case: joints only (its coordinate columns are blank in the copy).
CASE_B = ([300, 0, 80, 30], [47, 400, -75, 100], [
    (300.0000, 0, 80.0000, 30.0000), (320.9747, 40.0000, 77.5227, 11.6052), (345.3025, 73.5553, 72.4359, 0),
    (5.7809, 95.6200, 69.3403, 0), (19.7972, 118.2252, 64.1568, 0), (28.9644, 200.0000, -64.1700, 6.9307),
    (35.1348, 240.0000, -69.4503, 25.2206), (39.4785, 280.0000, -71.9744, 43.7947),
    (42.6683, 320.0000, -73.4243, 62.4818), (45.0963, 360.0000, -74.3555, 81.2250),
    (47.0000, 400.0000, -75.0000, 100.0000),
])


def _rows(p):
    return np.array([[r[k] for k in ("x", "y", "z", "q1", "q2", "q3", "q4")] for r in p.rows_paper_units()])


def test_first_printed_case_reproduces_to_printed_decimals():
    q_i, q_g, rows = CASE_A
    p = plan(P(q_i), P(q_g), 10)
    assert p.feasible and not p.replanned
    np.testing.assert_allclose(_rows(p), np.array(rows), atol=5.01e-5, rtol=0)


def test_second_printed_case_reproduces_q4_correction():
    q_i, q_g, rows = CASE_B
    p = plan(P(q_i), P(q_g), 10)
    assert p.feasible and not p.replanned
    np.testing.assert_allclose(_rows(p)[:, 3:], np.array(rows), atol=5.01e-5, rtol=0)


def _random_tasks(n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = PAPER_ARM.lower_array, PAPER_ARM.upper_array
    return rng.uniform(lo, hi, (n, 4)), rng.uniform(lo, hi, (n, 4))


def test_fk_of_every_row_is_its_path_point():
    q_i, q_g = _random_tasks(3000, 0)
    b = plan_batch(q_i, q_g, 25)
    assert b.feasible.mean() > 0.2  # many random pairs are infeasible for the method; enough are not
    ok = b.feasible
    err = np.linalg.norm(b.tip[ok] - b.points[ok], axis=-1)
    assert err.max() < 1e-9
    assert np.all(np.isfinite(b.q)) and np.all(np.isfinite(b.points))
    # The points lie on the segment from FK(q_initial used) to FK(q_goal), evenly spaced.
    t = np.linspace(0, 1, 26)
    start, end = forward(b.q_initial), forward(b.q_goal)
    np.testing.assert_allclose(b.points, start[:, None] + (end - start)[:, None] * t[None, :, None], atol=1e-9)
    # Joints of feasible plans are inside the limits; q1 in [0, 2π).
    q = b.q[ok]
    assert np.all((q[..., 0] >= 0) & (q[..., 0] < 2 * math.pi))
    assert np.all((q >= PAPER_ARM.lower_array - 1e-9) & (q <= PAPER_ARM.upper_array + 1e-9))


def test_batch_equals_single():
    q_i, q_g = _random_tasks(40, 1)
    b = plan_batch(q_i, q_g, 7)
    for k in range(40):
        s = plan(q_i[k], q_g[k], 7)
        np.testing.assert_array_equal(s.q, b.q[k])
        assert s.feasible == b.feasible[k] and s.replanned == b.replanned[k]


def test_infeasible_plan_says_why_without_nan():
    q_i, q_g = _random_tasks(3000, 2)
    b = plan_batch(q_i, q_g, 10)
    k = int(np.flatnonzero(~b.feasible)[0])
    p = plan(q_i[k], q_g[k], 10)
    assert not p.feasible and p.reason and "outside the allowed range" in p.reason and " at point " in p.reason
    assert np.all(np.isfinite(p.q))


def test_replanning_fires_and_gives_a_valid_tangent_path():
    """A path that dips into the unreachable ball around the lowest pivot is re-planned (eq. 30–34)."""
    q_i, q_g = _random_tasks(20000, 3)
    b = plan_batch(q_i, q_g, 10)
    re = np.flatnonzero(b.replanned)
    assert len(re) > 0
    assert np.all(b.feasible[re])
    assert np.all((b.q3_new[re] >= PAPER_ARM.lower[2] - 1e-9) & (b.q3_new[re] <= PAPER_ARM.upper[2] + 1e-9))
    np.testing.assert_allclose(b.q[re, 0, 2], b.q3_new[re], atol=1e-9)  # the new start is the first row
    np.testing.assert_allclose(b.q_initial[re][:, [0, 1, 3]], q_i[re][:, [0, 1, 3]])  # only q3 changes
    p = plan(q_i[re[0]], q_g[re[0]], 10)
    assert p.replanned and p.q3_new is not None and p.to_json()["q3_new"] == pytest.approx(math.degrees(p.q3_new))


@pytest.mark.parametrize("q_i, q_g", [
    ([0, 0, 100, 50], [0, 0, -60, 50]),  # back start, falling q3: the chord passes 13.9 mm from the pivot
    ([0, 0, 30, 50], [0, 0, 170, 50]),  # front start, rising q3
    ([0, 0, 120, 80], [0, 0, -50, 40]),  # unequal reaches
])
def test_replanned_line_is_tangent_to_the_d4_circle(q_i, q_g):
    """Where eq. 30–34's geometry holds exactly (q2 = 0 at both ends, one vertical plane), the new line
    from FK(q_initial with q3_new) to the goal touches the circle of radius d4 about the pivot (0, 0, d1):
    an independent check of the reconstructed eq. 31–32."""
    p = plan(P(q_i), P(q_g), 10)
    assert p.replanned and p.feasible
    a, b, c = p.points[0], p.points[-1], np.array([0.0, 0.0, PAPER_ARM.d1])
    t = (c - a) @ (b - a) / ((b - a) @ (b - a))
    assert 0 < t < 1  # the tangent point lies between the ends
    assert np.linalg.norm(a + t * (b - a) - c) == pytest.approx(PAPER_ARM.d4, abs=1e-9)


@pytest.mark.parametrize("q_i, q_g, n, match", [
    ([0, 0, 0, 500], [0, 0, 0, 0], 10, r"q4 = 500 mm is outside the allowed range \[0 mm, 400 mm\]"),
    ([0, math.nan, 0, 0], [0, 0, 0, 0], 10, "not finite"),
    ([0, 0, 0, 10], [0, 0, 0, 20], 0, "n_div = 0 must be an integer >= 1"),
    ([0, 0, 0, 10], [0, 0, 0, 20], 2.5, "n_div"),
    ([0, 0, 0.3, 10], [2 * math.pi, 0, 0.3, 10], 5, "same point"),
])
def test_bad_input(q_i, q_g, n, match):
    with pytest.raises(ValueError, match=match):
        plan(np.array(q_i, dtype=float), np.array(q_g, dtype=float), n)


def test_cli_json_schema_and_printed_case():
    out = subprocess.run([sys.executable, "-m", "sph4_env.planner", "--q-initial", "100", "120", "110", "30",
                          "--q-goal", "10", "40", "-15", "120", "--n-div", "10", "--json"],
                         capture_output=True, text=True, check=True).stdout
    data = json.loads(out)
    assert data["replanned"] is False and data["q3_new"] is None
    assert data["q_initial"] == [100.0, 120.0, 110.0, 30.0]
    assert len(data["rows"]) == 11
    for row in data["rows"]:
        assert set(row) == {"x", "y", "z", "q1", "q2", "q3", "q4", "xt", "yt", "zt"}
        assert 0 <= row["q1"] < 360
    assert data["rows"][1]["q1"] == pytest.approx(318.1140, abs=5e-5)


def test_cli_rejects_bad_input_with_message():
    res = subprocess.run([sys.executable, "-m", "sph4_env.planner", "--q-initial", "0", "0", "200", "0",
                          "--q-goal", "0", "0", "0", "0", "--n-div", "3"], capture_output=True, text=True, check=False)
    assert res.returncode == 2 and "q3 = 200° is outside the allowed range [-75°, 180°]" in res.stderr


def test_report_shows_the_papers_weakness():
    q_i, q_g, _ = CASE_A
    r = plan_report(plan(P(q_i), P(q_g), 10))
    assert r["max_joint_step"]["q1"] > 140 and r["max_joint_step_at"]["q1"] == 0
    assert r["max_interp_deviation_mm"] > 1.0  # linear joint interpolation leaves the line
    assert set(r["singular_min_distance"]) and all(v >= 0 for v in r["singular_min_distance"].values())
    rb = plan_report(plan(P(CASE_B[0]), P(CASE_B[1]), 10))
    assert rb["max_joint_step"]["q3"] > 120  # 64.16° -> -64.17° between rows 5 and 6


def test_expert_targets_point_forward_from_any_state():
    q_i, q_g, _ = CASE_A
    e = GeometricExpert(P(q_i), P(q_g), 10)
    np.testing.assert_array_equal(e.target_index(e.plan.q), [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 10])
    rng = np.random.default_rng(4)
    off_plan = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, (100, 4))
    idx = e.target_index(off_plan)
    t = e.progress(off_plan)
    assert np.all(idx / 10 > t - 1e-12) and np.all((idx >= 1) & (idx <= 10))
    assert e.target(off_plan).shape == (100, 4)
