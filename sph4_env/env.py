"""``Sph4StraightPath-v0``: follow a straight segment with the 4-DOF spherical arm."""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from .arm import DEFAULT_JOINT_SPEEDS, N_JOINTS, PAPER_ARM, ArmSpec
from .backends import make_backend
from .kinematics import forward_single
from .line_task import LineTask, TaskBuffers, goal_reward_of_goals
from .line_task import single_observation_space as _single_observation_space
from .params import (
    BACKENDS,
    DEFAULT_CONTROL_PERIOD,
    DEFAULT_SUCCESS_TOLERANCE,
    OBS,
    OBS_SIZE,
    EnvParams,
    EnvParamsView,
    action_space,
    refuse_unknown_keywords,
)
from .reward import RewardWeights
from .sensor import Encoders
from .task_space import TASK_ACTION_SIZE, TaskSpaceMap
from .tasks import Task, TaskDistribution, pinned_options, pinned_task

__all__ = ["BACKENDS", "DEFAULT_CONTROL_PERIOD", "DEFAULT_JOINT_SPEEDS", "DEFAULT_SUCCESS_TOLERANCE", "OBS",
           "OBS_SIZE", "Sph4StraightPathEnv", "Sph4StraightPathGoalEnv", "make_env"]

_ROW = np.zeros(1, dtype=np.intp)  # the single env is its task's row 0


class Sph4StraightPathEnv(EnvParamsView, gym.Env):
    """Move the tip of the spherical arm along a straight segment and arrive at its end.

    The arm is the 4-DOF spherical manipulator of Ehsan's paper (q1 base rotation, q2 vertical slide,
    q3 elevation, q4 radial slide; d1 = d4 = 30 mm). Each episode poses a task: start at q_initial and
    move the end-effector along the straight segment from FK(q_initial) to FK(q_goal), staying away from
    singular configurations (the exact catalogue of :mod:`sph4_env.singular`) and joint limits.

    ## Action Space
    ``Box(-1, 1, (4,), float32)``: joint-velocity commands as fractions of ``joint_speeds``
    (default 90°/s, 200 mm/s, 90°/s, 200 mm/s), held for one ``control_period`` (default 0.05 s).
    Actions outside [−1, 1] are clipped, as Gymnasium's envs do. The joint box is never left: a slide or
    the elevation joint that would pass a limit stops at it (the mechanical stop); q1 turns freely.
    NaN or infinite actions raise ``ValueError``, complex or non-numeric ones ``TypeError``, each naming the value
    and leaving the state untouched.

    With ``action_mode="task"``: ``Box(-1, 1, (2,), float32)``, the task's coordinates (:mod:`sph4_env.task_space`):
    ``a[0]`` the speed along the segment as a fraction of the fastest the joint-speed box allows at the current
    point (negative: back towards the start; the target point is clipped to the segment), ``a[1]`` the rate of q2
    as a fraction of its speed. They are mapped to the joint action above by the paper's exact closed-form IK
    (eq. 23–26) on the arm's branch, both scaled down together where a joint would leave the speed box or its
    range, and that joint action is applied as any joint action is: the tip stays on the line on the analytic
    backend. On MuJoCo the map steers by :attr:`settled_joints`, as the ``paper_ik_servo`` tracker does, so the
    settled joints land on the IK solution. The observation is unchanged; its previous action (idx 20–23) and the
    reward's action-effort term are those of the joint action actually applied.

    ## Observation Space
    ``Box(-1, 1, (24,), float32)`` (``observation_mode="vector"``), finite and bounded:

    | idx | observation | scaling |
    |---|---|---|
    | 0–1 | sin q1, cos q1 | — |
    | 2–4 | q2, q3, q4 | mapped from their ranges to [−1, 1] |
    | 5–7 | tip position | / R (R = d1 + d4 + q2_max + q4_max, 860 mm) |
    | 8–10 | deviation vector: tip − nearest point of the segment | / 2R |
    | 11–13 | goal − tip | / 2R |
    | 14–16 | unit direction of the segment | — |
    | 17 | progress along the segment, t ∈ [0, 1] | — |
    | 18 | distance to the goal | / (2√3 R) |
    | 19 | singular distance (normalized, see :mod:`sph4_env.singular`) | capped at 1 |
    | 20–23 | previous action | — |

    The slices have names in :data:`sph4_env.params.OBS` (``OBS.deviation``, ``OBS.goal``, ...); the scales
    are :class:`~sph4_env.params.EnvParams`' (``env.unwrapped.params.reach`` is R).

    With ``observation_mode="goal"`` the space is a ``Dict`` with ``observation`` (the 24 values),
    ``achieved_goal`` = [tip, segment start] / R and ``desired_goal`` = [goal, segment start] / R (6 values
    each: the goal is the segment, and the start travels with it so that a relabelled goal — a later
    ``achieved_goal`` of the same episode — still names the line to follow), and :meth:`compute_reward`
    recomputes the reward for any goal from the two goals alone (vectorized; ``info`` is not read), as
    SB3's ``HerReplayBuffer`` with its defaults (no info dicts kept) and Gymnasium-Robotics' ``GoalEnv``
    expect (the env is then a :class:`Sph4StraightPathGoalEnv`, whichever of the two classes is called).
    ``info["line_start"]`` (mm) is still there.

    ## Rewards
    ``r = −w_dev·deviation_mm − w_sing·singular_penalty − w_lim·limit_penalty − w_act·mean(a²)
    + w_prog·Δprogress + w_succ·[success]`` (``a`` the joint action applied: in task mode the one its map
    commanded) with the weights of :class:`~sph4_env.reward.RewardWeights`
    (:mod:`sph4_env.reward`). Every term is reported in ``info["reward_terms"]`` (signed, summing to the
    reward); also ``info["deviation_mm"]``, ``info["singular_distance"]``, ``info["is_success"]``,
    ``info["ee_position_mm"]`` (the tip, after ``reset`` too), ``info["progress"]`` and ``info["line_start"]``
    (the segment's start, (3,) mm). The task itself is ``env.unwrapped.task`` (:class:`~sph4_env.tasks.Task`).

    What the terms are worth per episode with the training recipe's weights (``configs/ppo.yaml``: deviation 1.0,
    success 100, the rest the defaults; the env's own defaults are deviation 0.1 and success 20), means over the 386
    trackable held-out tasks (``sph4-evaluate --model ppo_analytic --agents paper_ik --n-tasks 400 --seed 99
    --trackable-only``, which runs both on the model's env; every report tabulates them):

    =========================  =========  ========  ======  ======  ========  =======  ======
    tracker                    deviation  singular  limit   action  progress  success  return
    =========================  =========  ========  ======  ======  ========  =======  ======
    ``paper_ik``               −1.88      −2.75     −5.45   −0.14   199.80    99.74    289.32
    ``models/ppo_analytic``    −36.77     −3.05     −4.46   −0.11   199.60    99.22    254.43
    =========================  =========  ========  ======  ======  ========  =======  ======

    Progress and success are what a tracker that finishes earns (≈ 300); what separates trackers is the
    deviation (1 per mm and step) and the two proximity penalties: the singular penalty costs the exact tracker
    more than its deviation does, so the reward's optimum is not ``paper_ik`` but a tracker that is as exact and
    keeps farther from the singular sets (``paper_ik_safe`` earns 1.9 more).

    ## Starting State
    A task sampled from the env's RNG among configuration pairs the paper's geometric generator can plan
    (:class:`~sph4_env.tasks.TaskDistribution`); if the plan was re-planned, its start is the episode's. About
    3 % of them cannot be followed along the segment at all (a point of it is out of reach on the branch the
    arm starts on, and the branch changes only on the z-axis); ``task_distribution={"trackable_only": True}``
    leaves those out (:func:`~sph4_env.reachability.trackable`).
    ``reset(options={"q_initial": [q1°, q2 mm, q3°, q4 mm], "q_goal": [...]})`` pins a task (paper units),
    so the paper's cases are episodes; a task that cannot be planned is a ``ValueError`` saying why.

    ## Episode End
    Terminates when the tip is within ``success_tolerance`` (default 2 mm) of the goal; truncated at
    ``max_episode_steps`` (200 when made through ``gymnasium.make``).

    ## Backends
    * ``"analytic"`` (default): the joints integrate the commanded velocities exactly; the tip is the
      closed-form FK. Fast (a step costs about what Pendulum-v1's does) and batched in the vector env.
    * ``"mujoco"``: the arm as a rigid-body model built from the ArmSpec with ``mujoco.MjSpec``
      (:mod:`sph4_env.backends.mujoco`): masses, joint damping and armature, gravity, and one
      integrated-velocity servo per joint whose target moves exactly as the analytic backend's joints do.
      Physics timestep 10 ms (Reacher-v5's), frame skip 5 (one 0.05 s control period per step). Where
      it differs: the joints **lag** their targets by the servo time constant (25 ms: about 5 mm at
      200 mm/s, 2.25° at 90°/s); the slides **sag** under gravity (q2 about 1.5 mm); joint limits are
      **soft** constraints (a joint driven into a stop passes it by up to about 1.5 mm / 0.07°; the
      normalized joints in the observation are clamped to [−1, 1]). ``mujoco_options`` (a dict:
      ``timestep`` and the fields of :class:`~sph4_env.backends.mujoco.params.MujocoParams`) changes the model,
      e.g. ``{"timestep": 0.002, "servo_lag": 0.01}``: 2.5× lower lag, 0.2 mm sag, ~2.5× slower steps.
      ``{"servo_lag": 0.05, "plant_mass_scale": 1.5}`` is a perturbed plant (a 2x slower servo; parts 1.5x
      heavier than the design its servos and sag compensation were tuned for).
      ``info["ee_position_mm"]`` is the tip site's position; :attr:`commanded_joints` are the servo
      targets (what an open-loop plan drives); :attr:`settled_joints` are where the joints come to rest if the
      commands stop (the targets less the design model's gravity sag; the ``paper_ik_servo`` tracker steers
      by them). Rendering uses ``mujoco.Renderer`` (headless with ``MUJOCO_GL=egl``).

    ## Plants
    On MuJoCo the simulated arm may depart from the design its servos were tuned and its sag model fitted for,
    through the plant fields of :class:`~sph4_env.backends.mujoco.params.MujocoParams` in ``mujoco_options``:
    ``plant_mass_scale`` (every part's mass ×), ``payload_mass`` (kg at the tip), ``plant_damping_scale``,
    ``plant_frictionloss`` (dry friction, a fraction of each servo's force limit), ``plant_lag_scale`` (the
    servos ``s`` times slower than tuned; their sag ``s²`` larger), and on the measuring side
    ``encoder_noise_deg`` / ``encoder_noise_mm`` (Gaussian noise on the joints read) and ``observation_delay``
    (0 or 1 step). The encoders change what the env reports (the observation, :attr:`joints`,
    :attr:`settled_joints`), never what it rewards: the reward, success and ``info`` read the true state.
    ``plant_distribution`` draws a plant at every reset from the env's RNG
    (:class:`~sph4_env.plants.PlantDistribution`: ``{"ranges": {field: [low, high]}, "design_probability": p}``;
    ``info["plant"]`` at reset says which). :attr:`plant_settled_joints` is where the joints settle on this plant
    (its own sag): what an oracle knows and a controller does not; :attr:`servo_readings` is what a servo-level
    controller reads, the targets and the joints. The vector env draws its sub-envs' plants from a seeded pool.

    ## Arguments
    ``backend`` ("analytic" | "mujoco"), ``arm`` (an ArmSpec),
    ``reward_weights`` (RewardWeights or a dict of its fields), ``control_period`` (s),
    ``joint_speeds`` (4 values, rad/s and mm/s), ``success_tolerance`` (mm), ``task_distribution``
    (TaskDistribution or dict), ``observation_mode`` ("vector" | "goal"), ``render_mode``
    ("rgb_array" | "human"), ``mujoco_options`` (dict, backend="mujoco" only; see Backends and Plants),
    ``plant_distribution`` (dict or PlantDistribution, backend="mujoco" only; see Plants), ``action_mode``
    ("joints" | "task"; see Action Space). An unknown
    keyword is a ``TypeError`` listing the valid ones; every value is checked, naming it and its range.

    ## Version History
    * v0: initial version (package 0.1.0). Package 0.2.0 moved the modules behind it (the CHANGELOG) and changed
      nothing the env computes: the same dynamics, observation, reward and ``info`` keys for the same seed; it
      added the plant fields and ``plant_distribution`` (off by default: the design plant, as before). Package 0.3.0
      wrote the task once for both envs (:mod:`sph4_env.line_task`) and again changed nothing the env computes; it
      renamed ``env.weights`` to ``env.reward_weights`` and removed the vector env's ``q`` / ``settled_q`` aliases
      and its ``task_seeding`` (one stream of its own, ``SyncVectorEnv``'s; ``task_stream=`` for another); it added
      ``action_mode`` (``"task"``: the speed along the line and q2's rate, mapped by the closed-form IK; the default
      ``"joints"`` is the action space and dynamics as before).
    """

    metadata: ClassVar[dict] = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __new__(cls, *args, **kwargs):
        # observation_mode="goal" is the goal class (its compute_reward is what HER and the checkers look for): the
        # plain class called with it builds that one, as gymnasium.make does.
        built = Sph4StraightPathGoalEnv if cls is Sph4StraightPathEnv and kwargs.get("observation_mode") == "goal" else cls
        return super().__new__(built)

    def __init__(
        self,
        *,
        backend: str = "analytic",
        arm: ArmSpec = PAPER_ARM,
        reward_weights: RewardWeights | dict | None = None,
        control_period: float = DEFAULT_CONTROL_PERIOD,
        joint_speeds: Sequence[float] = DEFAULT_JOINT_SPEEDS,
        success_tolerance: float = DEFAULT_SUCCESS_TOLERANCE,
        task_distribution: TaskDistribution | dict | None = None,
        observation_mode: str = "vector",
        render_mode: str | None = None,
        mujoco_options: dict | None = None,
        plant_distribution: dict | None = None,
        action_mode: str = "joints",
    ):
        observation_space = _single_observation_space(observation_mode)  # checks the mode
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r} is not one of {self.metadata['render_modes']} or None")
        #: The validated parameters every part of the step reads (:class:`~sph4_env.params.EnvParams`).
        self.params = EnvParams(backend=backend, arm=arm, reward_weights=reward_weights,
                                control_period=control_period, joint_speeds=joint_speeds,
                                success_tolerance=success_tolerance, task_distribution=task_distribution,
                                mujoco_options=mujoco_options, plant_distribution=plant_distribution,
                                action_mode=action_mode)
        #: ``"joints"`` (joint-velocity fractions) or ``"task"`` (line speed and q2 rate, :mod:`sph4_env.task_space`).
        self.action_mode = self.params.action_mode
        #: Task mode's map of its actions to joint actions (:class:`~sph4_env.task_space.TaskSpaceMap`), else None.
        self.task_map = TaskSpaceMap(self.arm, self.params.step_size) if self.action_mode == "task" else None
        self.observation_mode = observation_mode
        self.render_mode = render_mode
        #: The task (:class:`~sph4_env.line_task.LineTask` with one row): segment, observation, reward, info.
        self.line = LineTask(self.params, 1, observation_mode)
        self.catalogue = self.line.catalogue
        #: The simulation backend (:mod:`sph4_env.backends`): the analytic integrator or a MuJoCo model.
        self.simulation = make_backend(self.params)
        if self.params.plant_distribution is not None:  # a range no plant can be built from fails now, not at a reset
            for corner in self.params.plant_distribution.corners():
                make_backend(self.params, corner)
        #: This episode's plant: its drawn fields (``plant_distribution``), ``{}`` for the plant of ``mujoco_options``.
        self.plant: dict = {}
        self._encoders = self._make_encoders()

        self.action_space = action_space(self.action_mode)
        self.observation_space = observation_space

        self.task: Task | None = None
        self._q: list[float] = self.simulation.joints().tolist()
        self._tip_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._trace: list[tuple[float, float, float]] = []
        self._renderer = None
        self._framed: Task | None = None
        self._window = None
        self._task_buffers = TaskBuffers(1, spec=self.arm, distribution=self.task_distribution)

    # ================================================================== gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # A pinned task is checked and planned before the RNG is reseeded: a rejected reset changes nothing.
        pinned = pinned_options(options)
        task = None if pinned is None else pinned_task(*pinned, spec=self.arm, n_div=self.task_distribution.n_div)
        super().reset(seed=seed)
        self.task = task if task is not None else self._next_sampled_task(reseeded=seed is not None)
        self.line.set_lines(_ROW, self.task.start[None], self.task.end[None])
        if self.params.plant_distribution is not None:  # a new plant for every episode, from the env's RNG
            self.plant = self.params.plant_distribution.draw(self.np_random)
            self._use_simulation(make_backend(self.params, self.plant))
        self.simulation.reset(self.task.q_initial)
        self._q = self.simulation.joints().tolist()
        if self._encoders is not None:
            self._encoders.start(np.arange(1), np.array(self._q)[:, None])
        tip = forward_single(self._q, self.arm)
        self._trace = [tip]
        encoders = self._encoders
        obs, reading, info = self.line.begin_single(self._q, tip, self.catalogue.distance_single(self._q), encoders,
                                                    None if encoders is None else self.np_random)
        self._tip_mm = tip
        if reading is not None:
            self._reading = reading
        if self.observation_mode == "goal":
            obs = self._with_goals(obs)
        if self.params.plant_distribution is not None:
            info["plant"] = dict(self.plant)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self.task is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self.task_map is not None:  # task mode: the joint action its map commands (then checked as any action)
            a = self._joint_action(action)
        elif type(action) is np.ndarray and action.shape == (N_JOINTS,) and action.dtype.kind == "f":
            a = action.tolist()  # plain floats: scalar numpy arithmetic costs ~10x more per operation
        else:
            a = real_action(action)
        for j in range(N_JOINTS):
            v = a[j]
            if not math.isfinite(v):
                raise ValueError(f"action[{j}] = {v!r} is not finite (allowed range [-1, 1]); state unchanged")
            a[j] = -1.0 if v < -1.0 else (min(v, 1.0))  # clipped like Gymnasium's Box actions
        q, tip = self.simulation.advance(a)  # the analytic integrator, or the servo targets under MuJoCo
        self._q = q
        sing = self.catalogue.distance_single(q, check=False)  # q is finite: the action was checked
        encoders = self._encoders
        obs, reading, reward, success, info = self.line.step_single(
            q, a, tip, sing, encoders, None if encoders is None else self.np_random)  # np_random is a property
        self._trace.append(tip)
        self._tip_mm = tip
        if reading is not None:
            self._reading = reading
        if self.observation_mode == "goal":
            obs = self._with_goals(obs)
            # compute_reward's value (what HER relabels with), on the scalar path: the same bits, a quarter the time
            reward = self.line.goal_reward_single(obs["achieved_goal"])
        if self.render_mode == "human":
            self.render()
        return obs, reward, bool(success), False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            self._renderer = self.simulation.make_renderer()
        if self._framed is not self.task:  # frame each task once: column, segment, the plan's arm poses
            plan_q = self.task.plan.q
            pivots = np.stack([np.zeros(len(plan_q)), np.zeros(len(plan_q)), self.arm.d1 + plan_q[:, 1]], axis=1)
            self._renderer.frame_points(np.concatenate([[[0.0, 0.0, 0.0]], pivots, self.task.plan.tip,
                                                        [self.task.start, self.task.end]]))
            self._framed = self.task
        frame = self.simulation.draw(self._renderer, self.task.start, self.task.end, np.array(self._trace))
        if self.render_mode == "human":
            if self._window is None:
                from .render import HumanWindow

                self._window = HumanWindow()
            self._window.show(frame, self.metadata["render_fps"])
            return None
        return frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            self._window.close()
            self._window = None

    # ================================================================== state
    @property
    def joints(self) -> np.ndarray:
        """Current joints (4,), internal units (a copy), as the encoders read them: on MuJoCo the simulated joints,
        with a plant's encoder noise and delay (``encoder_noise_*``, ``observation_delay``) where it has them."""
        return np.array(self._q if self._encoders is None else self._reading)

    @property
    def commanded_joints(self) -> np.ndarray:
        """Where the actions so far have commanded the joints (4,): the servo targets on MuJoCo, the
        joints themselves on the analytic backend. Feeding a plan open loop drives these, not ``joints``."""
        return self.simulation.targets()

    @property
    def settled_joints(self) -> np.ndarray:
        """Where the joints come to rest if the commands stop now (4,): on MuJoCo the servo targets less the static
        gravity sag of the design (``backends.mujoco.sag.GravitySag``, at the joints the encoders read), what a
        tracker that knows its own commands and the design's load steers by; the joints themselves on the
        analytic backend."""
        return self.simulation.settled_joints(None if self._encoders is None else self._reading)

    @property
    def servo_readings(self) -> np.ndarray:
        """What a servo-level controller reads, (8,): :attr:`commanded_joints`, then :attr:`joints` (the reading)."""
        return np.concatenate([self.commanded_joints, self.joints])

    @property
    def plant_settled_joints(self) -> np.ndarray:
        """:attr:`settled_joints` with this plant's own sag instead of the design's: an oracle's knowledge (a real
        controller cannot know its plant's masses, payload and servo gains); the same on the design plant."""
        return self.simulation.plant_settled_joints(None if self._encoders is None else self._reading)

    def goals(self) -> tuple[np.ndarray, np.ndarray]:
        """Goal mode's ``achieved_goal`` [tip, segment start] / R and ``desired_goal`` [goal, segment start] / R,
        (6,) float32 each, of the current state; in either observation mode (a goal-mode policy evaluated in a
        vector-mode env builds its input with it)."""
        return self.line.goals_single(self._tip_mm)

    @property
    def tip(self) -> np.ndarray:
        """The tip (3,) mm after the last reset or step (a copy; the same as ``info["ee_position_mm"]``)."""
        return np.array(self._tip_mm)

    # ================================================================== internals
    def _next_sampled_task(self, reseeded: bool) -> Task:
        """The next task of the env's buffer (:class:`~sph4_env.line_task.TaskBuffers`): 64 tasks sampled at once
        from the env's RNG (:data:`~sph4_env.line_task.TASK_BUFFER`), dropped on reseeding, so a seed fixes the whole
        sequence."""
        if reseeded:
            self._task_buffers.drop(0)
        *_, refs = self._task_buffers.next(_ROW, lambda _: self.np_random)
        return TaskBuffers.task_of(refs[0])

    def _make_encoders(self) -> Encoders | None:
        """The simulation's encoders (:class:`~sph4_env.sensor.Encoders`), or None where they are exact."""
        sim = self.simulation
        return Encoders.of(self.arm, sim.encoder_noise[:, None], np.array([sim.observation_delay]))

    def _use_simulation(self, simulation) -> None:
        """Run on another backend (an episode's plant): its renderer and encoders with it."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer, self._framed = None, None
        self.simulation = simulation
        self._encoders = self._make_encoders()

    def _joint_action(self, action) -> list[float]:
        """Task mode: the joint-velocity fractions (4 plain floats) that the task-space ``action`` (2,) commands from
        the joints the arm steers by (:attr:`settled_joints`: the joints on the analytic backend), by the closed-form
        IK (:meth:`~sph4_env.task_space.TaskSpaceMap.joint_action_single`)."""
        if np.shape(action) != (TASK_ACTION_SIZE,):  # real_action checks the size only; a (4,) joints action is wrong
            raise ValueError(f"action = {np.asarray(action).tolist()!r} has shape {np.shape(action)}: "
                             f"action_mode='task' takes (line speed, q2 rate), shape ({TASK_ACTION_SIZE},); "
                             "state unchanged")
        a = real_action(action, TASK_ACTION_SIZE, "task-space fractions (line speed, q2 rate)")
        for j, v in enumerate(a):
            if not math.isfinite(v):
                raise ValueError(f"action[{j}] = {v!r} is not finite (allowed range [-1, 1]); state unchanged")
            a[j] = -1.0 if v < -1.0 else (min(v, 1.0))  # clipped like Gymnasium's Box actions
        q = self._q if self.simulation.name == "analytic" else self.settled_joints.tolist()
        return self.task_map.joint_action_single(q, a[0], a[1], self.line.line0)

    def _with_goals(self, obs: np.ndarray) -> dict:
        """Goal mode's observation: the vector part and the goals of the current tip."""
        achieved, desired = self.goals()
        return {"observation": obs, "achieved_goal": achieved, "desired_goal": desired}


class Sph4StraightPathGoalEnv(Sph4StraightPathEnv):
    """The env with ``observation_mode="goal"``: a ``Dict`` observation and :meth:`compute_reward` for HER.

    A separate class because checkers (SB3's among them) treat any env with a ``compute_reward`` method
    as goal-conditioned.
    """

    def __init__(self, **kwargs):
        kwargs.setdefault("observation_mode", "goal")
        if kwargs["observation_mode"] != "goal":
            raise ValueError("Sph4StraightPathGoalEnv needs observation_mode='goal'")
        super().__init__(**kwargs)

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """The reward of ``observation_mode="goal"``, for any goal, from the goals alone (vectorized).

        :func:`sph4_env.reward.goal_reward` of the tip (``achieved_goal``), the goal point and the segment start
        (``desired_goal``): what HER relabels with. A relabelled ``desired_goal`` is a later ``achieved_goal``
        of the episode, whose start is the episode's, so the reward is that of the same line ending at the
        relabelled point.

        Args:
            achieved_goal: (..., 6) [tip, segment start] / R, as in the observation (:data:`~sph4_env.params.GOAL`).
            desired_goal: (..., 6) [goal, segment start] / R.
            info: ignored (accepted for the ``GoalEnv`` signature; SB3's HER passes a list of dicts, or
                nothing useful when it keeps none).
        Returns:
            (...) float64 rewards.
        """
        return goal_reward_of_goals(self.params, achieved_goal, desired_goal)


def real_action(action, size: int = N_JOINTS, what: str = "joint-velocity fractions") -> list[float]:
    """``action`` as ``size`` plain floats (unclipped), or a ``ValueError`` / ``TypeError`` that says which value is
    wrong: a shape other than (size,), a complex or non-numeric value (actions are real ``what`` in [-1, 1])."""
    try:
        arr = np.asarray(action)
    except (TypeError, ValueError) as err:  # ragged lists
        raise ValueError(f"action = {action!r} is not an array of {size} numbers ({err})") from None
    if arr.dtype.kind == "c":
        raise TypeError(f"action = {arr.tolist()!r} is complex: an action is {size} real {what} "
                        "in [-1, 1]; state unchanged")
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"action = {action!r} has dtype {arr.dtype}: an action is {size} real numbers in [-1, 1]; "
                        "state unchanged")
    if arr.size != size:
        raise ValueError(f"action must have shape ({size},), got {np.shape(action)}")
    return arr.astype(np.float64).reshape(-1).tolist()


def make_env(**kwargs) -> Sph4StraightPathEnv:
    """Entry point for ``gymnasium.make``: an unknown keyword is a TypeError that lists the valid ones.

    Returns :class:`Sph4StraightPathGoalEnv` for ``observation_mode="goal"``, else the plain env.
    """
    valid = [p for p in inspect.signature(Sph4StraightPathEnv.__init__).parameters if p != "self"]
    refuse_unknown_keywords("Sph4StraightPath-v0", kwargs, valid)
    if kwargs.get("observation_mode") == "goal":
        return Sph4StraightPathGoalEnv(**kwargs)
    return Sph4StraightPathEnv(**kwargs)
