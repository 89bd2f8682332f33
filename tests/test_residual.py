"""Residual learning on the paper's IK closed loop (agents.policy.residual): the wrappers' observations and actions, a
zero-initialised residual policy evaluated as exactly its expert, the config's checks, and a short run."""

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv
from tiny_config import tiny_config

from agents import training as train
from agents.evaluation import evaluate
from agents.evaluation.tasks import PAPER_CASES, default_tasks
from agents.policy.residual import ResidualVecEnv, combine
from agents.training.checkpoints import save_pair
from agents.training.envs import TaskCycle, make_train_env, make_validation_env
from agents.training.imitation import expert_tracker
from agents.training.sb3 import SB3VecEnv

RESIDUAL = {"policy": {"residual": "paper_ik", "residual_scale": 0.25, "log_std_init": -2.0},
            "ppo": {"n_steps": 32, "batch_size": 128, "n_epochs": 1},
            "train": {"total_timesteps": 512, "checkpoint_freq": 256}, "eval": {"freq": 256}}


def residual_config(**sections) -> train.Config:
    """The shared tiny config (tests/tiny_config.py) as a residual policy, with ``sections`` on top."""
    merged = {k: dict(v) for k, v in RESIDUAL.items()}
    for name, values in sections.items():
        merged.setdefault(name, {}).update(values)
    return tiny_config(**merged)


def test_the_wrapper_appends_the_expert_action_and_adds_the_policy_to_it():
    """ResidualVecEnv on the native env: the last four inputs are the paper_ik expert's labels; a zero policy
    steps the env with exactly them; a policy action adds ``scale`` times itself, clipped to [-1, 1]."""
    n = 6
    venv = ResidualVecEnv(SB3VecEnv(n, seed=3), scale=0.5)
    obs = venv.reset()
    assert obs.shape == (n, 24 + 4) and venv.observation_space.shape == (28,)
    native = venv.native
    reference = expert_tracker("geometric", native.params, n)
    reference.reset_from(native, range(n))
    for _ in range(30):
        np.testing.assert_allclose(obs[:, -4:], reference.act(native.joints), atol=1e-6)
        q_before = native.joints.copy()
        obs, _, dones, _ = venv.step(np.zeros((n, 4), np.float32))
        if dones.any():
            reference.reset_from(native, np.flatnonzero(dones))
        assert not np.array_equal(q_before, native.joints)
    assert np.allclose(combine(np.array([0.9, -0.2, 0.0, -1.0]), np.array([1.0, 1.0, 3.0, -1.0]), 0.5),
                       [1.0, 0.3, 0.5, -1.0])


@pytest.mark.parametrize("expert", ["paper_ik", "paper_ik_safe"])
def test_under_a_dummy_vec_env_a_zero_policy_drives_the_experts_episode(expert):
    """The validation form (a DummyVecEnv of single envs, one expert each): with zero residual actions the env runs
    exactly the episode the expert runs on the same task (paper case 0, which crosses the z-axis); paper_ik_safe
    as a residual's expert plans on its coarse grid (EXPERT_OPTIONS)."""
    import gymnasium as gym

    from agents.evaluation.episodes import make_eval_env, run_episode
    from agents.policy.residual import EXPERT_OPTIONS
    from agents.trackers import EnvTracker

    case = dict(PAPER_CASES[0])
    reference = run_episode(make_eval_env(), EnvTracker(expert, **EXPERT_OPTIONS.get(expert, {})), case)
    venv = ResidualVecEnv(DummyVecEnv([lambda: TaskCycle(gym.make("Sph4StraightPath-v0"), [case])]), scale=0.25,
                          expert=expert)
    venv.reset()
    tips = []
    for _ in range(reference.length):
        _, _, dones, infos = venv.step(np.zeros((1, 4), np.float32))
        tips.append(infos[0]["ee_position_mm"])
    assert dones[0]  # the episode ended where the reference's did
    np.testing.assert_allclose(np.array(tips), reference.tip[1:], atol=1e-9)


def test_a_zero_residual_policy_is_exactly_its_expert(tmp_path):
    """The model as built (its actor's output zeroed) evaluates to the paper_ik baseline episode for episode."""
    cfg = residual_config()
    vecnorm = make_train_env(cfg)
    vecnorm.reset()
    for _ in range(4):
        vecnorm.step(np.zeros((cfg.train.n_envs, 4), np.float32))  # some normalisation statistics
    model = train.build_model(cfg, vecnorm)
    run = tmp_path / "run"
    save_pair(run, model, vecnorm)
    train.save_config(cfg, run / "config.yaml")
    tasks = [dict(c) for c in PAPER_CASES] + default_tasks(n_tasks=4)[2:]
    result = evaluate([run / "model.zip"], ["paper_ik"], tasks=tasks, out=tmp_path / "eval", plots=False)
    model_metrics, expert_metrics = result["agents"]["model"], result["agents"]["paper_ik"]
    for key in ("success_rate", "mean_deviation_mm", "max_deviation_mm", "episode_length"):
        assert model_metrics[key] == pytest.approx(expert_metrics[key], rel=1e-6, abs=1e-9), key
    assert make_validation_env(cfg).observation_space.shape == vecnorm.observation_space.shape


def test_the_config_refuses_a_residual_with_imitation_or_an_unknown_expert():
    with pytest.raises(train.ConfigError, match="policy.residual = 'paper_ik' needs bc.enabled = false"):
        residual_config(bc={"enabled": True})
    with pytest.raises(train.ConfigError, match=r"policy.residual = 'clik' must be one of \[None, 'paper_ik', 'paper_ik_servo', 'paper_ik_adaptive', "
                       r"'paper_ik_safe', 'paper_ik_learned'\]"):
        residual_config(policy={"residual": "clik"})
    with pytest.raises(train.ConfigError, match=r"policy.residual_scale = 0.0 is outside the allowed range"):
        residual_config(policy={"residual_scale": 0.0})


def test_a_short_residual_run_trains_and_reports(tmp_path):
    cfg = residual_config(eval={"freq": 256, "n_tasks": 2, "final": True, "final_n_tasks": 1, "final_baselines": [],
                            "final_plots": False})
    result = train.train(cfg, tmp_path / "run")
    assert result.summary["num_timesteps"] >= 512
    assert set(result.summary["final_eval"]) == {"model"}


def test_the_single_env_wrapper_with_a_zero_policy_runs_the_paper_ik_episode():
    import gymnasium as gym

    from agents.evaluation.episodes import make_eval_env, run_episode
    from agents.policy.residual import ResidualWrapper
    from agents.trackers import EnvTracker

    case = dict(PAPER_CASES[1])
    reference = run_episode(make_eval_env(), EnvTracker("paper_ik"), case)
    env = ResidualWrapper(gym.make("Sph4StraightPath-v0"), scale=0.25)
    obs, _ = env.reset(options=case)
    assert obs.shape == (28,) and env.observation_space.shape == (28,)
    tips, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        tips.append(info["ee_position_mm"])
        done = terminated or truncated
    np.testing.assert_allclose(np.array(tips), reference.tip[1:], atol=1e-9)


def _tips(env, agent_or_action, case) -> np.ndarray:
    """The tips (T, 3) of one episode of ``env`` on ``case``, steered by an EnvTracker or by a constant action."""
    obs, _ = env.reset(options=case)
    tracker = hasattr(agent_or_action, "act")
    if tracker:
        agent_or_action.reset(env)
    tips, done = [], False
    while not done:
        action = agent_or_action.act(obs, env) if tracker else agent_or_action
        obs, _, terminated, truncated, info = env.step(action)
        tips.append(info["ee_position_mm"])
        done = terminated or truncated
    return np.array(tips)


def test_on_paper_ik_learned_the_residual_acts_only_while_the_module_steers():
    """residual_gate: on a design its module was not trained for, paper_ik_learned hands the arm to the adaptive
    loop, and a residual on it adds nothing whatever the policy says (the episode is paper_ik_adaptive's, to the
    bit); on the design the same policy action moves the arm elsewhere. The other experts' gate is always open."""
    import warnings

    import gymnasium as gym

    from agents.policy.residual import ResidualWrapper, residual_gate
    from agents.trackers import EnvTracker

    case, push = dict(PAPER_CASES[1]), np.full(4, 0.5, np.float32)
    other = {"backend": "mujoco", "mujoco_options": {"servo_lag": 0.04}}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="paper_ik_learned's estimator was trained for another design")
        gated = _tips(ResidualWrapper(gym.make("Sph4StraightPath-v0", **other), 0.25, "paper_ik_learned"), push, case)
    np.testing.assert_array_equal(gated, _tips(gym.make("Sph4StraightPath-v0", **other),
                                               EnvTracker("paper_ik_adaptive"), case))
    design = gym.make("Sph4StraightPath-v0", backend="mujoco")
    pushed = _tips(ResidualWrapper(design, 0.25, "paper_ik_learned"), push, case)
    alone = _tips(design, EnvTracker("paper_ik_learned"), case)
    assert pushed.shape != alone.shape or np.abs(pushed - alone).max() > 1.0
    assert residual_gate(EnvTracker("paper_ik_servo").tracker).tolist() == [1.0]
    assert np.array_equal(combine(np.array([[0.3, 0.0, 0.0, 0.0]] * 2), np.ones((2, 4)), 0.5, np.array([0.0, 1.0])),
                          [[0.3, 0.0, 0.0, 0.0], [0.8, 0.5, 0.5, 0.5]])
