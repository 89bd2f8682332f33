"""The learning algorithms a run can use, by name: PPO (on-policy) and SAC, TD3, TQC (off-policy, replay buffer).

``train.algo`` in a run's config names one; the training library builds it and the evaluation loads a saved
model with the class its run config names (:func:`algorithm_of_run`). TQC comes from sb3-contrib, the ``tqc``
extra (``pip install "sph4-env[tqc]"``); the others are stable-baselines3's own.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["ALGORITHMS", "OFF_POLICY", "algorithm_class", "algorithm_of_run"]

ALGORITHMS = ("ppo", "sac", "td3", "tqc")
OFF_POLICY = frozenset({"sac", "td3", "tqc"})


def algorithm_class(name: str):
    """The SB3 class of ``name`` (one of :data:`ALGORITHMS`).

    Raises:
        ValueError: an unknown name (the message lists the known ones).
        ImportError: ``tqc`` without sb3-contrib (the message names the extra).
    """
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHMS)}")
    if name == "tqc":
        try:
            from sb3_contrib import TQC
        except ImportError as exc:
            raise ImportError('TQC needs sb3-contrib: pip install "sph4-env[tqc]"', name="sb3_contrib") from exc
        return TQC
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[name]


def algorithm_of_run(run_config: Mapping | None) -> str:
    """The algorithm a run's config (``config.yaml`` as a mapping) names; ``ppo`` for runs from before the key."""
    return str(((run_config or {}).get("train") or {}).get("algo") or "ppo")
