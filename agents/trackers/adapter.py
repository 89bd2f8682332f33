"""One ``gymnasium`` env driven by a tracker: :class:`EnvTracker`, the evaluation's agent interface."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from sph4_env.params import EnvParams

from .base import Tracker
from .factory import make_tracker

__all__ = ["EnvTracker"]


class EnvTracker:
    """The tracker ``tracker`` (a name of :data:`~agents.trackers.TRACKERS`) driving one env.

    ``reset(env)`` hands a one-arm tracker the env's current task (building it for the env's parameters the first
    time, and again when they change), ``act(obs, env)`` returns its action (4,) for the env's joints, read as
    the tracker's :attr:`~agents.trackers.Tracker.steers_by` says (``obs`` is not read).

    Args:
        tracker: The tracker's name.
        name: The agent's name in reports (default: ``tracker``).
        **options: The tracker's options (:func:`~agents.trackers.make_tracker`), checked now.
    """

    def __init__(self, tracker: str, *, name: str | None = None, **options):
        self.tracker_name, self.name, self.options = tracker, name or tracker, dict(options)
        self._params = EnvParams()
        self.tracker: Tracker = make_tracker(tracker, self._params, 1, **self.options)  # a bad option fails now

    def reset(self, env: gym.Env) -> None:
        params = env.unwrapped.params
        if params != self._params:
            self._params, self.tracker = params, make_tracker(self.tracker_name, params, 1, **self.options)
        self.tracker.reset([0], [env.unwrapped.task])

    def joint_state(self, env: gym.Env) -> np.ndarray:
        """The env's joints (4,) as the tracker reads them."""
        return getattr(env.unwrapped, self.tracker.steers_by)

    def act(self, obs, env: gym.Env) -> np.ndarray:
        return self.tracker.act_on_env(env)

    def handed_over_now(self) -> bool | None:
        """Whether the tracker steers its arm by its fallback now (a tracker with a validity check:
        ``paper_ik_learned``'s ``handing``); None for one that has none."""
        handing = self.tracker.handing
        return None if handing is None else bool(handing[0])
