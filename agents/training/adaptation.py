"""Training ``paper_ik_learned``'s adaptation module (:class:`~agents.trackers.learned.SagEstimator`) by DAgger on
privileged labels.

In simulation the plant is known, so what a real controller lacks — the two numbers ``(a, b)`` its plant's sag is
made of (:mod:`agents.trackers.sag`) — is a label at every step. Training is regression on them (RMA's second
phase, with the oracle ``paper_ik_oracle`` in the role of the privileged policy):

1. *Round 0*: the oracle drives the native vector env, every sub-env on a plant of the ``plant_distribution``
   pool drawn per episode; each step's history inputs (:class:`~agents.trackers.learned.SagHistory`) and the
   plant's ``(a, b)`` are recorded, and the MLP is fitted to them.
2. *Rounds 1…R−1*: the learned tracker itself drives (its own estimates steer the arm, so the states are the
   ones it will meet), the data are aggregated and the MLP refitted from scratch on all of them.

Every round is saved (its data, the estimator, ``progress.csv``) before the next begins, atomically; an
interrupted run resumes at the first round it has not saved and ends with the same estimator as an uninterrupted
one (each round seeds its envs and its fit from ``seed`` and its index). :func:`train_adaptation` writes
``estimator.npz`` (the last round's), ``config.yaml`` and ``summary.json`` into the run folder.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
import warnings
import zipfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import yaml
from gymnasium.vector import AutoresetMode

from agents.support.errors import Interrupted, UserError
from agents.support.progress import Progress
from agents.support.shipped import recipe_path, resolve_recipe
from agents.trackers.design_domain import DesignDistribution, design_vector, slowest_lag_fraction
from agents.trackers.learned import FEATURES, LATENT, LearnedAdaptiveTracker, SagEstimator, SagHistory
from agents.trackers.paper_ik import PaperIKTracker
from agents.trackers.sag import SagModels, sag_latent
from sph4_env.files import atomic_write_bytes, atomic_write_text, output_folder, remove_held
from sph4_env.params import EnvParams
from sph4_env.streams import SharedStream
from sph4_env.vector_env import Sph4StraightPathVectorEnv

__all__ = ["DEFAULT_ADAPTATION_CONFIG", "AdaptationConfig", "AdaptationConfigError", "calibrate_check", "collect", "fit",
           "load_adaptation_config", "resume_adaptation_config", "train_adaptation"]

#: The shipped module's config.
DEFAULT_ADAPTATION_CONFIG = recipe_path("adaptation/mujoco")
#: The files of a run folder (what --force replaces).
RUN_FILES = ("estimator.npz", "config.yaml", "summary.json", "progress.csv", "rounds")


class AdaptationConfigError(UserError, ValueError):
    """A config value outside its range (the message names the key, the value and the range)."""


@dataclass
class AdaptationConfig:
    """An adaptation run: the envs it collects on and the estimator it fits.

    Attributes:
        env: Keywords of the native vector env (``backend: mujoco`` and a ``plant_distribution`` needed).
        history: Control steps the estimator sees (>= 1; 1: the present step only).
        hidden: Hidden layer widths of the MLP.
        activation: Of its hidden layers: ``relu`` or ``tanh``.
        n_envs: Sub-envs collecting at once.
        rounds: DAgger rounds (>= 1: round 0 the oracle drives, then the learned tracker).
        steps_per_round: Control steps of every sub-env per round (each round adds ``n_envs`` x this samples).
        epochs, batch_size, learning_rate: The fit (Adam, the learning rate falling linearly to a tenth).
        validation_fraction: Share of the samples held out to report the fit on.
        seed: Seeds the envs (round r: ``seed + 1000 r``) and the fit (``seed + r``).
        torch_threads: ``torch.set_num_threads`` for the fit.
        design_distribution: The designs to train over (:class:`~agents.trackers.design_domain.DesignDistribution`:
            ``ranges`` of design fields, ``designs`` drawn once, ``seed``, ``design_probability``), each with the
            ``plant_distribution``'s plants on top; the module then takes the design as an input. None: ``env``'s
            design only.
        design_input: Whether the module is told the design (with ``design_distribution``; False: the ablation
            that must infer it from the history alone).
        check_quantile: The validity check's thresholds (``paper_ik_learned``'s ``check``, one per bin of the
            module's estimate) are this quantile of the episodes' largest measured deviation (mean of
            :data:`~agents.trackers.learned.CHECK_WINDOW` steps) on the training plants, the final estimator driving
            (:func:`calibrate_check`): about ``1 − check_quantile`` of the training domain's episodes are handed over
            per bin, and one where the module does worse than on any training plant it took for alike is. In (0, 1].
    """

    env: dict = field(default_factory=dict)
    history: int = 8
    hidden: list[int] = field(default_factory=lambda: [256, 256, 256])
    activation: str = "relu"
    n_envs: int = 256
    rounds: int = 3
    steps_per_round: int = 300
    epochs: int = 20
    batch_size: int = 1024
    learning_rate: float = 1e-3
    validation_fraction: float = 0.1
    seed: int = 0
    torch_threads: int = 2
    check_quantile: float = 0.99
    design_distribution: dict | None = None
    design_input: bool = True

    def __post_init__(self) -> None:
        checks = {"history": (1, 64), "n_envs": (1, 100_000), "rounds": (1, 100), "steps_per_round": (1, 10**6),
                  "epochs": (1, 10_000), "batch_size": (1, 10**7), "seed": (0, 2**31 - 1), "torch_threads": (0, 1024)}
        for key, (low, high) in checks.items():
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise AdaptationConfigError(f"config key {key} = {value!r} must be an integer in [{low}, {high}]")
        if not (isinstance(self.hidden, list) and self.hidden
                and all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in self.hidden)):
            raise AdaptationConfigError(f"config key hidden = {self.hidden!r} must be a non-empty list of widths >= 1")
        if self.activation not in SagEstimator.ACTIVATIONS:
            raise AdaptationConfigError(f"config key activation = {self.activation!r} is not one of "
                                        f"{list(SagEstimator.ACTIVATIONS)}")
        if not (isinstance(self.learning_rate, (int, float)) and math.isfinite(self.learning_rate)
                and self.learning_rate > 0):
            raise AdaptationConfigError(f"config key learning_rate = {self.learning_rate!r} must be > 0")
        if not (isinstance(self.validation_fraction, (int, float)) and 0.0 <= self.validation_fraction < 0.5):
            raise AdaptationConfigError(f"config key validation_fraction = {self.validation_fraction!r} must be in "
                                        "[0, 0.5)")
        if not (isinstance(self.check_quantile, (int, float)) and not isinstance(self.check_quantile, bool)
                and 0.0 < self.check_quantile <= 1.0):
            raise AdaptationConfigError(f"config key check_quantile = {self.check_quantile!r} must be in (0, 1]")
        try:
            box = DesignDistribution.from_option(self.design_distribution)
        except (TypeError, ValueError) as err:
            raise AdaptationConfigError(f"config key {err}") from None
        if not isinstance(self.design_input, bool):
            raise AdaptationConfigError(f"config key design_input = {self.design_input!r} must be true or false")
        if box is not None and self.n_envs < box.designs:
            raise AdaptationConfigError(f"config key n_envs = {self.n_envs} must be >= design_distribution designs = "
                                        f"{box.designs} (every design collects on a sub-env at least)")
        if not isinstance(self.env, dict) or self.env.get("backend") != "mujoco" \
                or not self.env.get("plant_distribution"):
            raise AdaptationConfigError(f"config key env = {self.env!r} needs backend: mujoco and a "
                                        "plant_distribution (the plants to learn to infer)")
        try:
            Sph4StraightPathVectorEnv(1, **{**self.env, "plant_distribution": {
                **_as_mapping(self.env["plant_distribution"]), "pool": 1}}).close()
        except (TypeError, ValueError) as err:
            raise AdaptationConfigError(f"config key env: {err}") from None


def _as_mapping(option) -> dict:
    return dict(option) if "ranges" in option else {"ranges": dict(option)}


def load_adaptation_config(path: str | Path, overrides: dict | None = None) -> AdaptationConfig:
    """The config in ``path`` (YAML; or a recipe's name, ``"adaptation/mujoco"``), ``overrides`` (``{key: value}``)
    over it.

    Raises:
        AdaptationConfigError: an unreadable file, an unknown key, or a value outside its range.
    """
    try:
        data = yaml.safe_load(resolve_recipe(path).read_text()) or {}
    except FileNotFoundError as err:
        raise AdaptationConfigError(f"config {err}") from None
    except OSError as err:
        raise AdaptationConfigError(f"config {path} cannot be read ({err.strerror})") from None
    except yaml.YAMLError as err:
        raise AdaptationConfigError(f"config {path} is not YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise AdaptationConfigError(f"config {path} is not a mapping of config keys (it holds a {type(data).__name__})")
    data = {**data, **dict(overrides or {})}
    unknown = sorted(set(data) - {f.name for f in fields(AdaptationConfig)})
    if unknown:
        raise AdaptationConfigError(f"unknown config keys {unknown}; valid: {[f.name for f in fields(AdaptationConfig)]}")
    return AdaptationConfig(**data)


# ============================================================================= collecting
def training_envs(cfg: AdaptationConfig) -> list[tuple[dict, int, int]]:
    """The native vector envs a round collects on: ``(env keywords, sub-envs, index)`` each. One, ``cfg.env`` with
    ``n_envs`` sub-envs, for a config without ``design_distribution``; else one per drawn design (its fields and
    timestep over ``cfg.env``'s ``mujoco_options``), the sub-envs shared out and each with a plant pool of its own
    (``pool / designs`` plants at least 4, seeded by the design's index)."""
    box = DesignDistribution.from_option(cfg.design_distribution)
    if box is None:
        return [(cfg.env, cfg.n_envs, 0)]
    plants = _as_mapping(cfg.env["plant_distribution"])
    pool = max(4, math.ceil(int(plants.get("pool", 32)) / box.designs))
    base = dict(cfg.env.get("mujoco_options") or {})
    counts = np.full(box.designs, cfg.n_envs // box.designs) + (np.arange(box.designs) < cfg.n_envs % box.designs)
    return [({**cfg.env, "mujoco_options": {**base, **design},
              "plant_distribution": {**plants, "pool": pool, "seed": int(plants.get("seed", 0)) + i}}, int(count), i)
            for i, (design, count) in enumerate(zip(_drawn_designs(cfg, box), counts))]


def _drawn_designs(cfg: AdaptationConfig, box: DesignDistribution) -> list[dict]:
    """The box's designs, each one whose plants at the training ranges' slowest, most damped corner still build
    (a slow design's servos would need a negative velocity gain there: drawn again)."""
    from sph4_env.backends import make_backend

    plants = _as_mapping(cfg.env["plant_distribution"])["ranges"]
    corner = {f: float(plants[f][1]) for f in ("plant_lag_scale", "plant_damping_scale", "plant_mass_scale",
                                               "payload_mass") if f in plants}
    known = {f.name for f in fields(EnvParams)}
    base = {k: v for k, v in cfg.env.items() if k in known and k != "plant_distribution"}

    def buildable(design: dict) -> bool:
        try:
            params = EnvParams.from_kwargs(**{**base, "mujoco_options": {**(base.get("mujoco_options") or {}),
                                                                         **design}})
            make_backend(params, corner)
        except ValueError:
            return False
        return True

    return box.draw(slowest_lag_fraction(cfg.env), buildable)


def collect(cfg: AdaptationConfig, round_index: int, estimator: SagEstimator | None,
            progress: bool = True) -> dict[str, np.ndarray]:
    """One round's samples: ``x`` (n_envs · steps_per_round, history · FEATURES + design inputs), float32, ``y``
    (…, 2) float64 (the plant's ``(a, b)`` at each step), the sag error ``delta`` (…, 4) of the design's model
    (plant settled joints less the design's), the step of its episode ``age`` (…,), and the driver's ``deviation``
    (mm) and episode successes (``success``) for the record; over every env of :func:`training_envs`.

    ``estimator`` None: the oracle drives; else the learned tracker with it.
    """
    envs = training_envs(cfg)
    shown = Progress(f"adaptation round {round_index}: collecting", cfg.steps_per_round * len(envs), "steps",
                     enabled=progress)
    parts = [_collect_on(cfg, env, n, round_index, index, estimator, shown) for env, n, index in envs]
    shown.close()
    return {k: (np.concatenate([p[k] for p in parts]) if k != "success" else np.sum([p[k] for p in parts], axis=0))
            for k in parts[0]}


def _collect_on(cfg: AdaptationConfig, env: dict, n: int, round_index: int, index: int,
                estimator: SagEstimator | None, shown: Progress) -> dict[str, np.ndarray]:
    """:func:`collect` on one env (``n`` sub-envs; ``index`` of :func:`training_envs`)."""
    venv = Sph4StraightPathVectorEnv(n, autoreset_mode=AutoresetMode.SAME_STEP, task_stream=SharedStream,
                                     **env)  # the stream the shipped estimator was fitted on
    params = venv.params
    venv.reset(seed=cfg.seed + 1000 * round_index + 100_000 * index)
    if estimator is None:
        driver = PaperIKTracker(params, n, name="paper_ik_oracle")
    else:
        driver = LearnedAdaptiveTracker(params, n, estimator=estimator, check="off")  # its own states, all of them
    driver.reset_from(venv, range(n))
    inputs = SagHistory(n, cfg.history, SagModels(params),
                        design_vector(params.design()) if cfg.design_distribution and cfg.design_input else None)
    latents = np.array([sag_latent(p) for p in venv.simulation.pool_plants])  # (pool, 2): each plant's (a, b)
    inputs.reset(np.arange(n), venv.commanded_joints)
    xs, ys, deltas, ages, deviation, successes, episodes = [], [], [], [], [], 0, 0
    age = np.zeros(n, dtype=np.int32)
    for _ in range(cfg.steps_per_round):
        readings = venv.servo_readings
        xs.append(inputs.push(readings[:, :4], readings[:, 4:]).astype(np.float32))
        ys.append(latents[venv.simulation.plant_index])
        deltas.append(venv.plant_settled_joints - venv.settled_joints)
        ages.append(age.copy())
        _, _, terminated, truncated, info = venv.step(driver.act_on(venv))
        step_deviation = info["deviation_mm"]
        if "final_info" in info:  # a finished sub-env's row is its reset; its last step's is in final_info
            step_deviation = np.where(info["_final_info"], info["final_info"]["deviation_mm"], step_deviation)
        deviation.append(step_deviation)
        done = np.flatnonzero(terminated | truncated)
        age += 1
        age[done] = 0
        successes, episodes = successes + int(terminated.sum()), episodes + len(done)
        if len(done):
            driver.reset_from(venv, done)
            inputs.reset(done, venv.commanded_joints[done])
        shown.update(1)
    venv.close()
    return {"x": np.concatenate(xs), "y": np.concatenate(ys), "delta": np.concatenate(deltas), "age": np.concatenate(ages),
            "deviation": np.asarray(deviation).ravel(),
            "success": np.array([successes, episodes])}


# ============================================================================= the validity check's threshold
def calibrate_check(cfg: AdaptationConfig, estimator: SagEstimator, progress: bool = True) -> dict:
    """The thresholds of ``paper_ik_learned``'s validity check for ``estimator`` on ``cfg``'s training plants (and
    designs).

    The learned tracker (check off) drives every env of :func:`training_envs` for ``steps_per_round`` steps on a
    stream no round used (seed ``seed + 1000 · rounds``). At every step from
    :data:`~agents.trackers.learned.CHECK_AFTER` on it reads what the check reads: the mean over
    :data:`~agents.trackers.learned.CHECK_WINDOW` steps of the tip's distance from the line as the encoders show it,
    and the bin of the module's estimate ``â`` (:data:`~agents.trackers.learned.CHECK_A_EDGES`). Per episode and bin,
    the largest such distance (the episodes still running at the end count as far as they came). Returns
    ``{"thresholds_mm": per bin the check_quantile quantile of its episodes' largest (None for a bin no episode
    visited), "threshold_mm": the same over every bin, "quantile", "episodes", "episodes_per_bin",
    "peak_median_mm", "peak_max_mm"}`` (kept in the estimator's ``meta["check"]``, where the tracker reads it).
    """
    envs = training_envs(cfg)
    shown = Progress("adaptation: calibrating the check", cfg.steps_per_round * len(envs), "steps", enabled=progress)
    peaks = np.concatenate([_episode_peaks(cfg, env, n, index, estimator, shown) for env, n, index in envs])
    shown.close()
    visited = peaks >= 0  # (episodes, bins): -1 where an episode never had its estimate in that bin
    if not visited.any():
        from agents.trackers.learned import CHECK_AFTER, CHECK_WINDOW

        raise AdaptationConfigError(f"steps_per_round = {cfg.steps_per_round} gives no episode past the check's first "
                                    f"{CHECK_AFTER + CHECK_WINDOW - 1} steps: the check cannot be calibrated")
    overall = peaks.max(axis=1)[visited.any(axis=1)]
    per_bin = [float(np.quantile(peaks[visited[:, j], j], cfg.check_quantile)) if visited[:, j].any() else None
               for j in range(peaks.shape[1])]
    return {"thresholds_mm": per_bin, "threshold_mm": float(np.quantile(overall, cfg.check_quantile)),
            "quantile": cfg.check_quantile, "episodes": int(overall.size),
            "episodes_per_bin": visited.sum(axis=0).tolist(), "peak_median_mm": float(np.median(overall)),
            "peak_max_mm": float(overall.max())}


def _episode_peaks(cfg: AdaptationConfig, env: dict, n: int, index: int, estimator: SagEstimator,
                   shown: Progress) -> np.ndarray:
    """:func:`calibrate_check`'s peaks on one env: (episodes, bins) mm, -1 where an episode did not visit a bin."""
    from agents.trackers.learned import CHECK_A_EDGES, CHECK_AFTER, CHECK_WINDOW, check_bin

    bins = len(CHECK_A_EDGES) - 1
    venv = Sph4StraightPathVectorEnv(n, autoreset_mode=AutoresetMode.SAME_STEP, task_stream=SharedStream, **env)
    venv.reset(seed=cfg.seed + 1000 * cfg.rounds + 100_000 * index)
    driver = LearnedAdaptiveTracker(venv.params, n, estimator=estimator, check="off")
    driver.reset_from(venv, range(n))
    window = np.zeros((n, CHECK_WINDOW))
    age, peak, peaks = np.zeros(n, dtype=np.intp), np.full((n, bins), -1.0), []
    rows = np.arange(n)
    for _ in range(cfg.steps_per_round):
        readings = venv.servo_readings
        window[:, :-1] = window[:, 1:]
        window[:, -1] = driver.measured_deviation(readings[:, 4:])
        action = driver.act(readings)  # its estimate of this step: what the check would bin by
        counted = age >= CHECK_AFTER + CHECK_WINDOW - 1  # as the tracker's check: the window full after the settling
        b = check_bin(driver.latent[:, 0])
        peak[rows[counted], b[counted]] = np.maximum(peak[rows[counted], b[counted]], window.mean(axis=1)[counted])
        _, _, terminated, truncated, _ = venv.step(action)
        age += 1
        done = np.flatnonzero(terminated | truncated)
        if len(done):
            peaks.append(peak[done])
            driver.reset_from(venv, done)
            age[done], peak[done], window[done] = 0, -1.0, 0.0
        shown.update(1)
    venv.close()
    peaks.append(peak)  # the episodes still running, as far as they came
    return np.concatenate(peaks)


# ============================================================================= fitting
def fit(cfg: AdaptationConfig, x: np.ndarray, y: np.ndarray, round_index: int,
        meta: dict | None = None) -> tuple[SagEstimator, dict]:
    """Fit the MLP to ``x`` (M, history · FEATURES), ``y`` (M, 2) from scratch; returns it and, on the held-out
    share, the RMS error of ``(â, b̂)`` (``validation_rms``, against the labels' own spread ``label_rms``)."""
    import torch as th

    if cfg.torch_threads:
        th.set_num_threads(cfg.torch_threads)
    rng = np.random.default_rng(cfg.seed + round_index)
    order = rng.permutation(len(x))
    n_val = int(cfg.validation_fraction * len(x))
    val, train = order[:n_val], order[n_val:]
    x_mean, x_std = x[train].mean(axis=0), x[train].std(axis=0)
    x_std = np.where(x_std > 1e-9, x_std, 1.0)  # constant inputs (a slot always present) stay as they are
    y_mean, y_std = y[train].mean(axis=0), y[train].std(axis=0)
    y_std = np.where(y_std > 1e-12, y_std, 1.0)  # a latent the plants do not vary
    xt = th.as_tensor((x - x_mean) / x_std, dtype=th.float32)
    yt = th.as_tensor((y - y_mean) / y_std, dtype=th.float32)
    th.manual_seed(cfg.seed + round_index)
    layers, width = [], x.shape[1]
    for h in cfg.hidden:
        layers += [th.nn.Linear(width, h), th.nn.ReLU() if cfg.activation == "relu" else th.nn.Tanh()]
        width = h
    net = th.nn.Sequential(*layers, th.nn.Linear(width, LATENT))
    optimizer = th.optim.Adam(net.parameters(), lr=cfg.learning_rate)
    batches = max(1, math.ceil(len(train) / cfg.batch_size))
    schedule = th.optim.lr_scheduler.LinearLR(optimizer, 1.0, 0.1, total_iters=cfg.epochs * batches)
    train_t = th.as_tensor(train)
    for _ in range(cfg.epochs):
        perm = train_t[th.randperm(len(train_t))]
        for b in range(batches):
            idx = perm[b * cfg.batch_size:(b + 1) * cfg.batch_size]
            loss = th.mean((net(xt[idx]) - yt[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
    linear = [m for m in net if isinstance(m, th.nn.Linear)]
    weights = [(m.weight.detach().numpy().T.astype(np.float64), m.bias.detach().numpy().astype(np.float64))
               for m in linear]
    estimator = SagEstimator(weights, x_mean, x_std, y_mean, y_std, cfg.history, cfg.activation, meta,
                             x.shape[1] - cfg.history * FEATURES)
    held = val if n_val else train
    error = estimator(x[held]) - y[held]
    rms = np.sqrt(np.mean(error ** 2, axis=0))
    spread = np.sqrt(np.mean((y[held] - y[held].mean(axis=0)) ** 2, axis=0))
    return estimator, {"validation_rms": rms.tolist(), "label_rms": spread.tolist()}


# ============================================================================= the run
def train_adaptation(cfg: AdaptationConfig, out: str | Path, *, force: bool = False, resume: bool = False,
                     progress: bool = True) -> dict:
    """Collect and fit :attr:`AdaptationConfig.rounds` rounds into the run folder ``out``; returns the summary.

    Raises:
        sph4_env.files.OutputError: ``out`` holds a run and neither ``force`` (replace it) nor ``resume`` is given.
        AdaptationConfigError: ``resume`` with another config than the run's.
    """
    out = Path(out)
    config_text = yaml.safe_dump(asdict(cfg), sort_keys=False)
    if resume and (out / "config.yaml").is_file():
        if asdict(resume_adaptation_config(out)) != yaml.safe_load(config_text):
            raise AdaptationConfigError(f"--resume {out}: the run's config.yaml differs from this config; resume "
                                        f"with the run's own: sph4-train-adaptation --out {out} --resume (no --config)")
    else:
        output_folder(out, holds=RUN_FILES, force=force)
        if force:
            remove_held(out, RUN_FILES)
    atomic_write_text(out / "config.yaml", config_text)
    rounds = out / "rounds"
    started = time.perf_counter()
    rows, xs, ys, estimator = [], [], [], None
    try:
        for r in range(cfg.rounds):
            saved = _saved_round(rounds, r)  # an earlier run of this config saved it
            if saved is not None:
                data, estimator = saved
                row = estimator.meta["round"]
            else:
                data, estimator, row = _run_round(cfg, r, estimator, xs, ys, rounds, progress)
            seen = data["age"] > 0
            xs.append(data["x"][seen])
            ys.append(data["y"][seen])
            rows.append(row)
            _write_progress(out / "progress.csv", rows)
            if progress:
                print(f"adaptation round {r}: driver {row['driver']} mean deviation "
                      f"{row['driver_mean_deviation_mm']:.3f} mm; fit on {row['samples']:,} samples, validation RMS "
                      f"{np.round(row['validation_rms'], 3).tolist()} (label RMS {np.round(row['label_rms'], 3).tolist()})"
                      " of (a, b kg)", flush=True)
    except KeyboardInterrupt:
        kept = f"rounds 0-{len(rows) - 1} of {cfg.rounds} are saved in {rounds}" if rows else "no round was finished"
        raise Interrupted(f"{kept}; finish the run with: sph4-train-adaptation --out {out} --resume") from None
    if "check" not in estimator.meta:  # a resumed run's last round was calibrated when it ended
        estimator.meta["check"] = calibrate_check(cfg, estimator, progress)
        if progress:
            check = estimator.meta["check"]
            shown = ", ".join("-" if t is None else f"{t:.2f}" for t in check["thresholds_mm"])
            print(f"adaptation: validity check thresholds per bin of the estimate a: [{shown}] mm (the "
                  f"{cfg.check_quantile} quantile of {check['episodes']} training episodes' largest measured deviation; "
                  f"over all {check['threshold_mm']:.3f}, median {check['peak_median_mm']:.3f}, largest "
                  f"{check['peak_max_mm']:.3f})", flush=True)
    estimator.save(out / "estimator.npz")
    summary = {"rounds": rows, "check": estimator.meta["check"], "wall_seconds_this_run": time.perf_counter() - started,
               "estimator": str(out / "estimator.npz"), "history": cfg.history}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1))
    return summary


def resume_adaptation_config(out: str | Path) -> AdaptationConfig:
    """The config of the run in ``out`` (its ``config.yaml``), to resume it with.

    Raises:
        AdaptationConfigError: no run there, or a ``config.yaml`` that cannot be read or is not a config (naming it).
    """
    path = Path(out) / "config.yaml"
    if not path.is_file():
        raise AdaptationConfigError(f"--resume {out}: there is no run there ({path} does not exist)")
    try:
        return load_adaptation_config(path)
    except AdaptationConfigError as err:
        raise AdaptationConfigError(f"--resume {out}: the run's {err}; restore it, or start the run again with "
                                    "--force") from None


#: What a saved round's data file holds.
ROUND_KEYS = ("x", "y", "delta", "age", "deviation", "success")


def _saved_round(rounds: Path, r: int) -> tuple[dict, SagEstimator] | None:
    """Round ``r``'s saved data and estimator, or ``None`` if it was not saved or its files cannot be read whole (a
    copy or a save cut short: the round is then run again, with a warning; each round is seeded, so it comes out
    the same)."""
    data_path, model_path = rounds / f"data_{r}.npz", rounds / f"estimator_{r}.npz"
    if not (data_path.is_file() and model_path.is_file()):
        return None
    try:
        with np.load(data_path, allow_pickle=False) as saved:
            data = {k: saved[k] for k in ROUND_KEYS}
        estimator = SagEstimator.load(model_path)
        if "round" not in estimator.meta:
            raise KeyError("round")
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, ValueError) as err:
        warnings.warn(f"round {r}'s saved files ({data_path.name}, {model_path.name}) cannot be read whole "
                      f"({type(err).__name__}: {err}): round {r} is run again", stacklevel=3)
        return None
    return data, estimator


def _run_round(cfg: AdaptationConfig, r: int, estimator: SagEstimator | None, xs: list, ys: list, rounds: Path,
               progress: bool) -> tuple[dict, SagEstimator, dict]:
    """Collect round ``r`` (driven by ``estimator``, the oracle for None), fit on it and the earlier rounds' samples
    (``xs``, ``ys``), save both; returns its data, the new estimator and its progress row."""
    data_path, model_path = rounds / f"data_{r}.npz", rounds / f"estimator_{r}.npz"
    t0 = time.perf_counter()
    data = collect(cfg, r, estimator, progress)
    t1 = time.perf_counter()
    # an episode's first step is left out: nothing of the arm has been seen (the tracker takes the design)
    seen = data["age"] > 0
    x_all = np.concatenate([*xs, data["x"][seen]])
    y_all = np.concatenate([*ys, data["y"][seen]])
    row = {"round": r, "driver": "paper_ik_oracle" if r == 0 else "paper_ik_learned",
           "samples": len(x_all), "driver_mean_deviation_mm": float(np.mean(data["deviation"])),
           "driver_success_rate": float(data["success"][0] / max(data["success"][1], 1)),
           "collect_seconds": t1 - t0}
    estimator, figures = fit(cfg, x_all, y_all, r, meta={"config": asdict(cfg)})
    row |= figures | {"fit_seconds": time.perf_counter() - t1}
    estimator.meta["round"] = row
    buffer = io.BytesIO()
    np.savez(buffer, **data)
    atomic_write_bytes(data_path, buffer.getvalue())
    estimator.save(model_path)
    return data, estimator, row


def _write_progress(path: Path, rows: list[dict]) -> None:
    buffer = io.StringIO()
    flat = [{k: (json.dumps(v) if isinstance(v, list) else v) for k, v in row.items()} for row in rows]
    writer = csv.DictWriter(buffer, fieldnames=list(flat[0]))
    writer.writeheader()
    writer.writerows(flat)
    atomic_write_text(path, buffer.getvalue())
