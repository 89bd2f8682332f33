"""The config's schema: its sections as dataclasses, every hyperparameter a field.

A field's default is the default (``configs/ppo.yaml``, the recipe ``ppo``, lists them all:
:func:`~agents.training.config.loading.config_from_dict` of ``{}`` equals it), and its metadata says what values it
allows (:class:`Bounds`, choices), which :mod:`~agents.training.config.checks` checks. The choices that name
trackers and experts come from :mod:`agents.trackers.factory`, so the schema loads without torch. Units: s, mm, rad.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from agents.trackers.factory import IMITATION_EXPERTS, RESIDUAL_EXPERTS, TRACKERS
from sph4_env.arm import DEFAULT_JOINT_SPEEDS
from sph4_env.params import BACKENDS
from sph4_env.task_space import ACTION_MODES

__all__ = ["RESUME_MUTABLE", "BCSection", "Bounds", "Config", "DaggerSection", "EnvConfig", "EvalSection",
           "NormalizeConfig", "OffPolicyConfig", "PPOConfig", "PolicyConfig", "TrainSection", "env_kwargs"]

_SEED_MAX = 2**32 - 1  # numpy's and torch's seeds


@dataclass(frozen=True)
class Bounds:
    """Allowed values of a numeric field (or of each element of a list field): ``low`` to ``high``."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False  # low itself excluded

    def contains(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        return math.isfinite(value) and above and value <= self.high

    def __str__(self) -> str:
        def show(v: float) -> str:
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
            return str(int(v)) if float(v).is_integer() else f"{v:g}"

        left = "(" if self.low_open or self.low == -math.inf else "["
        right = ")" if self.high == math.inf else "]"
        return f"{left}{show(self.low)}, {show(self.high)}{right}"


def _f(default: Any = dataclasses.MISSING, *, low: float = -math.inf, high: float = math.inf, low_open: bool = False,
       choices: Sequence[str] | None = None, factory: Any = dataclasses.MISSING):
    """A config field with its allowed values (checked by :func:`~agents.training.config.checks.check`)."""
    meta = {"bounds": Bounds(low, high, low_open), "choices": tuple(choices) if choices else None}
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


POSITIVE = {"low": 0.0, "low_open": True}
NON_NEGATIVE = {"low": 0.0}
AT_LEAST_ONE = {"low": 1}
UNIT = {"low": 0.0, "high": 1.0}
SEED = {"low": 0, "high": _SEED_MAX}


# ============================================================================= sections
@dataclass
class EnvConfig:
    """Keyword arguments of ``Sph4StraightPath-v0`` (see its docstring), plus the episode length.

    ``reward_weights`` and ``task_distribution`` are the fields of :class:`~sph4_env.reward.RewardWeights` and
    :class:`~sph4_env.tasks.TaskDistribution`; the training defaults differ from the env's (the
    documentation's training page says why).
    """

    backend: str = _f("analytic", choices=BACKENDS)
    max_episode_steps: int = _f(200, **AT_LEAST_ONE)
    control_period: float = 0.05  # s; checked by EnvParams (as the other env keys)
    joint_speeds: list[float] = field(default_factory=lambda: list(DEFAULT_JOINT_SPEEDS))
    success_tolerance: float = 2.0  # mm
    reward_weights: dict = field(default_factory=lambda: {
        "deviation": 1.0, "singular": 1.0, "limit": 1.0, "action": 0.01, "progress": 200.0, "success": 100.0,
        "singular_margin": 0.05, "limit_margin": 0.02})
    task_distribution: dict = field(default_factory=lambda: {
        "lower": None, "upper": None, "min_length_mm": 50.0, "n_div": 20, "max_tries": 1000,
        "trackable_only": True})
    #: backend mujoco: ``timestep`` and fields of ``sph4_env.backends.mujoco.MujocoParams``; null = the defaults.
    mujoco_options: dict | None = None
    #: backend mujoco: plants drawn per episode (``sph4_env.plants.PlantDistribution``: ``ranges`` of plant
    #: fields as [low, high], ``pool``, ``seed``), in training, validation and the final report alike; null = the
    #: design plant of mujoco_options every episode.
    plant_distribution: dict | None = None
    #: ``"joints"`` (joint-velocity fractions (4,)) or ``"task"`` (line speed and q2 rate (2,), mapped by the
    #: closed-form IK: :mod:`sph4_env.task_space`), in training, validation and the final report alike; a model's
    #: evaluation reads it from its config.yaml (the trackers beside it act in joints).
    action_mode: str = _f("joints", choices=ACTION_MODES)


@dataclass
class PPOConfig:
    """Arguments of ``stable_baselines3.PPO`` (n_steps per env; one rollout = n_steps * n_envs steps)."""

    learning_rate: float = _f(1e-4, **POSITIVE)
    n_steps: int = _f(32, **AT_LEAST_ONE)
    batch_size: int = _f(2048, **AT_LEAST_ONE)
    n_epochs: int = _f(3, **AT_LEAST_ONE)
    gamma: float = _f(0.99, **UNIT)
    gae_lambda: float = _f(0.95, **UNIT)
    clip_range: float = _f(0.2, **POSITIVE)
    clip_range_vf: float | None = _f(None, **POSITIVE)
    normalize_advantage: bool = True
    ent_coef: float = _f(0.0, **NON_NEGATIVE)
    vf_coef: float = _f(0.5, **NON_NEGATIVE)
    max_grad_norm: float = _f(0.5, **POSITIVE)
    target_kl: float | None = _f(0.03, **POSITIVE)  # stops an update's epochs early
    #: Not a PPO argument: with a value, learning_rate decays linearly to it over the run (SB3 LinearSchedule).
    learning_rate_final: float | None = _f(3e-5, **POSITIVE)


@dataclass
class OffPolicyConfig:
    """Arguments of SAC, TD3 and TQC (``train.algo``: sac | td3 | tqc); each takes the keys it knows.

    Common: learning_rate, buffer_size, learning_starts, batch_size, tau, gamma, train_freq (env steps per
    sub-env between updates), gradient_steps (per update). SAC and TQC: ent_coef (null = "auto", learned),
    target_entropy (what "auto" tunes the policy's entropy to, in nats; null = SB3's -dim(action) = -4); TQC
    also n_quantiles and top_quantiles_to_drop_per_net. TD3: action_noise_std (Gaussian exploration noise, in
    units of the action range), policy_delay, target_policy_noise, target_noise_clip.
    """

    learning_rate: float = _f(3e-4, **POSITIVE)
    buffer_size: int = _f(300_000, **AT_LEAST_ONE)
    learning_starts: int = _f(5_000, **NON_NEGATIVE)
    batch_size: int = _f(256, **AT_LEAST_ONE)
    tau: float = _f(0.005, **UNIT)
    gamma: float = _f(0.99, **UNIT)
    train_freq: int = _f(1, **AT_LEAST_ONE)
    gradient_steps: int = _f(1, **AT_LEAST_ONE)
    ent_coef: float | None = _f(None, **POSITIVE)
    target_entropy: float | None = _f(None)
    n_quantiles: int = _f(25, **AT_LEAST_ONE)
    top_quantiles_to_drop_per_net: int = _f(2, **NON_NEGATIVE)
    action_noise_std: float = _f(0.1, **NON_NEGATIVE)
    policy_delay: int = _f(2, **AT_LEAST_ONE)
    target_policy_noise: float = _f(0.2, **NON_NEGATIVE)
    target_noise_clip: float = _f(0.5, **NON_NEGATIVE)
    #: Goal mode + hindsight experience replay (SB3's HerReplayBuffer, MultiInputPolicy): the env's
    #: observation_mode "goal", single envs under a DummyVecEnv, no policy features.
    her: bool = False
    her_n_sampled_goal: int = _f(4, **AT_LEAST_ONE)
    her_goal_selection_strategy: str = "future"  # future | final | episode


@dataclass
class PolicyConfig:
    """``MlpPolicy`` shape (separate actor and critic MLPs: ``net_arch``, and ``vf_net_arch`` for the critic if set)
    and the policy's extra inputs."""

    net_arch: list[int] = _f(factory=lambda: [128, 128], **AT_LEAST_ONE)  # noqa: RUF009 - _f is a field()
    #: The critic's own hidden layers; null: the same as net_arch.
    vf_net_arch: list[int] | None = _f(None, **AT_LEAST_ONE)  # noqa: RUF009 - _f is a field()
    activation: str = _f("tanh", choices=("tanh", "relu"))
    log_std_init: float = _f(-0.5)
    #: With a value, a ceiling on the policy's log_std that falls linearly from log_std_init to it over the
    #: run (applied at every rollout start): the exploration noise PPO trains under goes down with it.
    log_std_final: float | None = _f(-3.5)
    ortho_init: bool = True
    #: Fine goal features (agents/policy/features.py): clip(v / scale, -1, 1) of the deviation and goal vectors; 0: off.
    fine_features_mm: float = _f(20.0, **NON_NEGATIVE)
    #: Joint-space features (agents/policy/features.py): goal and line errors through the damped, limit-aware Jacobian.
    joint_features: bool = True
    #: Null-space feature (agents/policy/features.py, needs joint_features): the self-motion that centres q2-q4.
    null_features: bool = True
    #: Residual learning (agents/policy/residual.py): the env takes clip(expert + residual_scale * policy), the policy
    #: sees the expert's action, its output starts at 0; null: off. Needs no imitation (bc.enabled false).
    residual: str | None = _f(None, choices=(None, *RESIDUAL_EXPERTS))
    residual_scale: float = _f(0.25, low=0.0, high=2.0, low_open=True)  # of the full action range per joint
    #: Memory: the policy sees its input of the last ``history`` steps, newest last (SB3's VecFrameStack; zeros
    #: before an episode's first step). 1: the present step only.
    history: int = _f(1, low=1, high=32)


@dataclass
class NormalizeConfig:
    """``VecNormalize`` (its gamma is ppo.gamma)."""

    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = _f(10.0, **POSITIVE)
    clip_reward: float = _f(10.0, **POSITIVE)


@dataclass
class TrainSection:
    algo: str = "ppo"  # ppo | sac | td3 | tqc (agents.training.algorithms); off-policy ones read the offpolicy section
    total_timesteps: int = _f(6_000_000, **AT_LEAST_ONE)  # PPO's env steps (imitation's come on top)
    n_envs: int = _f(256, **AT_LEAST_ONE)
    seed: int = _f(0, **SEED)
    device: str = "cpu"  # a torch device ("cpu", "cuda", "cuda:1", ...) or "auto"
    torch_threads: int = _f(2, **NON_NEGATIVE)  # torch.set_num_threads; 0 leaves torch's default
    subproc: bool = False  # MuJoCo backend: SubprocVecEnv of single envs instead of the native batched env
    #: The success ball (mm) of the envs PPO and imitation run; null = env.success_tolerance. Validation and the
    #: final report always use env.success_tolerance (the benchmark's), so a smaller value here is a margin.
    success_tolerance: float | None = _f(1.0, **POSITIVE)
    checkpoint_freq: int = _f(1_000_000, **AT_LEAST_ONE)  # env steps between checkpoints (at rollout boundaries)
    keep_checkpoints: int = _f(2, **AT_LEAST_ONE)
    log_interval: int = _f(10, **AT_LEAST_ONE)  # rollouts between log dumps
    progress_bar: bool = True  # needs tqdm and rich; skipped with a warning without them
    verbose: int = _f(1, low=0, high=2)  # 0: no stdout log
    #: Domain randomisation of the training envs (backend mujoco, native env): a list of mujoco_options dicts
    #: merged over env.mujoco_options, sub-env k on plant k mod len (sph4_env.backends.mujoco.MujocoMixture).
    #: Validation and the final report run env.mujoco_options' plant. null = one plant.
    plant_variants: list[dict] | None = None


@dataclass
class EvalSection:
    freq: int = _f(500_000, **NON_NEGATIVE)  # env steps between validations (0: none)
    n_tasks: int = _f(10, **NON_NEGATIVE)  # validation tasks, sampled once with `seed`
    seed: int = _f(7, **SEED)
    final: bool = True  # the evaluation report at the end of training
    final_n_tasks: int = _f(50, **NON_NEGATIVE)  # the final report's sampled tasks (plus the paper's two cases)
    final_seed: int = _f(2024, **SEED)
    #: The final report's baselines beside the model: trackers (the evaluation's baselines are the trackers).
    final_baselines: list[str] = _f(factory=lambda: ["geometric", "clik", "paper_ik"], choices=TRACKERS)  # noqa: RUF009
    final_plots: bool = True
    final_scores: bool = True  # the final report's normalized score (its reference runs: agents.evaluation.scores)


@dataclass
class BCSection:
    """Behaviour cloning of the actor from expert demonstrations (agents/training/imitation.py)."""

    enabled: bool = True
    # clik (projection DLS) | geometric (the paper's IK closed loop) | plan
    expert: str = _f("clik", choices=IMITATION_EXPERTS)
    n_envs: int = _f(256, **AT_LEAST_ONE)  # sub-envs of the native vector env the demonstrations and DAgger run on
    n_episodes: int = _f(800, **AT_LEAST_ONE)  # expert episodes on sampled tasks
    seed: int = _f(100, **SEED)  # task seed of the demonstrations
    epochs: int = _f(10, **NON_NEGATIVE)
    batch_size: int = _f(1024, **AT_LEAST_ONE)
    learning_rate: float = _f(1e-3, **POSITIVE)
    loss: str = _f("mse", choices=("mse", "nll"))  # mse (mean action) | nll (log-likelihood, fits log_std too)
    log_std_floor: float = _f(-2.3)  # log(0.1): log_std is raised to at least this after imitation
    #: The CLIK expert's redundancy resolution (agents.trackers.clik.ClikConfig, which checks them): null-space gain
    #: k0 (s) and the weight of its joint-centring term (ClikConfig's defaults: 0.5, 1).
    clik_null_gain: float = 2.0
    clik_limit_weight: float = 5.0
    value_epochs: int = _f(10, **NON_NEGATIVE)  # critic warm-up on Monte-Carlo returns (0: none)
    value_learning_rate: float = _f(1e-3, **POSITIVE)


@dataclass
class DaggerSection:
    """DAgger after BC: the learner drives, the expert labels (needs bc.enabled)."""

    enabled: bool = True
    iterations: int = _f(5, **NON_NEGATIVE)
    episodes_per_iteration: int = _f(360, **AT_LEAST_ONE)
    epochs: int = _f(2, **NON_NEGATIVE)  # BC epochs on the aggregate after each iteration
    final_epochs: int = _f(0, **NON_NEGATIVE)  # BC epochs on the whole aggregate after the last iteration
    beta: float = _f(0.3, **UNIT)  # probability of executing the expert's action, decaying linearly to 0


@dataclass
class Config:
    """A whole training run (see :mod:`agents.training.config`)."""

    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    offpolicy: OffPolicyConfig = field(default_factory=OffPolicyConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    normalize: NormalizeConfig = field(default_factory=NormalizeConfig)
    train: TrainSection = field(default_factory=TrainSection)
    eval: EvalSection = field(default_factory=EvalSection)
    bc: BCSection = field(default_factory=BCSection)
    dagger: DaggerSection = field(default_factory=DaggerSection)


#: Keys that ``--resume`` may override: they do not change the training trajectory.
RESUME_MUTABLE = frozenset({"train.total_timesteps", "train.device", "train.progress_bar", "train.verbose",
                            "train.log_interval", "train.checkpoint_freq", "train.keep_checkpoints", "eval.final",
                            "eval.final_n_tasks", "eval.final_seed", "eval.final_baselines", "eval.final_plots",
                            "eval.final_scores"})


def env_kwargs(cfg: Config, *, training: bool = False) -> dict:
    """The env section as keyword arguments of the single / vector env (``max_episode_steps`` included);
    ``training``: with ``train.success_tolerance`` in place of the env's (the envs PPO and imitation run)."""
    kw = asdict(cfg.env)
    kw["joint_speeds"] = tuple(kw["joint_speeds"])
    if training and cfg.train.success_tolerance is not None:
        kw["success_tolerance"] = cfg.train.success_tolerance
    return kw
