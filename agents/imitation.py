"""Imitation of an expert by an SB3 PPO policy: behaviour cloning, DAgger, value warm-up.

The ``imitation`` library cannot be installed beside gymnasium 1.x / SB3 2.9, so these are short loops on
the SB3 policy itself (``ActorCriticPolicy``).

Experts (:data:`EXPERTS`, the ``expert`` argument):

``"geometric"`` (default)
    The paper's method closed loop, :class:`~agents.geometric.ClosedLoopTracker`: its closed-form IK at every
    step to the farthest point of the segment one step can reach (exact on the line wherever an exact step
    exists). A function of the joints, the segment and the goal point — what the observation shows — so it
    labels any state DAgger visits consistently. Single env: :class:`ClosedLoopExpert`.
``"plan"``
    The paper's open-loop plan (the expert ``"geometric"`` named before the closed loop). Demonstrations: the plan of each sampled task followed point after point, as
    :class:`~agents.geometric.PlanFollower` does (other backends: as :class:`ExpertLabeler`). DAgger labels:
    :class:`ExpertLabeler` (:func:`expert_action`): the next plan point of :meth:`GeometricExpert.target`
    (never behind the episode's previous one) turned into a joint-velocity action,
    ``(target - q) / (joint_speeds * dt)`` with q1 the short way round, scaled down *uniformly* to [-1, 1]
    (per-joint clipping would bend the joint-space motion and the tip would leave the line) — the rule
    PlanFollower itself uses. Its labels depend on the plan's joint waypoints (q2 runs linearly from
    q2_initial to q2_goal, eq. 24), which the observation does not contain: a cloned policy can only
    average over them.
``"clik"``
    :class:`ClikExpert`: damped-least-squares CLIK with the *projection* reference of
    :mod:`agents.clik` (desired point = the tip's projection onto the segment, speed from the distance
    left). It is a time-invariant feedback law of the joints and the segment — all in the observation —
    so a policy can represent it exactly, and it labels any state DAgger visits consistently.

* **Demonstrations** (:func:`collect_demonstrations`): the expert drives the N sub-envs of a native vector env
  (:class:`BatchExpert`: the batched forms of the experts, :class:`~agents.clik.ClikBatch` and
  :class:`~agents.geometric.GeometricBatch`, equal to the single ones to round-off); the states are the env's
  observations (with the policy's extra inputs), the labels the expert's normalized actions in [-1, 1]^4.
  The first ``n_episodes`` episodes to *start* are kept, each stored whole, episode after episode: the
  transitions a single env would give, so the normalisation and the returns below read them as before.
* **DAgger** (:func:`collect_dagger`): the learner drives (with probability ``beta`` per sub-env and step the
  expert does), and the expert labels every visited state.
* **Normalisation** (:func:`update_normalizer`): PPO trains on VecNormalize-d observations and rewards, so the
  demonstrations update the very ``VecNormalize`` PPO will use (observation statistics from the
  demonstration states; return statistics from their discounted returns, as VecNormalize would) and are then
  normalised with it. The same statistics keep updating during PPO.
* **Behaviour cloning** (:func:`behaviour_clone`): minibatch Adam on the actor (its own optimizer, not PPO's);
  ``loss="nll"``: the negative log-likelihood of the expert action (``policy.evaluate_actions``), which also
  fits ``log_std``; ``loss="mse"``: squared error of the mean action, after which :func:`fit_log_std` sets
  ``log_std`` to the clone's own RMS error. Then :func:`clamp_log_std` keeps ``log_std >= log_std_floor`` so
  PPO still explores.
* **Value warm-up** (:func:`warmup_value`): the critic is fitted to the Monte-Carlo returns of the
  (normalised) demonstration rewards, so PPO's first advantages are not noise that tears the cloned actor down.

Units: actions normalized, rewards the env's; nothing here touches joint units except :func:`expert_action`
(internal: rad, mm).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium.vector import AutoresetMode

from agents.clik import ClikBatch, ClikConfig, controller_for_task
from agents.features import PolicyFeatures
from agents.geometric import GeometricBatch, GeometricExpert, closed_loop_tracker
from agents.progress import Progress

__all__ = ["EXPERTS", "BatchExpert", "ClikExpert", "ClosedLoopExpert", "Demonstrations", "ExpertLabeler", "behaviour_clone", "clamp_log_std",
           "collect_dagger", "collect_demonstrations", "expert_action", "fit_log_std", "imitation_loss", "make_labeler",
           "monte_carlo_returns", "update_normalizer", "warmup_value"]

#: The experts imitation can learn from (see the module docstring).
EXPERTS: tuple[str, ...] = ("geometric", "clik", "plan")


@dataclass
class Demonstrations:
    """Transitions, in order, episode after episode (raw, unnormalised observations).

    Attributes:
        obs: (N, obs_dim) float32 observations before each step.
        actions: (N, 4) float32 expert labels in [-1, 1].
        rewards: (N,) float64 env rewards of the step taken.
        dones: (N,) bool, the episode ended with this step (terminated or truncated).
        terminated: (N,) bool, the episode terminated (success) with this step: no bootstrap after it.
        episodes: number of episodes; successes: how many of them terminated.
    """

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    terminated: np.ndarray
    episodes: int
    successes: int

    def __len__(self) -> int:
        return len(self.obs)

    @staticmethod
    def concat(parts: list[Demonstrations]) -> Demonstrations:
        return Demonstrations(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                                ("obs", "actions", "rewards", "dones", "terminated")),
                              episodes=sum(p.episodes for p in parts), successes=sum(p.successes for p in parts))


def expert_action(expert: GeometricExpert, q: np.ndarray, step_size: np.ndarray, *, floor: int = 1) -> tuple[np.ndarray, int]:
    """Normalized action (4,) towards the expert's next plan point from joints ``q`` (4,), internal units.

    The target is plan point ``max(floor, expert.target_index(q))``, moved on while the arm already stands on
    it; the action is ``(target - q) / step_size`` with q1 wrapped to (-pi, pi], scaled uniformly so the
    largest |component| is at most 1. ``step_size`` = joint_speeds * control_period (rad, mm).

    Returns ``(action, index)``; pass ``index`` back as ``floor`` on the next step of the same episode
    (:class:`ExpertLabeler` does): the progress-based index alone can fall back by one where the joint-space
    move towards a point bends the tip back along the line, and then chatters between two points forever.
    """
    q = np.asarray(q, dtype=np.float64)
    plan_q, n = expert.plan.q, expert.plan.n_div
    index = max(int(floor), int(expert.target_index(q)))
    delta = expert.spec.joint_difference(plan_q[index], q)
    while index < n and np.all(np.abs(delta / step_size) <= 1e-9):  # standing on it: the next one
        index += 1
        delta = expert.spec.joint_difference(plan_q[index], q)
    action = delta / step_size
    peak = float(np.max(np.abs(action)))
    return (action / peak if peak > 1.0 else action), index


class ExpertLabeler:
    """The geometric expert as a policy for any state of one episode (DAgger labels; MuJoCo's expert).

    ``reset(env)`` plans the env's current task; ``act(q)`` is :func:`expert_action` with the episode's
    index kept, so the target never moves back along the plan.
    """

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        self.expert = GeometricExpert(u.task.q_initial, u.task.q_goal, u.task_distribution.n_div, spec=u.arm)
        self.step_size = np.asarray(u.joint_speeds, dtype=np.float64) * u.control_period
        self.index = 1

    def act(self, q: np.ndarray) -> np.ndarray:
        action, self.index = expert_action(self.expert, q, self.step_size, floor=self.index)
        return action


class ClikExpert:
    """The CLIK expert for any state of one episode: DLS with the projection reference (:mod:`agents.clik`).

    ``reset(env)`` sets up the env's current segment with the env's control period and joint speeds;
    ``act(q)`` returns the normalized action in [-1, 1]^4 for joints ``q`` (4,), internal units.
    ``options``: further :class:`~agents.clik.ClikConfig` fields (e.g. ``null_gain``, ``limit_weight``).
    """

    def __init__(self, options: dict | None = None):
        self.options = dict(options or {})
        ClikConfig(method="dls", reference="projection", **self.options)  # validates the options now

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        self.controller = controller_for_task(u.params, u.task.q_initial, u.task.q_goal, method="dls",
                                              reference="projection", **self.options)

    def act(self, q: np.ndarray) -> np.ndarray:
        return self.controller.act_normalized(q)


class ClosedLoopExpert:
    """The closed-loop geometric expert for any state of one episode (:class:`~agents.geometric.ClosedLoopTracker`
    on one arm). ``options``: further :class:`~agents.clik.ClikConfig` fields of its CLIK fallback."""

    def __init__(self, options: dict | None = None):
        self.options = dict(options or {})
        ClikConfig(method="dls", reference="projection", **self.options)  # validates the options now

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        self.tracker = closed_loop_tracker(u.params, 1, self.options)
        self.tracker.reset([0], u.task.q_initial, u.task.q_goal)

    def act(self, q: np.ndarray) -> np.ndarray:
        return self.tracker.act(np.asarray(q, dtype=np.float64)[None, :])[0]


def make_labeler(expert: str, clik_options: dict | None = None) -> ExpertLabeler | ClikExpert | ClosedLoopExpert:
    """The expert that labels arbitrary states of one env (DAgger): ``"geometric"`` (:class:`ClosedLoopExpert`),
    ``"clik"`` (:class:`ClikExpert`) or ``"plan"`` (:class:`ExpertLabeler`); ``clik_options``: the CLIK law's
    further options (the fallback's, for ``"geometric"``)."""
    if expert not in EXPERTS:
        raise ValueError(f"expert = {expert!r} is not one of {list(EXPERTS)}")
    if expert == "plan":
        return ExpertLabeler()
    return ClikExpert(clik_options) if expert == "clik" else ClosedLoopExpert(clik_options)


class BatchExpert:
    """An expert for every sub-env of a native vector env at once (the batched forms of the experts above).

    ``"clik"``: :class:`~agents.clik.ClikBatch` (the law of :class:`ClikExpert`). ``"geometric"``:
    :class:`~agents.geometric.ClosedLoopTracker` (its fallback the CLIK law with ``clik_options``). ``"plan"``:
    :class:`~agents.geometric.GeometricBatch`, following each task's plan point after point with
    ``follow_plan`` (the demonstrations on the analytic backend, as :class:`~agents.geometric.PlanFollower`), else labelling by
    progress (:class:`ExpertLabeler`: DAgger labels, and demonstrations under dynamics).

    Args:
        expert: One of :data:`EXPERTS`.
        venv: The :class:`~sph4_env.vector_env.Sph4StraightPathVectorEnv` it labels (its parameters and size).
        clik_options: Further :class:`~agents.clik.ClikConfig` fields of the CLIK expert.
        follow_plan: See above (``"plan"`` only).
    """

    def __init__(self, expert: str, venv, clik_options: dict | None = None, *, follow_plan: bool = False):
        if expert not in EXPERTS:
            raise ValueError(f"expert = {expert!r} is not one of {list(EXPERTS)}")
        p, n = venv.params, venv.num_envs
        self.expert, self.follow_plan = expert, follow_plan and expert == "plan"
        if expert == "clik":
            config = ClikConfig(method="dls", reference="projection", dt=p.control_period,
                                max_joint_speed=p.joint_speeds, **dict(clik_options or {}))
            self._law = ClikBatch(config, n, p.arm)
        elif expert == "geometric":
            self._law = closed_loop_tracker(p, n, clik_options)
        else:
            self._law = GeometricBatch(n, p.task_distribution.n_div, p.step_size, follow_plan=self.follow_plan,
                                       spec=p.arm)

    def reset(self, venv, idx: Sequence[int]) -> None:
        """Take up the current tasks of sub-envs ``idx`` of ``venv``."""
        tasks = [venv.task(int(k)) for k in idx]
        q0 = np.array([t.q_initial for t in tasks]).reshape(-1, 4)
        q1 = np.array([t.q_goal for t in tasks]).reshape(-1, 4)
        if self.follow_plan:
            self._law.reset(idx, q0, q1, np.array([t.plan.q for t in tasks]))
        else:
            self._law.reset(idx, q0, q1)

    def act(self, q: np.ndarray) -> np.ndarray:
        """Labels (N, 4) in [-1, 1] for the joints ``q`` (N, 4)."""
        return self._law.act_normalized(q) if self.expert == "clik" else self._law.act(q)

    def get_state(self) -> dict:
        """The law's per-env state (copies), for a checkpoint: every numpy array of the law and of the
        ``agents`` objects it holds (its fallback), which is all that its :meth:`reset` and ``act`` change.
        Not a deepcopy or a pickle of the law: it holds the singular catalogue's generated functions, which
        neither copies."""
        return _array_state(self._law)

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` (the law must be of the same expert and size)."""
        _set_array_state(self._law, state)


def _array_state(obj: Any) -> dict:
    out: dict[str, Any] = {}
    for name, value in vars(obj).items():
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
        elif type(value).__module__.startswith("agents.") and hasattr(value, "__dict__"):
            out[name] = _array_state(value)
    return out


def _set_array_state(obj: Any, state: dict) -> None:
    for name, value in state.items():
        if isinstance(value, dict):
            _set_array_state(getattr(obj, name), value)
        else:
            setattr(obj, name, value.copy())


def _rollout(venv, expert: BatchExpert, n_episodes: int, seed: int, features: PolicyFeatures | None,
             choose: Callable[[np.ndarray, np.ndarray], np.ndarray], progress: str | None) -> Demonstrations:
    """Step all sub-envs until the first ``n_episodes`` episodes to *start* have ended; ``choose(policy input
    (N, D), labels (N, 4))`` gives the executed actions.

    Episodes are taken in the order they start (step, then sub-env), not the order they end, so short
    episodes are not favoured: the sample is the task distribution's, as one env stepping ``n_episodes``
    episodes would draw it. Each episode is stored contiguously, episode after episode. ``progress``: a
    description to show progress under (:class:`~agents.progress.Progress`), or None.
    """
    if venv.autoreset_mode != AutoresetMode.SAME_STEP:
        raise ValueError("imitation needs a vector env with autoreset_mode SAME_STEP (the next obs is the new task's)")
    n = venv.num_envs
    obs, _ = venv.reset(seed=seed)
    expert.reset(venv, range(n))
    columns: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "actions", "rewards", "dones", "terminated")}
    # The kept episodes as [start step, sub-env, end step]; open[k]: the one running in sub-env k, if kept.
    chosen: list[list[int]] = [[0, k, -1] for k in range(min(n, n_episodes))]
    open_: dict[int, list[int]] = {k: episode for k, episode in enumerate(chosen)}
    step = 0
    shown = Progress(progress or "", n_episodes, "episodes", enabled=progress is not None)
    while open_:
        x = features(obs) if features is not None and features.enabled else obs
        labels = expert.act(venv.q)
        obs, reward, terminated, truncated, _ = venv.step(choose(x, labels))
        done = terminated | truncated
        for key, value in (("obs", x), ("actions", labels), ("rewards", reward), ("dones", done),
                           ("terminated", terminated)):
            columns[key].append(np.asarray(value))
        for k in np.flatnonzero(done).tolist():
            if k in open_:
                open_.pop(k)[2] = step
                shown.update(1)
            if len(chosen) < n_episodes:  # the episode starting now in sub-env k is kept
                chosen.append([step + 1, k, -1])
                open_[k] = chosen[-1]
        if done.any():
            expert.reset(venv, np.flatnonzero(done))
        step += 1
    shown.close()
    data = {k: np.stack(v) for k, v in columns.items()}  # (T, N, ...); chosen is in start order already

    def take(key: str, dtype) -> np.ndarray:
        return np.concatenate([data[key][s:e + 1, k] for s, k, e in chosen]).astype(dtype)

    return Demonstrations(take("obs", np.float32), take("actions", np.float32), take("rewards", np.float64),
                          take("dones", bool), take("terminated", bool), episodes=len(chosen),
                          successes=int(sum(data["terminated"][e, k] for _, k, e in chosen)))


def collect_demonstrations(venv, n_episodes: int, seed: int, expert: str = "geometric",
                           clik_options: dict | None = None, features: PolicyFeatures | None = None,
                           progress: str | None = None) -> Demonstrations:
    """The expert drives the sub-envs of ``venv`` (seeded once with ``seed``) for ``n_episodes`` episodes.

    ``expert="geometric"``: the closed-loop tracker. ``expert="plan"``: the plan followed point after point on
    the analytic backend, labelled by progress on others (servos never stand exactly on a point).
    ``expert="clik"``: :class:`ClikExpert`'s law with ``clik_options``. ``features``: the policy's extra inputs, appended to the stored observations.
    """
    batch = BatchExpert(expert, venv, clik_options, follow_plan=venv.backend == "analytic")
    return _rollout(venv, batch, n_episodes, seed, features, choose=lambda x, labels: labels, progress=progress)


def collect_dagger(venv, policy, normalize: Callable[[np.ndarray], np.ndarray], n_episodes: int, seed: int,
                   beta: float = 0.0, rng: np.random.Generator | None = None, expert: str = "geometric",
                   clik_options: dict | None = None, features: PolicyFeatures | None = None,
                   progress: str | None = None) -> Demonstrations:
    """The learner drives (deterministic mean action) the sub-envs of ``venv``; the expert labels every state.

    With probability ``beta`` per sub-env and step the expert's action is executed instead (the DAgger
    mixture). ``normalize`` maps the policy's raw inputs to its normalised ones (the VecNormalize statistics).
    """
    rng = rng if rng is not None else np.random.default_rng(seed)
    batch = BatchExpert(expert, venv, clik_options)

    def choose(x: np.ndarray, labels: np.ndarray) -> np.ndarray:
        with th.inference_mode():
            actions, _ = policy.predict(normalize(x), deterministic=True)
        if beta > 0.0:
            actions = np.where((rng.random(len(labels)) < beta)[:, None], labels, actions)
        return actions

    return _rollout(venv, batch, n_episodes, seed, features, choose=choose, progress=progress)


# ============================================================================= normalisation
def update_normalizer(vecnorm, demos: Demonstrations) -> None:
    """Update ``vecnorm``'s statistics from demonstrations, as VecNormalize would while stepping them.

    Observations update ``obs_rms``; the running discounted return (``gamma`` of the VecNormalize, reset at
    episode ends) updates ``ret_rms``.
    """
    if vecnorm.norm_obs:
        vecnorm.obs_rms.update(demos.obs.astype(np.float64))
    if vecnorm.norm_reward:
        returns = np.empty(len(demos))
        running = 0.0
        for k in range(len(demos)):
            running = running * vecnorm.gamma + demos.rewards[k]
            returns[k] = running
            if demos.dones[k]:
                running = 0.0
        vecnorm.ret_rms.update(returns)


def monte_carlo_returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted return-to-go per transition, restarting at episode ends (no bootstrap after truncation)."""
    out = np.empty(len(rewards))
    running = 0.0
    for k in range(len(rewards) - 1, -1, -1):
        if dones[k]:
            running = 0.0
        running = rewards[k] + gamma * running
        out[k] = running
    return out


# ============================================================================= training loops
def _actor_parameters(policy) -> list[th.nn.Parameter]:
    """Every parameter except the critic's (``mlp_extractor.value_net``, ``value_net``)."""
    return [p for n, p in policy.named_parameters() if "value_net" not in n]


def _critic_parameters(policy) -> list[th.nn.Parameter]:
    return [p for n, p in policy.named_parameters() if "value_net" in n]


def _bc_loss(policy, obs: th.Tensor, actions: th.Tensor, loss: str) -> th.Tensor:
    if loss == "nll":
        _, log_prob, _ = policy.evaluate_actions(obs, actions)
        return -log_prob.mean()
    # The mean action alone (the Gaussian's mean is action_net's output): building the distribution object
    # for it would cost a third of a small minibatch's step.
    features = policy.extract_features(obs, policy.pi_features_extractor)
    mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
    return th.mean(th.sum((mean - actions) ** 2, dim=-1))


def imitation_loss(policy, obs: np.ndarray, actions: np.ndarray, loss: str = "mse") -> float:
    """The BC loss (``"nll"`` or ``"mse"``) of ``policy`` on normalised observations and labels, no gradient."""
    with th.no_grad():
        o = th.as_tensor(obs, dtype=th.float32, device=policy.device)
        a = th.as_tensor(actions, dtype=th.float32, device=policy.device)
        return float(_bc_loss(policy, o, a, loss))


def _minibatch_fit(policy, parameters, batch_loss, n: int, *, epochs: int, batch_size: int, learning_rate: float,
                   rng: np.random.Generator, progress: str | None = None) -> list[float]:
    """Adam over shuffled minibatches of ``n`` samples; ``batch_loss(idx)`` -> scalar tensor. Mean loss per epoch.

    ``progress``: a description to show the samples fitted under (:class:`~agents.progress.Progress`), or None.
    """
    policy.set_training_mode(True)
    optimizer = th.optim.Adam(parameters, lr=learning_rate, fused=policy.device.type == "cpu")  # one kernel per step
    history = []
    shown = Progress(progress or "", epochs * n, "samples", enabled=progress is not None)
    for _ in range(epochs):
        order = rng.permutation(n)
        total = 0.0
        for start in range(0, n, batch_size):
            idx = th.as_tensor(order[start:start + batch_size], device=policy.device)
            value = batch_loss(idx)
            optimizer.zero_grad()
            value.backward()
            optimizer.step()
            total += float(value.detach()) * len(idx)
            shown.update(len(idx))
        history.append(total / n)
    shown.close()
    policy.set_training_mode(False)
    return history


def behaviour_clone(policy, obs: np.ndarray, actions: np.ndarray, *, epochs: int, batch_size: int,
                    learning_rate: float, loss: str = "nll", rng: np.random.Generator,
                    progress: str | None = None) -> list[float]:
    """Fit the actor to (normalised obs, expert action) pairs; returns the mean loss of each epoch."""
    if loss not in ("nll", "mse"):
        raise ValueError(f"loss = {loss!r} must be 'nll' or 'mse'")
    o = th.as_tensor(obs, dtype=th.float32, device=policy.device)
    a = th.as_tensor(actions, dtype=th.float32, device=policy.device)
    return _minibatch_fit(policy, _actor_parameters(policy), lambda idx: _bc_loss(policy, o[idx], a[idx], loss),
                          len(o), epochs=epochs, batch_size=batch_size, learning_rate=learning_rate, rng=rng,
                          progress=progress)


def warmup_value(policy, obs: np.ndarray, returns: np.ndarray, *, epochs: int, batch_size: int,
                 learning_rate: float, rng: np.random.Generator, progress: str | None = None) -> list[float]:
    """Fit the critic to Monte-Carlo returns (MSE); returns the mean loss of each epoch."""
    o = th.as_tensor(obs, dtype=th.float32, device=policy.device)
    g = th.as_tensor(returns, dtype=th.float32, device=policy.device)
    return _minibatch_fit(policy, _critic_parameters(policy),
                          lambda idx: th.mean((policy.predict_values(o[idx]).flatten() - g[idx]) ** 2),
                          len(o), epochs=epochs, batch_size=batch_size, learning_rate=learning_rate, rng=rng,
                          progress=progress)


def fit_log_std(policy, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Set ``log_std`` to the log of the mean action's RMS error per action dimension on the data (in place).

    That is the maximum-likelihood std for the fitted mean — what ``loss="nll"`` learns along with it. After
    ``loss="mse"``, which leaves ``log_std`` at its initial value (``policy.log_std_init``, std 0.6 by default),
    PPO would otherwise start by exploring with noise several times the clone's own error and undo the clone.
    Returns the new ``log_std`` (4,).
    """
    with th.no_grad():
        o = th.as_tensor(obs, dtype=th.float32, device=policy.device)
        a = th.as_tensor(actions, dtype=th.float32, device=policy.device)
        mean = th.cat([policy.get_distribution(o[i:i + 65536]).distribution.mean for i in range(0, len(o), 65536)])
        rms = th.sqrt(th.mean((mean - a) ** 2, dim=0)).clamp_min(1e-6)
        policy.log_std.copy_(th.log(rms))
    return policy.log_std.detach().cpu().numpy().copy()


def clamp_log_std(policy, floor: float) -> float:
    """Raise every ``log_std`` entry below ``floor`` to it (in place); returns the smallest entry after."""
    with th.no_grad():
        policy.log_std.clamp_(min=floor)
    return float(policy.log_std.detach().min())
