"""The RL libraries a researcher already uses, each on the registered env as it is (docs/ecosystem.md, issue 39):
TorchRL's ``GymEnv`` by name, skrl's PPO through its Gymnasium wrapper (one env and ``gym.make_vec``), Tianshou's
PPO with its own vector envs, CleanRL's ``ppo_continuous_action.py`` env stack, rl-zoo3's train and enjoy. RLlib's
tests are in tests/test_ecosystem.py.

Each runs on one torch thread; the extras that bring them are ``torchrl``, ``skrl``, ``tianshou`` and ``zoo``. All but
Tianshou are in the dev extra (pyproject.toml says why Tianshou is not), so only its test may skip."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

import sph4_env  # noqa: F401 - registers the env
from agents.support.shipped import recipe_path

ENV_ID = "Sph4StraightPath-v0"
OBS, ACT = (24,), (4,)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# ============================================================================= TorchRL
def test_torchrl_gymenv_builds_the_env_by_name_and_its_specs_check():
    """TorchRL's GymEnv passes ``frameskip`` and retries without it only on Python's own wording of the refusal
    (``got an unexpected keyword argument 'frameskip'``): the env words it so (sph4_env.make)."""
    import multiprocessing

    start_method = multiprocessing.get_start_method(allow_none=True)
    try:
        from torchrl.envs import GymEnv
        from torchrl.envs.utils import check_env_specs
    finally:
        # importing torchrl sets the process's start method to spawn (torchrl/__init__.py): not for the tests after
        multiprocessing.set_start_method(start_method, force=True)

    env = GymEnv(ENV_ID)
    check_env_specs(env)
    td = env.rollout(400, break_when_any_done=False)  # two 200-step episodes, reset in between by the rollout
    assert td.batch_size == torch.Size([400])
    assert td["observation"].shape == (400, *OBS) and td["action"].shape == (400, *ACT)
    assert td["next", "reward"].shape == (400, 1)
    assert td["next", "truncated"].squeeze(-1).nonzero().squeeze(-1).tolist() == [199, 399]
    assert torch.isfinite(td["next", "reward"]).all()
    env.close()


# ============================================================================= skrl
def _skrl_ppo(env, timesteps: int):
    from skrl.agents.torch.ppo import PPO, PPO_CFG
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
    from skrl.resources.preprocessors.torch import RunningStandardScaler
    from skrl.trainers.torch import SequentialTrainer
    from skrl.utils import set_seed
    from torch import nn

    class Policy(GaussianMixin, Model):
        def __init__(self, observation_space, action_space, device):
            Model.__init__(self, observation_space=observation_space, action_space=action_space, device=device)
            GaussianMixin.__init__(self, clip_actions=True)
            self.net = nn.Sequential(nn.Linear(self.num_observations, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(),
                                     nn.Linear(64, self.num_actions))
            self.log_std_parameter = nn.Parameter(torch.zeros(self.num_actions))

        def compute(self, inputs, role=""):
            return torch.tanh(self.net(inputs["observations"])), {"log_std": self.log_std_parameter}

    class Value(DeterministicMixin, Model):
        def __init__(self, observation_space, action_space, device):
            Model.__init__(self, observation_space=observation_space, action_space=action_space, device=device)
            DeterministicMixin.__init__(self)
            self.net = nn.Sequential(nn.Linear(self.num_observations, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(),
                                     nn.Linear(64, 1))

        def compute(self, inputs, role=""):
            return self.net(inputs["observations"]), {}

    set_seed(0)
    env = wrap_env(env, verbose=False)
    device = env.device
    cfg = PPO_CFG(rollouts=256, learning_epochs=2, mini_batches=4, learning_rate=3e-4,
                  observation_preprocessor=RunningStandardScaler,
                  observation_preprocessor_kwargs={"size": env.observation_space, "device": device},
                  value_preprocessor=RunningStandardScaler, value_preprocessor_kwargs={"size": 1, "device": device})
    cfg.experiment.write_interval = 0  # no TensorBoard files, no checkpoints
    cfg.experiment.checkpoint_interval = 0
    models = {"policy": Policy(env.observation_space, env.action_space, device),
              "value": Value(env.observation_space, env.action_space, device)}
    agent = PPO(models=models, memory=RandomMemory(memory_size=256, num_envs=env.num_envs, device=device), cfg=cfg,
                observation_space=env.observation_space, action_space=env.action_space, device=device)
    before = [p.detach().clone() for p in models["policy"].parameters()]
    trainer = SequentialTrainer(cfg={"timesteps": timesteps, "headless": True, "disable_progressbar": True,
                                     "close_environment_at_exit": False},  # atexit: after pytest closed its streams
                                env=env, agents=agent)
    trainer.train()
    return env, before, list(models["policy"].parameters())


@pytest.mark.parametrize(("num_envs", "mode"), [(1, None), (4, "sync"), (4, "vector_entry_point")])
def test_skrl_ppo_trains_through_its_gymnasium_wrapper(num_envs, mode):
    """skrl's own PPO (its Pendulum example's pieces) on one env and on ``gym.make_vec`` of 4, Gymnasium's
    SyncVectorEnv and the native vector env: 2048 env steps, so 2048 / (256 x num_envs) updates."""
    env = gym.make(ENV_ID) if mode is None else gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode=mode)
    wrapped, before, after = _skrl_ppo(env, timesteps=2048 // num_envs)
    assert wrapped.num_envs == num_envs
    assert wrapped.observation_space.shape == OBS and wrapped.action_space.shape == ACT
    assert any(not torch.equal(b, a) for b, a in zip(before, after))  # the updates ran
    assert all(torch.isfinite(a).all() for a in after)
    wrapped.close()


# ============================================================================= Tianshou
def test_tianshou_ppo_trains_with_its_own_vector_envs():
    """Tianshou 2.1's PPO over its DummyVectorEnv (4 envs), one epoch of 2048 env steps in two collections; then its
    SubprocVectorEnv (worker processes) under the trained policy's collector."""
    pytest.importorskip("tianshou", reason="tianshou (the tianshou extra, not in dev: see pyproject.toml)")
    from tianshou.algorithm.modelfree.ppo import PPO
    from tianshou.algorithm.modelfree.reinforce import ProbabilisticActorPolicy
    from tianshou.algorithm.optim import AdamOptimizerFactory
    from tianshou.data import Collector, CollectStats, VectorReplayBuffer
    from tianshou.env import DummyVectorEnv, SubprocVectorEnv
    from tianshou.trainer import OnPolicyTrainerParams
    from tianshou.utils.net.common import Net
    from tianshou.utils.net.continuous import ContinuousActorProbabilistic, ContinuousCritic
    from torch.distributions import Independent, Normal

    torch.manual_seed(0)
    train_envs = DummyVectorEnv([lambda: gym.make(ENV_ID) for _ in range(4)])
    train_envs.seed(0)
    space = gym.make(ENV_ID)
    actor = ContinuousActorProbabilistic(preprocess_net=Net(state_shape=OBS, hidden_sizes=[64, 64]),
                                         action_shape=ACT, unbounded=True)
    critic = ContinuousCritic(preprocess_net=Net(state_shape=OBS, hidden_sizes=[64, 64]))
    policy = ProbabilisticActorPolicy(actor=actor, dist_fn=lambda loc_scale: Independent(Normal(*loc_scale), 1),
                                      action_space=space.action_space, action_scaling=False,
                                      action_bound_method="clip")
    algo = PPO(policy=policy, critic=critic, optim=AdamOptimizerFactory(lr=3e-4))
    train_collector = Collector[CollectStats](algo, train_envs, VectorReplayBuffer(1024, len(train_envs)))
    before = [p.detach().clone() for p in actor.parameters()]
    result = algo.run_training(OnPolicyTrainerParams(
        training_collector=train_collector, max_epochs=1, epoch_num_steps=2048, collection_step_num_env_steps=1024,
        update_step_num_repetitions=2, batch_size=256, show_progress=False, verbose=False))
    assert result.train_step == 2048
    assert any(not torch.equal(b, a) for b, a in zip(before, actor.parameters()))  # the updates ran

    # "sph4_env:ID": a worker started by spawn (the start method after `import torchrl`) has not imported sph4_env
    subproc = SubprocVectorEnv([lambda: gym.make(f"sph4_env:{ENV_ID}") for _ in range(2)])
    try:
        subproc.seed(1)
        stats = Collector[CollectStats](algo.policy, subproc).collect(n_step=400, reset_before_collect=True)
        assert stats.n_collected_steps == 400 and stats.n_collected_episodes == 2  # 200 steps each, 2 envs
    finally:
        subproc.close()
    train_envs.close()


# ============================================================================= CleanRL
def _cleanrl_make_env(env_id: str, gamma: float, *, patched: bool):
    """CleanRL's ``ppo_continuous_action.py`` ``make_env`` (vwxyzjn/cleanrl at fe8d8a0, the file last changed in
    35896b1): its wrapper stack, in its order. ``patched``: the one line its own code needs under Gymnasium 1.x,
    ``TransformObservation`` given the observation space it now requires (docs/ecosystem.md)."""
    def thunk():
        env = gym.make(env_id)
        env = gym.wrappers.FlattenObservation(env)
        env = gym.wrappers.RecordEpisodeStatistics(env)
        env = gym.wrappers.ClipAction(env)
        env = gym.wrappers.NormalizeObservation(env)
        if patched:
            env = gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10), env.observation_space)
        else:
            env = gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10))
        env = gym.wrappers.NormalizeReward(env, gamma=gamma)
        env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
        return env

    return thunk


def test_cleanrl_ppo_continuous_action_env_stack_runs_with_its_one_line_patch():
    """CleanRL's env setup for ``--env-id sph4_env:Sph4StraightPath-v0 --num-envs 2``: unpatched it stops in CleanRL's
    own wrapper code under Gymnasium 1.x (whatever the env); patched, 2048 steps of its SyncVectorEnv run (the
    script's own run of that length is in docs/ecosystem.md)."""
    with pytest.raises(TypeError, match="observation_space"):
        gym.vector.SyncVectorEnv([_cleanrl_make_env(f"sph4_env:{ENV_ID}", 0.99, patched=False)])

    envs = gym.vector.SyncVectorEnv([_cleanrl_make_env(f"sph4_env:{ENV_ID}", 0.99, patched=True) for _ in range(2)])
    assert isinstance(envs.single_action_space, gym.spaces.Box)  # the script's assert
    obs, _ = envs.reset(seed=1)
    rng = np.random.default_rng(0)
    dones, final_infos = 0, 0
    for _ in range(1024):
        action = rng.normal(size=(2, *ACT)).astype(np.float32)  # the script's Gaussian policy samples outside [-1, 1]
        obs, reward, terminated, truncated, infos = envs.step(action)
        assert obs.shape == (2, *OBS) and np.all(np.abs(obs) <= 10) and np.all(np.abs(reward) <= 10)
        dones += int(np.logical_or(terminated, truncated).sum())
        final_infos += "final_info" in infos
    assert dones >= 2 * (1024 // 201)  # 200-step episodes; Gymnasium 1.x's next-step autoreset adds a reset step
    # the script prints episodic returns from infos["final_info"], which Gymnasium 1.x's default (next-step)
    # autoreset no longer gives: its run trains, but prints no "episodic_return" lines (docs/ecosystem.md)
    assert final_infos == 0
    envs.close()


# ============================================================================= rl-zoo3


def _zoo_command(main, argv: list[str]) -> None:
    """``python -m rl_zoo3.<command> ARGV`` in this process (its start-up is most of a short run's time)."""
    saved = sys.argv
    sys.argv = ["rl_zoo3", *argv]
    try:
        main()
    finally:
        sys.argv = saved


def test_rl_zoo_trains_then_enjoy_replays_the_model_headless(tmp_path, capsys, gymnasium_as_it_was):
    """docs/ecosystem.md's commands: train on the shipped zoo/ppo (2048 steps of 8 envs), then ``rl_zoo3.enjoy
    --no-render -n 400`` on that run folder (it imports requests: the zoo extra has it)."""
    from rl_zoo3.enjoy import enjoy
    from rl_zoo3.train import train

    _zoo_command(train, ["--algo", "ppo", "--env", ENV_ID, "--gym-packages", "sph4_env", "-conf",
                         str(recipe_path("zoo/ppo")), "-n", "2048", "-params", "n_envs:8", "--eval-freq", "-1",
                         "--log-folder", str(tmp_path), "--seed", "0", "--device", "cpu", "--num-threads", "1"])
    assert (tmp_path / "ppo" / f"{ENV_ID}_1" / f"{ENV_ID}.zip").is_file()
    capsys.readouterr()
    _zoo_command(enjoy, ["--algo", "ppo", "--env", ENV_ID, "--gym-packages", "sph4_env", "-f", str(tmp_path),
                         "--exp-id", "1", "--no-render", "-n", "400", "--device", "cpu", "--num-threads", "1"])
    out = capsys.readouterr().out
    assert "Loading running average" in out  # the run's vecnormalize.pkl
    assert out.count("Episode Length 200") == 2 and "Mean episode length: 200.00" in out
