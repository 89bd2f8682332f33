"""The servos' static gravity sag of a compiled model (:class:`GravitySag`): what a controller that knows the
design subtracts from the servo targets to know where the joints come to rest. Units: joints [rad, mm, rad, mm]."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ...arm import N_JOINTS, ArmSpec
from .params import FROM_SI, TO_SI

__all__ = ["GravitySag"]


class GravitySag:
    """The static gravity sag of every servo at a configuration: ``qfrc_bias(q, q̇ = 0) / kp``, internal units.

    At rest a servo holds its joint where ``kp (target − q) = gravity load``, so the joint settles
    ``load / kp`` below (or beside) its target: 1.45 mm on q2, configuration-dependent on q3 and q4. The loads
    of this arm are exactly ``C · [1, cos q3, sin q3, q4 cos q3, q4 sin q3]`` (q1 turns about the vertical and
    q2 slides along it, so neither changes them; every centre of mass sits at a fixed point of the elevation
    frame, the rod's shifted by q4). ``C`` is fitted once to MuJoCo's own ``qfrc_bias`` at 64 random configurations
    and checked at 32 more, so a model whose loads leave that basis fails here instead of compensating wrongly.
    It is the servo's sag: a joint resting on a mechanical stop has part of its load carried by the stop.

    Args:
        model: A model compiled by :func:`.build_model`.
        arm: Its arm (the joint ranges to fit over).

    Raises:
        RuntimeError: if the loads are not in the basis (fit error above 1e-9 of the largest load).
    """

    def __init__(self, model: mujoco.MjModel, arm: ArmSpec):
        data = mujoco.MjData(model)
        rng = np.random.default_rng(0)
        lo = np.where(arm.continuous, -math.pi, arm.lower)
        hi = np.where(arm.continuous, math.pi, arm.upper)

        def loads(q: np.ndarray) -> np.ndarray:  # joints (k, 4) [rad, mm] -> gravity loads (k, 4) [N m, N]
            out = np.empty_like(q)
            for k, qk in enumerate(q):
                data.qpos[:] = qk * TO_SI
                data.qvel[:] = 0.0
                mujoco.mj_forward(model, data)
                out[k] = data.qfrc_bias[:N_JOINTS]
            return out

        fit_q = rng.uniform(lo, hi, size=(64, N_JOINTS))
        probe_q = rng.uniform(lo, hi, size=(32, N_JOINTS))
        fit_loads = loads(fit_q)
        coef, *_ = np.linalg.lstsq(self.basis(fit_q.T).T, fit_loads, rcond=None)
        error = np.abs(self.basis(probe_q.T).T @ coef - loads(probe_q)).max()
        scale = max(np.abs(fit_loads).max(), 1e-12)
        if error > 1e-9 * scale:
            raise RuntimeError(f"the model's gravity loads leave the basis [1, cos q3, sin q3, q4 cos q3, q4 sin q3] "
                               f"by {error:.3g} (largest load {scale:.3g}): GravitySag cannot compensate this model")
        kp = model.actuator_gainprm[:N_JOINTS, 0]
        #: (4, 5): sag per basis function, internal units (rad, mm) per joint.
        self.coef = (coef / kp).T * FROM_SI[:, None]

    @staticmethod
    def basis(q: np.ndarray) -> np.ndarray:
        """The basis ``[1, cos q3, sin q3, q4 cos q3, q4 sin q3]`` (5, ...) of the loads at joints ``q`` (4, ...)
        [rad, mm, rad, mm] (the last two in mm). The sag is :attr:`coef` (4, 5) on it (what calling the instance gives); any sag
        model of this arm is such a matrix (``agents.trackers.sag``). A new array."""
        q = np.asarray(q, dtype=np.float64)
        c, s, r = np.cos(q[2]), np.sin(q[2]), q[3]
        return np.stack([np.ones_like(c), c, s, r * c, r * s])

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Sag (4, ...) [rad, mm, rad, mm] at joints ``q`` (4, ...): where the joint settles is target − sag."""
        return np.tensordot(self.coef, self.basis(q), axes=1)
