"""A training run's config: sections of dataclasses, loaded from YAML and checked key by key and value by value.

Every hyperparameter is a field below; its default is the default, and ``configs/ppo.yaml`` (the recipe ``ppo``)
lists all of them: ``config_from_dict({})`` equals it. A YAML file is a mapping of sections (``env``, ``ppo``, ``offpolicy``, ``policy``, ``normalize``,
``train``, ``eval``, ``bc``, ``dagger``; ``train.algo`` picks PPO or SAC / TD3 / TQC, which read ``offpolicy``
instead of ``ppo``); keys left out take the defaults; a partial ``env.reward_weights`` or
``env.task_distribution`` is merged into the defaults. Overrides (``--set SECTION.KEY=VALUE``, VALUE parsed as
YAML; ``SECTION.KEY.FIELD=VALUE`` for one field of a mapping key) have the same shape.

Checks, all before anything runs (:class:`~agents.support.errors.ConfigError`, naming the key, the value and what is
allowed): unknown sections and keys; types (YAML's ``1e6`` is read as a number, ``8.0`` as an int where an
int is meant); ranges (a field's ``bounds`` metadata, e.g. ``ppo.gamma`` in [0, 1]); choices; and the
values other libraries define — the env section through :class:`~sph4_env.params.EnvParams`, the CLIK
expert's options through :class:`~agents.trackers.clik.ClikConfig` — so a bad value fails here, not minutes later.
Units: s, mm, rad.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import types
import typing
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import yaml

from agents.support.errors import ConfigError
from agents.support.shipped import recipe_path, resolve_recipe
from agents.trackers.clik import ClikConfig
from agents.trackers.factory import IMITATION_EXPERTS, RESIDUAL_EXPERTS, TRACKERS
from agents.training.algorithms import ALGORITHMS, OFF_POLICY
from sph4_env.arm import DEFAULT_JOINT_SPEEDS, PAPER_ARM
from sph4_env.files import atomic_write_text
from sph4_env.params import BACKENDS, EnvParams
from sph4_env.reward import RewardWeights
from sph4_env.tasks import TaskDistribution

__all__ = ["BUDGET_SCALED", "DEFAULT_CONFIG", "MIN_FINAL_TASKS", "MIN_IMITATION_EPISODES",
           "RESUME_MUTABLE", "BCSection", "Config", "ConfigError", "DaggerSection", "EnvConfig", "EvalSection",
           "NormalizeConfig", "PPOConfig", "PolicyConfig", "TrainSection", "config_from_dict", "env_kwargs",
           "load_config", "overrides_from_cli", "parse_set", "save_config", "scale_to_budget"]

#: The default config file (``sph4-train`` with no ``--config``): the recipe ``ppo`` (``configs/ppo.yaml``; its
#: values are this module's defaults, so ``config_from_dict({})`` equals it).
DEFAULT_CONFIG = recipe_path("ppo")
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
    """A config field with its allowed values (checked by :func:`config_from_dict`)."""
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


@dataclass
class BCSection:
    """Behaviour cloning of the actor from expert demonstrations (agents/training/imitation.py)."""

    enabled: bool = True
    expert: str = _f("clik", choices=IMITATION_EXPERTS)  # clik (projection DLS) | geometric (the paper's IK closed loop) | plan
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
    """A whole training run (see the module docstring)."""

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
                            "eval.final_n_tasks", "eval.final_seed", "eval.final_baselines", "eval.final_plots"})

_NESTED = {"env.reward_weights": RewardWeights, "env.task_distribution": TaskDistribution}


# ============================================================================= reading and checking
def _coerce(value: Any, hint: Any, key: str) -> Any:
    """``value`` as type ``hint`` (YAML reads 1e6 as a string, ints where floats are meant, ...)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], key)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"config key {key!r} = {value!r} must be true or false")
    if hint in (int, float):
        if isinstance(value, bool):
            raise ConfigError(f"config key {key!r} = {value!r} must be a number")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"config key {key!r} = {value!r} must be a number") from None
        if hint is int:
            if not number.is_integer():
                raise ConfigError(f"config key {key!r} = {value!r} must be an integer")
            return int(number)
        return number
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {key!r} = {value!r} must be a string")
        return value
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key {key!r} = {value!r} must be a list")
        return [_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value)] if args else list(value)
    if hint is dict or origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config key {key!r} = {value!r} must be a mapping")
        allowed = [f.name for f in dataclasses.fields(_NESTED[key])] if key in _NESTED else None
        if allowed is not None:
            unknown = sorted(set(value) - set(allowed))
            if unknown:
                raise ConfigError(f"unknown config key {key}.{unknown[0]!s} (valid keys of {key}: {allowed})")
        return dict(value)
    return value


def config_from_dict(data: Mapping | None, base: Config | None = None) -> Config:
    """Merge a (partial) mapping of sections into ``base`` (default: the defaults), checking every key and value."""
    cfg = copy.deepcopy(base) if base is not None else Config()
    data = data or {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"a config must be a mapping of sections, got {type(data).__name__}")
    sections = {f.name: f for f in dataclasses.fields(Config)}
    for name, values in data.items():
        if name not in sections:
            raise ConfigError(f"unknown config section {name!r} (valid sections: {list(sections)})")
        if values is None:
            continue
        if not isinstance(values, Mapping):
            raise ConfigError(f"config section {name!r} must be a mapping, got {values!r}")
        section = getattr(cfg, name)
        hints = typing.get_type_hints(type(section))
        valid = [f.name for f in dataclasses.fields(section)]
        for key, value in values.items():
            if key not in valid:
                raise ConfigError(f"unknown config key {name}.{key} (valid keys of {name}: {valid})")
            value = _coerce(value, hints[key], f"{name}.{key}")
            if isinstance(value, dict) and isinstance(getattr(section, key), dict):  # a mapping key is merged:
                value = {**getattr(section, key), **value}  # the fields left out keep their values
            setattr(section, key, value)
    _check(cfg)
    return cfg


def _check_fields(cfg: Config) -> None:
    """Each field against its ``bounds`` and ``choices`` metadata (list fields element by element)."""
    for section_field in dataclasses.fields(cfg):
        section = getattr(cfg, section_field.name)
        for f in dataclasses.fields(section):
            key, value = f"{section_field.name}.{f.name}", getattr(section, f.name)
            bounds, choices = f.metadata.get("bounds"), f.metadata.get("choices")
            items = value if isinstance(value, list) else [value]
            for item in items:
                if choices is not None and item not in choices:
                    if items is value:  # a list of choices
                        raise ConfigError(f"config key {key} has {item!r}; valid: {list(choices)}")
                    raise ConfigError(f"config key {key} = {value!r} must be one of {list(choices)}")
                if bounds is not None and isinstance(item, (int, float)) and not isinstance(item, bool) \
                        and not bounds.contains(item):
                    raise ConfigError(f"config key {key} = {value!r} is outside the allowed range {bounds}")


def _check_plant_variants(cfg: Config) -> None:
    """``train.plant_variants``: MuJoCo's native env, at most one plant per sub-env, each a buildable model."""
    variants = cfg.train.plant_variants
    if cfg.env.backend != "mujoco" or cfg.train.subproc:
        raise ConfigError("config key train.plant_variants needs env.backend = mujoco and train.subproc = false "
                          "(the native env simulates the plants side by side)")
    if not variants or len(variants) > cfg.train.n_envs:
        raise ConfigError(f"config key train.plant_variants has {len(variants)} plants; needs 1 to train.n_envs = "
                          f"{cfg.train.n_envs}")
    base = cfg.env.mujoco_options or {}
    for i, variant in enumerate(variants):
        _check_mujoco_options(cfg, {**base, **variant}, f"train.plant_variants[{i}] = {variant!r}")


def _check_mujoco_options(cfg: Config, options: Mapping, key: str) -> None:
    """Build the model of ``options`` now, so a bad option is a ConfigError naming ``key`` before any env exists."""
    from sph4_env.backends.mujoco import MujocoBackend

    try:
        MujocoBackend.from_options(PAPER_ARM, cfg.env.control_period, cfg.env.joint_speeds, options)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"config key {key}: {err}") from None


def _check(cfg: Config) -> None:
    """Every value, and the combinations the libraries would only report late (or not at all)."""
    _check_fields(cfg)
    env = {k: v for k, v in asdict(cfg.env).items() if k != "max_episode_steps"}
    for key, cls in (("reward_weights", RewardWeights), ("task_distribution", TaskDistribution)):
        try:
            cls(**env[key])
        except (TypeError, ValueError) as err:
            raise ConfigError(f"config key env.{key}: {err}") from None
    try:
        EnvParams(**env)
    except ValueError as err:
        raise ConfigError(f"config key env.{err}") from None
    if cfg.train.algo not in ALGORITHMS:
        raise ConfigError(f"config key train.algo = {cfg.train.algo!r} is not one of {', '.join(ALGORITHMS)}")
    if cfg.train.algo in OFF_POLICY:
        ppo_only = {"bc.enabled": cfg.bc.enabled, "dagger.enabled": cfg.dagger.enabled,
                    "policy.residual": cfg.policy.residual, "policy.log_std_final": cfg.policy.log_std_final}
        bad = [f"{k} = {v!r}" for k, v in ppo_only.items() if v not in (False, None)]
        if bad:
            raise ConfigError(f"config key train.algo = {cfg.train.algo!r} needs {', '.join(bad)} off (false / "
                              "null): the imitation warm start, the residual policy and the log_std ceiling are PPO's")
    if cfg.offpolicy.her:
        if cfg.train.algo not in OFF_POLICY:
            raise ConfigError(f"config key offpolicy.her = true needs an off-policy train.algo (sac, td3, tqc), "
                              f"got {cfg.train.algo!r}")
        strategies = ("future", "final", "episode")
        if cfg.offpolicy.her_goal_selection_strategy not in strategies:
            raise ConfigError(f"config key offpolicy.her_goal_selection_strategy = "
                              f"{cfg.offpolicy.her_goal_selection_strategy!r} is not one of {', '.join(strategies)}")
        extras = {"policy.fine_features_mm": cfg.policy.fine_features_mm, "policy.joint_features":
                  cfg.policy.joint_features, "policy.null_features": cfg.policy.null_features,
                  "train.subproc": cfg.train.subproc, "train.plant_variants": cfg.train.plant_variants}
        bad = [f"{k} = {v!r}" for k, v in extras.items() if v not in (False, None, 0, 0.0)]
        if bad:
            raise ConfigError(f"config key offpolicy.her = true needs {', '.join(bad)} off (0 / false / null): goal "
                              "mode trains single goal envs on their own observations")
        if cfg.policy.history != 1:
            raise ConfigError(f"config key offpolicy.her = true needs policy.history = 1, got {cfg.policy.history} "
                              "(HER relabels single goal observations)")
    if cfg.dagger.enabled and not cfg.bc.enabled:  # DAgger starts from the BC clone
        raise ConfigError("config key dagger.enabled = true needs bc.enabled = true (DAgger starts from the BC "
                          "clone); to train from scratch set both false (--no-imitation)")
    if cfg.policy.residual is not None and cfg.bc.enabled:
        raise ConfigError(f"config key policy.residual = {cfg.policy.residual!r} needs bc.enabled = false (the "
                          "residual policy starts as its expert; there is nothing to clone)")
    if cfg.policy.history > 1 and cfg.bc.enabled:
        raise ConfigError(f"config key policy.history = {cfg.policy.history} needs bc.enabled = false (the imitation "
                          "warm start clones single-step inputs)")
    if cfg.policy.residual is not None and cfg.train.subproc:
        raise ConfigError("config key policy.residual needs train.subproc = false (the expert reads the native "
                          "batched env)")
    if cfg.env.mujoco_options and cfg.env.backend == "mujoco":  # a bad option now, not when the envs are built
        _check_mujoco_options(cfg, cfg.env.mujoco_options, f"env.mujoco_options = {cfg.env.mujoco_options!r}")
    if cfg.train.plant_variants is not None:
        _check_plant_variants(cfg)
        if cfg.env.plant_distribution is not None:
            raise ConfigError("config keys train.plant_variants and env.plant_distribution are two ways of "
                              "randomising the plant: give one, not both")
    if cfg.env.plant_distribution is not None and cfg.train.subproc:
        raise ConfigError("config key env.plant_distribution needs train.subproc = false (the native env draws "
                          "the sub-envs' plants from one pool)")
    if cfg.policy.null_features and not cfg.policy.joint_features:
        raise ConfigError("config key policy.null_features = true needs policy.joint_features = true")
    try:  # the expert's own validation, reported under the config keys
        ClikConfig(null_gain=cfg.bc.clik_null_gain, limit_weight=cfg.bc.clik_limit_weight)
    except ValueError as err:
        raise ConfigError(f"config key bc.clik_{err}") from None
    ppo = cfg.train.algo == "ppo"  # the ppo section's checks matter only when PPO runs
    if ppo and cfg.ppo.normalize_advantage and cfg.ppo.batch_size < 2:  # SB3 asserts it: advantages need a spread
        raise ConfigError(f"config key ppo.batch_size = {cfg.ppo.batch_size} must be >= 2 with "
                          "ppo.normalize_advantage = true")
    if ppo and cfg.ppo.n_steps * cfg.train.n_envs < 2:
        raise ConfigError(f"config keys ppo.n_steps = {cfg.ppo.n_steps} and train.n_envs = {cfg.train.n_envs} "
                          "make a rollout of one step; PPO needs at least 2")
    device = cfg.train.device
    if device != "auto":
        _check_device(device)
    if ppo and (cfg.ppo.n_steps * cfg.train.n_envs) % cfg.ppo.batch_size:
        warnings.warn(f"ppo.batch_size {cfg.ppo.batch_size} does not divide the rollout "
                      f"(n_steps {cfg.ppo.n_steps} * n_envs {cfg.train.n_envs}): the last minibatch is truncated",
                      stacklevel=4)


def _check_device(device: str) -> None:
    """``train.device`` must be a torch device this machine has: torch would otherwise fail mid-run, or SB3 fall
    back to the CPU while the run's config still names the device."""
    import torch as th

    try:
        dev = th.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(f"config key train.device = {device!r} is not a torch device "
                          "(e.g. 'cpu', 'cuda', 'cuda:1', or 'auto')") from None
    if dev.type == "cuda":
        count = th.cuda.device_count()
        if count == 0 or (dev.index is not None and dev.index >= count):
            have = f"cuda:0 … cuda:{count - 1}" if count else "no CUDA device"
            raise ConfigError(f"config key train.device = {device!r} is not on this machine ({have}); use 'cpu' "
                              "or 'auto'")
    elif dev.type != "cpu" and not (dev.type == "mps" and th.backends.mps.is_available()):
        raise ConfigError(f"config key train.device = {device!r} is not on this machine; use 'cpu' or 'auto'")


def read_yaml(path: str | os.PathLike, kind: str, error: type[Exception] = ConfigError) -> Any:
    """The YAML document at ``path``; a missing file or bad YAML raises ``error`` naming the ``kind`` of file."""
    try:
        with open(path) as f:
            return yaml.safe_load(f)
    except FileNotFoundError:
        raise error(f"{kind} {path} does not exist") from None
    except yaml.YAMLError as err:
        raise error(f"{kind} {path} is not valid YAML: {str(err).splitlines()[0]}") from None


def load_config(path: str | os.PathLike | None = None, overrides: Mapping | None = None) -> Config:
    """Defaults <- the YAML file at ``path`` <- ``overrides`` (same shape).

    ``path`` is a file, or a shipped recipe's name (``"ppo_mujoco"``, ``"sac_her"``:
    :func:`agents.support.shipped.recipes` lists them; they work from an installed wheel as from a checkout); default
    the recipe ``ppo``.

    Raises:
        ConfigError: a file that is missing (and no recipe of that name) or not YAML, and every error of
            :func:`config_from_dict`.
    """
    try:
        path = resolve_recipe(path) if path is not None else DEFAULT_CONFIG
    except FileNotFoundError as err:
        raise ConfigError(f"config file {err}") from None
    data = read_yaml(path, "config file", ConfigError)
    try:
        cfg = config_from_dict(data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return config_from_dict(overrides, base=cfg) if overrides else cfg


def save_config(cfg: Config, path: str | os.PathLike) -> None:
    """Write the resolved config as YAML (atomically): :func:`load_config` reads it back equal."""
    atomic_write_text(path, yaml.safe_dump(asdict(cfg), sort_keys=False))


def env_kwargs(cfg: Config, *, training: bool = False) -> dict:
    """The env section as keyword arguments of the single / vector env (``max_episode_steps`` included);
    ``training``: with ``train.success_tolerance`` in place of the env's (the envs PPO and imitation run)."""
    kw = asdict(cfg.env)
    kw["joint_speeds"] = tuple(kw["joint_speeds"])
    if training and cfg.train.success_tolerance is not None:
        kw["success_tolerance"] = cfg.train.success_tolerance
    return kw


# ============================================================================= overrides
def parse_set(items: Sequence[str]) -> dict:
    """``SECTION.KEY=VALUE`` strings (VALUE parsed as YAML; ``SECTION.KEY.FIELD=VALUE`` for one field of a
    mapping key) as an override mapping of sections."""
    out: dict[str, dict] = {}
    for item in items:
        name, sep, value = item.partition("=")
        section, dot, key = name.partition(".")
        if not sep or not dot or not key:
            raise ConfigError(f"--set {item!r} must look like SECTION.KEY=VALUE (or SECTION.KEY.FIELD=VALUE)")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ConfigError(f"--set {item!r}: the value {value!r} is not valid YAML") from None
        key, _, sub = key.partition(".")
        if sub:  # one field of a mapping key (env.reward_weights.deviation=0.5): merged by config_from_dict
            out.setdefault(section, {}).setdefault(key, {})[sub] = parsed
        else:
            out.setdefault(section, {})[key] = parsed
    return out


def overrides_from_cli(set_items: Sequence[str] = (), *, total_timesteps: float | None = None,
                       seed: int | None = None, n_envs: int | None = None, device: str | None = None,
                       backend: str | None = None, bc: bool = False, dagger: bool = False, expert: str | None = None,
                       no_imitation: bool = False) -> dict:
    """The override mapping of ``scripts/train.py``'s flags (each flag is a shorthand for a config key)."""
    o = parse_set(set_items)

    def put(section: str, key: str, value: Any) -> None:
        o.setdefault(section, {})[key] = value

    for section, key, value in (("train", "total_timesteps", total_timesteps), ("train", "seed", seed),
                                ("train", "n_envs", n_envs), ("train", "device", device),
                                ("env", "backend", backend), ("bc", "expert", expert)):
        if value is not None:
            put(section, key, value)
    if bc or dagger:
        put("bc", "enabled", True)
        put("dagger", "enabled", bool(dagger))  # --bc alone: behaviour cloning only
    if no_imitation:
        if bc or dagger:
            raise ConfigError("--no-imitation contradicts --bc / --dagger")
        put("bc", "enabled", False)
        put("dagger", "enabled", False)
    return o


#: The fewest expert episodes a scaled imitation keeps: below it the warm start is dropped (a clone of a handful of
#: episodes is no warm start, and its cost is then most of a small run's).
MIN_IMITATION_EPISODES = 32
#: The fewest sampled tasks of a scaled run's final report (the paper's two cases come on top).
MIN_FINAL_TASKS = 5
#: The keys :func:`scale_to_budget` scales with the PPO steps (the rest of a recipe is the recipe).
BUDGET_SCALED = ("bc.n_episodes", "dagger.episodes_per_iteration", "eval.final_n_tasks")


def scale_to_budget(cfg: Config, recipe_timesteps: int, fixed: Mapping | None = None) -> tuple[Config, str | None]:
    """``cfg`` asked for fewer PPO steps than its recipe's: what goes with the steps scaled in proportion.

    A run asked for ``cfg.train.total_timesteps`` = ``s × recipe_timesteps`` (``s < 1``, ``--total-timesteps``)
    collects ``s ×`` the recipe's expert episodes (``bc.n_episodes``, ``dagger.episodes_per_iteration``; none, and no
    imitation, below :data:`MIN_IMITATION_EPISODES`) and writes its final report on ``s ×`` the tasks (at least
    :data:`MIN_FINAL_TASKS`), so that a smoke run of 4,096 steps takes seconds, not the recipe's minutes of
    imitation and report. A key named in ``fixed`` (the overrides, ``--set bc.n_episodes=...``) is left as given;
    ``s >= 1`` changes nothing.

    Returns:
        The config, and a line saying what was scaled (``None`` if nothing was).
    """
    fixed = fixed or {}
    share = cfg.train.total_timesteps / recipe_timesteps
    if share >= 1:
        return cfg, None

    def given(dotted: str) -> bool:
        section, key = dotted.split(".")
        return key in (fixed.get(section) or {})

    said = []
    bc, dagger, ev = cfg.bc, cfg.dagger, cfg.eval
    if bc.enabled and not given("bc.n_episodes"):
        episodes = round(bc.n_episodes * share)
        if episodes < MIN_IMITATION_EPISODES and not given("bc.enabled"):
            bc, dagger = replace(bc, enabled=False), replace(dagger, enabled=False)
            said.append(f"no imitation (it would be {episodes} of the recipe's {cfg.bc.n_episodes} expert "
                        f"episodes, under {MIN_IMITATION_EPISODES})")
        else:
            bc = replace(bc, n_episodes=max(episodes, 1))
            said.append(f"bc.n_episodes {cfg.bc.n_episodes} -> {bc.n_episodes}")
    if bc.enabled and dagger.enabled and not given("dagger.episodes_per_iteration"):
        dagger = replace(dagger, episodes_per_iteration=max(round(dagger.episodes_per_iteration * share), 1))
        said.append(f"dagger.episodes_per_iteration {cfg.dagger.episodes_per_iteration} -> "
                    f"{dagger.episodes_per_iteration}")
    if ev.final and not given("eval.final_n_tasks") and ev.final_n_tasks > MIN_FINAL_TASKS:
        ev = replace(ev, final_n_tasks=max(round(ev.final_n_tasks * share), MIN_FINAL_TASKS))
        if ev.final_n_tasks != cfg.eval.final_n_tasks:
            said.append(f"eval.final_n_tasks {cfg.eval.final_n_tasks} -> {ev.final_n_tasks}")
    if not said:
        return cfg, None
    line = (f"train.total_timesteps {cfg.train.total_timesteps} is {100 * share:.3g} % of the recipe's "
            f"{recipe_timesteps}, so is what goes with it: {'; '.join(said)} (--set a key to choose it)")
    return replace(cfg, bc=bc, dagger=dagger, eval=ev), line
