"""The trackers by name: :data:`TRACKERS` and :func:`make_tracker` (what each one is: :mod:`agents.trackers`), and the
names of imitation's experts (:data:`IMITATION_EXPERTS`) and of a residual policy's (:data:`RESIDUAL_EXPERTS`)."""

from __future__ import annotations

from .adaptive import AdaptiveTracker
from .base import Tracker
from .clik import ClikTracker
from .learned import LearnedAdaptiveTracker
from .mpc import MPCTracker
from .optimal import OptimalTracker
from .paper_ik import PaperIKTracker
from .plan import PlanTracker
from .safe import SafeTracker

__all__ = ["IMITATION_EXPERTS", "RESIDUAL_EXPERTS", "TRACKERS", "make_tracker"]

#: The trackers by name (see :mod:`agents.trackers`).
TRACKERS: tuple[str, ...] = ("geometric", "clik", "paper_ik", "paper_ik_servo", "paper_ik_adaptive", "paper_ik_learned",
                              "paper_ik_oracle", "paper_ik_mpc", "paper_ik_safe", "paper_ik_optimal")
#: The experts imitation learns from (:data:`agents.training.imitation.EXPERTS`, where each is described; ``bc.expert``
#: of the training config): ``geometric`` (the paper's IK closed loop, ``paper_ik``), ``clik`` (CLIK's projection
#: law) and ``plan`` (the paper's open-loop plan). Named here, beside the trackers they stand for, so that
#: ``sph4-train``'s parser offers them without importing torch.
IMITATION_EXPERTS: tuple[str, ...] = ("geometric", "clik", "plan")
#: The trackers a residual policy can sit on (:data:`agents.policy.residual.RESIDUAL_EXPERTS`, where each is
#: described; ``policy.residual`` of the training config). Named here for the same reason: the config checks them
#: without importing torch and stable-baselines3.
RESIDUAL_EXPERTS: tuple[str, ...] = ("paper_ik", "paper_ik_servo", "paper_ik_adaptive", "paper_ik_safe",
                                     "paper_ik_learned")


def make_tracker(name: str, params, num_envs: int = 1, **options) -> Tracker:
    """The tracker ``name`` (one of :data:`TRACKERS`) for envs of ``params`` (:class:`~sph4_env.params.EnvParams`)
    and ``num_envs`` arms; ``options``: its class's keyword arguments (checked there).

    Raises:
        ValueError: an unknown name, or an option outside its range (naming it).
        TypeError: an option the tracker does not take.
    """
    if name == "geometric":
        return PlanTracker(params, num_envs, **options)
    if name == "clik":
        return ClikTracker(params, num_envs, **options)
    if name in PaperIKTracker.STEERS_BY:
        return PaperIKTracker(params, num_envs, name=name, **options)
    if name == AdaptiveTracker.name:
        return AdaptiveTracker(params, num_envs, **options)
    if name == LearnedAdaptiveTracker.name:
        return LearnedAdaptiveTracker(params, num_envs, **options)
    if name == MPCTracker.name:
        return MPCTracker(params, num_envs, **options)
    if name == SafeTracker.name:
        return SafeTracker(params, num_envs, **options)
    if name == OptimalTracker.name:
        return OptimalTracker(params, num_envs, **options)
    raise ValueError(f"unknown tracker {name!r}; trackers are {list(TRACKERS)}")
