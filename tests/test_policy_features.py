"""agents/policy/features.py: the policy's extra inputs, checked against the env's own steps (independent FK)."""

import gymnasium as gym
import numpy as np
import pytest

import sph4_env  # noqa: F401 - registers the env
from agents.policy.features import JOINT_DAMPING_MM, PolicyFeatures, PolicyFeaturesWrapper
from sph4_env.arm import DEFAULT_JOINT_SPEEDS, PAPER_ARM, ArmSpec
from sph4_env.kinematics import jacobian
from sph4_env.params import DEFAULT_CONTROL_PERIOD, OBS_SIZE, EnvParams

FEATURES = PolicyFeatures(fine_mm=20.0, joint=True)
U_GOAL, U_LINE = slice(OBS_SIZE + 6, OBS_SIZE + 10), slice(OBS_SIZE + 10, OBS_SIZE + 14)


def _env():
    return PolicyFeaturesWrapper(gym.make("Sph4StraightPath-v0"), FEATURES)


def _goal_error(env):
    u = env.unwrapped
    return float(np.linalg.norm(u.task.end - u.tip))


def test_size_space_and_fine_features():
    env = _env()
    obs, info = env.reset(seed=3)
    assert obs.shape == (OBS_SIZE + 14,) == env.observation_space.shape and env.observation_space.contains(obs)
    u = env.unwrapped
    tip = np.asarray(info["ee_position_mm"])
    np.testing.assert_allclose(obs[OBS_SIZE + 3:OBS_SIZE + 6], np.clip((u.task.end - tip) / 20.0, -1, 1), atol=1e-5)
    assert PolicyFeatures(fine_mm=20.0).size(OBS_SIZE) == OBS_SIZE + 6 and not PolicyFeatures().enabled


@pytest.mark.parametrize("seed", range(8))
def test_goal_action_removes_a_small_goal_error_in_one_step(seed):
    """Away from stops, ``u_goal`` applied for one step leaves only the second-order remainder of the error."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0, 40, -60, 40.0]), np.array([360, 360, 160, 360.0])
    q = rng.uniform(lo, hi)
    if 80 < q[2] < 100:  # keep away from the z-axis (type-1 singular set), where the damping acts
        q[2] += 25
    goal = q + rng.uniform(-1, 1, 4) * np.array([0.4, 2.0, 0.4, 2.0])
    env = _env()
    obs, _ = env.reset(options={"q_initial": q.tolist(), "q_goal": goal.tolist()})
    e0 = _goal_error(env)
    u_goal = obs[U_GOAL]
    assert np.max(np.abs(u_goal)) < 1.0  # unsaturated: the one-step solution itself
    env.step(u_goal)
    assert _goal_error(env) < 0.05 * e0 + 0.02, (e0, _goal_error(env))


def test_line_action_returns_to_the_line():
    env = _env()
    q0, q1 = [40.0, 150.0, 20.0, 200.0], [80.0, 250.0, 40.0, 250.0]
    obs, _ = env.reset(options={"q_initial": q0, "q_goal": q1})
    for a in ([0.3, 0.0, 0.0, 0.0], [0.0, -0.2, 0.1, 0.0]):  # leave the line
        obs, _, _, _, info = env.step(np.array(a, dtype=np.float32))
    dev0 = info["deviation_mm"]
    assert dev0 > 2.0
    _, _, _, _, info = env.step(obs[U_LINE])
    assert info["deviation_mm"] < 0.1 * dev0


def test_a_joint_on_its_stop_is_left_out_and_the_others_take_over():
    """On the q3 = 180 deg stop, a goal that q3 would reach by passing the stop is reached by q1, q2, q4."""
    env = _env()
    q = [150.0, 60.0, 180.0, 300.0]
    # the goal of a q3 beyond its stop (181 deg), reachable on the stop by lowering q2 and lengthening q4
    tip_goal = PAPER_ARM.d1 + 60.0 + 330.0 * np.sin(np.radians(181.0))
    goal = [150.0, float(tip_goal - PAPER_ARM.d1), 180.0, 330.0 * np.cos(np.radians(1.0)) - PAPER_ARM.d4]
    obs, _ = env.reset(options={"q_initial": q, "q_goal": goal})
    target = env.unwrapped.task.end.copy()
    u_goal = FEATURES(obs[:OBS_SIZE])[U_GOAL]
    assert u_goal[2] == 0.0 and np.max(np.abs(u_goal)) <= 1.0
    free = FEATURES.joint_features(obs[:OBS_SIZE])  # same values from the function itself
    np.testing.assert_allclose(free[:4], u_goal, atol=1e-6)
    e0 = _goal_error(env)
    env.step(u_goal)
    q_after = ArmSpec.to_paper_units(env.unwrapped.joints)
    assert q_after[2] == pytest.approx(180.0) and _goal_error(env) < 0.05 * e0 + 0.05
    np.testing.assert_allclose(env.unwrapped.task.end, target)


def test_far_goal_is_scaled_not_clipped():
    """A far goal: the damped least-squares solution (built here from kinematics.jacobian) scaled to max 1."""
    env = _env()
    obs, _ = env.reset(seed=11)
    u = obs[U_GOAL]
    assert np.max(np.abs(u)) == pytest.approx(1.0, abs=1e-6)
    unwrapped = env.unwrapped
    J = jacobian(unwrapped.joints) * np.asarray(FEATURES.joint_step)
    e = unwrapped.task.end - unwrapped.tip
    full = J.T @ np.linalg.solve(J @ J.T + JOINT_DAMPING_MM**2 * np.eye(3), e)
    np.testing.assert_allclose(u, full / np.max(np.abs(full)), atol=1e-5)


def test_batched_equals_single_and_bad_arguments():
    env = _env()
    rows = [env.reset(seed=s)[0][:OBS_SIZE] for s in range(5)]
    batch = FEATURES(np.stack(rows))
    for k, row in enumerate(rows):
        np.testing.assert_allclose(batch[k], FEATURES(row), atol=1e-6)
    with pytest.raises(ValueError, match="joint_speeds"):
        PolicyFeatures(joint=True, params=EnvParams(joint_speeds=(0.1, -1.0, 0.1, 1.0)))
    with pytest.raises(ValueError, match="fine_mm"):
        PolicyFeatures(fine_mm=-1.0)
    # a run config's sections give the same features as the parameters themselves
    env_section = {"joint_speeds": [2.0, 100.0, 1.0, 150.0], "control_period": 0.04, "max_episode_steps": 80}
    from_config = PolicyFeatures.from_run_config({"fine_features_mm": 20.0, "joint_features": True}, env_section)
    assert from_config.joint_step == pytest.approx((0.08, 4.0, 0.04, 6.0)) and from_config.fine_mm == 20.0
    assert not from_config.null_space and from_config.size(OBS_SIZE) == OBS_SIZE + 14


NULL_FEATURES = PolicyFeatures(fine_mm=20.0, joint=True, null_space=True)
U_NULL = slice(OBS_SIZE + 14, OBS_SIZE + 18)


def _centring(q):
    """The objective the null feature ascends, -sum of (q2, q3, q4 mapped to [-1, 1])^2, by hand."""
    lo, hi = PAPER_ARM.lower_array[1:], PAPER_ARM.upper_array[1:]
    n = (np.asarray(q)[1:] - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
    return -float(n @ n)


@pytest.mark.parametrize("seed", range(6))
def test_null_action_keeps_the_tip_and_centres_the_joints(seed):
    """A small step along ``u_null`` moves the tip only to second order and raises the centring objective
    (the env's own step and FK; the objective by hand)."""
    rng = np.random.default_rng(100 + seed)
    q = rng.uniform([0, 30, -60, 30.0], [360, 370, 170, 370.0])
    if 80 < q[2] < 100:
        q[2] += 25
    env = PolicyFeaturesWrapper(gym.make("Sph4StraightPath-v0"), NULL_FEATURES)
    obs, info = env.reset(options={"q_initial": q.tolist(), "q_goal": (q + [20, 30, 10, 30]).tolist()})
    assert obs.shape == (OBS_SIZE + 18,) == env.observation_space.shape
    u_null = obs[U_NULL]
    assert 0.0 < np.max(np.abs(u_null)) <= 1.0 + 1e-6 and u_null[0] == 0.0  # q1 never takes part
    tip0, c0 = np.asarray(info["ee_position_mm"]), _centring(env.unwrapped.joints)
    scale = 0.05  # of a full step: joint motion <= 0.5 mm / 0.22 deg
    _, _, _, _, info = env.step((scale * u_null).astype(np.float32))
    joint_motion = env.unwrapped.joints - q
    first_order = np.linalg.norm(jacobian(q) @ joint_motion)  # the tip motion a non-null step would give
    assert np.linalg.norm(np.asarray(info["ee_position_mm"]) - tip0) < 0.02, first_order
    assert _centring(env.unwrapped.joints) > c0


def test_null_action_on_the_stops_of_task_26():
    """The suite's task 26 stall (q2 = 400 mm and q4 = 0 on their stops, r = d4): the feature says q2 down and
    q3 up towards mid-range (the self-motion there also shortens q4 by 0.4 mm per mm of q2, into its stop: the
    corner is a trap for the null motion too, which is why the expert must not enter it); at the centre of the
    ranges it is zero."""
    spec = PAPER_ARM
    stuck = np.array([np.radians(226.6), 400.0, np.radians(-25.0), 0.0])
    centre = np.concatenate([[1.0], 0.5 * (spec.lower_array[1:] + spec.upper_array[1:])])
    env = gym.make("Sph4StraightPath-v0")
    obs = []
    for q in (stuck, centre):
        obs.append(env.reset(options={"q_initial": ArmSpec.to_paper_units(q).tolist(),
                                      "q_goal": [46.0, 293.6, 101.6, 69.0]})[0])
    u_stuck, u_centre = NULL_FEATURES(np.stack(obs))[:, U_NULL]
    assert u_stuck[1] < -0.1 and u_stuck[2] > 0.5 and u_stuck[3] < 0.0, u_stuck
    m = np.array([0.0, -30.0, np.cos(stuck[2]), 30.0 * np.sin(stuck[2])])  # the null direction by hand, r = 30 mm
    m_action = m / (np.asarray(DEFAULT_JOINT_SPEEDS) * DEFAULT_CONTROL_PERIOD)
    np.testing.assert_allclose(u_stuck / np.max(np.abs(u_stuck)), m_action / np.max(np.abs(m_action)), atol=1e-5)
    np.testing.assert_allclose(u_centre, 0.0, atol=1e-6)
    with pytest.raises(ValueError, match="null_space needs the joint-space features"):
        PolicyFeatures(null_space=True)
    with pytest.raises(ValueError, match="policy.joint_features"):
        PolicyFeatures.from_run_config({"null_features": True}, {})
