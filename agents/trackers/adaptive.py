"""``paper_ik_adaptive``: the servo-steered closed loop with its gravity sag estimated online, and the oracle.

``paper_ik_servo`` steers by where the joints will settle, the servo targets less the *design's* static sag
(:class:`~sph4_env.backends.mujoco.sag.GravitySag`). On a plant that departs from the design (heavier parts, a
payload, a slower servo) that sag is wrong and the tip leaves the line by the difference. This tracker measures
it instead: at every step each joint's servo error ``e_j = target_j − q_j`` (the commanded joints less the joints
read) is regressed, by recursive least squares, on

    x = [v_j(t), v_j(t − 1), φ(q)],        φ(q) = [1, cos q3, sin q3, q4 cos q3, q4 sin q3]

where ``v_j`` are the commanded joint velocities of the last two steps (the servo's lag: a critically damped servo
following a ramp trails it by about ``τ v``) and ``φ`` is the exact basis of this arm's gravity loads (the same one
``GravitySag`` fits: every plant of the arm, payload included, has its sag in it; only the coefficients change).
The estimate starts at the design (the sag coefficients ``GravitySag.coef``, the lag ``servo_lag``). Its prior
spread is shaped by how a plant of this arm departs from its design: a sag is a load over a servo gain, so parts
``m`` times heavier and servos ``s`` times slower scale the design's sag row ``c_j`` by ``m s²``, and a payload of
``p`` kg at the tip adds ``p s²`` times the sag of one kilogram there (``u_j``, fitted once from the design with a
payload). Per joint the prior covariance of the sag coefficients is therefore::

    Σ_j = σ_m² c_j c_jᵀ + σ_p² u_j u_jᵀ + (ε · |c_j|)² I

(``mass_spread`` σ_m, ``payload_spread`` σ_p kg, ``prior_scale`` ε for whatever else a plant does): the estimate
moves fast along the two directions the arm's physics allows and slowly elsewhere, so it settles within a few
steps where an isotropic prior needs most of an episode. The settled joints it steers by are
``target − ĉ_j · φ(q)``. A joint whose target stands on its stop is not updated (the stop carries the load), nor
is any in the first :data:`WARMUP` steps of an episode (the arm starts at rest on its targets, so it is still
sagging into its load: the model above holds once the servo has settled). The estimate restarts at every task (a
plant may change between episodes); within one, every step sharpens it.

``paper_ik_oracle`` is the same loop on the plant's *true* settled joints (``plant_settled_joints``: its own
``GravitySag``, fitted to its masses, payload and servo gains): what a tracker that knew the arm would do, the
per-plant limit of model-based tracking. On the design plant all three are ``paper_ik_servo``; on the analytic
backend all are ``paper_ik``.

Units: joints [rad, mm, rad, mm], velocities per second.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sph4_env.arm import REVOLUTE, short_way
from sph4_env.tasks import Task

from .base import Tracker
from .paper_ik import closed_loop_tracker
from .sag import SagModels

__all__ = ["AdaptiveTracker"]

#: Regressors per joint: two lag terms, then the five of the sag basis.
_N_LAG, _N_SAG = 2, 5
#: Steps of an episode before the first update (the servos settle into their load in about 4 τ).
WARMUP = 2


class AdaptiveTracker(Tracker):
    """The closed loop steered by an online estimate of the settled joints (see the module docstring).

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams` (its ``mujoco_options`` give the design).
        num_envs: N.
        forgetting: RLS forgetting factor in (0, 1] (1: every step of the episode counts alike).
        mass_spread: Prior standard deviation of the factor on the design's sag (parts' mass times the servos'
            slowness squared), >= 0.
        payload_spread: Prior standard deviation of the payload (times the slowness squared), kg, >= 0.
        prior_scale: Prior standard deviation of the sag coefficients in any other direction, relative to the
            design's (> 0).
        noise_mm: Assumed measurement noise of the servo error, mm (or mrad), > 0: the RLS's noise variance.
        clik_options, ``**options``: As :class:`~agents.trackers.paper_ik.PaperIKTracker`'s.
    """

    name = "paper_ik_adaptive"
    steers_by = "servo_readings"

    def __init__(self, params, num_envs: int = 1, *, forgetting: float = 1.0, mass_spread: float = 2.0,
                 payload_spread: float = 1.0, prior_scale: float = 0.1, noise_mm: float = 0.2,
                 clik_options: dict | None = None, **options):
        for name, value, ok, allowed in (("forgetting", forgetting, 0.0 < forgetting <= 1.0, "in (0, 1]"),
                                         ("mass_spread", mass_spread, mass_spread >= 0.0, ">= 0"),
                                         ("payload_spread", payload_spread, payload_spread >= 0.0, ">= 0 kg"),
                                         ("prior_scale", prior_scale, prior_scale > 0.0, "> 0"),
                                         ("noise_mm", noise_mm, noise_mm > 0.0, "> 0 mm")):
            if not ok:
                raise ValueError(f"{name} = {value!r} must be {allowed}")
        self.num_envs, self.arm, self.dt = int(num_envs), params.arm, params.control_period
        self.forgetting = float(forgetting)
        # The noise variance per joint: noise_mm in mm on the slides, in mrad on the revolute joints.
        self.noise2 = (float(noise_mm) * np.where(REVOLUTE, 1e-3, 1.0)) ** 2
        self.law = closed_loop_tracker(params, self.num_envs, clik_options, **options)
        self.dynamic = params.backend == "mujoco"
        n, k = self.num_envs, _N_LAG + _N_SAG
        self._prior = np.zeros((4, k))
        self._prior_cov = np.broadcast_to(np.eye(k), (4, k, k)).copy()
        if self.dynamic:
            models = SagModels(params)  # the design: what the tracker knows
            sag, per_kg = models.design_coef, models.per_kg_coef  # (4, 5) per basis function, internal units
            self._prior[:, _N_LAG:] = sag
            self._prior[:, 0] = models.servo_lag
            scale = np.maximum(np.abs(sag), 1e-3 * np.abs(sag).max(axis=1, keepdims=True) + 1e-12)
            self._prior_cov[:, :_N_LAG, :_N_LAG] = np.eye(_N_LAG) * models.servo_lag ** 2
            self._prior_cov[:, _N_LAG:, _N_LAG:] = (
                mass_spread ** 2 * np.einsum("ja,jb->jab", sag, sag)
                + payload_spread ** 2 * np.einsum("ja,jb->jab", per_kg, per_kg)
                + np.einsum("ja,ab->jab", (prior_scale * scale) ** 2, np.eye(_N_SAG)))
        self.theta = np.zeros((n, 4, k))
        self.cov = np.zeros((n, 4, k, k))
        self._targets = np.zeros((n, 4))
        self._velocity = np.zeros((n, 4, _N_LAG))  # the commanded velocities of the last _N_LAG steps, newest first
        self._age = np.zeros(n, dtype=np.intp)  # steps since the arm's task began
        self._lower, self._upper = self.arm.lower_array, self.arm.upper_array
        self._limited = np.asarray(self.arm.limited_mask)

    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        q0 = np.array([t.q_initial for t in tasks]).reshape(-1, 4)
        self.law.reset(idx, q0, np.array([t.q_goal for t in tasks]).reshape(-1, 4))
        self.theta[idx] = self._prior
        self.cov[idx] = self._prior_cov
        self._targets[idx] = q0
        self._velocity[idx] = 0.0
        self._age[idx] = 0

    @staticmethod
    def _basis(q: np.ndarray) -> np.ndarray:
        """(N, 5) sag basis of joints (N, 4)."""
        c, s, r = np.cos(q[:, 2]), np.sin(q[:, 2]), q[:, 3]
        return np.stack([np.ones_like(c), c, s, r * c, r * s], axis=1)

    def settled(self, targets: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The estimated settled joints (N, 4): the targets less the estimated sag at ``q``."""
        return targets - np.einsum("njk,nk->nj", self.theta[:, :, _N_LAG:], self._basis(q))

    def reference(self, readings: np.ndarray) -> np.ndarray:
        """The estimated settled joints (N, 4) of ``readings`` (N, 8), with the estimate as it stands."""
        readings = np.asarray(readings, dtype=np.float64)
        return self.settled(readings[:, :4], readings[:, 4:])

    def act(self, readings: np.ndarray) -> np.ndarray:
        return self.law.act(self.observe(readings))

    def observe(self, readings: np.ndarray) -> np.ndarray:
        """Take the step read now (``readings`` (N, 8): targets, joints) into the estimate and return the estimated
        settled joints (N, 4) it steers by: :meth:`act` without the step (a tracker that hands over to this one
        keeps it warm so)."""
        readings = np.asarray(readings, dtype=np.float64)
        if readings.shape != (self.num_envs, 8):
            raise ValueError(f"servo readings must have shape ({self.num_envs}, 8), got {readings.shape}")
        targets, q = readings[:, :4], readings[:, 4:]
        if self.dynamic:
            self._update(targets, q)
        return self.settled(targets, q)

    def _update(self, targets: np.ndarray, q: np.ndarray) -> None:
        """One RLS step per arm and joint on this step's servo error."""
        step = targets - self._targets
        step[:, 0] = short_way(step[:, 0])
        velocity = step / self.dt
        error = targets - q
        error[:, 0] = short_way(error[:, 0])
        history = np.concatenate([velocity[:, :, None], self._velocity[:, :, :-1]], axis=2)  # (N, 4, _N_LAG)
        x = np.concatenate([history, np.broadcast_to(self._basis(q)[:, None, :], (self.num_envs, 4, _N_SAG))], axis=2)
        at_stop = self._limited & ((targets <= self._lower + 1e-9) | (targets >= self._upper - 1e-9))
        px = np.einsum("njab,njb->nja", self.cov, x)
        gain = px / (self.noise2 + np.einsum("nja,nja->nj", x, px))[..., None]  # noise2 (4,) per joint
        innovation = error - np.einsum("nja,nja->nj", x, self.theta)
        update = ~at_stop & (self._age >= WARMUP)[:, None]
        self.theta += np.where(update[..., None], gain * innovation[..., None], 0.0)
        shrunk = (self.cov - np.einsum("nja,njb->njab", gain, px)) / self.forgetting
        self.cov = np.where(update[..., None, None], shrunk, self.cov)
        self._targets, self._velocity = targets.copy(), history
        self._age += 1
