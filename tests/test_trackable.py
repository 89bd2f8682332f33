"""sph4_env.reachability.trackable: which sampled segments can be followed at all (checked by brute force)."""

import numpy as np
import pytest

from agents.evaluation import default_tasks
from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.kinematics import forward
from sph4_env.reachability import reachable_on_branch, trackable
from sph4_env.tasks import TaskDistribution, pinned_task, sample_task_batch


def _brute_force_reachable(points, back, n_q2=801):
    """Reachability on a branch by a q2 grid: some q2 gives (r, q3) inside the limits and the branch."""
    lo, hi = PAPER_ARM.lower_array, PAPER_ARM.upper_array
    rho = np.hypot(points[:, 0], points[:, 1])
    h = points[:, 2:3] - PAPER_ARM.d1 - np.linspace(lo[1], hi[1], n_q2)[None, :]
    r = np.hypot(rho[:, None], h)
    q3 = np.where(back[:, None], np.arctan2(h, -rho[:, None]), np.arctan2(h, rho[:, None]))
    in_branch = np.where(back[:, None], (q3 >= np.pi / 2) & (q3 <= hi[2]), (q3 >= lo[2]) & (q3 <= np.pi / 2))
    return ((r >= PAPER_ARM.d4 + lo[3]) & (r <= PAPER_ARM.d4 + hi[3]) & in_branch).any(axis=1)


def test_every_configuration_reaches_its_own_tip_on_its_own_branch():
    rng = np.random.default_rng(0)
    q = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, (2000, 4))
    assert reachable_on_branch(forward(q), np.cos(q[:, 2]) < 0).all()


def test_reachability_equals_a_brute_force_search():
    rng = np.random.default_rng(1)
    points = rng.uniform([-500, -500, -450], [500, 500, 900], (4000, 3))
    for back in (False, True):
        side = np.full(len(points), back)
        exact, brute = reachable_on_branch(points, side), _brute_force_reachable(points, side)
        assert 0.1 < exact.mean() < 0.9  # both answers occur
        # the grid can only miss thin slivers: it may say no where the closed form says yes, rarely
        assert not (brute & ~exact).any()
        assert (exact & ~brute).mean() < 0.002


def test_the_suites_untrackable_task_is_found_and_trackable_only_rejects_such_draws():
    tasks = [pinned_task(t["q_initial"], t["q_goal"]) for t in default_tasks()]
    ok = trackable(np.array([t.q_initial for t in tasks]), np.array([t.start for t in tasks]),
                   np.array([t.end for t in tasks]))
    # task 32: goal below the lowest q3 pivot (front branch only), start on the back branch, the segment
    # never meets the z-axis; every agent fails it
    assert np.flatnonzero(~ok).tolist() == [32]
    plain = sample_task_batch(np.random.default_rng(5), 2000)
    assert 0.01 < 1 - trackable(plain.q_initial, plain.start, plain.end).mean() < 0.06
    # 3000 draws hold re-planned tasks whose new start is on the other branch: checked on the start used
    only = sample_task_batch(np.random.default_rng(5), 3000, distribution=TaskDistribution(trackable_only=True))
    assert trackable(only.q_initial, only.start, only.end).all()
    # the suite ignores the flag: a training choice does not change the benchmark
    same = default_tasks(env_kwargs={"task_distribution": {"trackable_only": True}})
    assert same == default_tasks()


@pytest.mark.parametrize("q3", [100.0, 170.0])
def test_a_segment_that_dives_below_the_pivot_from_the_back_branch_is_untrackable(q3):
    start = pinned_task([0.0, 100.0, q3, 200.0], [0.0, 100.0, q3 - 20.0, 200.0])
    assert trackable(start.q_initial[None], start.start[None], start.end[None]).all()
    q = np.radians([0.0, 0.0, q3, 0.0]) + np.array([0, 100.0, 0, 200.0])
    below = forward(q) + np.array([0.0, 0.0, -400.0])  # far under the lowest pivot: front branch only
    assert not trackable(q[None], forward(q)[None], below[None]).any()


def test_a_spec_outside_the_closed_form_is_refused():
    spec = ArmSpec.from_paper_units(d1=30.0, d4=30.0, lower=(0, 0, -75, 0), upper=(360, 400, 80, 400))
    with pytest.raises(ValueError, match=r"q3_max <= 180 deg, got \[-75, 80\] deg"):
        reachable_on_branch(np.zeros((1, 3)), np.zeros(1, dtype=bool), spec=spec)
