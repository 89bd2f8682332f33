"""Imitation of an expert by an SB3 PPO policy: behaviour cloning, DAgger, value warm-up.

The ``imitation`` library cannot be installed beside gymnasium 1.x / SB3 2.9, so these are short loops on
the SB3 policy itself (``ActorCriticPolicy``).

Experts (:data:`EXPERTS`, the ``expert`` argument; each a :class:`~agents.trackers.Tracker`, :func:`expert_tracker`):

``"geometric"`` (default)
    The paper's method closed loop, ``paper_ik`` (:class:`~agents.trackers.paper_ik.ClosedLoopTracker`): its
    closed-form IK at every step to the farthest point of the segment one step can reach (exact on the line
    wherever an exact step exists). A function of the joints, the segment and the goal point — what the
    observation shows — so it labels any state DAgger visits consistently.
``"plan"``
    The paper's open-loop plan (the expert ``"geometric"`` named before the closed loop;
    :mod:`agents.trackers.plan`). Demonstrations: the plan of each sampled task followed point after point on the
    analytic backend, targeted by progress on others. DAgger labels: the next plan point beyond the tip's
    progress (never behind the episode's previous one) turned into a joint-velocity action,
    ``(target - q) / (joint_speeds * dt)`` with q1 the short way round, scaled down *uniformly* to [-1, 1]
    (per-joint clipping would bend the joint-space motion and the tip would leave the line). Its labels depend
    on the plan's joint waypoints (q2 runs linearly from q2_initial to q2_goal, eq. 24), which the observation
    does not contain: a cloned policy can only average over them.
``"clik"``
    Damped-least-squares CLIK with the *projection* reference of :mod:`agents.trackers.clik` (desired point =
    the tip's projection onto the segment, speed from the distance left). It is a time-invariant feedback law
    of the joints and the segment — all in the observation — so a policy can represent it exactly, and it
    labels any state DAgger visits consistently.

* **Demonstrations** (:func:`collect_demonstrations`): the expert drives the N sub-envs of a native vector env
  (one batched tracker for all of them); the states are the env's observations (with the policy's extra
  inputs), the labels the expert's normalized actions in [-1, 1]^4. The first ``n_episodes`` episodes to
  *start* are kept, each stored whole, episode after episode: the transitions a single env would give, so the
  normalisation and the returns below read them as before.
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

Units: actions normalized, rewards the env's; nothing here touches joint units.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch as th
from gymnasium.vector import AutoresetMode

from agents.policy.features import PolicyFeatures
from agents.support.progress import Progress
from agents.trackers import Tracker, make_tracker
from agents.trackers.factory import IMITATION_EXPERTS

__all__ = ["EXPERTS", "Demonstrations", "behaviour_clone", "clamp_log_std", "collect_dagger", "collect_demonstrations",
           "expert_tracker", "fit_log_std", "imitation_loss", "monte_carlo_returns", "update_normalizer", "warmup_value"]

#: The experts imitation can learn from (see the module docstring; defined with the trackers, where a command's
#: parser reads them without torch: :data:`agents.trackers.factory.IMITATION_EXPERTS`).
EXPERTS: tuple[str, ...] = IMITATION_EXPERTS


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


def expert_tracker(expert: str, params, num_envs: int, clik_options: dict | None = None, *,
                   follow_plan: bool = False) -> Tracker:
    """The tracker behind the imitation expert ``expert`` (one of :data:`EXPERTS`) for N sub-envs of ``params``.

    ``"geometric"``: ``paper_ik`` (its CLIK fallback with ``clik_options``); ``"clik"``: CLIK with the projection
    reference and ``clik_options``; ``"plan"``: the plan tracker, following each task's plan point after point
    with ``follow_plan`` (the demonstrations on the analytic backend), else targeting by progress (DAgger labels,
    and demonstrations under dynamics).

    Raises:
        ValueError: an unknown expert, or a CLIK option outside its range.
    """
    if expert not in EXPERTS:
        raise ValueError(f"expert = {expert!r} is not one of {list(EXPERTS)}")
    options = dict(clik_options or {})
    if expert == "geometric":
        return make_tracker("paper_ik", params, num_envs, clik_options=options)
    if expert == "clik":
        return make_tracker("clik", params, num_envs, reference="projection", **options)
    return make_tracker("geometric", params, num_envs, follow_plan=follow_plan)


def _rollout(venv, expert: Tracker, n_episodes: int, seed: int, features: PolicyFeatures | None,
             choose: Callable[[np.ndarray, np.ndarray], np.ndarray], progress: str | None) -> Demonstrations:
    """Step all sub-envs until the first ``n_episodes`` episodes to *start* have ended; ``choose(policy input
    (N, D), labels (N, 4))`` gives the executed actions.

    Episodes are taken in the order they start (step, then sub-env), not the order they end, so short
    episodes are not favoured: the sample is the task distribution's, as one env stepping ``n_episodes``
    episodes would draw it. Each episode is stored contiguously, episode after episode. ``progress``: a
    description to show progress under (:class:`~agents.support.progress.Progress`), or None.
    """
    if venv.autoreset_mode != AutoresetMode.SAME_STEP:
        raise ValueError("imitation needs a vector env with autoreset_mode SAME_STEP (the next obs is the new task's)")
    n = venv.num_envs
    obs, _ = venv.reset(seed=seed)
    expert.reset_from(venv, range(n))
    columns: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "actions", "rewards", "dones", "terminated")}
    # The kept episodes as [start step, sub-env, end step]; open[k]: the one running in sub-env k, if kept.
    chosen: list[list[int]] = [[0, k, -1] for k in range(min(n, n_episodes))]
    open_: dict[int, list[int]] = {k: episode for k, episode in enumerate(chosen)}
    step = 0
    shown = Progress(progress or "", n_episodes, "episodes", enabled=progress is not None)
    while open_:
        x = features(obs) if features is not None and features.enabled else obs
        labels = expert.act_on(venv)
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
            expert.reset_from(venv, np.flatnonzero(done))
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
    ``expert="clik"``: the CLIK law with the projection reference and ``clik_options``. ``features``: the policy's
    extra inputs, appended to the stored observations.
    """
    tracker = expert_tracker(expert, venv.params, venv.num_envs, clik_options, follow_plan=venv.backend == "analytic")
    return _rollout(venv, tracker, n_episodes, seed, features, choose=lambda x, labels: labels, progress=progress)


def collect_dagger(venv, policy, normalize: Callable[[np.ndarray], np.ndarray], n_episodes: int, seed: int,
                   beta: float = 0.0, rng: np.random.Generator | None = None, expert: str = "geometric",
                   clik_options: dict | None = None, features: PolicyFeatures | None = None,
                   progress: str | None = None) -> Demonstrations:
    """The learner drives (deterministic mean action) the sub-envs of ``venv``; the expert labels every state.

    With probability ``beta`` per sub-env and step the expert's action is executed instead (the DAgger
    mixture). ``normalize`` maps the policy's raw inputs to its normalised ones (the VecNormalize statistics).
    """
    rng = rng if rng is not None else np.random.default_rng(seed)
    tracker = expert_tracker(expert, venv.params, venv.num_envs, clik_options)

    def choose(x: np.ndarray, labels: np.ndarray) -> np.ndarray:
        with th.inference_mode():
            actions, _ = policy.predict(normalize(x), deterministic=True)
        if beta > 0.0:
            actions = np.where((rng.random(len(labels)) < beta)[:, None], labels, actions)
        return actions

    return _rollout(venv, tracker, n_episodes, seed, features, choose=choose, progress=progress)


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

    ``progress``: a description to show the samples fitted under (:class:`~agents.support.progress.Progress`), or None.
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
