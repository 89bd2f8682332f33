"""paper_ik_safe: the planner is the optimum of its problem (against brute force), its nodes are exact, the tracker
follows the line exactly and keeps farther from the singular sets than paper_ik; the margin metrics and the
near-singular split."""

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import sph4_env  # noqa: F401  (registers the env)
from agents.evaluation.episodes import run_agents, run_episode
from agents.evaluation.tasks import default_tasks, near_singular_tasks, trackable_tasks
from agents.trackers import EnvTracker, PaperIKTracker, SafeTracker
from agents.trackers.safe import PlannedProfileLoop, SafeProfilePlanner
from sph4_env.kinematics import forward
from sph4_env.params import EnvParams
from sph4_env.singular import catalogue
from sph4_env.tasks import TaskDistribution, sample_tasks

PARAMS = EnvParams()


def _brute_force(planner: SafeProfilePlanner, q_initial, q_goal):
    """Every path of the grid: the largest bottleneck (nodes after the start and edge interiors) within the budget
    and the fewest steps at it; an edge whose interior leaves the joint ranges is not a path's."""
    g = planner.nodes(np.asarray(q_initial), np.asarray(q_goal))
    m, v = planner.points, g["q"].shape[1]
    edges = [planner.edge_steps(g["q"][i], g["q"][i + 1], g["branch"][i], g["branch"][i + 1], bool(g["crossing"][i]))
             for i in range(m)]
    inner = [planner.edge_interiors(g, i) for i in range(m)]
    paths = []
    for tail in itertools.product(range(v), repeat=m):
        nodes = (0, *tail)
        if not all(g["valid"][i, n] for i, n in enumerate(nodes)):
            continue
        hops = [(i, nodes[i], nodes[i + 1]) for i in range(m)]
        if any(inner[i][a, b] == -np.inf for i, a, b in hops):
            continue
        steps = sum(edges[i][a, b] for i, a, b in hops)
        if math.isfinite(steps):
            bottleneck = min(min(g["distance"][i, n] for i, n in enumerate(nodes) if i > 0),
                             min(inner[i][a, b] for i, a, b in hops))
            paths.append((bottleneck, steps))
    fewest = min(s for _, s in paths)
    feasible = [(b, s) for b, s in paths if s <= planner.budget * fewest]
    best = max(b for b, _ in feasible)
    return best, min(s for b, s in feasible if b == best), fewest


@pytest.mark.parametrize("seed", [5, 11])
def test_the_plan_is_the_optimum_of_its_grid(seed):
    """On grids small enough to list every path, the bisection's plan has the largest bottleneck within the step
    budget, and the fewest steps among the paths that have it."""
    planner = SafeProfilePlanner(PARAMS.step_size, PARAMS.arm, points=3, q2_grid=4, budget=1.2)
    for task in sample_tasks(np.random.default_rng(seed), 4, distribution=TaskDistribution()):
        best, steps, fewest = _brute_force(planner, task.q_initial, task.q_goal)
        plan = planner.plan(task.q_initial, task.q_goal)
        assert plan.bottleneck == pytest.approx(best, abs=1e-12)
        assert plan.steps == pytest.approx(steps, rel=1e-12)
        assert plan.fewest_steps == pytest.approx(fewest, rel=1e-12)
        assert plan.steps <= 1.2 * plan.fewest_steps + 1e-9
        assert planner.margin_bounds(task.q_initial, task.q_goal)["path"] == pytest.approx(best, abs=1e-12)


def test_the_plans_nodes_are_on_the_line_inside_the_limits_and_their_distances_are_the_catalogues():
    planner = SafeProfilePlanner(PARAMS.step_size, PARAMS.arm)
    cat = catalogue(PARAMS.arm)
    for task in sample_tasks(np.random.default_rng(3), 5, distribution=TaskDistribution(trackable_only=True)):
        plan = planner.plan(task.q_initial, task.q_goal)
        start, end = forward(task.q_initial, spec=PARAMS.arm), forward(task.q_goal, spec=PARAMS.arm)
        s = plan.t / np.linalg.norm(end - start)
        np.testing.assert_allclose(forward(plan.q, spec=PARAMS.arm), start + s[:, None] * (end - start), atol=1e-9)
        lo, hi = PARAMS.arm.lower_array, PARAMS.arm.upper_array
        assert np.all(plan.q[:, 1:] >= lo[1:] - 1e-9) and np.all(plan.q[:, 1:] <= hi[1:] + 1e-9)
        np.testing.assert_allclose(plan.distance, cat.distance(np.clip(plan.q, lo, hi)), atol=1e-12)
        # the bottleneck counts the edges' interiors too: never above the nodes', and the interiors of the plan's
        # edges (by their definition, on a finer check than the planner's) are not far below it
        assert plan.bottleneck <= plan.distance[1:].min()
        g = planner.nodes(np.asarray(task.q_initial), np.asarray(task.q_goal))
        nodes = [int(np.flatnonzero(np.all(g["q"][i] == plan.q[i], axis=1))[0]) for i in range(planner.points + 1)]
        inside = min(_start_interior_by_hand(planner, g, nodes[1], 32),
                     *(_interior_by_hand(planner, g, i, nodes[i], nodes[i + 1], 8) for i in range(1, planner.points)))
        assert inside >= plan.bottleneck - 0.01
        # no path keeps more than the best node of the line's worst point
        bounds = planner.margin_bounds(task.q_initial, task.q_goal)
        assert bounds["pointwise"] >= bounds["path"] == plan.bottleneck
        g = planner.nodes(np.asarray(task.q_initial), np.asarray(task.q_goal))
        assert bounds["pointwise"] == pytest.approx(min(max(row) for row in g["distance"][1:]))


def test_the_planner_refuses_values_outside_their_ranges():
    for kwargs, name in (({"points": 0}, "points"), ({"q2_grid": 1}, "q2_grid"), ({"budget": 0.9}, "budget")):
        with pytest.raises(ValueError, match=name):
            SafeProfilePlanner(PARAMS.step_size, PARAMS.arm, **kwargs)
    with pytest.raises(ValueError, match="band"):
        SafeTracker(PARAMS, 1, band=-1.0)


def _tasks(n):
    return trackable_tasks(default_tasks(99, n))


def test_the_safe_tracker_follows_the_line_exactly_and_keeps_farther_from_the_singular_sets():
    """On tasks where paper_ik comes inside the margin, paper_ik_safe stays on the line (as exactly as paper_ik)
    inside the speed box, at about its pace, and keeps a larger episode minimum, mostly its plan's bottleneck (the
    first steps, between the start and the plan's first point, can come closer)."""
    env = gym.make("Sph4StraightPath-v0")
    near = near_singular_tasks(_tasks(24))
    assert len(near) >= 4
    safe, exact = EnvTracker("paper_ik_safe"), EnvTracker("paper_ik")
    kept, planned, steps = [], [], []
    for i, task in enumerate(near[:6]):
        a = run_episode(env, exact, task, i, seed=i)
        b = run_episode(env, safe, task, i, seed=i)
        assert b.success
        assert b.max_deviation_mm <= max(a.max_deviation_mm, 1e-6)
        assert b.max_joint_step_ratio <= 1.0 + 1e-9
        kept.append((a.min_singular_distance, b.min_singular_distance))
        planned.append(safe.tracker.bottleneck[0])
        steps.append(b.length / a.length)
    kept = np.array(kept)
    assert np.median(kept[:, 1]) > np.median(kept[:, 0]) + 0.01
    assert np.mean(kept[:, 1] >= np.minimum(planned, 1.0) - 0.01) >= 0.5
    assert np.mean(steps) <= 1.15


def test_the_safe_tracker_batched_equals_one_arm_at_a_time_and_restores_its_state():
    venv = gym.make_vec("Sph4StraightPath-v0", num_envs=3).unwrapped
    venv.reset(seed=4)
    batched = SafeTracker(venv.params, 3)
    batched.reset_from(venv, range(3))
    singles = []
    for k in range(3):
        one = SafeTracker(venv.params, 1)
        one.reset([0], [venv.task(k)])
        singles.append(one)
    q = venv.joints.copy()
    state = batched.get_state()
    first = batched.act(q)
    np.testing.assert_array_equal(first, np.vstack([s.act(q[k:k + 1]) for k, s in enumerate(singles)]))
    batched.act(np.clip(q + 0.01, venv.params.arm.lower_array, venv.params.arm.upper_array))
    batched.set_state(state)
    np.testing.assert_array_equal(batched.act(q), first)
    assert isinstance(batched.law, PlannedProfileLoop)


def test_margin_metrics_are_what_the_steps_say():
    """The episode's fraction of steps inside the margin and its singular penalty, from its own trace and the
    penalty's formula; the summary's counts and median from the episodes."""
    tasks = _tasks(6)
    res = run_agents([EnvTracker("paper_ik")], tasks, env_kwargs={}, seed=3)["paper_ik"]
    margin = PARAMS.reward_weights.singular_margin
    for e in res["episodes"]:
        d = e.singular_distance
        assert e.inside_margin_fraction == pytest.approx(np.mean(d < margin))
        assert e.singular_penalty == pytest.approx(np.sum(np.maximum(0.0, 1.0 - d / margin) ** 2)
                                                   * PARAMS.reward_weights.singular)
        assert e.inside_margin == (d.min() < margin)
        assert sum(e.return_terms.values()) == pytest.approx(e.episode_return, abs=1e-9)
        assert e.return_terms["singular"] == pytest.approx(-e.singular_penalty)
    m = res["metrics"]
    assert m["episodes_inside_margin"] == pytest.approx(np.mean([e.inside_margin for e in res["episodes"]]))
    assert m["median_min_singular_distance"] == pytest.approx(
        np.median([e.min_singular_distance for e in res["episodes"]]))


def test_the_near_singular_split_keeps_the_tasks_paper_ik_brings_inside_the_margin():
    tasks = _tasks(20)
    near = near_singular_tasks(tasks)
    res = run_agents([EnvTracker("paper_ik")], tasks, env_kwargs={}, seed=0)["paper_ik"]["episodes"]
    assert near == [t for t, e in zip(tasks, res) if e.min_singular_distance < PARAMS.reward_weights.singular_margin]
    assert 0 < len(near) < len(tasks)
    # a wider margin keeps more
    wider = near_singular_tasks(tasks, {"reward_weights": {"singular_margin": 0.2}})
    assert set(map(str, near)) <= set(map(str, wider)) and len(wider) > len(near)


def test_safe_is_paper_ik_where_the_grid_has_no_path():
    """A segment the planner cannot plan is followed with paper_ik's profile (the same actions)."""
    task = _tasks(1)[0]
    env = gym.make("Sph4StraightPath-v0")
    env.reset(options=task)
    t = env.unwrapped.task
    safe, exact = SafeTracker(PARAMS, 1), PaperIKTracker(PARAMS, 1)
    safe.planner.plan = lambda *a: (_ for _ in ()).throw(ValueError("no path"))
    safe.reset([0], [t])
    exact.reset([0], [t])
    q = env.unwrapped.joints[None]
    np.testing.assert_array_equal(safe.act(q), exact.act(q))
    assert np.isnan(safe.bottleneck[0])


def test_edge_steps_are_the_speed_box_between_every_pair_of_nodes():
    """The vectorised step counts against the definition, pair by pair: the slowest joint's |Δq| over its step
    (q1 the short way round), infinite across branches off the z-axis."""
    planner = SafeProfilePlanner(PARAMS.step_size, PARAMS.arm, points=4, q2_grid=5)
    task = sample_tasks(np.random.default_rng(2), 1, distribution=TaskDistribution())[0]
    g = planner.nodes(np.asarray(task.q_initial), np.asarray(task.q_goal))
    for i in range(2):
        got = planner.edge_steps(g["q"][i], g["q"][i + 1], g["branch"][i], g["branch"][i + 1], False)
        for a, qa in enumerate(g["q"][i]):
            for b, qb in enumerate(g["q"][i + 1]):
                dq = qb - qa
                dq[0] = (dq[0] + math.pi) % (2 * math.pi) - math.pi
                want = np.max(np.abs(dq) / PARAMS.step_size) if g["branch"][i, a] == g["branch"][i + 1, b] else math.inf
                assert got[a, b] == pytest.approx(want, rel=1e-12)


def _interior_by_hand(planner, g, i, a, b, steps):
    """An edge's interior by its definition, one point at a time: the tip on the line between points i and i + 1,
    the slide linear between the nodes' q2, q3 and q4 from the tip's height over the pivot on the nodes' branch,
    clipped into the ranges; -inf between the pivot's two sides where the piece stays within d4 + q4_min of the
    z-axis (the tip cannot pass h = 0 there)."""
    spec, cat = PARAMS.arm, catalogue(PARAMS.arm)
    qa, qb = g["q"][i][a], g["q"][i + 1][b]
    p0, p1 = g["points"][i], g["points"][i + 1]
    h0, h1 = p0[2] - spec.d1 - qa[1], p1[2] - spec.d1 - qb[1]
    if (h0 >= 0) != (h1 >= 0) and max(math.hypot(*p0[:2]), math.hypot(*p1[:2])) < spec.d4 + spec.lower_array[3]:
        return -math.inf
    back = g["branch"][i + 1, b] == 1
    worst = math.inf
    for j in range(1, steps):
        s = j / steps
        x, y, z = p0 + s * (p1 - p0)
        q2 = (1 - s) * qa[1] + s * qb[1]
        rho, h = math.hypot(x, y), z - spec.d1 - q2
        q1 = math.atan2(y, x) + (math.pi if back else 0.0)
        q3 = math.pi - math.atan2(h, rho) if back else math.atan2(h, rho)
        q = np.array([q1 % (2 * math.pi), q2, q3, math.hypot(rho, h) - spec.d4])
        worst = min(worst, float(cat.distance(np.clip(q, spec.lower_array, spec.upper_array))))
    return worst


def _start_interior_by_hand(planner, g, b, steps):
    """The start's edge to node b: its interior's smallest distance where it dips below both ends, else inf."""
    v = _interior_by_hand(planner, g, 0, 0, b, steps)
    return v if v < min(g["distance"][0, 0], g["distance"][1, b]) else math.inf


def test_edge_interiors_are_the_closed_loops_motion_between_nodes():
    """The vectorised interiors (a finer grid's solutions gathered per edge) against their definition, edge by
    edge, from the start and between grid nodes; +inf across branches."""
    planner = SafeProfilePlanner(PARAMS.step_size, PARAMS.arm, points=4, q2_grid=6, interior_steps=3, start_steps=5)
    for task in sample_tasks(np.random.default_rng(4), 3, distribution=TaskDistribution()):
        g = planner.nodes(np.asarray(task.q_initial), np.asarray(task.q_goal))
        k = planner.q2_grid
        start_row = planner.edge_interiors(g, 0)[0]
        for b in range(2 * k):
            if g["branch"][1, b] == g["branch"][0, 0]:
                assert start_row[b] == pytest.approx(_start_interior_by_hand(planner, g, b, 5), abs=1e-12)
            else:
                assert start_row[b] == math.inf
        for i in (1, 2):
            got = planner.edge_interiors(g, i)
            for a in range(2 * k):
                for b in range(2 * k):
                    if g["branch"][i, a] != g["branch"][i + 1, b]:
                        assert got[a, b] == math.inf
                    else:
                        assert got[a, b] == pytest.approx(_interior_by_hand(planner, g, i, a, b, 3), abs=1e-12)


def test_every_report_has_the_margin_section_and_the_bounds_on_request(tmp_path):
    from agents.evaluation.runner import evaluate

    tasks = _tasks(2)
    evaluate([], ["paper_ik", "paper_ik_safe"], tasks=tasks, out=tmp_path / "a", plots=False)
    text = (tmp_path / "a" / "eval.md").read_text()
    assert "## Singular margin" in text and "## The return, term by term" in text and "fewest steps" not in text
    rows = (tmp_path / "a" / "margin_bounds.csv").read_text().splitlines()
    assert rows[0] == "task,pointwise_bound" and len(rows) == len(tasks) + 1
    evaluate([], ["paper_ik"], tasks=tasks, out=tmp_path / "b", plots=True, margin_bounds=True)
    rows = (tmp_path / "b" / "margin_bounds.csv").read_text().splitlines()
    assert rows[0] == "task,pointwise_bound,path_bound"
    assert all(float(r.split(",")[1]) >= float(r.split(",")[2]) for r in rows[1:])
    assert (tmp_path / "b" / "deviation_margin.png").stat().st_size > 0
