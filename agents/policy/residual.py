"""Residual learning on top of the paper's IK closed loop (Silver et al. 2018, "Residual policy learning";
Johannink et al. 2019, "Residual reinforcement learning for robot control").

The env is driven by ``clip(expert + scale · policy, -1, 1)``: the closed-loop tracker (``paper_ik`` or
``paper_ik_servo`` of :mod:`agents.trackers`, with its default CLIK fallback) proposes an action, the policy adds
a correction of at most ``scale`` of the full range per joint, and the policy sees the expert's action as four more inputs (appended
after the policy features). With the actor's output layer started at zero (:func:`zero_actor_output`) the
learner *is* the expert at the start, deterministically; PPO can then only learn what the expert gets wrong —
under dynamics its lag and sag, which a kinematic tracker cannot see.

* :class:`ResidualVecEnv`: the SB3 ``VecEnvWrapper`` of the training env (the native batched env, one batched
  expert) and of the validation env (a ``DummyVecEnv``, an expert per env).
* :class:`ResidualWrapper`: the ``gymnasium.Wrapper`` of one env, for using a residual policy outside SB3's
  VecEnvs. The evaluation's :class:`agents.evaluation.agents.ModelAgent` adds the expert itself.

The expert is ``paper_ik`` (the tracker steered by the measured joints), ``paper_ik_safe`` (the same with its
redundant q2 planned away from the singular sets; as an expert on the coarse grid of :data:`EXPERT_OPTIONS`),
``paper_ik_servo`` (steered by where the joints settle: MuJoCo's servo targets less the design's gravity sag),
``paper_ik_adaptive`` (the same with the sag estimated online) or ``paper_ik_learned`` (the same with the sag
inferred by the learned adaptation module, handed over to the adaptive loop where its check fails; see
:mod:`agents.trackers`). The last three are ``paper_ik`` on the analytic backend. A policy on a
servo-steered expert also sees the state its expert steers by: ``(reference − measured joints) / step_size``
(:func:`servo_error` of :meth:`~agents.trackers.Tracker.reference`, four more inputs after the expert's action;
zeros on the analytic backend), the lag and sag a correction has to lead.

*The residual knows where its expert stands* (:func:`residual_gate`): on ``paper_ik_learned`` the correction applies
only while the module steers. Where the tracker has handed an arm over to the adaptive loop (a design its module was
not trained for, or its validity check fired) the arm is outside what the module, and so the residual trained on
top of it, has seen; there the env takes the expert's action alone.

Config: ``policy.residual`` (one of :data:`RESIDUAL_EXPERTS`) and ``policy.residual_scale`` (:mod:`agents.training.config`).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from agents.trackers import EnvTracker, factory, make_tracker
from sph4_env.arm import short_way

__all__ = ["EXPERT_OPTIONS", "KINEMATIC_EXPERTS", "RESIDUAL_EXPERTS", "ResidualVecEnv", "ResidualWrapper", "combine",
           "expert_inputs", "expert_tracker", "extra_inputs", "residual_gate", "residual_space", "servo_error",
           "single_env_inputs", "zero_actor_output"]

#: The experts a residual policy can sit on (the names ``policy.residual`` takes; named in
#: :data:`agents.trackers.factory.RESIDUAL_EXPERTS`, so that the training config reads them without torch).
RESIDUAL_EXPERTS: tuple[str, ...] = factory.RESIDUAL_EXPERTS
#: The experts steered by the measured joints (no servo error among the policy's inputs).
KINEMATIC_EXPERTS = ("paper_ik", "paper_ik_safe")
#: An expert's options where its defaults are too slow to sit under a policy in training: ``paper_ik_safe`` plans
#: at every episode start of every sub-env, so there it plans on a coarse grid (16 points × 41 slide positions:
#: about 5 ms a plan against 0.4 s).
EXPERT_OPTIONS = {"paper_ik_safe": {"points": 16, "q2_grid": 41}}


def expert_tracker(expert: str, params=None, num_envs: int | None = None):
    """The residual's expert: a batched tracker for ``num_envs`` arms of ``params``, or (``params`` None) a
    single-env :class:`~agents.trackers.EnvTracker`; with :data:`EXPERT_OPTIONS`."""
    options = EXPERT_OPTIONS.get(expert, {})
    return EnvTracker(expert, **options) if params is None else make_tracker(expert, params, num_envs, **options)


def _check_expert(expert: str) -> None:
    if expert not in RESIDUAL_EXPERTS:
        raise ValueError(f"residual expert = {expert!r} is not one of {list(RESIDUAL_EXPERTS)}")


def combine(expert_action: np.ndarray, policy_action: np.ndarray, scale: float, gate=1.0) -> np.ndarray:
    """The env's action (..., 4) in [-1, 1]: ``expert + gate · scale · policy``, clipped (the env's own box); float64,
    so a zero policy steps exactly as its expert (float32 would move the tip off the line by ~1e-7 mm). ``gate``
    (a number or (...,)): :func:`residual_gate`."""
    correction = scale * np.clip(policy_action, -1.0, 1.0) * np.asarray(gate, np.float64)[..., None]
    return np.clip(np.asarray(expert_action, np.float64) + correction, -1.0, 1.0)


def residual_gate(tracker) -> np.ndarray:
    """(N,) float64: 1 for the arms whose residual correction applies, 0 for those its expert has handed over to
    its fallback (:attr:`~agents.trackers.Tracker.handing`: ``paper_ik_learned``'s adaptive loop; see the module
    docstring); ones for an expert without a fallback. Read after the expert's ``act``: its check may fire there."""
    if tracker.handing is None:
        return np.ones(tracker.num_envs)
    return (~tracker.handing).astype(np.float64)


def extra_inputs(expert: str) -> int:
    """How many inputs a residual policy on ``expert`` adds to its observation: the expert's action (4), and for
    the servo-steered experts (``paper_ik_servo``, ``paper_ik_adaptive``) the servo error (4)."""
    _check_expert(expert)
    return 4 if expert in KINEMATIC_EXPERTS else 8


def servo_error(settled: np.ndarray, q: np.ndarray, step_size) -> np.ndarray:
    """``(settled − q) / step_size`` (..., 4), float32: where the joints will rest against where they are, in full-action
    steps (q1's difference wrapped into [-π, π)). About ``(lag − dt) · speed + sag``: up to ~0.6 step at full speed."""
    d = np.asarray(settled, np.float64) - np.asarray(q, np.float64)
    d[..., 0] = short_way(d[..., 0])
    return (d / np.asarray(step_size, np.float64)).astype(np.float32)


def expert_inputs(action: np.ndarray, reference: np.ndarray, q: np.ndarray, servo: bool, step_size) -> np.ndarray:
    """The residual policy's extra inputs (..., 4 or 8) float32 from its expert's ``action`` (..., 4): the action,
    then with ``servo`` (a servo-steered expert) the servo error of the joints ``reference`` its expert steered by
    (:meth:`~agents.trackers.Tracker.reference`) against the joints read ``q``."""
    if not servo:
        return action.astype(np.float32)
    return np.concatenate([action.astype(np.float32), servo_error(reference, q, step_size)], axis=-1)


def single_env_inputs(expert: EnvTracker, env: gym.Env) -> tuple[np.ndarray, np.ndarray, float]:
    """One env's expert action (4,) float64, the residual policy's extra inputs (4 or 8,) float32
    (:func:`expert_inputs`) and the gate of its correction (:func:`residual_gate`). ``expert`` has been reset on
    ``env``'s task."""
    state = expert.joint_state(env)
    action = np.asarray(expert.act(None, env), dtype=np.float64)
    u = env.unwrapped
    reference = expert.tracker.reference(state[None])[0]
    inputs = expert_inputs(action, reference, u.joints, expert.tracker.name not in KINEMATIC_EXPERTS,
                           u.params.step_size)
    return action, inputs, float(residual_gate(expert.tracker)[0])


def residual_space(space: spaces.Box, extra: int = 4) -> spaces.Box:
    """The observation space with the expert's ``extra`` inputs (:func:`extra_inputs`) appended: its four actions in
    [-1, 1], then any servo error (unbounded in principle, a fraction of a step in practice)."""
    low = np.concatenate([space.low, -np.ones(4, np.float32), np.full(extra - 4, -np.inf, np.float32)])
    high = np.concatenate([space.high, np.ones(4, np.float32), np.full(extra - 4, np.inf, np.float32)])
    return spaces.Box(low, high, dtype=np.float32)


def zero_actor_output(policy) -> None:
    """Start the actor's mean at 0 (its output layer's weights and bias zeroed): the residual policy begins as its
    expert."""
    with th.no_grad():
        policy.action_net.weight.zero_()
        policy.action_net.bias.zero_()


class ResidualVecEnv(VecEnvWrapper):
    """The residual policy's view of an SB3 VecEnv: observations with the expert's action appended, the policy's
    actions added to it.

    Under the native batched env (an :class:`agents.training.sb3.SB3VecEnv`, found through any wrappers) one batched
    expert serves every sub-env; under a ``DummyVecEnv`` of ``gymnasium`` envs (validation) each env has its own.

    Args:
        venv: The SB3 VecEnv (its observations: the env's, with the policy features if any).
        scale: The residual's share of the full action range (> 0).
        expert: One of :data:`RESIDUAL_EXPERTS`.
    """

    def __init__(self, venv: VecEnv, scale: float, expert: str = "paper_ik"):
        from stable_baselines3.common.vec_env import DummyVecEnv

        from agents.training.sb3 import find_native

        if not scale > 0.0:
            raise ValueError(f"residual scale = {scale} must be > 0")
        super().__init__(venv, observation_space=residual_space(venv.observation_space, extra_inputs(expert)))
        self.scale = float(scale)
        self.servo = expert not in KINEMATIC_EXPERTS
        self.extra = extra_inputs(expert)
        adapter, inner = find_native(venv), venv
        while not isinstance(inner, DummyVecEnv) and hasattr(inner, "venv"):
            inner = inner.venv
        if adapter is not None:
            self.native = adapter.native
            self.batch = expert_tracker(expert, self.native.params, self.native.num_envs)
        elif isinstance(inner, DummyVecEnv):
            self.native, self.envs = None, inner.envs
            self.singles = [expert_tracker(expert) for _ in self.envs]
        else:
            raise ValueError("ResidualVecEnv needs the native batched env (agents.training.sb3.SB3VecEnv) or a "
                             "DummyVecEnv")
        self._expert_action = np.zeros((self.num_envs, 4))
        self._gate = np.ones(self.num_envs)

    def get_wrapper_state(self) -> dict:
        """The expert's state and its last action (copies), for a checkpoint: a resumed run's first step must
        add the policy's action to the same expert action (:mod:`agents.training.checkpoints`)."""
        if self.native is None:  # (only the training env, always native when checkpointed, has to resume)
            raise ValueError("ResidualVecEnv keeps a checkpointable state under the native batched env only")
        return {"expert_action": self._expert_action.copy(), "gate": self._gate.copy(), "expert": self.batch.get_state()}

    def set_wrapper_state(self, state: dict) -> None:
        """Restore :meth:`get_wrapper_state`."""
        self._expert_action = state["expert_action"].copy()
        self._gate = state["gate"].copy() if "gate" in state else np.ones(self.num_envs)  # (a checkpoint before it)
        self.batch.set_state(state["expert"])

    def _reset_experts(self, idx) -> None:
        if self.native is not None:
            self.batch.reset_from(self.native, idx)
        else:
            for k in idx:
                self.singles[k].reset(self.envs[k])

    def _with_expert(self, obs: np.ndarray) -> np.ndarray:
        if self.native is None:
            triples = [single_env_inputs(e, env) for e, env in zip(self.singles, self.envs)]
            self._expert_action = np.stack([action for action, _, _ in triples])
            self._gate = np.array([gate for _, _, gate in triples])
            return np.concatenate([obs, np.stack([inputs for _, inputs, _ in triples])], axis=1)
        state = getattr(self.native, self.batch.steers_by)
        self._expert_action = np.asarray(self.batch.act(state), dtype=np.float64)
        self._gate = residual_gate(self.batch)
        inputs = expert_inputs(self._expert_action, self.batch.reference(state), self.native.joints, self.servo,
                               self.native.params.step_size)
        return np.concatenate([obs, inputs], axis=1)

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self._reset_experts(range(self.num_envs))
        return self._with_expert(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(combine(self._expert_action, actions, self.scale, self._gate))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = np.flatnonzero(dones)
        for k in ended:
            if "terminal_observation" in infos[k]:  # (only a truncation's value bootstrap reads it)
                # The expert's action at the final state is gone with its task (the sub-env already holds the
                # next one): zeros keep the shape.
                infos[k]["terminal_observation"] = np.concatenate([infos[k]["terminal_observation"],
                                                                   np.zeros(self.extra, np.float32)])
        if len(ended):
            self._reset_experts(ended)  # the new episodes' tasks (SB3 auto-resets in the same step)
        return self._with_expert(obs), rewards, dones, infos


class ResidualWrapper(gym.Wrapper):
    """:class:`ResidualVecEnv` for one ``gymnasium`` env (under the policy features' wrapper, if any)."""

    def __init__(self, env: gym.Env, scale: float, expert: str = "paper_ik"):
        if not scale > 0.0:
            raise ValueError(f"residual scale = {scale} must be > 0")
        super().__init__(env)
        self.observation_space = residual_space(env.observation_space, extra_inputs(expert))
        self.scale = float(scale)
        self.expert = expert_tracker(expert)
        self._expert_action, self._gate = np.zeros(4), 1.0

    def _with_expert(self, obs: np.ndarray) -> np.ndarray:
        self._expert_action, inputs, self._gate = single_env_inputs(self.expert, self.env)
        return np.concatenate([obs, inputs])

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.expert.reset(self.env)
        return self._with_expert(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(combine(self._expert_action, action, self.scale,
                                                                         self._gate))
        return self._with_expert(obs), reward, terminated, truncated, info
