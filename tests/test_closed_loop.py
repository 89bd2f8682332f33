"""The paper's IK closed loop (agents.trackers.paper_ik.ClosedLoopTracker): exact steps, checked against the independent
inverse kinematics of sph4_env.kinematics, the corridor that keeps it out of traps, and its batched form."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sph4_env  # noqa: F401 - registers the env
from agents.evaluation.episodes import make_eval_env, run_episode
from agents.evaluation.tasks import default_tasks
from agents.trackers import EnvTracker
from agents.trackers.paper_ik import ClosedLoopTracker, closed_loop_tracker
from agents.training import imitation as im
from sph4_env.arm import PAPER_ARM
from sph4_env.kinematics import forward, inverse_position
from sph4_env.params import EnvParams
from sph4_env.vector_env import Sph4StraightPathVectorEnv

PARAMS = EnvParams()
STEP = np.asarray(PARAMS.step_size)
#: Task 37 of the held-out tasks (``--n-tasks 400 --seed 99``), paper units: a straight descent onto a goal just
#: above the q3 pivot and 3 mm from the z-axis. Below the pivot is the fast side at first, but it is cut off
#: from the goal where the segment passes within 30 mm of the axis.
TRAP_TASK = {"q_initial": [318.85866158410755, 383.3435519813669, -9.857393596870468, 96.90099673533811],
             "q_goal": [342.44205734290426, 45.2766212648827, 86.65943531532581, 22.053312628180866]}


def line_distance(x, a, b):
    """Distance (mm) of points x (..., 3) from the segments a → b."""
    d = b - a
    t = np.clip(np.sum((x - a) * d, axis=-1) / np.sum(d * d, axis=-1), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * d), axis=-1)


def brute_force_reachable(q, point, samples=4001):
    """Whether some q2 in the one-step box of q (4,) puts the tip on ``point`` (3,) with q1, q3, q4 in their
    boxes too, on either branch — by the IK of sph4_env.kinematics on a dense grid of q2; and the margin (how far
    inside the boxes the best sample is, in step units: < 0 outside)."""
    lo = np.maximum(PAPER_ARM.lower_array, q - STEP)
    hi = np.minimum(PAPER_ARM.upper_array, q + STEP)
    q2 = np.linspace(lo[1], hi[1], samples)
    best = -np.inf
    for branch in ("front", "back"):
        sol = inverse_position(np.broadcast_to(point, (samples, 3)), q2, branch=branch)
        dq = np.abs(PAPER_ARM.joint_difference(sol.q, q)) / STEP
        inside = np.minimum(sol.q[:, 1:] - lo[1:], hi[1:] - sol.q[:, 1:]) / STEP[1:]
        margin = np.minimum(1.0 - dq[:, 0], inside.min(axis=1))
        best = max(best, float(margin.max()))
    return best >= 0.0, best


def test_the_closed_form_heights_agree_with_the_inverse_kinematics_on_a_q2_grid():
    """For random joints and random points within a step's reach, ``heights`` says "reachable in one step"
    exactly where a dense q2 scan of eq. 23–26 (sph4_env.kinematics.inverse_position) finds a solution in the box
    (points whose brute-force margin is within the grid's resolution are skipped)."""
    rng = np.random.default_rng(7)
    tracker = closed_loop_tracker(PARAMS, 1)
    checked = agree = reachable = 0
    while checked < 300:
        q = PAPER_ARM.lower_array + rng.random(4) * PAPER_ARM.range_array
        tip = forward(q)
        point = tip + rng.normal(size=3) * rng.choice([2.0, 8.0, 20.0])
        ok_bf, margin = brute_force_reachable(q, point)
        if abs(margin) < 2e-3:
            continue
        box_lo = np.maximum(PAPER_ARM.lower_array, q - STEP)[None]
        box_hi = np.minimum(PAPER_ARM.upper_array, q + STEP)[None]
        f = tracker.heights(point[None, None, :], box_lo, box_hi, q[None, 0], float(STEP[0]))
        checked += 1
        reachable += ok_bf
        agree += bool(f["valid"].any()) == ok_bf
    assert agree == checked
    assert 30 <= reachable <= checked - 30  # both answers occur among the samples: the check is not vacuous


def test_every_exact_step_ends_on_the_line_and_inside_the_speed_box():
    """64 sampled tasks on the native vector env, one episode each: after every exact step (modes 0 and 1) the
    tip is on the segment to 1e-9 mm — with actions the env clips to [-1, 1], so each exact step was inside the
    speed box — and nearly all steps are exact."""
    n = 64
    venv = Sph4StraightPathVectorEnv(n, max_episode_steps=200, task_distribution={"trackable_only": True})
    venv.reset(seed=5)
    tasks = [venv.task(k) for k in range(n)]
    tracker = closed_loop_tracker(venv.params, n)
    tracker.reset(np.arange(n), np.array([t.q_initial for t in tasks]), np.array([t.q_goal for t in tasks]))
    a, b = np.array([t.start for t in tasks]), np.array([t.end for t in tasks])
    alive, modes, successes = np.ones(n, dtype=bool), [], np.zeros(n, dtype=bool)
    while alive.any():
        action = tracker.act(venv.joints)  # clipped to [-1, 1]: a step that needed more would miss the line below
        mode = tracker.mode.copy()
        _, _, term, trunc, _ = venv.step(action)
        tip = forward(np.where(alive[:, None], venv.joints, 0.0))
        exact = alive & (mode < 2) & ~(term | trunc)  # (the finished ones are reset to a new task)
        assert np.all(line_distance(tip[exact], a[exact], b[exact]) < 1e-9)
        modes.extend(mode[alive].tolist())
        successes |= alive & term
        alive &= ~(term | trunc)
    assert successes.all()
    assert np.mean(np.asarray(modes) == 0) > 0.95


def test_the_exact_step_goes_as_far_as_the_box_allows():
    """On the line at random points of sampled tasks: the step's target point is reachable in one step by the
    brute-force IK, and a point 0.5 mm farther along the segment is not (or the target is the goal)."""
    rng = np.random.default_rng(11)
    venv = Sph4StraightPathVectorEnv(16, max_episode_steps=200, task_distribution={"trackable_only": True})
    venv.reset(seed=2)
    tested = 0
    for k in range(16):
        task = venv.task(k)
        tracker = closed_loop_tracker(venv.params, 1)
        tracker.reset([0], task.q_initial[None], task.q_goal[None])
        tracker._connected[:] = True  # the step's own reach, not the corridor's restriction, is under test
        q = task.q_initial.copy()
        for _ in range(int(rng.integers(0, 6))):  # a few exact steps in
            q = PAPER_ARM.wrap(q + tracker.act(q[None])[0] * STEP)
        action = tracker.act(q[None])[0]
        if tracker.mode[0] != 0:
            continue
        target = forward(PAPER_ARM.wrap(q + action * STEP))
        direction = (task.end - task.start) / np.linalg.norm(task.end - task.start)
        assert brute_force_reachable(q, target)[1] > -2e-3  # at the edge: within the q2 grid's resolution
        if np.linalg.norm(target - task.end) > 1e-6:
            assert not brute_force_reachable(q, target + 0.5 * direction)[0]
        tested += 1
    assert tested >= 10


def test_the_corridor_keeps_the_tracker_out_of_the_trap_that_greed_walks_into():
    """TRAP_TASK: with the corridor, every step is exact and the goal is reached; with the corridor switched off
    (every side counted as connected) the same tracker descends below the pivot, ends with q3 and q4 on their
    stops and leaves the line."""
    env = make_eval_env()
    record = run_episode(env, EnvTracker("paper_ik"), TRAP_TASK)
    assert record.success and record.max_deviation_mm < 1e-9

    env.reset(options=TRAP_TASK)
    u = env.unwrapped
    greedy = closed_loop_tracker(u.params, 1)
    greedy.reset([0], u.task.q_initial, u.task.q_goal)
    greedy._connected[:] = True
    worst, done = 0.0, False
    while not done:
        _, _, term, trunc, info = env.step(greedy.act(u.joints[None])[0])
        worst, done = max(worst, info["deviation_mm"]), term or trunc
    assert worst > 1.0
    assert math.degrees(u.joints[2]) == pytest.approx(-75.0) and u.joints[3] == pytest.approx(0.0)


def test_the_paper_cases_and_the_suite_are_tracked_exactly_where_the_line_allows():
    """The default suite: every task reached but task 32 (no path along the line exists); the paper's two cases
    (case 1 crosses the z-axis from the back branch to the front) exactly, and so every task whose start is
    inside the goal's corridor (mode 2 never used)."""
    env = make_eval_env()
    tasks = default_tasks()
    exact_tasks = 0
    for k, task in enumerate(tasks):
        agent = EnvTracker("paper_ik")
        record = run_episode(env, agent, task, index=k)
        assert record.success == (k != 32), k
        if k in (0, 1):
            assert record.max_deviation_mm < 1e-9
        exact_tasks += record.max_deviation_mm < 1e-9
    assert exact_tasks >= 48


def test_the_batched_tracker_equals_one_tracker_per_arm():
    n = 8
    venv = Sph4StraightPathVectorEnv(n, max_episode_steps=120)
    venv.reset(seed=9)
    tasks = [venv.task(k) for k in range(n)]
    q0, q1 = np.array([t.q_initial for t in tasks]), np.array([t.q_goal for t in tasks])
    batch = closed_loop_tracker(venv.params, n)
    batch.reset(np.arange(n), q0, q1)
    singles = [closed_loop_tracker(venv.params, 1) for _ in range(n)]
    for k, s in enumerate(singles):
        s.reset([0], q0[k:k + 1], q1[k:k + 1])
    q = q0.copy()
    for _ in range(40):
        got = batch.act(q)
        for k in range(n):
            np.testing.assert_allclose(got[k], singles[k].act(q[k:k + 1])[0], rtol=0, atol=1e-12)
        q = PAPER_ARM.wrap(np.clip(q + got * STEP, PAPER_ARM.lower_array, np.where(
            PAPER_ARM.limited_mask, PAPER_ARM.upper_array, np.inf)))


def test_the_geometric_expert_of_imitation_is_the_closed_loop_tracker():
    """The batched "geometric" expert labels what the paper_ik tracker labels in single envs, and its demonstrations on
    the analytic backend are exact episodes of the paper's IK closed loop."""
    n = 6
    venv = Sph4StraightPathVectorEnv(n, max_episode_steps=200, autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=4)
    batch = im.expert_tracker("geometric", venv.params, n)
    batch.reset_from(venv, range(n))
    labels = batch.act(venv.joints)
    for k in range(n):
        env = gym.make("Sph4StraightPath-v0")
        env.reset(options=venv.task(k).to_paper())
        single = EnvTracker("paper_ik")
        single.reset(env)
        np.testing.assert_allclose(labels[k], single.act(None, env), atol=1e-9)
    demos = im.collect_demonstrations(venv, 6, seed=4, expert="geometric")
    assert demos.successes >= 5


def test_bad_arguments_are_refused_naming_the_value():
    fallback = closed_loop_tracker(PARAMS, 2).fallback
    with pytest.raises(ValueError, match=r"grid = 1 must be >= 2"):
        ClosedLoopTracker(2, STEP, fallback, grid=1)
    with pytest.raises(ValueError, match=r"lookahead = -1.0 must be >= 0 mm"):
        ClosedLoopTracker(2, STEP, fallback, lookahead=-1.0)
    with pytest.raises(ValueError, match=r"the fallback law serves 2 arms"):
        ClosedLoopTracker(3, STEP, fallback)
    tracker = ClosedLoopTracker(2, STEP, fallback)
    with pytest.raises(ValueError, match=r"q must have shape \(2, 4\)"):
        tracker.act(np.zeros((3, 4)))
