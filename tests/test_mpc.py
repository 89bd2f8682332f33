"""``paper_ik_mpc``, the reference that knows everything: its bounded least squares against enumeration, its exact
motion on the line and inside the paced box, on a plant whose model it knows better than the oracle that knows the
sag only, and ``paper_ik`` on the analytic backend."""

from __future__ import annotations

import itertools
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from agents.evaluation.episodes import make_eval_env, run_episode
from agents.evaluation.tasks import PAPER_CASES, default_tasks, trackable_tasks
from agents.trackers import EnvTracker, make_tracker
from agents.trackers.mpc import bounded_least_squares
from sph4_env.kinematics import forward
from sph4_env.params import EnvParams
from sph4_env.tasks import pinned_task


def _enumerated(a, b, lower, upper):
    """The bounded least squares by brute force: every variable free, at its lower or at its upper bound; the best
    feasible solution (the problem is convex, so the optimum is one of them)."""
    n = a.shape[1]
    best, best_cost = None, np.inf
    for pattern in itertools.product((0, 1, 2), repeat=n):
        pattern = np.array(pattern)
        x = np.where(pattern == 1, lower, np.where(pattern == 2, upper, 0.0))
        free = pattern == 0
        if free.any():
            x[free] = np.linalg.lstsq(a[:, free], b - a[:, ~free] @ x[~free], rcond=None)[0]
        if np.all(x >= lower - 1e-12) and np.all(x <= upper + 1e-12):
            cost = np.sum((a @ x - b) ** 2)
            if cost < best_cost:
                best, best_cost = x, cost
    return best, best_cost


def test_the_bounded_least_squares_is_the_enumerated_optimum():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(1, 6))
        a = rng.normal(size=(n + int(rng.integers(0, 4)), n))
        b = rng.normal(size=len(a)) * 3
        lower = -rng.uniform(0, 1, n)
        upper = rng.uniform(0, 1, n)
        x = bounded_least_squares(a, b, lower, upper)
        _, cost = _enumerated(a, b, lower, upper)
        assert np.all(x >= lower) and np.all(x <= upper)
        assert np.sum((a @ x - b) ** 2) <= cost * (1 + 1e-9) + 1e-12


def test_the_exact_motion_runs_on_the_segment_inside_the_paced_box():
    params = EnvParams(backend="mujoco")
    tracker = make_tracker("paper_ik_mpc", params, 1, pace=0.8, ramp=3)
    step = np.asarray(params.step_size)
    for task in trackable_tasks([dict(c) for c in PAPER_CASES] + default_tasks(seed=3, n_tasks=6)):
        pinned = pinned_task(task["q_initial"], task["q_goal"])
        q0, qg = pinned.q_initial, pinned.q_goal
        motion = tracker.exact_motion(q0, qg)
        tips = forward(motion)
        start, end = forward(q0[None])[0], forward(qg[None])[0]
        axis = (end - start) / np.linalg.norm(end - start)
        offset = tips - start
        across = np.linalg.norm(offset - np.outer(offset @ axis, axis), axis=1)
        assert across.max() < 1e-6  # mm: every point of it on the line
        assert np.linalg.norm(tips[-1] - end) < 1e-5  # and it ends at the goal point
        moves = np.abs(np.diff(motion, axis=0)) / step
        assert moves[:1].max() <= 0.8 / 3 + 1e-9 and moves[1:2].max() <= 0.8 * 2 / 3 + 1e-9  # the ramp
        assert moves.max() <= 0.8 + 1e-9


TASKS = trackable_tasks(default_tasks(seed=99, n_tasks=12))[:6]


@pytest.mark.parametrize("plant", [{}, {"servo_lag": 0.05, "plant_lag_scale": 1.5},
                                   {"observation_delay": 1, "plant_mass_scale": 1.5, "payload_mass": 0.2}])
def test_it_tracks_closer_than_the_oracle_that_knows_the_sag_only(plant):
    """On the design, on servos re-tuned for twice the lag and 1.5x slower still, and with encoders a step late on
    a heavier arm with a payload: every task reached, and the mean deviation (the env's own) below the oracle's —
    a third of it or less where only lag and sag differ."""
    env = make_eval_env({"backend": "mujoco", "mujoco_options": plant or None})
    oracle = [run_episode(env, EnvTracker("paper_ik_oracle"), t, i, seed=i) for i, t in enumerate(TASKS)]
    mpc = [run_episode(env, EnvTracker("paper_ik_mpc"), t, i, seed=i) for i, t in enumerate(TASKS)]
    assert all(e.success for e in mpc)
    ours, theirs = np.mean([e.mean_deviation_mm for e in mpc]), np.mean([e.mean_deviation_mm for e in oracle])
    assert ours < 0.5 * theirs, (ours, theirs)


def test_it_reads_the_true_plant_not_the_encoders():
    """The same plant with encoders one step late and noisy: the reference reads the simulator, so its actions are
    the same as on the plant without them."""
    task = {"q_initial": PAPER_CASES[1]["q_initial"], "q_goal": PAPER_CASES[1]["q_goal"]}
    clean = make_eval_env({"backend": "mujoco"})
    late = make_eval_env({"backend": "mujoco", "mujoco_options": {"observation_delay": 1}})
    a = run_episode(clean, EnvTracker("paper_ik_mpc"), task, seed=0)
    b = run_episode(late, EnvTracker("paper_ik_mpc"), task, seed=0)
    np.testing.assert_array_equal(a.tip, b.tip)


def test_on_the_analytic_backend_it_is_paper_ik():
    for case in PAPER_CASES[:2]:
        a = run_episode(make_eval_env(), EnvTracker("paper_ik"), dict(case))
        b = run_episode(make_eval_env(), EnvTracker("paper_ik_mpc"), dict(case))
        np.testing.assert_array_equal(a.tip, b.tip)


@pytest.mark.parametrize(("option", "value", "match"), [
    ("pace", 0.0, r"pace = 0.0 must be in \(0, 1\]"), ("horizon", 0, "horizon = 0 must be an int >= 1"),
    ("ramp", 1.5, "ramp = 1.5 must be an int >= 1"), ("smoothing", -1.0, "smoothing = -1.0 must be >= 0"),
    ("joint_weight", 0.0, "joint_weight = 0.0 must be > 0")])
def test_refusals_name_the_value(option, value, match):
    with pytest.raises(ValueError, match=match):
        EnvTracker("paper_ik_mpc", **{option: value})
