"""``paper_ik_learned``: the servo-steered closed loop with its plant's sag inferred by a learned adaptation module.

``paper_ik_servo`` steers by the settled joints of the *design* (the servo targets less the design's gravity sag);
on a plant that departs from the design (heavier parts, a payload, slower servos) those are wrong, and the
oracle (``paper_ik_oracle``), which knows the plant, steers by the plant's own. A plant of this arm sags by
``a · design sag(q) + b · sag of 1 kg at the tip(q)`` with ``a = m s²``, ``b = p s²`` (parts ``m`` times heavier, a
payload of ``p`` kg, servos ``s`` times slower: :mod:`agents.trackers.sag`), so knowing the plant's sag is knowing
two numbers that stay fixed through an episode. This tracker infers them from what it has seen of its arm so far,
the way RMA's adaptation module infers the environment's extrinsics from a history of proprioception: a small MLP
(:class:`SagEstimator`) reads the last ``history`` control steps of

    [servo error less the design's sag (4), the commanded target step (4), cos q3, sin q3, q4 / 100 mm,
     the design's sag (3: q2–q4), the sag of 1 kg at the tip (3), present]

(:class:`SagHistory`; ``present`` is 0 for the slots before the episode's first step) and returns ``(â, b̂)``
(before the first step, when nothing of the arm has been seen yet, the design's ``(1, 0)``); the closed loop (:class:`~agents.trackers.paper_ik.ClosedLoopTracker`) steers by ``targets − â · design sag(q) −
b̂ · sag of 1 kg(q)``. The estimator is trained by regression on the plant's true ``(a, b)``, which a simulator
knows, over plants drawn from a distribution and the states the tracker visits (DAgger:
:mod:`agents.training.adaptation`). Inference is numpy (the weights are a ``.npz``; no torch at run time). On the
analytic backend there is no sag: it is ``paper_ik``.

The estimator knows the designs it was trained for (its training config, in the file): one design, or a box of
them (:mod:`agents.trackers.design_domain`: servos tuned for another lag, other part masses, another force margin,
the timestep that goes with the lag), in which case the design is its input beside the history
(:func:`~agents.trackers.design_domain.design_vector`). An env whose design lies outside
(:meth:`~sph4_env.params.EnvParams.design`, :meth:`SagEstimator.outside`) is outside what it learned, so the tracker
does not extrapolate there in silence: it warns and steers as ``paper_ik_adaptive`` does
(``outside_design="adaptive"``, the default), or refuses (``outside_design="refuse"``).

*It knows where it stands.* A plant outside the training plants (another delay, a payload never seen) can still
make the module wrong, and then the tip leaves the line. So ``paper_ik_adaptive``'s estimator runs beside the module
from every episode's start, and the tracker watches the tip the encoders show (the forward kinematics of the joints
read, what a controller has): once its distance from the line, averaged over :data:`CHECK_WINDOW` steps from step
:data:`CHECK_AFTER` on, exceeds a threshold, the rest of the episode is steered by the adaptive loop's estimate
(warm: made from the same steps). The threshold is calibrated where the module was trained
(:func:`agents.training.adaptation.calibrate_check`: a high quantile of the training episodes' largest such distance,
kept in the estimator file), and it depends on what the module believes: one threshold per bin of its estimate ``â``
(:data:`CHECK_A_EDGES`), since a plant that sags much deviates more than one that sags little, whoever steers. A
module that believes its plant is light and stiff while the tip leaves the line by more than such plants ever did
in training is then caught, where a single threshold, set by the training domain's heaviest and slowest corners,
would let it be. And where the loop stands still (it believes the arm has arrived) for :data:`STALL_STEPS` steps
while the measured tip is farther from the goal than the success tolerance, the module's sag estimate is wrong
along the line, which the distance from the line does not show: that too hands the episode over.
:attr:`LearnedAdaptiveTracker.handing` says which arms are handed over, :attr:`LearnedAdaptiveTracker.handover_rate`
how often it happened; ``check="off"`` lets the module steer whatever it sees (DAgger's collection, the ablation).

Units: joints [rad, mm, rad, mm]; ``a`` a factor, ``b`` kg.
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import ClassVar

import numpy as np

from agents.support.errors import UserError
from agents.support.shipped import models_dir
from sph4_env.arm import short_way
from sph4_env.files import atomic_path
from sph4_env.kinematics import forward
from sph4_env.params import EnvParams
from sph4_env.tasks import Task

from .adaptive import AdaptiveTracker
from .base import Tracker
from .design_domain import DesignDistribution, design_vector, slowest_lag_fraction
from .paper_ik import closed_loop_tracker
from .sag import SagModels

__all__ = ["CHECKS", "CHECK_AFTER", "CHECK_A_EDGES", "CHECK_WINDOW", "DEFAULT_DESIGNS_ESTIMATOR", "DEFAULT_ESTIMATOR",
           "DEFAULT_ESTIMATORS", "FEATURES", "LATENT", "OUTSIDE_DESIGN", "SHIPPED_ESTIMATORS", "STALL_STEPS", "STILL",
           "EstimatorError", "LearnedAdaptiveTracker", "SagEstimator", "SagHistory", "check_bin"]

#: The shipped estimators: the default design's specialist (``models/adaptation_mujoco/``), the tracker's default,
#: and the module trained over a box of designs (``models/adaptation_mujoco_designs/``), opt-in
#: (``estimator=SHIPPED_ESTIMATORS``: the first whose designs hold the env's). Not the default because, measured on
#: ``configs/plants/designs.yaml``, it is less precise than the adaptive loop on fast-servo designs
#: (``models/adaptation_mujoco_designs/README.md``), and the adaptive loop is what the specialist hands over to.
DEFAULT_ESTIMATOR = models_dir() / "adaptation_mujoco" / "estimator.npz"
DEFAULT_DESIGNS_ESTIMATOR = models_dir() / "adaptation_mujoco_designs" / "estimator.npz"
DEFAULT_ESTIMATORS = (DEFAULT_ESTIMATOR,)
SHIPPED_ESTIMATORS = (DEFAULT_ESTIMATOR, DEFAULT_DESIGNS_ESTIMATOR)
#: Inputs per step of history.
FEATURES = 18
#: The estimator's outputs: the plant's (a, b).
LATENT = 2
#: What :class:`LearnedAdaptiveTracker` does on a design its estimator was not trained for.
OUTSIDE_DESIGN = ("adaptive", "refuse")
#: Its validity checks: the tip the encoders show against the line (``"measured"``), or none (``"off"``).
CHECKS = ("measured", "off")
#: Steps over which the check averages the measured deviation, and the steps of an episode before it counts (the
#: arm starts at rest on its targets and sags into its load first).
CHECK_WINDOW, CHECK_AFTER = 5, 6
#: Steps the loop may stand still (every action below :data:`STILL`) short of the goal, as measured, before the check
#: hands over: the module believes the arm has arrived where the encoders say it has not.
STALL_STEPS, STILL = 3, 1e-3
#: The check's threshold depends on what the module believes of its plant: the bins of its estimate ``â`` (the
#: factor on the design's sag) that the calibration gives a threshold each (√2 apart around the design's 1).
CHECK_A_EDGES = (0.0, 0.5, 0.71, 1.0, 1.41, 2.0, 2.83, 4.0, 5.66, 8.0, 11.3, math.inf)


class EstimatorError(UserError, ValueError):
    """A sag estimator file that is missing, unreadable, cut short, not an estimator or holds non-finite weights;
    or a design it was not trained for, with ``outside_design="refuse"`` (the message names the file or the fields)."""


class SagHistory:
    """The last ``history`` steps' inputs of N arms, newest last, and the design's: ``(N, history · FEATURES + D)``
    float64.

    Args:
        num_envs: N.
        history: Steps kept (>= 1).
        sag: The design's sag shapes (:class:`~agents.trackers.sag.SagModels`).
        design: The design's D inputs (a module trained over designs), or None.
    """

    def __init__(self, num_envs: int, history: int, sag: SagModels, design: np.ndarray | None = None):
        self.num_envs, self.history, self.sag = int(num_envs), int(history), sag
        self.buffer = np.zeros((self.num_envs, self.history, FEATURES))
        self._targets = np.zeros((self.num_envs, 4))
        #: The design's inputs appended to every row ((D,): :func:`~agents.trackers.design_domain.design_vector`), or
        #: none (D = 0: a module trained on one design).
        self.design = np.zeros(0) if design is None else np.asarray(design, dtype=np.float64).reshape(-1)

    def reset(self, idx: np.ndarray, q0: np.ndarray) -> None:
        """Arms ``idx`` (k,) begin an episode at rest at ``q0`` (k, 4) with their targets there."""
        self.buffer[idx] = 0.0
        self._targets[idx] = q0

    def push(self, targets: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Add the step read now (servo targets and joints (N, 4)); returns the inputs (N, history · FEATURES)."""
        error = targets - q
        error[:, 0] = short_way(error[:, 0])
        step = targets - self._targets
        step[:, 0] = short_way(step[:, 0])
        self._targets = targets.copy()
        design = self.sag.design_sag(q)
        row = np.concatenate([error - design, step, np.cos(q[:, 2:3]), np.sin(q[:, 2:3]), q[:, 3:4] / 100.0,
                              design[:, 1:], self.sag.per_kg_sag(q)[:, 1:], np.ones((self.num_envs, 1))], axis=1)
        self.buffer[:, :-1] = self.buffer[:, 1:]
        self.buffer[:, -1] = row
        flat = self.buffer.reshape(self.num_envs, -1)
        if not self.design.size:
            return flat
        return np.concatenate([flat, np.broadcast_to(self.design, (self.num_envs, self.design.size))], axis=1)


class SagEstimator:
    """An MLP ``inputs (N, history · FEATURES) -> (â, b̂) (N, 2)``: tanh hidden layers, a linear output, inputs and
    outputs standardised with the training data's statistics. Numpy only.

    Args:
        weights: ``[(W, b), ...]`` per layer, ``W`` (n_in, n_out).
        x_mean, x_std: The inputs' statistics (n_in,).
        y_mean, y_std: The outputs' statistics (2,).
        history: Steps of input (the inputs are ``history · FEATURES + design_inputs`` long).
        activation: Of the hidden layers: ``"relu"`` or ``"tanh"``.
        meta: What made it (the training config, its figures), kept in the file.
        design_inputs: Inputs after the history that say the design (0: a module trained on one design; else
            :func:`~agents.trackers.design_domain.design_vector`'s).
    """

    ACTIVATIONS: ClassVar[dict] = {"relu": lambda h: np.maximum(h, 0.0), "tanh": np.tanh}

    def __init__(self, weights: Sequence[tuple[np.ndarray, np.ndarray]], x_mean: np.ndarray, x_std: np.ndarray,
                 y_mean: np.ndarray, y_std: np.ndarray, history: int, activation: str = "relu",
                 meta: Mapping | None = None, design_inputs: int = 0):
        if activation not in self.ACTIVATIONS:
            raise ValueError(f"activation = {activation!r} is not one of {list(self.ACTIVATIONS)}")
        self.activation, self._act = activation, self.ACTIVATIONS[activation]
        self.weights = [(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64)) for w, b in weights]
        self.x_mean, self.x_std = np.asarray(x_mean, np.float64), np.asarray(x_std, np.float64)
        self.y_mean, self.y_std = np.asarray(y_mean, np.float64), np.asarray(y_std, np.float64)
        self.history, self.meta, self.design_inputs = int(history), dict(meta or {}), int(design_inputs)
        n_in = self.history * FEATURES + self.design_inputs
        if self.weights[0][0].shape[0] != n_in or self.x_mean.shape != (n_in,) or self.weights[-1][0].shape[1] != LATENT:
            raise ValueError(f"an estimator of history {self.history} and {self.design_inputs} design inputs takes {n_in} "
                             f"inputs and gives {LATENT} outputs; these weights take {self.weights[0][0].shape[0]} and "
                             f"give {self.weights[-1][0].shape[1]}")

    def __call__(self, inputs: np.ndarray) -> np.ndarray:
        h = (np.asarray(inputs, dtype=np.float64) - self.x_mean) / self.x_std
        for w, b in self.weights[:-1]:
            h = self._act(h @ w + b)
        w, b = self.weights[-1]
        return (h @ w + b) * self.y_std + self.y_mean

    def save(self, path: str | os.PathLike) -> Path:
        """Write the estimator to ``path`` (``.npz``, atomically)."""
        arrays = {f"W{i}": w for i, (w, _) in enumerate(self.weights)}
        arrays |= {f"b{i}": b for i, (_, b) in enumerate(self.weights)}
        arrays |= {"x_mean": self.x_mean, "x_std": self.x_std, "y_mean": self.y_mean, "y_std": self.y_std,
                   "history": np.array(self.history), "activation": np.array(self.activation),
                   "design_inputs": np.array(self.design_inputs),
                   "meta": np.array(json.dumps(self.meta, default=str))}
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, **arrays)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> SagEstimator:
        """Read :meth:`save`'s file (plain arrays: no pickle).

        Raises:
            EstimatorError: (a ``ValueError``) a file that is missing, unreadable, cut short or not an estimator, or
                whose weights or statistics are not all finite (naming it).
        """
        path = Path(path)
        if not path.is_file():
            raise EstimatorError(f"sag estimator {path} does not exist (sph4-train-adaptation writes one)")
        try:
            with np.load(path, allow_pickle=False) as data:
                layers = sum(1 for k in data.files if k.startswith("W"))
                weights = [(data[f"W{i}"], data[f"b{i}"]) for i in range(layers)]
                design_inputs = int(data["design_inputs"]) if "design_inputs" in data.files else 0  # older files: none
                estimator = cls(weights, data["x_mean"], data["x_std"], data["y_mean"], data["y_std"],
                                int(data["history"]), str(data["activation"]), json.loads(str(data["meta"])),
                                design_inputs)
        except (OSError, EOFError, zipfile.BadZipFile, KeyError, ValueError, IndexError, TypeError) as err:
            # BadZipFile / EOFError: a file cut short (a copy or a save interrupted); ValueError: pickled or bad arrays
            raise EstimatorError(f"{path} is not a sag estimator ({type(err).__name__}: {err})") from None
        arrays = [a for pair in estimator.weights for a in pair]
        arrays += [estimator.x_mean, estimator.x_std, estimator.y_mean, estimator.y_std]
        if not all(np.isfinite(a).all() for a in arrays) or not (estimator.x_std > 0).all():
            raise EstimatorError(f"{path} is not a usable sag estimator: its weights or statistics are not all finite "
                                 "(or a standard deviation is not > 0); train it again (sph4-train-adaptation)")
        return estimator

    def trained_design(self) -> dict | None:
        """The design (:meth:`~sph4_env.params.EnvParams.design`) of the env it was trained on, from its training
        config; ``None`` for an estimator whose file does not say."""
        env = (self.meta.get("config") or {}).get("env")
        if not isinstance(env, Mapping):
            return None
        known = {f.name for f in fields(EnvParams)}  # the vector env's own keywords aside
        return EnvParams.from_kwargs(**{k: v for k, v in env.items() if k in known and k != "plant_distribution"}
                                     ).design()

    def trained_designs(self) -> DesignDistribution | None:
        """The box of designs it was trained over (its config's ``design_distribution``), or None (one design)."""
        return DesignDistribution.from_option((self.meta.get("config") or {}).get("design_distribution"))

    def outside(self, design: Mapping) -> str:
        """Where ``design`` (:meth:`~sph4_env.params.EnvParams.design`) lies outside what it was trained on (``""``:
        inside; also for a file that does not say what it was trained on)."""
        trained = self.trained_design()
        if trained is None:
            return ""
        box = self.trained_designs()
        if box is None:
            return _design_difference(trained, design)
        return box.outside(design, trained, slowest_lag_fraction(self.meta["config"]["env"]))


class LearnedAdaptiveTracker(Tracker):
    """The closed loop steered by the settled joints of the plant its module infers (see the module docstring).

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams` (its ``mujoco_options`` less their plant fields are
            the design).
        num_envs: N.
        estimator: A :class:`SagEstimator` or the path of one, or several: the first whose trained designs hold the
            env's is used (default: :data:`DEFAULT_ESTIMATORS`, the default design's specialist;
            :data:`SHIPPED_ESTIMATORS` adds the module trained over a box of designs).
        outside_design: On a design other than the one the estimator was trained for: ``"adaptive"`` (warn, and steer
            as ``paper_ik_adaptive`` does: :attr:`handed_over`) or ``"refuse"`` (:class:`EstimatorError`).
        check: ``"measured"`` (the default): the validity check of the module docstring hands an episode over to
            the adaptive loop when the tip the encoders show leaves the line by more than the threshold (mean of the
            last :data:`CHECK_WINDOW` steps), or when the loop stands still short of the goal as measured;
            ``"off"``: never (the module steers whatever it sees: DAgger's collection, the ablation).
        check_threshold_mm: The check's threshold, mm (> 0), the same whatever the module believes; default the
            estimator's calibration (its file's ``meta["check"]``: a threshold per bin of the estimate ``â``,
            :data:`CHECK_A_EDGES`), or the env's success tolerance for a file that has none.
        clik_options, ``**options``: As :class:`~agents.trackers.paper_ik.PaperIKTracker`'s.

    Attributes:
        handed_over: The adaptive loop this tracker hands *every* episode to, on a design its estimator was not
            trained for (else None).
        handing: (N,) bool: which arms the adaptive loop steers in this episode (the design, or the check fired).
        episodes, handovers: Episodes begun, and of them those handed over (by the design or by the check), since
            construction: :attr:`handover_rate` is their ratio.

    Raises:
        EstimatorError: (MuJoCo) an estimator file that is missing or not a usable estimator; a design outside its
            training with ``outside_design="refuse"``.
    """

    name = "paper_ik_learned"
    steers_by = "servo_readings"

    def __init__(self, params, num_envs: int = 1, *,
                 estimator: SagEstimator | str | os.PathLike | Sequence[SagEstimator | str | os.PathLike] | None = None,
                 outside_design: str = "adaptive", check: str = "measured", check_threshold_mm: float | None = None,
                 clik_options: dict | None = None, **options):
        if outside_design not in OUTSIDE_DESIGN:
            raise ValueError(f"outside_design = {outside_design!r} is not one of {list(OUTSIDE_DESIGN)}")
        if check not in CHECKS:
            raise ValueError(f"check = {check!r} is not one of {list(CHECKS)}")
        if check_threshold_mm is not None and not (np.isfinite(check_threshold_mm) and check_threshold_mm > 0):
            raise ValueError(f"check_threshold_mm = {check_threshold_mm!r} must be a finite number > 0 mm")
        self.num_envs, self.arm = int(num_envs), params.arm
        self.law = closed_loop_tracker(params, self.num_envs, clik_options, **options)
        self.dynamic = params.backend == "mujoco"
        self.estimator = None
        self.handed_over: AdaptiveTracker | None = None
        self.check = check
        self.handing = np.zeros(self.num_envs, dtype=bool)
        self.episodes = self.handovers = 0
        if self.dynamic:
            self.estimator, outside = _choose_estimator(DEFAULT_ESTIMATORS if estimator is None else estimator,
                                                        params.design())
            # the adaptive loop runs beside the module from every episode's start, so that a hand-over mid-episode
            # finds it warm (its estimate made from the same steps)
            self.fallback = AdaptiveTracker(params, self.num_envs, clik_options=clik_options, **options)
            if outside:
                message = (f"paper_ik_learned's estimator was trained for another design than this env's ({outside}): "
                           "it would extrapolate")
                if outside_design == "refuse":
                    raise EstimatorError(f"{message}; train one for this design (sph4-train-adaptation with these "
                                         "mujoco_options), or pass outside_design='adaptive'")
                warnings.warn(f"{message}, so it steers as paper_ik_adaptive does", stacklevel=2)
                self.handed_over = self.fallback
            self.sag = SagModels(params)
            design = design_vector(params.design()) if self.estimator.design_inputs else None
            if design is not None and design.size != self.estimator.design_inputs:
                raise EstimatorError(f"the estimator takes {self.estimator.design_inputs} design inputs; this package "
                                     f"gives {design.size}: train it again (sph4-train-adaptation)")
            self.inputs = SagHistory(self.num_envs, self.estimator.history, self.sag, design)
            calibration = self.estimator.meta.get("check") or {}
            calibrated = calibration.get("threshold_mm")
            self.check_threshold_mm = float(check_threshold_mm if check_threshold_mm is not None
                                            else calibrated if calibrated is not None else params.success_tolerance)
            #: The threshold per bin of the estimate â (:data:`CHECK_A_EDGES`), mm: the calibration's, where it gives
            #: one per bin and no threshold is passed; else :attr:`check_threshold_mm` in every bin.
            per_bin = calibration.get("thresholds_mm") if check_threshold_mm is None else None
            self.check_thresholds_mm = np.array(
                [self.check_threshold_mm if t is None else float(t) for t in per_bin] if per_bin
                else [self.check_threshold_mm] * (len(CHECK_A_EDGES) - 1))
        #: (N, 2): the plants' (a, b) as last inferred (the design's (1, 0) before the first step).
        self.latent = np.tile([1.0, 0.0], (self.num_envs, 1))
        self._age = np.zeros(self.num_envs, dtype=np.intp)  # steps since the arm's task began
        self._measured = np.zeros((self.num_envs, CHECK_WINDOW))  # the last steps' measured deviations, mm
        self._start, self._axis = np.zeros((self.num_envs, 3)), np.zeros((self.num_envs, 3))
        self._goal = np.zeros((self.num_envs, 3))
        self._still = np.zeros(self.num_envs, dtype=np.intp)  # steps the loop has stood still, in a row
        self.tolerance = params.success_tolerance

    @property
    def handover_rate(self) -> float:
        """The share of the episodes begun that the adaptive loop steered (from their start, or from when the check
        fired); 0 before any."""
        return self.handovers / self.episodes if self.episodes else 0.0

    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        self.episodes += len(idx)
        if self.handed_over is not None:
            self.handed_over.reset(idx, tasks)
            self.handing[idx] = True
            self.handovers += len(idx)
            return
        q0 = np.array([t.q_initial for t in tasks]).reshape(-1, 4)
        q_goal = np.array([t.q_goal for t in tasks]).reshape(-1, 4)
        self.law.reset(idx, q0, q_goal)
        if self.dynamic:
            self.fallback.reset(idx, tasks)
            self.inputs.reset(idx, q0)
            start, end = forward(q0, spec=self.arm), forward(q_goal, spec=self.arm)
            self._start[idx], self._axis[idx] = start, (end - start) / np.linalg.norm(end - start, axis=1, keepdims=True)
            self._goal[idx] = end
            self._still[idx] = 0
        self.latent[idx] = [1.0, 0.0]
        self._age[idx] = 0
        self._measured[idx] = 0.0
        self.handing[idx] = False

    def settled(self, readings: np.ndarray, latent: np.ndarray) -> np.ndarray:
        """The joints it steers by (N, 4): the targets of ``readings`` (N, 8) less the sag of the plants ``latent``
        (N, 2) at the joints read."""
        targets, q = readings[:, :4], readings[:, 4:]
        if not self.dynamic:
            return q
        return targets - self.sag.plant_sag(q, latent[:, 0], latent[:, 1])

    def reference(self, readings: np.ndarray) -> np.ndarray:
        """The joints (N, 4) it steered by in its last :meth:`act` (its estimate then) for ``readings`` (N, 8)."""
        if self.handed_over is not None:
            return self.handed_over.reference(readings)
        readings = np.asarray(readings, dtype=np.float64)
        own = self.settled(readings, self.latent)
        if not self.dynamic:
            return own
        return np.where(self.handing[:, None], self.fallback.reference(readings), own)

    def infer(self, readings: np.ndarray) -> np.ndarray:
        """Take the step read now (``readings`` (N, 8)) into the history and return ``(â, b̂)`` (N, 2)."""
        if self.dynamic:
            readings = np.asarray(readings, dtype=np.float64)
            inferred = self.estimator(self.inputs.push(readings[:, :4], readings[:, 4:]))
            # nothing seen yet, or an estimate that is not a number (inputs far outside training): the design
            seen = (self._age > 0)[:, None] & np.isfinite(inferred).all(axis=1, keepdims=True)
            self.latent = np.where(seen, inferred, [1.0, 0.0])
            self._age += 1
        return self.latent

    def measured_deviation(self, q: np.ndarray) -> np.ndarray:
        """The distance (N,) mm of the tip the encoders show (the forward kinematics of the joints read ``q``
        (N, 4)) from each arm's line: what the check compares with its threshold."""
        offset = forward(q, spec=self.arm) - self._start
        along = np.einsum("ni,ni->n", offset, self._axis)
        return np.linalg.norm(offset - along[:, None] * self._axis, axis=1)

    def _stalled(self, q: np.ndarray, action: np.ndarray) -> None:
        """Hand over the arms whose loop has stood still for :data:`STALL_STEPS` steps while the tip the encoders show
        is farther from the goal than the success tolerance: the module's settled joints say the arm is there, the
        measurement says it is not (a sag estimate wrong along the line, which the distance from it does not show)."""
        self._still = np.where(np.abs(action).max(axis=1) < STILL, self._still + 1, 0)
        short = np.linalg.norm(forward(q, spec=self.arm) - self._goal, axis=1) > self.tolerance
        fired = (self._still >= STALL_STEPS) & short & ~self.handing
        if fired.any():
            self.handing |= fired
            self.handovers += int(fired.sum())

    def _check(self, q: np.ndarray) -> None:
        """Hand over the arms whose tip, as measured, has left the line by more than the threshold of their estimate's
        bin over the last :data:`CHECK_WINDOW` steps, once the servos have settled into their load
        (:data:`CHECK_AFTER` steps)."""
        self._measured[:, :-1] = self._measured[:, 1:]
        self._measured[:, -1] = self.measured_deviation(q)
        ready = self._age >= CHECK_AFTER + CHECK_WINDOW
        threshold = self.check_thresholds_mm[check_bin(self.latent[:, 0])]
        fired = ready & ~self.handing & (self._measured.mean(axis=1) > threshold)
        if fired.any():
            self.handing |= fired
            self.handovers += int(fired.sum())

    def act(self, readings: np.ndarray) -> np.ndarray:
        readings = np.asarray(readings, dtype=np.float64)
        if readings.shape != (self.num_envs, 8):
            raise ValueError(f"servo readings must have shape ({self.num_envs}, 8), got {readings.shape}")
        if self.handed_over is not None:
            return self.handed_over.act(readings)
        own = self.settled(readings, self.infer(readings))
        if not self.dynamic or self.check == "off":  # nothing to hand over to: the fallback need not keep up
            return self.law.act(own)
        adaptive = self.fallback.observe(readings)
        if self.check == "measured":
            self._check(readings[:, 4:])
        action = self.law.act(np.where(self.handing[:, None], adaptive, own))
        if self.check == "measured" and not self.handing.all():
            self._stalled(readings[:, 4:], action)
            if self.handing.any():  # handed over just now: this step's action is the adaptive loop's already
                action = self.law.act(np.where(self.handing[:, None], adaptive, own))
        return action


def _choose_estimator(given, design: Mapping) -> tuple[SagEstimator, str]:
    """The first of ``given`` (an estimator, a path, or a sequence of them) whose trained designs hold ``design``,
    and ``""``; or, if none does, the last and where the design lies outside it."""
    candidates = [given] if isinstance(given, (SagEstimator, str, os.PathLike)) else list(given)
    if not candidates:
        raise EstimatorError("no sag estimator given")
    for candidate in candidates:
        estimator = candidate if isinstance(candidate, SagEstimator) else SagEstimator.load(candidate)
        outside = estimator.outside(design)
        if not outside:
            return estimator, ""
    return estimator, outside


def check_bin(a: np.ndarray) -> np.ndarray:
    """The bin (N,) ints of :data:`CHECK_A_EDGES` of the estimates ``a`` (N,)."""
    return np.clip(np.searchsorted(CHECK_A_EDGES, np.asarray(a, dtype=np.float64), side="right") - 1, 0,
                   len(CHECK_A_EDGES) - 2)


def _design_difference(trained: Mapping | None, design: Mapping) -> str:
    """The fields in which ``design`` differs from ``trained`` (``"servo_lag 0.05 (trained: 0.025)"``), or ``""``
    where they agree or the estimator does not say what it was trained for."""
    if trained is None:
        return ""
    return ", ".join(f"{k} {design.get(k)!r} (trained: {trained.get(k)!r})"
                     for k in sorted(set(trained) | set(design)) if trained.get(k) != design.get(k))
