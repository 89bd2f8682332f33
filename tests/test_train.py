"""agents.training and agents/training/imitation.py: a short run end to end, resume after Ctrl-C equal to an
uninterrupted run (through scripts/train.py), checkpoints and their fallback, config validation, and behaviour
cloning / DAgger / value warm-up on the SB3 policy.

Everything runs on the analytic backend (MuJoCo where said) with tiny networks and a few thousand steps."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch as th
import yaml
from tiny_config import TINY, tiny_config

from agents import training as train
from agents.support.errors import RunFolderError
from agents.trackers.plan import GeometricExpert, PlanFollower, expert_action
from agents.training import imitation as im
from agents.training.checkpoints import latest_checkpoint, load_latest
from agents.training.envs import (
    make_imitation_env,
    make_single_env,
    make_train_env,
    make_validation_env,
    policy_features,
)

ROOT = Path(__file__).resolve().parents[1]
TRAIN_SCRIPT = ROOT / "scripts" / "train.py"

def policy_vector(model) -> np.ndarray:
    return th.cat([p.detach().flatten() for p in model.policy.state_dict().values()]).numpy()


# ============================================================================= end to end
def test_short_run_writes_the_run_folder(tmp_path):
    cfg = tiny_config(eval={"final": True, "final_n_tasks": 1, "final_baselines": ["geometric"], "final_plots": False})
    result = train.train(cfg, tmp_path)
    summary = result.summary
    assert result.run == tmp_path and result.model_path == tmp_path / "model.zip"
    assert json.loads((tmp_path / "summary.json").read_text())["num_timesteps"] == summary["num_timesteps"]
    for name in ("model.zip", "vecnormalize.pkl", "config.yaml", "progress.csv", "summary.json", "evaluations.npz",
                 "best/model.zip", "best/vecnormalize.pkl", "eval/eval.md", "eval/eval.csv"):
        assert (tmp_path / name).is_file(), name
    assert summary["num_timesteps"] >= 2048
    assert summary["env_steps_per_second"] > 0
    assert set(summary["final_eval"]) == {"model", "geometric"}
    # the resolved config round-trips
    assert train.load_config(tmp_path / "config.yaml") == cfg
    # the latest marker names a complete checkpoint
    ckpt = latest_checkpoint(tmp_path)
    assert {p.name for p in ckpt.iterdir()} == {"model.zip", "vecnormalize.pkl", "state.pkl", "config.yaml"}
    assert not list(tmp_path.rglob(".*tmp*"))  # no temporary file left behind
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert any(r.get("eval/success_rate") not in (None, "") for r in rows)
    assert any(r.get("eval/mean_deviation_mm") not in (None, "") for r in rows)
    assert max(int(float(r["time/total_timesteps"])) for r in rows if r.get("time/total_timesteps")) >= 2048


class _Interrupt:
    """An SB3 callback that raises KeyboardInterrupt (as Ctrl-C would) once ``at`` steps have been taken."""

    def __new__(cls, at: int):
        from stable_baselines3.common.callbacks import BaseCallback

        class Interrupt(BaseCallback):
            def _on_step(self) -> bool:
                if self.model.num_timesteps >= at:
                    raise KeyboardInterrupt
                return True

        return Interrupt()


#: A plant per episode from a pool of 3, for the robust recipe's resume.
PLANTS = {"ranges": {"plant_mass_scale": [0.5, 2.0], "payload_mass": [0.0, 0.3], "plant_lag_scale": [1.0, 2.0]},
          "pool": 3, "seed": 0}


@pytest.mark.parametrize(("backend", "residual", "robust"), [
    ("analytic", None, False), ("mujoco", None, False), ("analytic", "paper_ik", False),
    ("mujoco", "paper_ik_servo", False), ("mujoco", "paper_ik_adaptive", True)])
def test_resume_after_interrupt_equals_an_uninterrupted_run(tmp_path, backend, residual, robust):
    """Ctrl-C in the middle of a rollout, --resume to the same total: bit-identical policy, optimizer and stats.

    MuJoCo included: the native vector env's get_state/set_state carries the simulations' state; a residual
    policy's expert (its per-env state and last action) is in the checkpoint too; and with the robust recipe's
    plant per episode and memory, each sub-env's plant and the policy's history (HistoryVecEnv's stack)."""
    cfg = tiny_config(train={"total_timesteps": 2048, "checkpoint_freq": 10**9}, normalize={"norm_reward": True},
                      env={"backend": backend, "plant_distribution": PLANTS if robust else None},
                      policy={"residual": residual, "history": 3 if robust else 1})
    straight = tmp_path / "straight"
    train.train(cfg, straight)

    interrupted = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        train.train(cfg, interrupted, callbacks=[_Interrupt(at=1024 + 200)])  # in the third rollout (512 each)
    ckpt = latest_checkpoint(interrupted)
    assert int(ckpt.name) == 1024  # the state at the start of the interrupted rollout
    assert (interrupted / "model.zip").is_file() and (interrupted / "vecnormalize.pkl").is_file()

    proc = subprocess.run([sys.executable, str(TRAIN_SCRIPT), "--resume", str(interrupted)], capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((interrupted / "summary.json").read_text())
    assert summary["resumed_from"] == 1024 and summary["env_state_restored"] is True

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    a = PPO.load(straight / "model.zip", device="cpu")
    b = PPO.load(interrupted / "model.zip", device="cpu")
    assert a.num_timesteps == b.num_timesteps == 2048
    np.testing.assert_array_equal(policy_vector(a), policy_vector(b))
    opt_a, opt_b = a.policy.optimizer.state_dict()["state"], b.policy.optimizer.state_dict()["state"]
    for k in opt_a:
        for name in ("exp_avg", "exp_avg_sq"):
            assert th.equal(opt_a[k][name], opt_b[k][name])
    import pickle

    with open(straight / "vecnormalize.pkl", "rb") as f:
        va: VecNormalize = pickle.load(f)
    with open(interrupted / "vecnormalize.pkl", "rb") as f:
        vb: VecNormalize = pickle.load(f)
    np.testing.assert_array_equal(va.obs_rms.mean, vb.obs_rms.mean)
    np.testing.assert_array_equal(va.obs_rms.var, vb.obs_rms.var)
    np.testing.assert_array_equal(va.ret_rms.var, vb.ret_rms.var)
    # the CSV log kept the rows from before the interrupt
    with open(interrupted / "progress.csv") as f:
        steps = [int(float(r["time/total_timesteps"])) for r in csv.DictReader(f) if r.get("time/total_timesteps")]
    assert min(steps) <= 1024 and max(steps) >= 2048


def test_checkpoints_are_pruned_and_marked(tmp_path):
    cfg = tiny_config(train={"checkpoint_freq": 512, "keep_checkpoints": 2}, eval={"freq": 0})
    train.train(cfg, tmp_path)
    folders = sorted(p.name for p in (tmp_path / "checkpoints").iterdir() if p.is_dir())
    assert len(folders) == 2
    assert (tmp_path / "checkpoints" / "latest").read_text().strip() == folders[-1]


def test_an_unreadable_latest_checkpoint_falls_back_to_the_previous_one(tmp_path):
    """A truncated model.zip in the newest checkpoint: resume warns and loads the one before it; with every
    checkpoint broken it says that none is usable."""
    cfg = tiny_config(train={"checkpoint_freq": 512, "keep_checkpoints": 2}, eval={"freq": 0})
    train.train(cfg, tmp_path)
    newest, previous = sorted(p for p in (tmp_path / "checkpoints").iterdir() if p.is_dir())[::-1]
    (newest / "model.zip").write_bytes((newest / "model.zip").read_bytes()[:100])  # cut short
    venv = make_train_env(cfg).venv
    with pytest.warns(UserWarning, match=f"checkpoint {newest} cannot be read"):
        ckpt = load_latest(tmp_path, venv)
    assert ckpt.folder == previous and ckpt.model.num_timesteps == int(previous.name)
    (previous / "state.pkl").write_bytes(b"not a pickle")
    with pytest.warns(UserWarning), pytest.raises(RunFolderError, match="no checkpoint of .* can be read"):
        load_latest(tmp_path, venv)
    with pytest.raises(RunFolderError, match="has no complete checkpoint"):
        latest_checkpoint(tmp_path / "nothing")


# ============================================================================= config
def test_unknown_config_keys_are_errors_naming_them(tmp_path):
    with pytest.raises(train.ConfigError, match=r"ppo\.lerning_rate"):
        train.config_from_dict({"ppo": {"lerning_rate": 1e-3}})
    with pytest.raises(train.ConfigError, match="optimiser"):
        train.config_from_dict({"optimiser": {}})
    with pytest.raises(train.ConfigError, match=r"env\.reward_weights\.progres"):
        train.config_from_dict({"env": {"reward_weights": {"progres": 1.0}}})
    with pytest.raises(train.ConfigError, match=r"train\.n_envs"):
        train.config_from_dict({"train": {"n_envs": "many"}})
    bad = tmp_path / "bad.yaml"
    bad.write_text("train:\n  total_timestep: 10\n")
    with pytest.raises(train.ConfigError, match=r"bad\.yaml.*train\.total_timestep"):
        train.load_config(bad)
    with pytest.raises(train.ConfigError, match=r"bc\.epoch"):
        train.load_config(ROOT / "configs" / "ppo.yaml", train.parse_set(["bc.epoch=3"]))


@pytest.mark.parametrize(("item", "match"), [
    ("ppo.gamma=1.5", r"config key ppo.gamma = 1.5 is outside the allowed range \[0, 1\]"),
    ("ppo.n_steps=-5", r"config key ppo.n_steps = -5 is outside the allowed range \[1, inf\)"),
    ("ppo.learning_rate=0", r"ppo.learning_rate = 0.0 is outside the allowed range \(0, inf\)"),
    ("ppo.batch_size=1", r"ppo.batch_size = 1 must be >= 2 with ppo.normalize_advantage = true"),
    ("dagger.beta=2", r"dagger.beta = 2.0 is outside the allowed range \[0, 1\]"),
    ("policy.net_arch=[64, 0]", r"policy.net_arch = \[64, 0\] is outside the allowed range \[1, inf\)"),
    ("policy.activation=sigmoid", r"policy.activation = 'sigmoid' must be one of \['tanh', 'relu'\]"),
    ("eval.final_baselines=[clik, rrt]", (r"eval.final_baselines has 'rrt'; valid: \['geometric', 'clik', 'paper_ik', "
     r"'paper_ik_servo', 'paper_ik_adaptive', 'paper_ik_learned', 'paper_ik_oracle', 'paper_ik_mpc', 'paper_ik_safe', "
     r"'paper_ik_optimal'\]")),
    ("env.control_period=0", r"config key env.control_period = 0.0 s must be finite and > 0"),
    ("env.joint_speeds=[1, 2, 3]", r"config key env.joint_speeds = .* must be 4 finite values > 0"),
    ("env.reward_weights.deviation=-1", r"env.reward_weights: reward weight deviation = -1 must be finite"),
    ("env.task_distribution.n_div=0", r"config key env.task_distribution"),
    ("train.device=gpu7", r"train.device = 'gpu7' is not a torch device"),
    ("train.seed=-1", r"train.seed = -1 is outside the allowed range \[0, 4294967295\]"),
    ("ppo.gamma=.nan", r"ppo.gamma = nan is outside the allowed range"),
])
def test_config_values_are_checked_not_only_keys(item, match):
    with pytest.raises(train.ConfigError, match=match):
        train.load_config(overrides=train.parse_set([item]))


def test_set_one_field_of_a_mapping_key_keeps_the_others():
    cfg = train.config_from_dict(train.parse_set(["env.reward_weights.deviation=0.5", "env.task_distribution.n_div=10"]))
    defaults = train.Config().env
    assert cfg.env.reward_weights == {**defaults.reward_weights, "deviation": 0.5}
    assert cfg.env.task_distribution == {**defaults.task_distribution, "n_div": 10}
    with pytest.raises(train.ConfigError, match=r"env\.reward_weights\.deviaton"):
        train.config_from_dict(train.parse_set(["env.reward_weights.deviaton=1"]))


def test_training_success_tolerance_is_only_for_training():
    """train.success_tolerance shrinks the success ball of the envs PPO and imitation run; validation and the
    final report keep env.success_tolerance (the benchmark's)."""
    cfg = tiny_config(train={"success_tolerance": 1.25})
    venv = make_train_env(cfg)
    assert venv.get_attr("success_tolerance") == [1.25] * cfg.train.n_envs
    assert make_single_env(cfg).unwrapped.success_tolerance == 1.25
    validation = make_validation_env(cfg)
    assert validation.get_attr("success_tolerance") == [cfg.env.success_tolerance] * cfg.eval.n_tasks == [2.0] * 2
    assert train.env_kwargs(cfg)["success_tolerance"] == 2.0  # what the final report is given
    assert make_train_env(tiny_config(train={"success_tolerance": None})).get_attr("success_tolerance")[0] == 2.0
    with pytest.raises(train.ConfigError, match="train.success_tolerance = -1"):
        tiny_config(train={"success_tolerance": -1.0})


def test_learning_rate_final_decays_linearly():
    cfg = tiny_config(ppo={"learning_rate": 4e-4, "learning_rate_final": 1e-4})
    model = train.build_model(cfg, make_train_env(cfg))
    assert [model.lr_schedule(p) for p in (1.0, 0.5, 0.0)] == pytest.approx([4e-4, 2.5e-4, 1e-4])
    flat = tiny_config(ppo={"learning_rate_final": None})
    constant = train.build_model(flat, make_train_env(flat))
    assert constant.lr_schedule(0.0) == constant.lr_schedule(1.0) == train.Config().ppo.learning_rate


def test_log_std_final_lowers_the_exploration_noise(tmp_path):
    cfg = tiny_config(policy={"log_std_init": -0.5, "log_std_final": -3.0}, eval={"freq": 0})
    train.train(cfg, tmp_path)
    from stable_baselines3 import PPO

    log_std = PPO.load(tmp_path / "model.zip", device="cpu").policy.log_std.detach().numpy()
    # ceiling at the last rollout start (1536 of 2048 steps): -0.5 - 2.5 * 0.75; one update may move it a little
    assert np.all(log_std < -2.3)


def test_config_values_are_coerced():
    cfg = train.config_from_dict({"train": {"total_timesteps": "1e6", "n_envs": 8.0},
                                  "ppo": {"learning_rate": 1, "target_kl": None}})
    assert cfg.train.total_timesteps == 1_000_000 and isinstance(cfg.train.total_timesteps, int)
    assert cfg.train.n_envs == 8 and cfg.ppo.learning_rate == 1.0 and cfg.ppo.target_kl is None


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "configs").glob("*.yaml")))
def test_shipped_configs_list_every_key(name):
    with open(ROOT / "configs" / name) as f:
        data = yaml.safe_load(f)
    defaults = asdict(train.Config())
    assert set(data) == set(defaults)
    for section, values in defaults.items():
        assert set(data[section]) == set(values), section
    train.load_config(ROOT / "configs" / name)  # validates


def test_default_yaml_equals_the_dataclass_defaults():
    assert train.load_config() == train.Config()


# ============================================================================= imitation
@pytest.fixture(scope="module")
def tiny_model():
    """A tiny model, its training env, and the imitation vector env (4 sub-envs) with the policy's features."""
    cfg = tiny_config(bc={"n_envs": 4})
    vecnorm = make_train_env(cfg)
    model = train.build_model(cfg, vecnorm)
    venv = make_imitation_env(cfg)
    yield cfg, model, vecnorm, venv
    venv.close()


def test_expert_action_matches_the_plan_follower_on_its_plan():
    import gymnasium as gym

    import sph4_env  # noqa: F401

    env = gym.make("Sph4StraightPath-v0")
    env.reset(seed=0, options={"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]})
    u = env.unwrapped
    follower = PlanFollower(u.task.plan, u.joint_speeds, u.control_period)
    expert = GeometricExpert(u.task.q_initial, u.task.q_goal, u.task_distribution.n_div)
    step = np.asarray(u.joint_speeds) * u.control_period
    agree = []
    for _ in range(40):
        q = u.joints
        a = follower.act(q)
        b, _ = expert_action(expert, q, step)
        assert np.all(np.abs(b) <= 1 + 1e-12)
        agree.append(np.allclose(a, b, atol=1e-9))
        _, _, term, _, _ = env.step(a)
        if term:
            break
    assert np.mean(agree) > 0.5  # the same rule; they differ only where the progress skips a plan point


class _ProgressLabeler:
    """The single-arm labeler by progress: :func:`expert_action` with the episode's plan index kept."""

    def __init__(self, env):
        u = env.unwrapped
        self.expert = GeometricExpert(u.task.q_initial, u.task.q_goal, u.task_distribution.n_div, spec=u.arm)
        self.step_size = np.asarray(u.joint_speeds, dtype=np.float64) * u.control_period
        self.index = 1

    def act(self, q):
        action, self.index = expert_action(self.expert, q, self.step_size, floor=self.index)
        return action


@pytest.mark.parametrize("follow_plan", [True, False], ids=["plan-follower", "labeler"])
def test_the_batched_geometric_expert_equals_the_single_ones(follow_plan):
    """GeometricBatch on 12 sampled tasks, stepped in the vector env, commands what PlanFollower (follow_plan)
    or the progress labeler command in 12 single envs given the same tasks, step for step until every episode ends."""
    import gymnasium as gym

    from agents.trackers.plan import GeometricBatch
    from sph4_env.vector_env import Sph4StraightPathVectorEnv

    n = 12
    venv = Sph4StraightPathVectorEnv(n, max_episode_steps=300)
    venv.reset(seed=3)
    tasks = [venv.task(k) for k in range(n)]
    singles = [gym.make("Sph4StraightPath-v0", max_episode_steps=300) for _ in range(n)]
    experts = []
    for env, task in zip(singles, tasks):
        env.reset(options=task.to_paper())
        u = env.unwrapped
        if follow_plan:
            experts.append(PlanFollower(u.task.plan, u.joint_speeds, u.control_period))
        else:
            experts.append(_ProgressLabeler(env))
    batch = GeometricBatch(n, 20, venv.params.step_size, follow_plan=follow_plan)
    batch.reset(np.arange(n), np.array([t.q_initial for t in tasks]), np.array([t.q_goal for t in tasks]),
                np.array([t.plan.q for t in tasks]) if follow_plan else None)
    alive = np.ones(n, dtype=bool)
    while alive.any():
        got = batch.act(venv.joints)
        for k in np.flatnonzero(alive):
            expected = experts[k].act(singles[k].unwrapped.joints)
            np.testing.assert_allclose(got[k], expected, rtol=0, atol=1e-12)
            _, _, term, trunc, _ = singles[k].step(expected)
            alive[k] = not (term or trunc)
        venv.step(got)


def test_behaviour_cloning_lowers_the_imitation_loss(tiny_model):
    cfg, model, vecnorm, env = tiny_model
    demos = im.collect_demonstrations(env, 6, seed=3, features=policy_features(cfg))
    assert demos.obs.shape[1] == model.observation_space.shape[0]  # stored as the policy sees them
    assert demos.successes == 6 and len(demos) == len(demos.actions) == len(demos.rewards)
    assert np.all(np.abs(demos.actions) <= 1.0 + 1e-6)
    count_before = vecnorm.obs_rms.count
    im.update_normalizer(vecnorm, demos)
    assert vecnorm.obs_rms.count == pytest.approx(count_before + len(demos))
    obs = vecnorm.normalize_obs(demos.obs)
    rng = np.random.default_rng(0)
    for loss in ("mse", "nll"):
        before = im.imitation_loss(model.policy, obs, demos.actions, loss)
        history = im.behaviour_clone(model.policy, obs, demos.actions, epochs=15, batch_size=128,
                                     learning_rate=3e-3, loss=loss, rng=rng)
        after = im.imitation_loss(model.policy, obs, demos.actions, loss)
        assert after < before - 0.1 * abs(before), (loss, before, after)
        assert history[-1] < history[0]
    assert im.clamp_log_std(model.policy, -1.0) >= -1.0
    # value warm-up fits the Monte-Carlo returns
    returns = im.monte_carlo_returns(vecnorm.normalize_reward(demos.rewards).astype(float), demos.dones, 0.99)
    v = im.warmup_value(model.policy, obs, returns, epochs=20, batch_size=128, learning_rate=3e-3, rng=rng)
    assert v[-1] < v[0]


def test_fit_log_std_is_the_maximum_likelihood_std_of_the_clone(tiny_model):
    """After an MSE clone, log_std = log RMS error of the mean per dimension: the NLL is lowest there."""
    cfg, model, vecnorm, env = tiny_model
    demos = im.collect_demonstrations(env, 3, seed=11, features=policy_features(cfg))
    obs = vecnorm.normalize_obs(demos.obs)
    im.behaviour_clone(model.policy, obs, demos.actions, epochs=5, batch_size=128, learning_rate=3e-3, loss="mse",
                       rng=np.random.default_rng(0))
    fitted = im.fit_log_std(model.policy, obs, demos.actions)
    with th.no_grad():
        mean = model.policy.get_distribution(th.as_tensor(obs)).distribution.mean.numpy()
    np.testing.assert_allclose(fitted, np.log(np.sqrt(np.mean((mean - demos.actions) ** 2, axis=0))), rtol=1e-5)
    np.testing.assert_allclose(model.policy.log_std.detach().numpy(), fitted)
    best = im.imitation_loss(model.policy, obs, demos.actions, "nll")
    for shift in (-0.3, 0.3):
        with th.no_grad():
            model.policy.log_std.copy_(th.as_tensor(fitted + shift))
        assert im.imitation_loss(model.policy, obs, demos.actions, "nll") > best


def test_monte_carlo_returns_restart_at_episode_ends():
    r = np.array([1.0, 1.0, 1.0, 2.0, 2.0])
    d = np.array([False, False, True, False, True])
    np.testing.assert_allclose(im.monte_carlo_returns(r, d, 0.5), [1.75, 1.5, 1.0, 3.0, 2.0])


def test_dagger_labels_learner_states(tiny_model):
    cfg, model, vecnorm, env = tiny_model
    features = policy_features(cfg)
    data = im.collect_dagger(env, model.policy, vecnorm.normalize_obs, 2, seed=5, beta=0.5, features=features)
    assert data.episodes == 2 and len(data) > 0 and data.dones.sum() == 2 and data.dones[-1]
    assert np.all(np.abs(data.actions) <= 1.0 + 1e-6)
    again = im.collect_dagger(env, model.policy, vecnorm.normalize_obs, 2, seed=5, beta=0.5, features=features)
    np.testing.assert_array_equal(data.obs, again.obs)  # deterministic for a seed


def test_episodes_are_kept_in_the_order_they_start_each_one_whole():
    """With as many episodes as sub-envs, the kept ones are every sub-env's first episode, whatever their
    lengths (not the first to end, which would favour short tasks), each stored contiguously."""
    from sph4_env.vector_env import Sph4StraightPathVectorEnv

    venv = Sph4StraightPathVectorEnv(6, autoreset_mode="SameStep", max_episode_steps=60)
    demos = im.collect_demonstrations(venv, 6, seed=2, expert="clik")
    lengths = np.diff(np.concatenate([[-1], np.flatnonzero(demos.dones)]))
    assert demos.episodes == 6 and len(lengths) == 6 and lengths.sum() == len(demos)
    first_obs, _ = Sph4StraightPathVectorEnv(6, autoreset_mode="SameStep", max_episode_steps=60).reset(seed=2)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    np.testing.assert_array_equal(demos.obs[starts], first_obs)  # sub-env k's first episode is the k-th kept
    assert len(set(lengths.tolist())) > 1  # tasks of several lengths: the test would see a length bias
    assert demos.terminated[np.flatnonzero(demos.dones)].sum() == demos.successes


def _relabelled_dagger_episode(model, vecnorm, cfg, options):
    """One CLIK-labelled DAgger episode (seed 5, one sub-env); its first 20 labels are checked against a
    projection-reference DLS controller with ``options`` fed the same joints (replayed from the learner's
    actions in a fresh env of the same seed)."""
    from agents.trackers.clik import ClikConfig, ClikController
    from sph4_env.vector_env import Sph4StraightPathVectorEnv

    features = policy_features(cfg)
    make = lambda: Sph4StraightPathVectorEnv(1, autoreset_mode="SameStep", max_episode_steps=200)
    data = im.collect_dagger(make(), model.policy, vecnorm.normalize_obs, 1, seed=5, beta=0.0, expert="clik",
                             clik_options=options, features=features)
    venv = make()
    obs, _ = venv.reset(seed=5)
    task = venv.task(0)
    p = venv.params
    ctrl = ClikController(ClikConfig(method="dls", reference="projection", dt=p.control_period,
                                     max_joint_speed=p.joint_speeds, **options), p.arm)
    ctrl.reset(task.q_initial, task.q_goal)
    for k in range(min(len(data), 20)):
        np.testing.assert_allclose(data.actions[k], ctrl.act_normalized(venv.joints[0]), atol=1e-6)
        action, _ = model.policy.predict(vecnorm.normalize_obs(features(obs)), deterministic=True)
        obs, *_ = venv.step(action)
    return data


def test_clik_expert_demonstrations_and_labels(tiny_model):
    """The CLIK expert drives its demonstrations to the goal, and labels DAgger states exactly as a projection-
    reference DLS controller would from those joints (a function of the state, not of the clock)."""
    cfg, model, vecnorm, env = tiny_model
    demos = im.collect_demonstrations(env, 4, seed=3, expert="clik")
    assert demos.successes == 4 and np.all(np.abs(demos.actions) <= 1.0 + 1e-9)
    data = _relabelled_dagger_episode(model, vecnorm, cfg, {})
    # The expert's redundancy options (bc.clik_null_gain, bc.clik_limit_weight) reach its controller.
    strong = _relabelled_dagger_episode(model, vecnorm, cfg, {"null_gain": 2.0, "limit_weight": 5.0})
    assert not np.allclose(strong.actions[:20], data.actions[:20])  # the options change the labels
    with pytest.raises(ValueError, match="null_gain"):
        im.expert_tracker("clik", env.params, 1, {"null_gain": -1.0})
    with pytest.raises(train.ConfigError, match="bc.clik_limit_weight = -1"):
        train.load_config(overrides={"bc": {"clik_limit_weight": -1.0}})
    with pytest.raises(train.ConfigError, match="policy.null_features = true needs policy.joint_features = true"):
        train.load_config(overrides={"policy": {"null_features": True, "joint_features": False}})
    with pytest.raises(ValueError, match=r"expert = 'rrt' is not one of \['geometric', 'clik', 'plan'\]"):
        im.collect_demonstrations(env, 1, seed=3, expert="rrt")
    with pytest.raises(train.ConfigError, match="bc.expert = 'rrt'"):
        train.load_config(overrides={"bc": {"expert": "rrt"}})
    for flags, expected in (({"dagger": True, "expert": "geometric"}, (True, True, "geometric")),
                            ({"bc": True}, (True, False, "clik")), ({"no_imitation": True}, (False, False, "clik")),
                            ({}, (True, True, "clik"))):
        cfg = train.config_from_dict(train.overrides_from_cli(**flags))
        assert (cfg.bc.enabled, cfg.dagger.enabled, cfg.bc.expert) == expected, flags
    with pytest.raises(train.ConfigError, match="dagger.enabled = true needs bc.enabled = true"):
        train.load_config(overrides={"bc": {"enabled": False}})  # the default has DAgger on: say so, not ignore
    with pytest.raises(train.ConfigError, match="--no-imitation contradicts"):
        train.overrides_from_cli(no_imitation=True, dagger=True)


def test_train_with_bc_and_dagger_flags(tmp_path):
    cfg = train.load_config(overrides={**TINY, "train": {**TINY["train"], "total_timesteps": 512},
                                       "bc": {"enabled": True, "n_episodes": 4, "epochs": 2, "value_epochs": 2},
                                       "dagger": {"enabled": True, "iterations": 1, "episodes_per_iteration": 2,
                                                  "epochs": 1}})
    stats = train.train(cfg, tmp_path).summary["imitation"]
    assert stats["bc/loss_after"] < stats["bc/loss_before"]
    assert "dagger/iter0_loss" in stats and stats["bc/log_std_min"] >= cfg.bc.log_std_floor - 1e-6


# --- a budget below the recipe's --------------------------------------------------------------------------------
def test_a_smaller_budget_scales_the_imitation_and_the_report_in_proportion():
    from agents.training.config import MIN_IMITATION_EPISODES, scale_to_budget

    recipe = train.load_config()
    total = recipe.train.total_timesteps
    tenth, said = scale_to_budget(train.load_config(None, {"train": {"total_timesteps": total // 10}}), total)
    assert (tenth.bc.enabled, tenth.bc.n_episodes, tenth.dagger.episodes_per_iteration, tenth.eval.final_n_tasks) \
        == (True, round(recipe.bc.n_episodes / 10), round(recipe.dagger.episodes_per_iteration / 10),
            round(recipe.eval.final_n_tasks / 10))
    assert said.startswith(f"train.total_timesteps {total // 10} is 10 % of the recipe's {total}")
    # the rest of the recipe is the recipe's
    assert (tenth.ppo, tenth.policy, tenth.dagger.iterations) == (recipe.ppo, recipe.policy, recipe.dagger.iterations)
    smoke, said = scale_to_budget(train.load_config(None, {"train": {"total_timesteps": 4096}}), total)
    assert not smoke.bc.enabled and not smoke.dagger.enabled and smoke.eval.final_n_tasks == 5
    assert f"no imitation (it would be 1 of the recipe's 800 expert episodes, under {MIN_IMITATION_EPISODES})" in said
    fixed = {"train": {"total_timesteps": 4096}, "bc": {"n_episodes": 64}, "eval": {"final_n_tasks": 20}}
    chosen, _ = scale_to_budget(train.load_config(None, fixed), total, fixed)
    assert (chosen.bc.enabled, chosen.bc.n_episodes, chosen.eval.final_n_tasks) == (True, 64, 20)
    assert chosen.dagger.episodes_per_iteration == 1  # 300 x 0.063 % rounds to 0: at least one
    assert scale_to_budget(recipe, total) == (recipe, None)
    longer = train.load_config(None, {"train": {"total_timesteps": 2 * total}})
    assert scale_to_budget(longer, total) == (longer, None)


def test_the_train_command_scales_only_for_a_budget_it_was_given(monkeypatch, capsys):
    from agents.commands import train as command

    seen = []
    monkeypatch.setattr(train, "train", lambda cfg, out, **kw: seen.append(cfg))
    command.run(["--total-timesteps", "4096", "--out", "unused"])
    command.run(["--set", "train.seed=3", "--out", "unused"])
    assert (seen[0].bc.enabled, seen[0].eval.final_n_tasks) == (False, 5)
    assert (seen[1].bc.enabled, seen[1].eval.final_n_tasks) == (True, 50)
    assert capsys.readouterr().err.count("so is what goes with it") == 1
