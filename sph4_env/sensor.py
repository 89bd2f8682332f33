"""Joint encoders: what a controller reads of the joints, with noise and a delay, for N arms at once.

A real arm's encoders are neither exact nor instantaneous. :class:`Encoders` turns the simulated joints into the
reading the env reports (its observation, its ``joints`` and the settled joints derived from them): Gaussian noise
of a standard deviation per joint and sub-env, and for the sub-envs with a one-step delay the joints of the step
before. The reward, the success test and the metrics keep reading the true state. The noise comes from the env's
own RNG, so a seed still fixes an episode. Units: joints [rad, mm, rad, mm], rows (4, N).
"""

from __future__ import annotations

import numpy as np

from .arm import ArmSpec

__all__ = ["Encoders"]


class Encoders:
    """The encoders of N arms.

    Args:
        arm: The arm (q1 is wrapped into its range after the noise).
        noise: Standard deviation per joint and arm (4, N) [rad, mm, rad, mm].
        delay: Per arm, 1 if its reading is the previous step's joints, else 0 (N,).
    """

    def __init__(self, arm: ArmSpec, noise: np.ndarray, delay: np.ndarray):
        self.arm = arm
        self.noise = np.array(noise, dtype=np.float64)
        self.delay = np.array(delay, dtype=bool)
        self._previous = np.zeros_like(self.noise)
        self.reading = np.zeros_like(self.noise)

    @classmethod
    def of(cls, arm: ArmSpec, noise: np.ndarray, delay: np.ndarray, *, may_change: bool = False) -> Encoders | None:
        """The encoders of N arms with noise (4, N) and delay (N,) as a backend reports them
        (``Backend.encoder_noise`` / ``BatchBackend.encoders()``), or ``None`` where every reading is exact and
        stays so (``may_change``: a sub-env may move to an inexact plant of a pool later)."""
        encoders = cls(arm, noise, delay)
        return encoders if encoders.active or may_change else None

    @property
    def active(self) -> bool:
        """Whether the reading can differ from the joints (noise or delay anywhere)."""
        return bool(np.any(self.noise > 0) or self.delay.any())

    def configure(self, idx: np.ndarray, noise: np.ndarray, delay: np.ndarray) -> None:
        """Arms ``idx`` (k,) get other encoders: noise (4, k), delay (k,) (a plant drawn for a new episode)."""
        self.noise[:, idx], self.delay[idx] = noise, delay

    def start(self, idx: np.ndarray, q: np.ndarray) -> None:
        """Arms ``idx`` (k,) begin an episode at rest at ``q`` (4, k): a delayed reading shows it at first."""
        self._previous[:, idx] = q

    def read(self, q: np.ndarray, rng: np.random.Generator, idx: np.ndarray | None = None) -> np.ndarray:
        """Read the joints ``q`` (4, N) now: every arm, or only the arms ``idx`` (the others keep their last
        reading and history: in a step that restarts some sub-envs, only those are read again). Returns the whole
        reading (4, N), also kept in :attr:`reading`."""
        rows = slice(None) if idx is None else np.asarray(idx, dtype=np.intp)
        new = np.where(self.delay[rows], self._previous[:, rows], q[:, rows])
        self._previous[:, rows] = q[:, rows]
        noise = self.noise[:, rows]
        if np.any(noise > 0):
            new = new + noise * rng.standard_normal(new.shape)
        self.reading[:, rows] = self.arm.wrap_rows(new)
        return self.reading

    def get_state(self) -> dict:
        return {"previous": self._previous.copy(), "reading": self.reading.copy(), "noise": self.noise.copy(),
                "delay": self.delay.copy()}

    def set_state(self, state: dict) -> None:
        self._previous, self.reading = state["previous"].copy(), state["reading"].copy()
        self.noise, self.delay = state["noise"].copy(), state["delay"].copy()
