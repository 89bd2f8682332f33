"""The single env's MuJoCo backend (:class:`MujocoBackend`): one arm, velocity commands -> servo targets -> physics.

Its model is :func:`.build_model`'s; the controller's sag model is the design's :class:`.GravitySag`, the plant's
own one beside it for oracles. Units at the interface: joints [rad, mm, rad, mm], tip mm; SI inside MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from ...arm import DEFAULT_JOINT_SPEEDS, N_JOINTS, PAPER_ARM, ArmSpec
from .model import build_model
from .params import DEFAULT_CONTROL_PERIOD, DEFAULT_PARAMS, DEFAULT_TIMESTEP, FROM_SI, TIP_SITE, TO_SI, MujocoParams
from .render import MujocoRenderer
from .sag import GravitySag

__all__ = ["MujocoBackend"]


class MujocoBackend:
    """Dynamic simulation of the arm: velocity commands -> servo targets -> MuJoCo physics.

    Args:
        arm: The arm (internal units rad, mm).
        control_period: Seconds per :meth:`step` (one env step).
        joint_speeds: Full-action speeds [q1 rad/s, q2 mm/s, q3 rad/s, q4 mm/s].
        timestep: Physics step, s. ``frame_skip = round(control_period / timestep)`` physics steps make one
            :meth:`step`; ``control_period`` must be that multiple of ``timestep`` within 1e-9 s.
        params: Physical parameters (:class:`.MujocoParams`).

    Attributes:
        model, data: The ``mujoco.MjModel`` and ``mujoco.MjData`` (for rendering; read, do not keep views).
        frame_skip: Physics steps per :meth:`step`.

    Raises:
        ValueError: on a control period that is not a positive multiple of the timestep, and on the
            errors of :func:`.build_spec`.

    All state accessors return new arrays in internal units; the same :meth:`reset` and actions give
    bit-identical states (MuJoCo is deterministic on one thread).
    """

    name = "mujoco"

    def __init__(
        self,
        arm: ArmSpec = PAPER_ARM,
        control_period: float = DEFAULT_CONTROL_PERIOD,
        joint_speeds: Sequence[float] = DEFAULT_JOINT_SPEEDS,
        timestep: float = DEFAULT_TIMESTEP,
        *,
        params: MujocoParams = DEFAULT_PARAMS,
        payload_geom: bool = False,
    ):
        if not (math.isfinite(control_period) and control_period > 0):
            raise ValueError(f"control_period = {control_period!r} s must be finite and > 0")
        if not (math.isfinite(timestep) and timestep > 0):
            raise ValueError(f"timestep = {timestep!r} s must be finite and > 0")
        frame_skip = round(control_period / timestep)
        if frame_skip < 1 or abs(frame_skip * timestep - control_period) > 1e-9:
            raise ValueError(
                f"control_period = {control_period!r} s must be a whole multiple (>= 1) of timestep = {timestep!r} s "
                f"within 1e-9 s (nearest: {max(frame_skip, 1)} x {timestep!r} s = {max(frame_skip, 1) * timestep!r} s)"
            )
        self.arm = arm
        self.control_period = float(control_period)
        self.timestep = float(timestep)
        self.frame_skip = int(frame_skip)
        self.joint_speeds = np.array(joint_speeds, dtype=np.float64)
        self.params = params
        self.model = build_model(arm, timestep=timestep, joint_speeds=self.joint_speeds, params=params,
                                 payload_geom=payload_geom)
        self.data = mujoco.MjData(self.model)
        self._ctrl_scale = self.joint_speeds * TO_SI  # action -> ctrl (rad/s, m/s)
        self._ctrl_scale_list = self._ctrl_scale.tolist()
        self._from_si_list = FROM_SI.tolist()
        self._site = self.model.site(TIP_SITE).id
        self._lo = np.asarray(arm.lower)
        self._hi = np.asarray(arm.upper)
        self._limited = arm.limited_mask
        self._wrap = [i for i in range(N_JOINTS) if arm.continuous[i]]
        self._badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        #: The servos' static gravity sag (:class:`.GravitySag`) of the design (what a controller knows, not the
        #: plant: :meth:`.MujocoParams.design`).
        design = self.model if params.model_is_design else build_model(
            arm, timestep=timestep, joint_speeds=self.joint_speeds, params=params.design())
        self.gravity_sag = GravitySag(design, arm)
        #: The plant's own sag (an oracle's knowledge: :meth:`plant_settled_joints`).
        self.plant_sag = self.gravity_sag if params.model_is_design else GravitySag(self.model, arm)
        self.reset(np.clip(np.zeros(N_JOINTS), self._lo, self._hi))

    @classmethod
    def from_options(cls, arm: ArmSpec, control_period: float, joint_speeds: Sequence[float],
                     options: dict | None = None, *, payload_geom: bool = False) -> MujocoBackend:
        """The backend of an env's ``mujoco_options``: ``timestep`` (s) and fields of :class:`.MujocoParams`
        (``payload_geom``: as :func:`.build_spec`'s).

        Raises:
            ValueError: on an unknown option (listing the valid ones) and on the errors of the constructor.
        """
        options = dict(options or {})
        timestep = options.pop("timestep", DEFAULT_TIMESTEP)
        valid = ["timestep", *MujocoParams.__dataclass_fields__]
        unknown = sorted(set(options) - set(valid))
        if unknown:
            raise ValueError(f"unknown mujoco_options {unknown}; valid: {valid}")
        return cls(arm, control_period=control_period, joint_speeds=tuple(joint_speeds), timestep=float(timestep),
                   params=MujocoParams(**options), payload_geom=payload_geom)

    # ------------------------------------------------------------------ commands
    def reset(self, q) -> None:
        """Put the arm at rest at ``q`` (4,) [rad, mm, rad, mm], with the servo targets at ``q``.

        The MjData is reset first (time, warm starts), so a reset followed by the same actions reproduces a
        run bit for bit. q1 is taken as given (unwrapped); a limited joint must lie in its range (round-off
        up to ``arm.LIMIT_TOLERANCE`` is clipped to the limit).

        Raises:
            ValueError: if ``q`` is not 4 finite values or a limited joint is out of range (naming it).
        """
        q = self.arm.validate_joints(np.asarray(q, dtype=np.float64).reshape(-1), name="q")
        if q.shape != (N_JOINTS,):
            raise ValueError(f"q must have shape ({N_JOINTS},), got {q.shape}")
        q = np.where(self._limited, np.clip(q, self._lo, self._hi), q)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q * TO_SI
        d.act[:] = d.qpos
        mujoco.mj_forward(m, d)

    def step(self, action) -> None:
        """Advance one control period under the velocity command ``action`` (4,), fractions of ``joint_speeds``.

        The servo targets move by ``action · joint_speeds · control_period`` (linearly over the period;
        limited joints' targets stop at the limits; q1's is unwrapped), then ``frame_skip`` physics steps
        run. Actions are expected in [-1, 1] (the env clips); larger ones are clamped by the actuators'
        ``ctrlrange``.

        Raises:
            ValueError: if ``action`` is not 4 finite values (the state is then untouched).
            RuntimeError: if MuJoCo reports a diverged simulation (bad accelerations).
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (N_JOINTS,) or not np.isfinite(a).all():
            raise ValueError(f"action must be {N_JOINTS} finite values in [-1, 1], got {action!r}")
        self.advance(a.tolist())

    def advance(self, action: list[float]) -> tuple[list[float], tuple[float, float, float]]:
        """:meth:`step` for a caller that has already checked the action (the env's per-step call).

        Args:
            action: 4 finite plain floats, fractions of ``joint_speeds`` (not checked here).

        Returns:
            ``(q, tip)``: the joints after the step as a list [rad, mm, rad, mm] (q1 wrapped, as
            :meth:`joints`) and the tip as a tuple (mm, as :meth:`tip`), plain floats — new objects.

        Raises:
            RuntimeError: if MuJoCo reports a diverged simulation (bad accelerations).
        """
        # Plain floats in and out: each numpy call on a 4-vector costs ~0.5-2 µs, a third of the
        # non-physics cost of an env step (scripts/bench.py --only mujoco).
        m, d = self.model, self.data
        d.ctrl[:] = [a * c for a, c in zip(action, self._ctrl_scale_list)]
        mujoco.mj_step(m, d, self.frame_skip)
        # mj_step leaves positions derived (site_xpos, xpos) one substep behind qpos: bring them to the state.
        mujoco.mj_kinematics(m, d)
        if d.warning[self._badqacc].number:
            raise RuntimeError(f"MuJoCo simulation diverged (bad qacc at t = {d.time:.4f} s); call reset()")
        q = [v * f for v, f in zip(d.qpos.tolist(), self._from_si_list)]
        for i in self._wrap:
            q[i] = self.arm.wrap_joint(i, q[i])
        x, y, z = d.site_xpos[self._site].tolist()
        return q, (x * 1e3, y * 1e3, z * 1e3)

    # ------------------------------------------------------------------ state
    def joints(self) -> np.ndarray:
        """Joint positions (4,) float64 [rad, mm, rad, mm], continuous joints (q1) wrapped into
        ``[lower, lower + 2π)`` as the analytic backend reports them; a new array."""
        return self.arm.wrap(self.raw_joints())

    def raw_joints(self) -> np.ndarray:
        """:meth:`joints` with MuJoCo's unwrapped hinge angle for q1 (compare it with :meth:`raw_targets`)."""
        return self.data.qpos[:N_JOINTS] * FROM_SI

    def joint_velocities(self) -> np.ndarray:
        """Joint velocities (4,) float64 [rad/s, mm/s, rad/s, mm/s], a new array."""
        return self.data.qvel[:N_JOINTS] * FROM_SI

    def targets(self) -> np.ndarray:
        """Servo position targets (4,) float64 [rad, mm, rad, mm], q1 wrapped as in :meth:`joints`; a new array."""
        return self.arm.wrap(self.raw_targets())

    def raw_targets(self) -> np.ndarray:
        """:meth:`targets` with q1 unwrapped (MuJoCo's own value)."""
        return self.data.act[:N_JOINTS] * FROM_SI

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints come to rest if the commands stop now (4,) [rad, mm, rad, mm]: the servo targets less
        the design's static gravity sag (:class:`.GravitySag`) at the joints ``q`` (default: the simulated ones;
        the env passes what its encoders read), q1 wrapped. A new array."""
        return self.targets() - self.gravity_sag(self.joints() if q is None else np.asarray(q, dtype=np.float64))

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` with the plant's own sag instead of the design's: what only an oracle that knows
        the plant (its masses, payload and servo gains) can compute; the same as :meth:`settled_joints` on the
        design plant."""
        return self.targets() - self.plant_sag(self.joints() if q is None else np.asarray(q, dtype=np.float64))

    @property
    def encoder_noise(self) -> np.ndarray:
        """The encoders' noise std per joint (4,) [rad, mm, rad, mm] (zeros: exact)."""
        return self.params.sensor_noise

    @property
    def observation_delay(self) -> int:
        """Env steps by which the encoders' reading lags the joints (0 or 1)."""
        return self.params.observation_delay

    def tip(self) -> np.ndarray:
        """Position (3,) of the ``tip`` site in mm (world frame), a new array."""
        return self.data.site_xpos[self._site] * 1e3

    def actuator_forces(self) -> np.ndarray:
        """Servo forces (4,) after limiting, SI units [N m, N, N m, N], a new array."""
        return self.data.actuator_force[:N_JOINTS].copy()

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return float(self.data.time)

    @property
    def ctrl_scale(self) -> np.ndarray:
        """Action fraction -> actuator control, per joint (4,) [rad/s, m/s, rad/s, m/s] (a copy)."""
        return self._ctrl_scale.copy()

    def plant_state(self, k: int = 0) -> tuple[MujocoBackend, mujoco.MjData]:
        """The backend of arm ``k``'s plant (this one: ``k`` is 0) and the MjData holding its state, to read (or to
        copy the state from, ``mj_getState``): what an oracle that rolls the true plant forward needs
        (``agents.trackers.mpc``); the batch classes give the same for their sub-envs."""
        if k != 0:
            raise IndexError(f"a single backend has one arm (k = 0), not k = {k}")
        return self, self.data

    # ------------------------------------------------------------------ rendering
    def make_renderer(self) -> MujocoRenderer:
        """A :class:`.MujocoRenderer` of this model (creates the OpenGL context)."""
        return MujocoRenderer(self.model)

    def draw(self, renderer: MujocoRenderer, line_start, line_end, trace) -> np.ndarray:
        """A frame of the current simulation state with the segment and the tip's trace (mm)."""
        return renderer.draw(self.data, line_start, line_end, trace)
