"""The ecosystem's own tools on the package (docs/ecosystem.md): rl-zoo3 trains PPO and TQC + HER from the shipped
hyperparameter files, which are the recipes they translate; RLlib's EnvRunners get the env through
:func:`agents.ecosystem.rllib.register_rllib_env` (or the ``"sph4_env:ID"`` form); Minari datasets of the classical
trackers (:mod:`agents.ecosystem.datasets`) load back with Minari and replay exactly."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import sph4_env  # noqa: F401 - registers the env
from agents.support.shipped import recipe_path
from agents.training import load_config
from agents.training.config import env_kwargs

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
ENV_ID = "Sph4StraightPath-v0"


# ============================================================================= rl-zoo3
@pytest.fixture(autouse=True)
def _gymnasium_restored(gymnasium_as_it_was):
    """rl_zoo3's TimeLimit put back after each test of the module (tests/conftest.py)."""


def _zoo(name: str) -> dict:
    return yaml.safe_load(recipe_path(name).read_text())[ENV_ID]


def _zoo_env_kwargs(cfg) -> dict:
    kw = env_kwargs(cfg, training=True)
    kw["joint_speeds"] = list(kw["joint_speeds"])
    return {k: v for k, v in kw.items() if v is not None}  # mujoco_options, plant_distribution: null = left out


def test_the_zoo_files_are_the_recipes_they_translate():
    """Independent of rl-zoo3: each value read from the recipe through the project's own config loader."""
    ppo, cfg = _zoo("zoo/ppo"), load_config("ppo_scratch")
    assert ppo["n_timesteps"] == cfg.train.total_timesteps and ppo["n_envs"] == cfg.train.n_envs
    for key in ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "normalize_advantage",
                "ent_coef", "vf_coef", "max_grad_norm", "target_kl"):
        assert ppo[key] == getattr(cfg.ppo, key), key
    schedule, _, start = ppo["learning_rate"].partition("_")  # the zoo's linear schedule to 0 (the recipe's: to 3e-5)
    assert schedule == "lin" and float(start) == cfg.ppo.learning_rate and cfg.ppo.clip_range_vf is None
    assert ppo["normalize"] == (f"dict(norm_obs={cfg.normalize.norm_obs}, norm_reward={cfg.normalize.norm_reward}, "
                                f"clip_obs={cfg.normalize.clip_obs}, clip_reward={cfg.normalize.clip_reward})")
    assert ppo["policy_kwargs"] == (f"dict(net_arch={list(cfg.policy.net_arch)}, activation_fn=nn.Tanh, "
                                    f"log_std_init={cfg.policy.log_std_init}, ortho_init={cfg.policy.ortho_init})")
    assert cfg.policy.activation == "tanh" and cfg.policy.vf_net_arch is None
    assert ppo["env_wrapper"] == [{"agents.ecosystem.zoo.ZooPolicyFeatures": {
        "fine_features_mm": cfg.policy.fine_features_mm, "joint_features": cfg.policy.joint_features,
        "null_features": cfg.policy.null_features}}]
    assert ppo["callback"] == [{"agents.training.callbacks.LogStdCeiling": {
        "init": cfg.policy.log_std_init, "final": cfg.policy.log_std_final, "total": cfg.train.total_timesteps}}]
    assert ppo["env_kwargs"] == _zoo_env_kwargs(cfg)

    tqc, cfg = _zoo("zoo/tqc"), load_config("tqc_her")
    assert cfg.train.algo == "tqc" and cfg.offpolicy.her and tqc["policy"] == "MultiInputPolicy"
    assert tqc["n_timesteps"] == cfg.train.total_timesteps and tqc["n_envs"] == cfg.train.n_envs
    for key in ("learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma", "train_freq",
                "gradient_steps", "top_quantiles_to_drop_per_net"):
        assert tqc[key] == getattr(cfg.offpolicy, key), key
    assert cfg.offpolicy.ent_coef is None and cfg.offpolicy.target_entropy is None
    assert tqc["ent_coef"] == tqc["target_entropy"] == "auto"
    assert tqc["replay_buffer_class"] == "HerReplayBuffer"
    assert tqc["replay_buffer_kwargs"] == (f"dict(n_sampled_goal={cfg.offpolicy.her_n_sampled_goal}, "
                                           f"goal_selection_strategy='{cfg.offpolicy.her_goal_selection_strategy}')")
    assert tqc["policy_kwargs"] == (f"dict(net_arch={list(cfg.policy.net_arch)}, activation_fn=nn.ReLU, "
                                    f"log_std_init={cfg.policy.log_std_init}, n_quantiles={cfg.offpolicy.n_quantiles})")
    assert cfg.policy.activation == "relu" and not cfg.policy.joint_features and cfg.policy.fine_features_mm == 0
    assert tqc["normalize"] == (f"dict(norm_obs={cfg.normalize.norm_obs}, norm_reward={cfg.normalize.norm_reward}, "
                                f"clip_obs={cfg.normalize.clip_obs}, clip_reward={cfg.normalize.clip_reward}, "
                                "norm_obs_keys=['observation'])")
    assert "env_wrapper" not in tqc and tqc["env_kwargs"] == {"observation_mode": "goal", **_zoo_env_kwargs(cfg)}


def _rl_zoo_train(argv: list[str]) -> None:
    """``python -m rl_zoo3.train ARGV`` in this process (its start-up is most of a short run's time)."""
    import torch
    from rl_zoo3.train import train

    threads = torch.get_num_threads()
    saved = sys.argv
    sys.argv = ["rl_zoo3.train", *argv]
    try:
        train()
    finally:
        sys.argv = saved
        torch.set_num_threads(threads)


def test_rl_zoo_trains_ppo_from_the_shipped_hyperparameters(tmp_path):
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 (the zoo extra) is not installed")
    from stable_baselines3 import PPO

    # the shipped file, with rollouts of 8 envs x 128 steps in place of 64 x 128 (two PPO iterations), and the
    # log_std ceiling falling over those 2048 steps in place of 14e6 (as docs/ecosystem.md overrides it)
    ceiling = "callback:[{'agents.training.callbacks.LogStdCeiling': dict(init=-0.5, final=-3.5, total=1024)}]"
    _rl_zoo_train(["--algo", "ppo", "--env", ENV_ID, "--gym-packages", "sph4_env", "-conf",
                   str(recipe_path("zoo/ppo")), "-n", "2048", "-params", "n_envs:8", ceiling, "--eval-freq", "-1",
                   "--log-folder", str(tmp_path), "--seed", "0", "--device", "cpu", "--num-threads", "1"])
    run = tmp_path / "ppo" / f"{ENV_ID}_1"
    model = PPO.load(run / f"{ENV_ID}.zip", device="cpu")
    assert model.num_timesteps == 2048
    assert model.observation_space.shape == (24 + 6 + 8 + 4,)  # the policy's extra inputs (agents.ecosystem.zoo)
    assert model.n_steps == 128 and model.batch_size == 1024 and model.n_epochs == 5 and model.target_kl == 0.03
    # the ceiling clamped log_std to -3.5 at the second rollout's start; one update of 5 Adam steps moved it little
    assert model.policy.log_std.detach().max() < -3.4
    config = yaml.load((run / ENV_ID / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(config)["env_kwargs"]["reward_weights"]["deviation"] == 1.0
    assert (run / ENV_ID / "vecnormalize.pkl").is_file()


def test_rl_zoo_trains_tqc_her_in_goal_mode_and_evaluates(tmp_path):
    """The shipped TQC + HER file, shrunk to 2 envs and a first update at 400 steps (HER samples only after an
    episode has ended), with the evaluation env the docs give (rl-zoo3 2.9 does not pass the hyperparameters'
    env_kwargs to it: --eval-env-kwargs)."""
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 (the zoo extra) is not installed")
    from sb3_contrib import TQC
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.vec_env import DummyVecEnv

    _rl_zoo_train(["--algo", "tqc", "--env", ENV_ID, "--gym-packages", "sph4_env", "-conf",
                   str(recipe_path("zoo/tqc")), "-n", "440",
                   "-params", "n_envs:2", "learning_starts:400", "batch_size:64", "buffer_size:2000",
                   "--eval-env-kwargs", "observation_mode:'goal'", "reward_weights:dict(deviation=1.0, success=100.0)",
                   "--eval-freq", "420", "--eval-episodes", "1",
                   "--log-folder", str(tmp_path), "--seed", "0", "--device", "cpu", "--num-threads", "1"])
    run = tmp_path / "tqc" / f"{ENV_ID}_1"
    env = DummyVecEnv([lambda: gym.make(ENV_ID, observation_mode="goal")])  # HER loads with an env
    model = TQC.load(run / f"{ENV_ID}.zip", env=env, device="cpu")
    # from 400 steps on, gradient_steps 2 per step of the 2 envs
    assert model.num_timesteps == 440 and model._n_updates == 2 * (440 - 400) // 2
    assert isinstance(model.observation_space, gym.spaces.Dict)
    assert set(model.observation_space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    assert model.replay_buffer_class is HerReplayBuffer and model.top_quantiles_to_drop_per_net == 2
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [420] and evaluations["ep_lengths"].shape == (1, 1)


# ============================================================================= RLlib
_FRESH_PROCESS = """
import pickle, sys
import gymnasium as gym
try:
    gym.make("Sph4StraightPath-v0")
    print("plain id: made")
except gym.error.NameNotFound:
    print("plain id: NameNotFound")
creator = pickle.loads(sys.stdin.buffer.read())  # as an EnvRunner gets it: by reference to agents.ecosystem.rllib
env = creator({"observation_mode": "goal", "max_episode_steps": 7})
print(type(env.unwrapped).__name__, sorted(env.observation_space.spaces), env.spec.max_episode_steps)
print(gym.make("sph4_env:Sph4StraightPath-v0").spec.id)
"""


def test_register_rllib_env_gives_a_creator_that_works_where_sph4_env_was_never_imported():
    """The registered creator, pickled as Ray ships it, in a fresh process (an EnvRunner's situation): there the
    plain ID is unknown, the creator builds the env with the env config as keywords, and "sph4_env:ID" works."""
    pytest.importorskip("ray.tune", reason="ray[tune] (the sweep extra) is not installed")
    import cloudpickle
    from ray.tune.registry import ENV_CREATOR, _global_registry

    from agents.ecosystem.rllib import make_env, register_rllib_env

    assert register_rllib_env("sph4-test") == "sph4-test"
    creator = _global_registry.get(ENV_CREATOR, "sph4-test")  # where RLlib looks a config's env string up
    assert creator is make_env
    assert register_rllib_env() == ENV_ID and _global_registry.contains(ENV_CREATOR, ENV_ID)
    done = subprocess.run([sys.executable, "-c", _FRESH_PROCESS], input=cloudpickle.dumps(creator),
                          capture_output=True, timeout=120, cwd=ROOT, check=False)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    assert done.stdout.decode().splitlines() == [
        "plain id: NameNotFound",
        "Sph4StraightPathGoalEnv ['achieved_goal', 'desired_goal', 'observation'] 7",
        ENV_ID]


@pytest.mark.xdist_group("ray")  # with pytest-xdist: on the worker of the sweep runner's tests (one Ray at a time)
def test_rllib_ppo_runs_one_iteration_on_the_registered_env():
    """RLlib's new API stack, one local EnvRunner process (num_env_runners=1: the env is built where sph4_env was
    never imported). Needs the ray[rllib] extra's packages (dm-tree, lz4, ormsgpack): the rllib extra, and dev,
    have them without ray[rllib]'s gymnasium==1.2.2 pin (docs/ecosystem.md)."""
    pytest.importorskip("tree", reason="RLlib's dm-tree is not installed (the rllib extra)")
    pytest.importorskip("ray.rllib", reason="RLlib does not import here")
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig

    from agents.ecosystem.rllib import register_rllib_env

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    try:
        config = (PPOConfig()
                  .environment(register_rllib_env(), env_config={"max_episode_steps": 50})
                  .env_runners(num_env_runners=1)
                  .training(train_batch_size_per_learner=200, minibatch_size=100, num_epochs=1)
                  .debugging(seed=0))
        algo = config.build_algo()
        try:
            result = algo.train()
        finally:
            algo.stop()
    finally:
        ray.shutdown()
    assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 200
    assert result["env_runners"]["episode_len_max"] <= 50


# ============================================================================= Minari
def test_the_dataset_metadata_names_the_projects_source():
    from agents.ecosystem.datasets import AUTHOR, CODE_PERMALINK

    assert CODE_PERMALINK == PYPROJECT["project"]["urls"]["Source"]
    assert AUTHOR == PYPROJECT["project"]["authors"][0]["name"]


def _tracker_actions(expert: str, mode: str, seed: int) -> list[np.ndarray]:
    """The tracker's actions on a fresh env reset with ``seed``, without Minari."""
    from agents.trackers import EnvTracker

    env = gym.make(ENV_ID, observation_mode=mode)
    tracker = EnvTracker(expert)
    obs, _ = env.reset(seed=seed)
    tracker.reset(env)
    actions, done = [], False
    while not done:
        action = np.asarray(tracker.act(obs, env), dtype=np.float32)
        obs, _, terminated, truncated, _ = env.step(action)
        actions.append(action)
        done = terminated or truncated
    return actions


def _episode_return(env: gym.Env, tracker_name: str, seed: int) -> float:
    """The undiscounted return of the tracker on ``env`` reset with ``seed`` (float32 actions, as collected)."""
    from agents.trackers import EnvTracker

    tracker = EnvTracker(tracker_name)
    obs, _ = env.reset(seed=seed)
    tracker.reset(env)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(np.asarray(tracker.act(obs, env), dtype=np.float32))
        total, done = total + float(reward), terminated or truncated
    return total


def _flat(obs) -> np.ndarray:
    return np.concatenate([obs[k] for k in sorted(obs)], axis=-1) if isinstance(obs, dict) else np.asarray(obs)


@pytest.mark.parametrize(("dataset_id", "expert", "mode", "n"), [("sph4/paper_ik-v0", "paper_ik", "vector", 3),
                                                                 ("sph4/clik-goal-v0", "clik", "goal", 2)])
def test_a_minari_dataset_of_a_tracker_loads_back_and_replays(tmp_path, monkeypatch, dataset_id, expert, mode, n):
    minari = pytest.importorskip("minari", reason="minari (the minari extra) is not installed")
    from agents.ecosystem.datasets import write_expert_dataset

    write_expert_dataset(dataset_id, expert=expert, n_episodes=n, observation_mode=mode, seed=5, data_path=tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset(dataset_id)
    env = gym.make(ENV_ID, observation_mode=mode)
    assert dataset.total_episodes == n and dataset.spec.env_spec.id == ENV_ID
    assert dataset.spec.env_spec.kwargs == {"observation_mode": mode}
    assert dataset.observation_space == env.observation_space and dataset.action_space == env.action_space
    meta = dataset.storage.metadata
    assert meta["algorithm_name"] == expert and meta["code_permalink"] == PYPROJECT["project"]["urls"]["Source"]
    seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(range(n))]
    assert seeds == [5 + i for i in range(n)]

    episodes = list(dataset.iterate_episodes())
    returns = []
    for episode, seed in zip(episodes, seeds, strict=True):
        steps = len(episode.actions)
        assert episode.actions.shape == (steps, 4) and episode.actions.dtype == np.float32
        assert np.all(np.abs(episode.actions) <= 1.0)
        if mode == "goal":
            assert {k: v.shape for k, v in episode.observations.items()} == {
                "observation": (steps + 1, 24), "achieved_goal": (steps + 1, 6), "desired_goal": (steps + 1, 6)}
        else:
            assert episode.observations.shape == (steps + 1, 24)
        assert episode.terminations[-1] or episode.truncations[-1]
        # the tracker itself, re-run on the episode's seed without Minari, takes the same actions
        np.testing.assert_array_equal(np.stack(_tracker_actions(expert, mode, seed)), episode.actions)
        returns.append(float(np.sum(episode.rewards)))

    # independent truth: the first episode's stored actions replayed in a fresh env give the stored observations
    first, fresh = episodes[0], gym.make(ENV_ID, observation_mode=mode)
    obs, _ = fresh.reset(seed=seeds[0])
    replayed, rewards = [_flat(obs)], []
    for action in first.actions:
        obs, reward, *_ = fresh.step(action)
        replayed.append(_flat(obs))
        rewards.append(reward)
    stored = _flat(first.observations)
    np.testing.assert_allclose(np.stack(replayed), stored, rtol=0, atol=1e-6)
    np.testing.assert_allclose(rewards, first.rewards, rtol=1e-6)

    # the reference scores, the reports' scale written out: random actions (episode k: the action Box seeded with
    # default_rng([0, k])) and paper_ik_optimal (the analytic backend's reference) on the same seeds
    random_returns, optimal_returns = [], []
    for k, seed in enumerate(seeds):
        box = gym.spaces.Box(-1.0, 1.0, (4,), np.float32, seed=np.random.default_rng([0, k]))
        fresh.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = fresh.step(box.sample())
            total, done = total + float(reward), terminated or truncated
        random_returns.append(total)
        optimal_returns.append(_episode_return(fresh, "paper_ik_optimal", seed))
    assert meta["ref_min_score"] == pytest.approx(np.mean(random_returns), rel=1e-9)
    assert meta["ref_max_score"] == pytest.approx(np.mean(optimal_returns), rel=1e-9)
    assert meta["ref_min_score"] < meta["ref_max_score"] and meta["num_episodes_average_score"] == n
    np.testing.assert_allclose(minari.get_normalized_score(dataset, np.array([meta["ref_max_score"]])), [1.0])
    assert dataset.recover_environment().observation_space == env.observation_space


def test_the_dataset_command_writes_refuses_to_replace_and_forces(tmp_path, capsys):
    minari = pytest.importorskip("minari", reason="minari (the minari extra) is not installed")
    from agents.commands.dataset import main

    argv = ["sph4/paper_ik-v0", "--episodes", "1", "--data-path", str(tmp_path), "--no-infos"]
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith(f"wrote sph4/paper_ik-v0 to {tmp_path}")
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and "exists" in capsys.readouterr().err
    assert main([*argv[:2], "2", *argv[3:], "--force"]) == 0
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(tmp_path))
        assert minari.load_dataset("sph4/paper_ik-v0").total_episodes == 2
    for bad, message in ((["sph4/paper_ik"], "is not Minari's"), (["sph4/x-v0", "--env", "nope=1"], "nope"),
                         (["sph4/x-v0", "--episodes", "0"], "--episodes 0")):
        with pytest.raises(SystemExit) as exit_:
            main([*bad, "--data-path", str(tmp_path)])
        assert exit_.value.code == 2 and message in capsys.readouterr().err
