"""``paper_ik_mpc``: the reference that knows everything — the exact motion tracked by model-predictive control on
a copy of the true plant's MuJoCo state.

``paper_ik_oracle`` knows a plant's gravity sag but steers as if its servos had the design's lag and its encoders
no delay: it runs the servo *targets* on the exact line and lets the joints trail them. This tracker knows the plant
as the simulator does — its masses and payload (the sag), its servo gains and damping (the lag), its dry friction
and force limits, its true joints (no encoder delay or noise) — and uses all of it:

1. *The exact motion* (at reset): the paper's closed loop (:class:`~agents.trackers.paper_ik.ClosedLoopTracker`)
   run kinematically from ``q_initial`` at ``pace`` of the joint-speed box, one control step at a time, until it
   arrives: a joint reference ``R_0 … R_M`` (``R_0 = q_initial``) whose every point puts the tip on the segment.
   The pace is below 1 because a lagging servo can follow a moving target without delay only if its target may
   run ahead of it, which takes speed to spare; ``ramp`` steps bring it up from rest (a target that jumps to full
   speed leaves a critically damped servo behind by its lag, whatever follows).
2. *The control* (every step, per arm): from the plant's true state (``qpos, qvel, act`` and the rest of MuJoCo's
   integration state, copied), the next ``horizon`` commands ``a_1 … a_H`` minimise

       Σ_h  ‖P⊥ (tip_h(a) − s)‖²  +  w_p (u·(tip_h(a) − s) − t_h)²  +  w_q ‖W (q_h(a) − R_{j+h})‖²
            + smoothing · ‖a_h − a_{h−1}‖²

   subject to ``−1 ≤ a ≤ 1`` and no servo target past its stop, where ``q_h(a)``, ``tip_h(a)`` are the joints and
   the tip the plant reaches at the next H control instants, ``s`` and ``u`` the segment's start and direction,
   ``P⊥ = I − u uᵀ`` (the tip's distance from the line: the deviation the env measures), ``t_h`` the progress of
   reference point ``R_{j+h}``, ``W`` the joint weights (the revolute joints by a 300 mm lever, so that every joint
   counts in tip millimetres). The line term dominates; progress (``progress_weight``) paces the motion by the
   reference's clock; the small joint term (``joint_weight``) keeps the redundant slide near the exact motion
   without taking from the line what q2's redundancy can give (a plant sagging at the start is held on the line
   by q3 and q4, not pulled back to the reference's q2). The model is the true plant linearised about the last
   plan shifted by one step (``1 + 4H`` rollouts: servo, integrator and arm are linear in the command up to the
   configuration's change, the force limits, friction and the stops; a command that would drive a target into
   its stop is bounded instead, since there the rollout's derivative does not hold). The problem is a small
   bounded least squares (:func:`bounded_least_squares`); the first command is applied, the rest warm-starts
   the next step. ``j`` is the reference's clock, held back to one point ahead of the nearest reference point
   (in ``W``) when the arm falls behind.

It is slow (``1 + 4H`` rollouts of ``H`` control periods per arm and step) and it reads what no controller can
(the simulator's state), so it is a reference, not a controller: on each plant it bounds the deviation a tracker
that knew everything could reach at about this pace. The evaluation reports it beside ``paper_ik_oracle``. On the
analytic backend there are no dynamics: it is ``paper_ik``.

Units: joints [rad, mm, rad, mm]; actions fractions of the joint speeds.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from sph4_env.arm import N_JOINTS, REVOLUTE
from sph4_env.backends.mujoco.params import FROM_SI  # joints from MuJoCo's SI units (m -> mm)
from sph4_env.kinematics import forward
from sph4_env.tasks import Task

from .base import Tracker
from .paper_ik import closed_loop_tracker

__all__ = ["MPCTracker", "bounded_least_squares"]

#: mm per rad of a revolute joint's error in the objective (about the arm's mean reach).
LEVER_MM = 300.0
#: The exact motion ends where its tip is this near the goal point, mm.
ARRIVED_MM = 1e-6
#: What a rollout restores: everything a step depends on.
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def bounded_least_squares(a: np.ndarray, b: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                          iterations: int = 50) -> np.ndarray:
    """``argmin ‖a x − b‖²`` subject to ``lower ≤ x ≤ upper`` (an active-set method: Lawson and Hanson's BVLS
    idea, kept small here because scipy is not a dependency of the package).

    Args:
        a: (m, n), full column rank (the caller's regularisation makes it so).
        b: (m,).
        lower, upper: (n,) bounds, ``lower ≤ upper``.
        iterations: Active-set changes at most.

    Returns:
        x (n,): exact at a KKT point (each variable free with zero gradient, or at a bound with the gradient
        pointing out of the box).
    """
    x = np.clip(np.linalg.lstsq(a, b, rcond=None)[0], lower, upper)
    at_lo, at_hi = x <= lower, x >= upper
    for _ in range(iterations):
        free = ~(at_lo | at_hi)
        x_fixed = np.where(at_lo, lower, np.where(at_hi, upper, 0.0))
        residual = b - a[:, ~free] @ x_fixed[~free]
        x_new = x_fixed.copy()
        if free.any():
            x_new[free] = np.linalg.lstsq(a[:, free], residual, rcond=None)[0]
        # a free variable that left its box: step back to the box along the way, and fix it at the bound it hit
        outside = free & ((x_new < lower) | (x_new > upper))
        if outside.any():
            direction = x_new - x
            with np.errstate(all="ignore"):  # a variable that does not move: no room to count (inf, nan: not taken)
                room = np.where(direction < 0, (lower - x) / direction, (upper - x) / direction)
            alpha = float(np.clip(np.min(np.where(outside, room, np.inf)), 0.0, 1.0))
            x = np.clip(x + alpha * direction, lower, upper)
            at_lo |= free & (x <= lower + 1e-12)
            at_hi |= free & (x >= upper - 1e-12)
            continue
        x = x_new
        gradient = a.T @ (a @ x - b)  # d/dx of ½‖ax − b‖²
        release = (at_lo & (gradient < 0)) | (at_hi & (gradient > 0))  # a bound that holds x back from the optimum
        if not release.any():
            return x
        j = int(np.argmax(np.where(release, np.abs(gradient), -np.inf)))
        at_lo[j] = at_hi[j] = False
    return np.clip(x, lower, upper)


class MPCTracker(Tracker):
    """The exact motion tracked by MPC on the true plant (see the module docstring).

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams`.
        num_envs: N.
        pace: The exact motion's speed, a fraction of the joint-speed box in (0, 1].
        ramp: Control steps over which the motion's speed rises from rest to ``pace`` (>= 1; 1: no ramp).
        horizon: Control steps the MPC looks ahead, >= 1.
        smoothing: Weight of the commands' step-to-step change, mm² per (action fraction)², >= 0.
        deviation_weight: Weight of the tip's distance from the line (mm²), > 0.
        progress_weight: Weight of the tip's progress along the line against the reference's (mm²), >= 0.
        joint_weight: Weight of the joints' distance from the reference (mm², the revolute joints through the
            lever), > 0.
        max_steps: Steps of the exact motion at most (it ends at the goal before, on any trackable task).
        clik_options, ``**options``: As :class:`~agents.trackers.paper_ik.PaperIKTracker`'s (the exact motion's law).

    Attributes:
        reference: Per arm, its exact motion (M_k + 1, 4) [rad, mm, rad, mm], q1 unwrapped from ``q_initial``.
    """

    name = "paper_ik_mpc"
    #: Reads the envs' ``simulation`` (the true plant, privileged); on the analytic backend the joints.
    steers_by = "simulation"

    def __init__(self, params, num_envs: int = 1, *, pace: float = 0.9, ramp: int = 3, horizon: int = 6,
                 smoothing: float = 1e-2, deviation_weight: float = 1.0, progress_weight: float = 0.1,
                 joint_weight: float = 0.01, max_steps: int = 1000, clik_options: dict | None = None, **options):
        for name, value, ok, allowed in (("pace", pace, 0.0 < pace <= 1.0, "in (0, 1]"),
                                         ("ramp", ramp, isinstance(ramp, int) and ramp >= 1, "an int >= 1"),
                                         ("horizon", horizon, isinstance(horizon, int) and horizon >= 1, "an int >= 1"),
                                         ("smoothing", smoothing, smoothing >= 0.0, ">= 0"),
                                         ("deviation_weight", deviation_weight, deviation_weight > 0.0, "> 0"),
                                         ("progress_weight", progress_weight, progress_weight >= 0.0, ">= 0"),
                                         ("joint_weight", joint_weight, joint_weight > 0.0, "> 0"),
                                         ("max_steps", max_steps, isinstance(max_steps, int) and max_steps >= 1,
                                          "an int >= 1")):
            if not ok:
                raise ValueError(f"{name} = {value!r} must be {allowed}")
        self.num_envs, self.arm = int(num_envs), params.arm
        self.pace, self.ramp, self.horizon, self.smoothing = float(pace), int(ramp), int(horizon), float(smoothing)
        self.max_steps = int(max_steps)
        self.deviation_weight, self.progress_weight = float(deviation_weight), float(progress_weight)
        self.joint_weight = float(joint_weight)
        self.dynamic = params.backend == "mujoco"
        if not self.dynamic:
            self.steers_by = "joints"
        self.law = closed_loop_tracker(params, self.num_envs, clik_options, **options)  # paper_ik (analytic)
        # the exact motion's laws: the box at (i + 1) / ramp of the pace for the ramp's steps i, then at the pace
        speeds = np.asarray(params.joint_speeds)
        self._motion_laws = [closed_loop_tracker(params.replace(joint_speeds=tuple(speeds * self.pace * min(
            1.0, (i + 1) / self.ramp))), 1, clik_options, **options) for i in range(self.ramp)]
        self.reference: list[np.ndarray] = [np.zeros((1, N_JOINTS)) for _ in range(self.num_envs)]
        self._plan = np.zeros((self.num_envs, self.horizon, N_JOINTS))
        self._last = np.zeros((self.num_envs, N_JOINTS))
        self._index = np.zeros(self.num_envs, dtype=np.intp)  # the reference point the arm should be on now
        self._started = np.zeros(self.num_envs, dtype=np.intp)  # 0 before an episode's first step, else 1
        self._start, self._axis = np.zeros((self.num_envs, 3)), np.zeros((self.num_envs, 3))  # the segments, mm
        weight = np.where(REVOLUTE, LEVER_MM, 1.0)
        self._weight = np.tile(weight, self.horizon)  # (4H,)
        self._scratch: dict[int, tuple[mujoco.MjModel, mujoco.MjData]] = {}  # a rollout MjData per plant model
        to_si = 1.0 / FROM_SI
        self._stops = (np.where(self.arm.limited_mask, self.arm.lower_array, -np.inf) * to_si,
                       np.where(self.arm.limited_mask, self.arm.upper_array, np.inf) * to_si)

    # ------------------------------------------------------------------ tasks
    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        q0 = np.array([t.q_initial for t in tasks], dtype=np.float64).reshape(-1, N_JOINTS)
        q_goal = np.array([t.q_goal for t in tasks], dtype=np.float64).reshape(-1, N_JOINTS)
        self.law.reset(idx, q0, q_goal)
        if not self.dynamic:
            return
        for k, start, goal in zip(idx, q0, q_goal):
            self.reference[k] = self.exact_motion(start, goal)
        tip0, tip1 = forward(q0, spec=self.arm), forward(q_goal, spec=self.arm)
        self._start[idx] = tip0
        self._axis[idx] = (tip1 - tip0) / np.linalg.norm(tip1 - tip0, axis=1, keepdims=True)
        self._plan[idx] = 0.0
        self._last[idx] = 0.0
        self._index[idx] = 0
        self._started[idx] = 0

    def exact_motion(self, q_initial: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
        """The exact motion (M + 1, 4) from ``q_initial`` (4,) to the goal point of ``q_goal`` (4,): the closed loop
        on a kinematic arm with its step box scaled to :attr:`pace` (after :attr:`ramp` steps of a smaller box), q1
        unwrapped (continuous from ``q_initial``'s)."""
        for law in self._motion_laws:
            law.reset([0], q_initial[None], q_goal[None])
        q = q_initial.copy()
        goal = forward(q_goal, spec=self.arm)
        motion = [q.copy()]
        for i in range(self.max_steps):
            law = self._motion_laws[min(i, len(self._motion_laws) - 1)]
            move = law.act(q[None])[0] * law.step_size
            q = self.arm.wrap(q + move)
            motion.append(motion[-1] + move)
            if np.linalg.norm(forward(q, spec=self.arm) - goal) < ARRIVED_MM or not np.any(np.abs(move) > 1e-9):
                break  # at the goal point (the law would go on centring the redundant slide there)
        return np.array(motion)

    # ------------------------------------------------------------------ acting
    def act_on(self, venv) -> np.ndarray:
        if not self.dynamic:
            return self.act(venv.joints)
        return self.act([venv.simulation.plant_state(k) for k in range(self.num_envs)])

    def act_on_env(self, env) -> np.ndarray:
        if not self.dynamic:
            return super().act_on_env(env)
        return self.act([env.unwrapped.simulation.plant_state(0)])[0]

    def act(self, arms) -> np.ndarray:
        """Actions (N, 4) for ``arms``: per arm ``(backend, MjData)`` of its true plant (``plant_state``); on the
        analytic backend the joints (N, 4)."""
        if not self.dynamic:
            return self.law.act(np.asarray(arms, dtype=np.float64))
        if len(arms) != self.num_envs:
            raise ValueError(f"{self.num_envs} arms' plant states expected, got {len(arms)}")
        actions = np.empty((self.num_envs, N_JOINTS))
        for k, (backend, data) in enumerate(arms):
            actions[k] = self._control(k, backend, data)
        return actions

    def _control(self, k: int, backend, data: mujoco.MjData) -> np.ndarray:
        """Arm ``k``'s command (4,): the first of the horizon's plan (module docstring, step 2)."""
        h_n, ref = self.horizon, self.reference[k]
        # The clock, unless the arm fell behind: undisturbed the arm is on reference point k at step k; one that
        # fell behind (a plant sagging into its load at the start, a stop) is led on from at most one point ahead
        # of the reference point nearest to it, instead of being pulled towards the clock's point. "Nearest" is in
        # joint space (weighted as the objective), searched from the last index on: the tip's progress along the
        # line alone cannot tell the points of a self-motion apart.
        q_now = np.asarray(data.qpos[:N_JOINTS]) * FROM_SI
        ahead = ref[int(self._index[k]):int(self._index[k]) + 2 * h_n + 1]
        nearest = int(self._index[k]) + int(np.argmin(np.sum((self._weight[:N_JOINTS] * (ahead - q_now)) ** 2, axis=1)))
        clock = int(self._index[k]) + (self._started[k])
        self._started[k] = 1
        self._index[k] = min(clock, nearest + 1, len(ref) - 1)
        rows = np.minimum(self._index[k] + 1 + np.arange(h_n), len(ref) - 1)
        target = ref[rows]  # (H, 4)
        nominal = np.vstack([self._plan[k, 1:], self._plan[k, -1:]])  # the last plan, shifted a step
        q_base, q_gain, tip_base, tip_gain, nominal, bounds = self._linearise(backend, data, nominal)
        # least squares in δ = a − nominal, block by block (bounded below: the box and the stops)
        start, axis = self._start[k], self._axis[k]
        across = np.eye(3) - np.outer(axis, axis)  # the tip's offset from the line
        tip_off = (tip_base.reshape(h_n, 3) - start)  # (H, 3)
        t_target = (forward(target, spec=self.arm) - start) @ axis  # (H,) mm along
        blocks, rhs = [], []
        tip_gain = tip_gain.reshape(h_n, 3, -1)
        for h in range(h_n):
            blocks += [np.sqrt(self.deviation_weight) * across @ tip_gain[h],
                       np.sqrt(self.progress_weight) * axis @ tip_gain[h][None]]
            rhs += [-np.sqrt(self.deviation_weight) * across @ tip_off[h],
                    np.sqrt(self.progress_weight) * np.atleast_1d(t_target[h] - tip_off[h] @ axis)]
        w = np.sqrt(self.joint_weight) * self._weight
        blocks.append(w[:, None] * q_gain)
        rhs.append(w * (target.reshape(-1) - q_base))
        diff = np.eye(h_n * N_JOINTS) - np.eye(h_n * N_JOINTS, k=-N_JOINTS)
        previous = np.concatenate([self._last[k], np.zeros((h_n - 1) * N_JOINTS)])
        root = np.sqrt(self.smoothing)
        blocks.append(root * diff)
        rhs.append(root * (previous - diff @ nominal.reshape(-1)))
        flat = nominal.reshape(-1)
        # the box, and no target past its stop (where it would stop, the linear model would not)
        delta = bounded_least_squares(np.vstack(blocks), np.concatenate(rhs), bounds[0] - flat, bounds[1] - flat)
        plan = np.clip(flat + delta, -1.0, 1.0).reshape(h_n, N_JOINTS)
        self._plan[k], self._last[k] = plan, plan[0]
        return plan[0]

    def _linearise(self, backend, data: mujoco.MjData, nominal: np.ndarray) -> tuple[np.ndarray, ...]:
        """The joints (4H,) the plant reaches at the next H instants under the commands ``nominal`` (H, 4) kept from
        driving a servo target past its stop, and their derivative (4H, 4H) by each command (forward differences);
        the same of the tip, (3H,) mm and (3H, 4H); those commands (H, 4); and the bounds (2, 4H) of commands
        that keep the targets inside the stops, given the nominal's earlier commands."""
        model = backend.model
        kept = self._scratch.get(id(model))
        if kept is None or kept[0] is not model:  # (an id is reused once its model is gone)
            kept = self._scratch[id(model)] = (model, mujoco.MjData(model))
        scratch = kept[1]
        state = np.empty(mujoco.mj_stateSize(model, _STATE))
        mujoco.mj_getState(model, data, state, _STATE)
        h_n, scale, skip = self.horizon, backend.ctrl_scale, backend.frame_skip
        eps = 1e-2
        # The servo targets stop at a limited joint's stops (actrange): a command that drives a target into its
        # stop has no effect, and its derivative none. So the nominal keeps every target inside its range, and
        # each command is perturbed towards the side with room (inside the box and before the stop).
        step = scale * skip * model.opt.timestep  # SI per unit command and control period
        target = np.array(data.act[:N_JOINTS])
        flat = nominal.reshape(-1).copy()
        lower, upper = self._stops
        room_up = np.zeros(flat.size, dtype=bool)
        bounds = np.empty((2, flat.size))  # the commands that keep each target inside its stops, given the nominal
        for h in range(h_n):
            row = slice(h * N_JOINTS, (h + 1) * N_JOINTS)
            bounds[0, row] = np.clip((lower - target) / step, -1.0, 0.0)
            bounds[1, row] = np.clip((upper - target) / step, 0.0, 1.0)
            flat[row] = np.clip(flat[row], bounds[0, row], bounds[1, row])
            target = target + flat[row] * step
            room_up[row] = (flat[row] + eps <= 1.0) & (target + eps * step <= upper)
        signs = np.where(room_up, 1.0, -1.0)
        runs = np.repeat(flat[None], 1 + flat.size, axis=0)
        runs[np.arange(1, 1 + flat.size), np.arange(flat.size)] += eps * signs
        out = np.empty((len(runs), h_n * N_JOINTS))
        for r, commands in enumerate(runs.reshape(len(runs), h_n, N_JOINTS)):
            mujoco.mj_setState(model, scratch, state, _STATE)
            for h in range(h_n):
                scratch.ctrl[:N_JOINTS] = commands[h] * scale
                mujoco.mj_step(model, scratch, skip)
                out[r, h * N_JOINTS:(h + 1) * N_JOINTS] = scratch.qpos[:N_JOINTS] * FROM_SI
        tips = forward(out.reshape(-1, N_JOINTS), spec=self.arm).reshape(len(runs), h_n * 3)
        per_unit = (eps * signs)[None, :]
        return (out[0], (out[1:] - out[0]).T / per_unit, tips[0], (tips[1:] - tips[0]).T / per_unit,
                flat.reshape(h_n, N_JOINTS), bounds)
