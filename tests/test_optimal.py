"""paper_ik_optimal: the planner's dynamic programme is the optimum of its grid (against brute force, discounted and
not), inside the budget, its terms are the env's reward; the tracker follows the line exactly and, on the
first held-out tasks, earns at least paper_ik's and paper_ik_safe's (not on every task: docs/trackers.md)."""

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import sph4_env  # noqa: F401  (registers the env)
from agents.evaluation.episodes import run_episode
from agents.evaluation.tasks import default_tasks, trackable_tasks
from agents.trackers import EnvTracker, OptimalTracker, make_tracker
from agents.trackers.optimal import GoalReachingLoop, OptimalProfilePlanner
from sph4_env.params import EnvParams
from sph4_env.reward import reward_terms_single
from sph4_env.singular import catalogue
from sph4_env.tasks import TaskDistribution, sample_tasks

PARAMS = EnvParams()


def _brute_force(planner, q_initial, q_goal, gamma):
    """Every path of the grid and every split of its time over its edges (each edge from its fewest units up
    to the budget's slack more): the best return within the budget."""
    h = planner.graph(np.asarray(q_initial), np.asarray(q_goal))
    m, v = planner.points, h["g"]["q"].shape[1]
    paths = []
    for tail in itertools.product(range(v), repeat=m):
        nodes = (0, *tail)
        fewest = [h["units"][i][nodes[i], nodes[i + 1]] for i in range(m)]
        if all(math.isfinite(u) for u in fewest):
            paths.append((nodes, [int(u) for u in fewest]))
    least = min(sum(u) for _, u in paths)
    horizon = math.floor(planner.budget * least + 1e-9)
    best = -math.inf
    for nodes, fewest in paths:
        for extra in itertools.product(range(horizon - least + 1), repeat=m):
            units = [u + e for u, e in zip(fewest, extra)]
            if sum(units) <= horizon:
                best = max(best, planner.path_return(h, nodes, units, gamma))
    return best, least


@pytest.mark.parametrize(("seed", "gamma"), [(5, None), (11, None), (5, 0.9)])
def test_the_plan_is_the_optimum_of_its_grid_within_the_budget(seed, gamma):
    """On grids small enough to list every path and every split of its time, the programme's plan has the best
    return (undiscounted, or discounted when the objective is), within budget × the fewest units."""
    planner = OptimalProfilePlanner(PARAMS.step_size, PARAMS.reward_weights, PARAMS.arm, points=3, q2_grid=3,
                                    budget=1.3, resolution=2, gamma=gamma)
    for task in sample_tasks(np.random.default_rng(seed), 3, distribution=TaskDistribution(trackable_only=True)):
        best, least = _brute_force(planner, task.q_initial, task.q_goal, gamma)
        plan = planner.plan(task.q_initial, task.q_goal)
        got = plan.return_ if gamma is None else plan.discounted_return
        assert got == pytest.approx(best, abs=1e-9)
        assert plan.fewest_steps == least / planner.resolution
        assert plan.steps <= planner.budget * plan.fewest_steps + 1e-9
        assert np.all(np.diff(plan.time) > 0) and plan.time[-1] == plan.steps


def test_the_edges_terms_are_the_envs_reward_of_the_loops_motion():
    """An edge's penalty: the mean over its samples of the env's singular and limit terms at the joints of the loop's
    motion (the tip on the line, q2 linear, q3 and q4 in closed form); its effort: the action term of a step that
    spreads the motion over τ steps, times τ."""
    planner = OptimalProfilePlanner(PARAMS.step_size, PARAMS.reward_weights, PARAMS.arm, points=4, q2_grid=5,
                                    samples=3)
    spec, cat, w = PARAMS.arm, catalogue(PARAMS.arm), PARAMS.reward_weights
    task = sample_tasks(np.random.default_rng(7), 1, distribution=TaskDistribution(trackable_only=True))[0]
    h = planner.graph(np.asarray(task.q_initial), np.asarray(task.q_goal))
    g = h["g"]
    for i in (1, 2):
        for a, b in itertools.product(range(2 * planner.q2_grid), repeat=2):
            if not (g["valid"][i, a] and g["valid"][i + 1, b]) or g["branch"][i, a] != g["branch"][i + 1, b]:
                continue
            qa, qb = g["q"][i][a], g["q"][i + 1][b]
            back = g["branch"][i + 1, b] == 1
            want = 0.0
            for j in range(1, 4):
                s = j / 3
                x, y, z = g["points"][i] + s * (g["points"][i + 1] - g["points"][i])
                q2 = (1 - s) * qa[1] + s * qb[1]
                rho, hh = math.hypot(x, y), z - spec.d1 - q2
                q = np.array([(math.atan2(y, x) + (math.pi if back else 0.0)) % (2 * math.pi), q2,
                              math.pi - math.atan2(hh, rho) if back else math.atan2(hh, rho),
                              math.hypot(rho, hh) - spec.d4])
                q = np.clip(q, spec.lower_array, spec.upper_array)
                terms = reward_terms_single(w, spec, q, np.zeros(4), 0.0, float(cat.distance(q)), 0.0, False)
                want -= (terms["singular"] + terms["limit"]) / 3
            assert h["penalty"][i][a, b] == pytest.approx(want, abs=1e-9)
            tau = 2.5
            dq = qb - qa
            dq[0] = (dq[0] + math.pi) % (2 * math.pi) - math.pi
            action = dq / (tau * np.asarray(PARAMS.step_size))
            step = reward_terms_single(w, spec, qb, action, 0.0, 1.0, 0.0, False)["action"]
            assert -h["effort"][i][a, b] / tau == pytest.approx(tau * step, rel=1e-9)


def test_the_planner_and_the_loop_refuse_values_outside_their_ranges():
    for kwargs, name in (({"resolution": 0}, "resolution"), ({"gamma": 0.0}, "gamma"), ({"points": 0}, "points"),
                         ({"report_gamma": 1.5}, "report_gamma")):
        with pytest.raises(ValueError, match=name):
            OptimalProfilePlanner(PARAMS.step_size, PARAMS.reward_weights, PARAMS.arm, **kwargs)
    with pytest.raises(ValueError, match="goal_tolerance"):
        OptimalTracker(PARAMS, 1, goal_tolerance=-1.0)


def test_the_tracker_is_built_by_name_from_the_envs_weights():
    params = EnvParams(reward_weights={"singular": 3.0})
    tracker = make_tracker("paper_ik_optimal", params, 2)
    assert isinstance(tracker, OptimalTracker) and isinstance(tracker.law, GoalReachingLoop)
    assert tracker.planner.weights.singular == 3.0 and tracker.law.goal_tolerance == params.success_tolerance


def test_the_optimal_tracker_follows_the_line_exactly_and_earns_more():
    """On the first 6 tasks of the held-out suite (on 28 of all 386 it earns less than paper_ik): every episode succeeds on the line (deviation <= 0.001 mm) inside
    the speed box, and earns at least paper_ik's and paper_ik_safe's return on the same task."""
    env = gym.make("Sph4StraightPath-v0")
    tasks = trackable_tasks(default_tasks(99, 6))[:6]
    trackers = {n: EnvTracker(n) for n in ("paper_ik", "paper_ik_safe", "paper_ik_optimal")}
    for i, task in enumerate(tasks):
        e = {n: run_episode(env, t, task, i, seed=i) for n, t in trackers.items()}
        best = e["paper_ik_optimal"]
        assert best.success and best.max_deviation_mm <= 1e-3 and best.max_joint_step_ratio <= 1.0 + 1e-9
        assert best.episode_return >= max(e["paper_ik"].episode_return, e["paper_ik_safe"].episode_return) - 1e-9
        assert math.isfinite(trackers["paper_ik_optimal"].tracker.planned_return[0])


def test_the_last_step_lands_on_the_goal_exactly():
    """Tasks of the held-out suite where the farthest point on the plan falls inside the success ball short of the
    goal: the loop steps to a point before the ball and then nearer the goal, on the line, and earns more of the
    progress than with goal_tolerance 0 (PlannedProfileLoop's targets, where the episode ends at that point)."""
    env = gym.make("Sph4StraightPath-v0")
    tasks = trackable_tasks(default_tasks(99, 400))
    for k in (25, 188):
        e = run_episode(env, EnvTracker("paper_ik_optimal"), tasks[k], k, seed=k)
        assert e.success and e.max_deviation_mm <= 1e-3
        short = run_episode(env, EnvTracker("paper_ik_optimal", goal_tolerance=0.0), tasks[k], k, seed=k)
        assert short.return_terms["progress"] < e.return_terms["progress"] - 0.1


def test_the_margin_bounds_are_the_segments_not_the_objectives():
    """The bound report's margins (what an exact tracker can keep) are those of the bottleneck planner on the same
    grid, whatever this planner optimises."""
    from agents.trackers.optimal import OptimalProfilePlanner
    from agents.trackers.safe import SafeProfilePlanner
    from sph4_env.arm import ArmSpec
    from sph4_env.params import EnvParams

    params = EnvParams()
    q_i, q_g = ArmSpec.from_paper_joints([100, 120, 110, 30]), ArmSpec.from_paper_joints([10, 40, -15, 120])
    optimal = OptimalProfilePlanner(params.step_size, params.reward_weights, points=8, q2_grid=9)
    safe = SafeProfilePlanner(params.step_size, points=8, q2_grid=9, interior_steps=4, start_steps=8)
    assert optimal.margin_bounds(q_i, q_g) == safe.margin_bounds(q_i, q_g)
