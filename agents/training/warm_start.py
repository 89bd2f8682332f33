"""The imitation warm start of a run: BC (and DAgger) of the actor, critic warm-up, log_std set and floored.

The loops are :mod:`agents.training.imitation`'s, run on the PPO policy before PPO starts (``bc``, ``dagger`` sections):
demonstrations of the expert, behaviour cloning, DAgger rounds in which the learner drives and the expert
labels, a critic fitted to the demonstrations' returns, and the log-std set to the clone's own error
(``bc.loss: mse``), floored at ``bc.log_std_floor`` so PPO still explores. The demonstrations update the very
VecNormalize statistics PPO trains with.
"""

from __future__ import annotations

import time

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecNormalize

from agents.training import imitation as im
from agents.training.config import Config
from agents.training.envs import make_imitation_env, policy_features

__all__ = ["pretrain"]


def pretrain(model: PPO, vecnorm: VecNormalize, cfg: Config, logger: Logger) -> dict:
    """Run the warm start of ``cfg`` on ``model``'s policy; returns its statistics (also logged at step 0).

    ``imitation/env_steps`` is the env steps it took (demonstrations and DAgger rollouts), counted on top of
    PPO's ``train.total_timesteps``; ``imitation/rollout_seconds`` the wall seconds of those rollouts (expert,
    learner and env stepping; the cloning excluded), ``bc/seconds`` of the whole warm start.
    """
    policy, rng = model.policy, np.random.default_rng(cfg.bc.seed)
    venv, features = make_imitation_env(cfg), policy_features(cfg)
    t0 = time.time()
    clik_options = {"null_gain": cfg.bc.clik_null_gain, "limit_weight": cfg.bc.clik_limit_weight}

    def shown(desc: str) -> str | None:  # the progress of a phase, or none
        return f"imitation: {desc}" if cfg.train.progress_bar else None

    rollout_s = time.time()
    demos = im.collect_demonstrations(venv, cfg.bc.n_episodes, seed=cfg.bc.seed, expert=cfg.bc.expert,
                                      clik_options=clik_options, features=features,
                                      progress=shown(f"{cfg.bc.expert} demonstrations"))
    rollout_s = time.time() - rollout_s
    im.update_normalizer(vecnorm, demos)
    norm = vecnorm.normalize_obs

    stats = {"bc/demo_transitions": len(demos), "bc/demo_success_rate": demos.successes / max(demos.episodes, 1)}
    stats["bc/loss_before"] = im.imitation_loss(policy, norm(demos.obs), demos.actions, cfg.bc.loss)
    history = im.behaviour_clone(policy, norm(demos.obs), demos.actions, epochs=cfg.bc.epochs,
                                 batch_size=cfg.bc.batch_size, learning_rate=cfg.bc.learning_rate, loss=cfg.bc.loss,
                                 rng=rng, progress=shown("cloning the demonstrations"))
    stats["bc/loss_after"] = history[-1] if history else stats["bc/loss_before"]
    data = demos
    if cfg.dagger.enabled:
        for i in range(cfg.dagger.iterations):
            beta = cfg.dagger.beta * (1.0 - i / max(cfg.dagger.iterations, 1))
            rounds = f"DAgger round {i + 1}/{cfg.dagger.iterations}"
            t_round = time.time()
            new = im.collect_dagger(venv, policy, norm, cfg.dagger.episodes_per_iteration,
                                    seed=cfg.bc.seed + 1000 * (i + 1), beta=beta, rng=rng, expert=cfg.bc.expert,
                                    clik_options=clik_options, features=features, progress=shown(rounds))
            rollout_s += time.time() - t_round
            stats[f"dagger/iter{i}_learner_success_rate"] = new.successes / max(new.episodes, 1)
            im.update_normalizer(vecnorm, new)
            data = im.Demonstrations.concat([data, new])
            history = im.behaviour_clone(policy, norm(data.obs), data.actions, epochs=cfg.dagger.epochs,
                                         batch_size=cfg.bc.batch_size, learning_rate=cfg.bc.learning_rate,
                                         loss=cfg.bc.loss, rng=rng, progress=shown(f"{rounds}, cloning"))
            stats[f"dagger/iter{i}_loss"] = history[-1]
        if cfg.dagger.final_epochs > 0:  # one longer fit on everything collected, after the last round
            history = im.behaviour_clone(policy, norm(data.obs), data.actions, epochs=cfg.dagger.final_epochs,
                                         batch_size=cfg.bc.batch_size, learning_rate=cfg.bc.learning_rate,
                                         loss=cfg.bc.loss, rng=rng, progress=shown("cloning all DAgger data"))
            stats["dagger/final_loss"] = history[-1]
        stats["dagger/transitions"] = len(data)
    if cfg.bc.value_epochs > 0:
        rewards = vecnorm.normalize_reward(demos.rewards).astype(np.float64)
        returns = im.monte_carlo_returns(rewards, demos.dones, cfg.ppo.gamma)
        vh = im.warmup_value(policy, norm(demos.obs), returns, epochs=cfg.bc.value_epochs,
                             batch_size=cfg.bc.batch_size, learning_rate=cfg.bc.value_learning_rate, rng=rng,
                             progress=shown("fitting the critic"))
        stats["bc/value_loss"] = vh[-1]
    if cfg.bc.loss == "mse":  # the mean was fitted, log_std was not: give it the clone's own error
        fitted = im.fit_log_std(policy, norm(data.obs), data.actions)
        stats["bc/log_std_fitted_mean"] = float(np.mean(fitted))
    stats["bc/log_std_min"] = im.clamp_log_std(policy, cfg.bc.log_std_floor)
    stats["imitation/env_steps"] = len(data)
    stats["imitation/rollout_seconds"] = rollout_s
    stats["bc/seconds"] = time.time() - t0
    venv.close()
    for k, v in stats.items():
        logger.record(k, v)
    logger.dump(0)
    return stats
