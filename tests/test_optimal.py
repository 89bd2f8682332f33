"""paper_ik_optimal: the step programme is the optimum of its grid (against the enumeration of every step sequence,
discounted and not) within the budget; a plan's return is the env's episode return to round-off (the playback
executes the motion, pace and profile); with its candidates it earns at least paper_ik's and paper_ik_safe's; the
return-bound report."""

import csv
import functools
import math

import gymnasium as gym
import numpy as np
import pytest

import sph4_env  # noqa: F401  (registers the env)
from agents.evaluation.episodes import run_episode
from agents.evaluation.return_bounds import return_bounds_markdown, task_return_bounds, write_return_bounds
from agents.evaluation.tasks import default_tasks, trackable_tasks
from agents.trackers import EnvTracker, OptimalTracker, make_tracker
from agents.trackers.optimal import OptimalProfilePlanner
from sph4_env.arm import ArmSpec
from sph4_env.kinematics import forward_single
from sph4_env.params import EnvParams
from sph4_env.reward import reward_terms_single, segment_state_single, total_reward

PARAMS = EnvParams()
START = [30, 150, 20, 150]  # paper units


def _enumerate(planner, q_initial, q_goal, gamma):
    """Every sequence of grid nodes (forward along the line) whose steps stay inside the speed box, scored by the
    env's kernels step by step: the best return arriving within budget × the fewest steps, and those steps."""
    spec, w, step = PARAMS.arm, PARAMS.reward_weights, np.asarray(PARAMS.step_size)
    g = planner.grid(q_initial, q_goal)
    n_points = len(g["s"])
    q_all, ok = g["q"].reshape(n_points, -1, 4), g["usable"].reshape(n_points, -1)
    point, q_nodes = np.nonzero(ok)[0], q_all[ok]
    start, end = forward_single(list(q_initial), spec), forward_single(list(q_goal), spec)
    axis = np.subtract(end, start)
    line = (list(start), list(axis / np.linalg.norm(axis)), list(end), float(np.linalg.norm(axis)))

    def successors(i, q):
        ratio = np.max(np.abs(spec.joint_difference(q_nodes, q) / step), axis=1)
        return np.flatnonzero((ratio <= 1 + 1e-12) & (point >= i))

    nexts = {-1: successors(0, q_initial), **{n: successors(point[n], q_nodes[n]) for n in range(len(q_nodes))}}

    @functools.cache
    def reward(a, b):
        q = q_initial if a < 0 else q_nodes[a]
        action = np.clip(spec.joint_difference(q_nodes[b], q) / step, -1, 1)
        progress0 = segment_state_single(forward_single(list(q), spec), *line)[2]
        dev, _, progress, _, goal = segment_state_single(forward_single(list(q_nodes[b]), spec), *line)
        terms = reward_terms_single(w, spec, list(q_nodes[b]), list(action), dev,
                                    planner.catalogue.distance_single(list(q_nodes[b])), progress - progress0,
                                    goal <= PARAMS.success_tolerance)
        return total_reward(terms), goal <= PARAMS.success_tolerance

    best = {}

    def walk(k, node, total, limit):
        for b in nexts[node]:
            r, arrived = reward(node, int(b))
            value = total + (1.0 if gamma is None else gamma ** k) * r
            if arrived:
                best[k + 1] = max(best.get(k + 1, -math.inf), value)
            elif k + 1 < limit:
                walk(k + 1, int(b), value, limit)

    limit = 0
    while not best:
        limit += 1
        walk(0, -1, 0.0, limit)
    fewest = min(best)
    horizon = math.floor(planner.budget * fewest + 1e-9)
    best.clear()
    walk(0, -1, 0.0, horizon)
    return max(best.values()), fewest, horizon


@pytest.mark.parametrize(("goal", "q2_grid", "gamma"), [([36, 150, 26, 175], 41, None), ([36, 150, 26, 175], 41, 0.9),
                                                        ([40, 160, 24, 190], 21, None), ([40, 160, 24, 190], 21, 0.9),
                                                        ([37, 170, 30, 180], 41, None)])
def test_the_plan_is_the_optimum_of_its_grid_within_the_budget(goal, q2_grid, gamma):
    """On grids small enough to list every step sequence, the programme's value is the best return (undiscounted, or
    discounted when the objective is) within budget × the fewest steps, and its motion's exact return is that value."""
    q_i, q_g = ArmSpec.from_paper_joints(START), ArmSpec.from_paper_joints(goal)
    planner = OptimalProfilePlanner(PARAMS.step_size, PARAMS.reward_weights, PARAMS.arm, points=8, q2_grid=q2_grid,
                                    azimuth_split=1, budget=1.5, gamma=gamma, report_gamma=gamma)
    best, fewest, horizon = _enumerate(planner, q_i, q_g, gamma)
    plan = planner.plan(q_i, q_g)
    assert plan.source == "grid" and plan.fewest_steps == fewest and plan.horizon == horizon
    assert plan.grid_return == pytest.approx(best, abs=1e-9)
    assert (plan.return_ if gamma is None else plan.discounted_return) == pytest.approx(best, abs=1e-9)
    assert plan.steps <= horizon and len(plan.q) == plan.steps + 1


def test_a_grid_plans_return_is_the_envs_episode_return():
    """The grid's own plan (no candidates), played back in the env: the episode's summed rewards (undiscounted and with
    γ 0.99) are the plan's to round-off, its pace is the plan's, it stays on the line inside the speed box."""
    env = gym.make("Sph4StraightPath-v0")
    tasks = trackable_tasks(default_tasks(99, 8))[:4]
    agent = EnvTracker("paper_ik_optimal", candidates=())
    for i, task in enumerate(tasks):
        e = run_episode(env, agent, task, i, seed=i)
        tracker = agent.tracker
        plan = tracker.plans[0]
        assert plan.source == "grid" and e.success and e.length == plan.steps
        assert e.episode_return == pytest.approx(plan.return_, abs=1e-9)
        assert plan.return_ == pytest.approx(plan.grid_return, abs=1e-9)  # the programme's sums are the env's
        assert e.max_deviation_mm <= 1e-6 and e.max_joint_step_ratio <= 1.0 + 1e-9
        discounted = sum(0.99 ** k * r for k, r in enumerate(_rewards(env, agent, task, i)))
        assert discounted == pytest.approx(tracker.planned_discounted_return[0], abs=1e-9)


def _rewards(env, agent, task, seed):
    env.reset(seed=seed, options={"q_initial": task["q_initial"], "q_goal": task["q_goal"]})
    agent.reset(env)
    out, done = [], False
    while not done:
        _, r, terminated, truncated, _ = env.step(agent.act(None, env))
        out.append(r)
        done = terminated or truncated
    return out


def test_the_tracker_earns_at_least_paper_ik_and_paper_ik_safe():
    """With its candidates (their own episodes, rolled out on the analytic model) the tracker's return is at least
    both trackers' on the same task, and its planned return is its episode's."""
    env = gym.make("Sph4StraightPath-v0")
    tasks = trackable_tasks(default_tasks(99, 6))[:3]
    trackers = {n: EnvTracker(n) for n in ("paper_ik", "paper_ik_safe", "paper_ik_optimal")}
    for i, task in enumerate(tasks):
        e = {n: run_episode(env, t, task, i, seed=i) for n, t in trackers.items()}
        plan = trackers["paper_ik_optimal"].tracker.plans[0]
        for name in ("paper_ik", "paper_ik_safe"):
            # the rollout is the tracker's episode; its playback moves the joints by the same steps to round-off
            assert plan.candidate_returns[name] == pytest.approx(e[name].episode_return, abs=1e-9)
            assert e["paper_ik_optimal"].episode_return >= e[name].episode_return - 1e-9
        assert e["paper_ik_optimal"].episode_return == pytest.approx(plan.return_, abs=1e-9)


def test_the_planner_and_the_tracker_refuse_values_outside_their_ranges():
    for kwargs, name in (({"gamma": 0.0}, "gamma"), ({"points": 0}, "points"), ({"report_gamma": 1.5}, "report_gamma"),
                         ({"azimuth_split": 0}, "azimuth_split"), ({"max_steps": 0}, "max_steps"),
                         ({"success_tolerance": 0.0}, "success_tolerance")):
        with pytest.raises(ValueError, match=name):
            OptimalProfilePlanner(PARAMS.step_size, PARAMS.reward_weights, PARAMS.arm, **kwargs)
    planner = OptimalProfilePlanner(PARAMS.step_size, PARAMS.reward_weights, PARAMS.arm, points=8, q2_grid=21)
    q_i, q_g = ArmSpec.from_paper_joints(START), ArmSpec.from_paper_joints([36, 150, 26, 175])
    with pytest.raises(ValueError, match="q_goal"):
        planner.plan(q_i, [0.0, 1.0])
    with pytest.raises(ValueError, match="horizon"):
        planner.plan(q_i, q_g, horizon=0)
    with pytest.raises(ValueError, match="motion"):
        planner.motion_return(np.zeros(4))
    with pytest.raises(ValueError, match="candidates"):
        OptimalTracker(PARAMS, 1, candidates=("clik",))


def test_the_tracker_is_built_by_name_from_the_envs_weights():
    params = EnvParams(reward_weights={"singular": 3.0})
    tracker = make_tracker("paper_ik_optimal", params, 2, candidates=("paper_ik",))
    assert isinstance(tracker, OptimalTracker) and tracker.sources == ("grid", "paper_ik")
    assert tracker.planner.weights.singular == 3.0 and tracker.planner.success_tolerance == params.success_tolerance


def test_the_return_bounds_hold_the_plan_and_the_trackers(tmp_path):
    """The fine grid holds the coarse grid's motions and the same candidates, within the same horizon: its bound is at
    least the plan's return; the CSV and the report's section carry every column."""
    tasks = trackable_tasks(default_tasks(99, 3))[:2]
    rows = task_return_bounds(tasks, fine={"points": 96, "q2_grid": 81, "azimuth_split": 4})
    for row in rows:
        assert row["bound"] >= row["plan_return"] - 1e-9
        assert row["plan_return"] >= max(row["paper_ik"], row["paper_ik_safe"]) - 1e-12
    returns = {"paper_ik_optimal": [r["plan_return"] for r in rows]}
    path = write_return_bounds(rows, tmp_path / "return_bounds.csv", returns)
    read = list(csv.DictReader(path.open()))
    assert len(read) == 2 and float(read[0]["paper_ik_optimal_return"]) == rows[0]["plan_return"]
    assert "| paper_ik_optimal |" in return_bounds_markdown(rows, returns)


def test_the_margin_bounds_are_the_segments_not_the_objectives():
    """The bound report's margins (what an exact tracker can keep) are the bottleneck planner's at its defaults,
    whatever this planner optimises."""
    from agents.trackers.safe import SafeProfilePlanner

    q_i, q_g = ArmSpec.from_paper_joints([100, 120, 110, 30]), ArmSpec.from_paper_joints([10, 40, -15, 120])
    optimal = OptimalProfilePlanner(PARAMS.step_size, PARAMS.reward_weights, points=8, q2_grid=9)
    assert optimal.margin_bounds(q_i, q_g, path=False) == SafeProfilePlanner(PARAMS.step_size).margin_bounds(
        q_i, q_g, path=False)


def test_a_report_has_the_return_bounds_on_request(tmp_path):
    """``evaluate(..., return_bounds=N)`` (``--return-bounds N``): return_bounds.csv for the first N tasks with the
    agents' returns beside the bound, and the report's section; N < 1 on the command line is one error."""
    from agents.commands.evaluate import run
    from agents.evaluation.runner import evaluate

    tasks = trackable_tasks(default_tasks(99, 3))[:2]
    evaluate([], ["paper_ik"], tasks=tasks, out=tmp_path / "a", plots=False, return_bounds=1)
    read = list(csv.DictReader((tmp_path / "a" / "return_bounds.csv").open()))
    assert len(read) == 1 and float(read[0]["bound"]) >= float(read[0]["paper_ik_return"]) - 1e-9
    assert float(read[0]["paper_ik"]) == pytest.approx(float(read[0]["paper_ik_return"]), abs=1e-9)
    assert "## Return bound" in (tmp_path / "a" / "eval.md").read_text()
    with pytest.raises(SystemExit):
        run(["--agents", "paper_ik", "--return-bounds", "0", "--out", str(tmp_path / "b")])
