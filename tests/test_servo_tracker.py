"""The paper's IK closed loop steered by the settled joints (``paper_ik_servo``): the analytic backend's paper_ik,
on MuJoCo the same segment with its gravity sag fed forward; the batch's settled joints; the evaluation's
``trackable_only`` and ``mujoco_options``; the residual policy on this expert."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from agents.evaluation import evaluate
from agents.evaluation.episodes import make_eval_env, run_episode
from agents.evaluation.tasks import PAPER_CASES, default_tasks, trackable_tasks
from agents.trackers import EnvTracker
from sph4_env.vector_env import Sph4StraightPathVectorEnv

TASKS = [dict(c) for c in PAPER_CASES] + default_tasks(seed=5, n_tasks=4)[2:]


def test_on_the_analytic_backend_it_is_paper_ik():
    for task in TASKS[:3]:
        a = run_episode(make_eval_env(), EnvTracker("paper_ik"), task)
        b = run_episode(make_eval_env(), EnvTracker("paper_ik_servo"), task)
        np.testing.assert_array_equal(a.tip, b.tip)


def test_on_mujoco_it_halves_paper_iks_deviation():
    """What the servo steering is for: the lag stays along the path and the sag is compensated."""
    measured = [run_episode(make_eval_env(backend="mujoco"), EnvTracker("paper_ik"), t) for t in TASKS]
    settled = [run_episode(make_eval_env(backend="mujoco"), EnvTracker("paper_ik_servo"), t) for t in TASKS]
    assert all(e.success for e in settled)
    def mean(episodes):
        return np.mean([e.deviation.mean() for e in episodes])

    def largest(episodes):
        return np.mean([e.deviation.max() for e in episodes])

    assert mean(settled) < 0.5 * mean(measured)
    assert largest(settled) < 0.5 * largest(measured)


def test_the_batch_settled_joints_are_the_single_envs():
    venv = Sph4StraightPathVectorEnv(3, backend="mujoco")
    venv.reset(seed=0, options={"q_initial": PAPER_CASES[0]["q_initial"], "q_goal": PAPER_CASES[0]["q_goal"]})
    single = make_eval_env(backend="mujoco")
    single.reset(options=dict(PAPER_CASES[0]))
    rng = np.random.default_rng(1)
    for _ in range(6):
        a = rng.uniform(-1, 1, 4)
        venv.step(np.tile(a, (3, 1)))
        single.step(a)
    np.testing.assert_allclose(venv.settled_joints, np.tile(single.unwrapped.settled_joints, (3, 1)), atol=1e-9)
    analytic = Sph4StraightPathVectorEnv(2)
    analytic.reset(seed=0)
    np.testing.assert_array_equal(analytic.settled_joints, analytic.joints)


def test_trackable_only_keeps_the_followable_tasks():
    tasks = default_tasks(seed=99, n_tasks=400)
    kept = trackable_tasks(tasks)
    assert (len(tasks), len(kept)) == (402, 386)
    assert all(t in tasks for t in kept)


def test_the_evaluation_runs_agents_on_a_perturbed_plant(tmp_path):
    """``mujoco_options`` reaches every agent's env: a 2x slower servo changes paper_ik's episode."""
    tasks = [dict(PAPER_CASES[1])]
    nominal = evaluate([], ["paper_ik"], tasks=tasks, backend="mujoco", out=tmp_path / "a", plots=False)
    slow = evaluate([], ["paper_ik"], tasks=tasks, backend="mujoco", out=tmp_path / "b", plots=False,
                    mujoco_options={"servo_lag": 0.05})
    assert slow["agents"]["paper_ik"]["mean_deviation_mm"] != nominal["agents"]["paper_ik"]["mean_deviation_mm"]
    assert "servo_lag" in (tmp_path / "b" / "eval.md").read_text()


def test_the_cli_refuses_mujoco_options_that_are_not_a_mapping(tmp_path):
    script = Path(__file__).resolve().parents[1] / "scripts" / "evaluate.py"
    proc = subprocess.run([sys.executable, str(script), "--agents", "paper_ik", "--mujoco-options", "[1, 2]",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert "--mujoco-options" in proc.stderr and "not a YAML mapping" in proc.stderr


def test_a_zero_residual_on_paper_ik_servo_is_its_expert_and_sees_the_servo_error():
    """The residual wrappers on MuJoCo with ``paper_ik_servo``: a zero policy runs the expert's episode; the last four
    inputs are (settled - measured joints) / step, the same in the native and the single-env form."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.policy.residual import ResidualVecEnv, ResidualWrapper, servo_error
    from agents.training.envs import TaskCycle
    from agents.training.sb3 import SB3VecEnv

    case = dict(PAPER_CASES[1])
    reference = run_episode(make_eval_env(backend="mujoco"), EnvTracker("paper_ik_servo"), case)
    env = ResidualWrapper(gym.make("Sph4StraightPath-v0", backend="mujoco"), scale=0.25, expert="paper_ik_servo")
    obs, _ = env.reset(options=case)
    assert obs.shape == env.observation_space.shape == (32,)
    u = env.unwrapped  # reset puts the joints on their targets: they are about to sag by the model's sag
    sag = u.simulation.gravity_sag(u.joints)
    np.testing.assert_allclose(obs[-4:], -sag / np.asarray(u.params.step_size), rtol=1e-6)
    tips, errors, done = [], [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        u = env.unwrapped
        np.testing.assert_allclose(obs[-4:], servo_error(u.settled_joints, u.joints, u.params.step_size), atol=1e-6)
        tips.append(info["ee_position_mm"])
        errors.append(obs[-4:])
        done = terminated or truncated
    np.testing.assert_allclose(np.array(tips), reference.tip[1:], atol=1e-9)
    assert np.abs(np.array(errors)).max() > 0.1  # the servo state is there to see

    venv = ResidualVecEnv(DummyVecEnv([lambda: TaskCycle(gym.make("Sph4StraightPath-v0", backend="mujoco"),
                                                         [case])]), scale=0.25, expert="paper_ik_servo")
    first = venv.reset()
    assert first.shape == (1, 32)
    native = ResidualVecEnv(SB3VecEnv(2, seed=0, backend="mujoco"), scale=0.25, expert="paper_ik_servo")
    obs = native.reset()
    for _ in range(3):
        obs, *_ = native.step(np.zeros((2, 4), np.float32))
    n = native.native
    np.testing.assert_allclose(obs[:, -4:], servo_error(n.settled_joints, n.joints, n.params.step_size), atol=1e-6)
    assert np.abs(obs[:, -4:]).max() > 0.01


def test_servo_error_wraps_q1():
    from agents.policy.residual import servo_error

    e = servo_error(np.array([0.01, 0.0, 0.0, 0.0]), np.array([2 * np.pi - 0.01, 0.0, 0.0, 0.0]), [0.1, 10, 0.1, 10])
    assert e[0] == pytest.approx(0.2, rel=1e-6)
