"""paper_ik_learned and its adaptation module: the sag of a plant in two numbers (exact), the estimator file, the
tracker on the design before it has seen anything and on the oracle's joints once it knows the plant, and a
short DAgger run that refuses to overwrite, resumes to the same estimator and checks its config."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from lockstep import assert_same_actions

from agents.evaluation.episodes import run_episode, summarize
from agents.evaluation.tasks import PAPER_CASES
from agents.trackers.adapter import EnvTracker
from agents.trackers.learned import (
    CHECK_A_EDGES,
    DEFAULT_ESTIMATOR,
    FEATURES,
    LATENT,
    LearnedAdaptiveTracker,
    SagEstimator,
    check_bin,
)
from agents.trackers.sag import SagModels, sag_latent
from agents.training.adaptation import (
    DEFAULT_ADAPTATION_CONFIG,
    AdaptationConfig,
    AdaptationConfigError,
    load_adaptation_config,
    train_adaptation,
)
from sph4_env.backends import make_backend
from sph4_env.files import OutputError
from sph4_env.params import EnvParams

PLANT = {"plant_mass_scale": 1.7, "payload_mass": 0.22, "plant_lag_scale": 1.6, "plant_damping_scale": 2.0,
         "plant_frictionloss": 0.005}
TINY = {"env": {"backend": "mujoco", "max_episode_steps": 40,
                "plant_distribution": {"ranges": {"plant_mass_scale": [0.5, 2.0], "payload_mass": [0.0, 0.3]},
                                       "pool": 4, "seed": 0}},
        "history": 3, "hidden": [16], "n_envs": 8, "rounds": 2, "steps_per_round": 30, "epochs": 2,
        "batch_size": 64, "torch_threads": 1}


def _case() -> dict:
    return {"q_initial": PAPER_CASES[1]["q_initial"], "q_goal": PAPER_CASES[1]["q_goal"]}


def _constant_estimator(latent, history: int = 2) -> SagEstimator:
    """An estimator that always answers ``latent`` (zero weights, the output mean)."""
    n_in = history * FEATURES
    weights = [(np.zeros((n_in, 4)), np.zeros(4)), (np.zeros((4, LATENT)), np.zeros(LATENT))]
    return SagEstimator(weights, np.zeros(n_in), np.ones(n_in), np.asarray(latent, float), np.ones(LATENT), history)


def test_a_plants_sag_is_two_numbers_times_the_designs_shapes():
    """Parts 1.7x heavier, a 0.22 kg payload, servos 1.6x slower (and damping and friction, which do not move
    the rest position): the plant's own fitted sag is a·design + b·(1 kg at the tip), a = m s², b = p s²."""
    params = EnvParams(backend="mujoco")
    models = SagModels(params)
    plant = make_backend(params, PLANT)
    q = np.random.default_rng(0).uniform(params.arm.lower_array, params.arm.upper_array, (25, 4))
    a, b = sag_latent(PLANT)
    assert (a, b) == pytest.approx((1.7 * 1.6 ** 2, 0.22 * 1.6 ** 2))
    expected = plant.plant_sag(q.T).T
    np.testing.assert_allclose(models.plant_sag(q, np.full(25, a), np.full(25, b)), expected, atol=1e-9)
    assert np.abs(expected).max() > 5.0  # millimetres: not a vacuous comparison


def test_the_estimator_file_round_trips_and_a_bad_one_is_refused(tmp_path):
    rng = np.random.default_rng(1)
    n_in = 2 * FEATURES
    est = SagEstimator([(rng.normal(size=(n_in, 8)), rng.normal(size=8)), (rng.normal(size=(8, 2)), rng.normal(size=2))],
                       rng.normal(size=n_in), rng.uniform(1, 2, n_in), rng.normal(size=2), rng.uniform(1, 2, 2), 2,
                       "tanh", {"note": "test"})
    x = rng.normal(size=(5, n_in))
    back = SagEstimator.load(est.save(tmp_path / "e.npz"))
    np.testing.assert_array_equal(back(x), est(x))
    assert back.meta == {"note": "test"} and back.activation == "tanh" and back.history == 2
    # the forward pass, by hand
    h = np.tanh(((x - est.x_mean) / est.x_std) @ est.weights[0][0] + est.weights[0][1])
    np.testing.assert_allclose(est(x), (h @ est.weights[1][0] + est.weights[1][1]) * est.y_std + est.y_mean)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="is not a sag estimator"):
        SagEstimator.load(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="does not exist"):
        SagEstimator.load(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="history 3 and 0 design inputs takes 54 inputs and gives 2 outputs; these weights take 36"):
        SagEstimator(est.weights, est.x_mean, est.x_std, est.y_mean, est.y_std, 3)


def test_the_learned_tracker_starts_on_the_design_and_steers_by_the_plant_it_infers():
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options=PLANT)
    u = env.unwrapped
    learned = EnvTracker("paper_ik_learned", estimator=_constant_estimator(sag_latent(PLANT)))
    servo = EnvTracker("paper_ik_servo")
    obs, _ = env.reset(options=_case())
    learned.reset(env)
    servo.reset(env)
    # nothing seen yet: the design's sag, paper_ik_servo's first action
    np.testing.assert_array_equal(learned.act(obs, env), servo.act(obs, env))
    for _ in range(5):
        obs, *_ = env.step(servo.act(obs, env))
        learned.act(obs, env)  # it infers (a, b) = the plant's: it steers by the oracle's settled joints
        np.testing.assert_allclose(learned.tracker.reference(u.servo_readings[None])[0], u.plant_settled_joints,
                                   atol=1e-9)
    assert np.abs(u.settled_joints - u.plant_settled_joints).max() > 1.0  # which the design's model misses


def _episode(env, agent) -> tuple[bool, float]:
    obs, _ = env.reset(options=_case())
    agent.reset(env)
    deviations = []
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(agent.act(obs, env))
        deviations.append(info["deviation_mm"])
        if terminated or truncated:
            break
    return bool(info["is_success"]), float(np.mean(deviations))


def test_the_check_hands_a_silently_wrong_module_over_and_not_a_right_one():
    """A module that knows the plant is never handed over; one whose estimate is eight times the plant's sag (what a
    module extrapolating in silence does) is, from the step its measured tip leaves the line: the episode then
    ends on the adaptive loop, closer to the line than the same module unchecked."""
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options=PLANT)
    right = EnvTracker("paper_ik_learned", estimator=_constant_estimator(sag_latent(PLANT)))
    assert _episode(env, right)[0] and right.tracker.handovers == 0 and right.tracker.handover_rate == 0.0
    assert right.tracker.check_threshold_mm == env.unwrapped.params.success_tolerance  # a file without calibration
    wrong_latent = 8 * np.asarray(sag_latent(PLANT))
    wrong = EnvTracker("paper_ik_learned", estimator=_constant_estimator(wrong_latent))
    unchecked = EnvTracker("paper_ik_learned", estimator=_constant_estimator(wrong_latent), check="off")
    success, deviation = _episode(env, wrong)
    assert success and wrong.tracker.handing[0] and wrong.tracker.handover_rate == 1.0
    _, unchecked_deviation = _episode(env, unchecked)
    assert unchecked.tracker.handovers == 0 and deviation < 0.5 * unchecked_deviation
    # the evaluation records it per episode, and its metrics give the share
    records = [run_episode(env, agent, _case(), seed=0) for agent in (right, wrong)]
    assert [r.handed_over for r in records] == [False, True]
    assert summarize(records)["handover_rate"] == 0.5 and "handover_rate" not in summarize(
        [run_episode(env, EnvTracker("paper_ik_servo"), _case(), seed=0)])
    with pytest.raises(ValueError, match="check = 'sometimes' is not one of"):
        EnvTracker("paper_ik_learned", check="sometimes")
    with pytest.raises(ValueError, match="check_threshold_mm = -1.0 must be a finite number > 0 mm"):
        EnvTracker("paper_ik_learned", check_threshold_mm=-1.0)


def test_the_check_hands_over_a_loop_that_stands_still_short_of_the_goal():
    """A module that believes the plant is the design (what it would say of a plant it cannot tell apart) steers the
    heavier, slower PLANT by the design's sag, stands still short of the goal and fails; the check, with its
    distance threshold out of the way, sees the loop stand still while the measured tip is not at the goal and hands
    the episode to the adaptive loop, which arrives."""
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options=PLANT)
    unchecked = EnvTracker("paper_ik_learned", estimator=_constant_estimator([1.0, 0.0]), check="off")
    checked = EnvTracker("paper_ik_learned", estimator=_constant_estimator([1.0, 0.0]), check_threshold_mm=1000.0)
    assert not _episode(env, unchecked)[0]
    assert _episode(env, checked)[0] and checked.tracker.handovers == 1


def test_the_learned_tracker_is_paper_ik_on_the_analytic_backend():
    assert_same_actions(gym.make("Sph4StraightPath-v0"), EnvTracker("paper_ik_learned"), EnvTracker("paper_ik"),
                        _case(), 10)


def test_the_shipped_estimator_loads_and_tracks_the_paper_case_on_a_heavy_plant():
    est = SagEstimator.load(DEFAULT_ESTIMATOR)
    assert est.history == 8 and est.meta["config"]["env"]["plant_distribution"]
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"plant_mass_scale": 1.5})
    tracker = EnvTracker("paper_ik_learned")
    obs, _ = env.reset(options=_case())
    tracker.reset(env)
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(tracker.act(obs, env))
        if terminated or truncated:
            break
    assert info["is_success"]


def test_a_short_adaptation_run_saves_each_round_and_resumes_to_the_same_estimator(tmp_path):
    cfg = AdaptationConfig(**TINY)
    whole = train_adaptation(cfg, tmp_path / "whole", progress=False)
    assert [r["driver"] for r in whole["rounds"]] == ["paper_ik_oracle", "paper_ik_learned"]
    assert whole["rounds"][1]["samples"] > whole["rounds"][0]["samples"]  # DAgger aggregates
    for name in ("estimator.npz", "config.yaml", "summary.json", "progress.csv", "rounds/data_1.npz"):
        assert (tmp_path / "whole" / name).is_file()
    # the check's threshold, calibrated on the training plants, is in the file, and the tracker takes it from there
    check = whole["check"]
    assert check["threshold_mm"] > 0 and check["quantile"] == cfg.check_quantile and check["episodes"] >= cfg.n_envs
    assert check["threshold_mm"] <= check["peak_max_mm"]
    assert len(check["thresholds_mm"]) == len(CHECK_A_EDGES) - 1 == len(check["episodes_per_bin"])
    assert all((t is None) == (k == 0) for t, k in zip(check["thresholds_mm"], check["episodes_per_bin"]))
    tracker = LearnedAdaptiveTracker(EnvParams(backend="mujoco"), estimator=tmp_path / "whole" / "estimator.npz")
    assert tracker.check_threshold_mm == check["threshold_mm"]
    assert tracker.check_thresholds_mm.tolist() == [check["threshold_mm"] if t is None else t
                                                    for t in check["thresholds_mm"]]
    np.testing.assert_array_equal(check_bin(np.array([0.2, 1.0, 1.2, 50.0])), [0, 3, 3, len(CHECK_A_EDGES) - 2])
    with pytest.raises(OutputError, match="already holds"):
        train_adaptation(cfg, tmp_path / "whole", progress=False)

    # an interrupt after round 0: round 1's files missing; --resume reads round 0 back and runs round 1 alike
    part = tmp_path / "part"
    train_adaptation(AdaptationConfig(**{**TINY, "rounds": 1}), part, progress=False)
    with pytest.raises(AdaptationConfigError, match="differs from this config"):
        train_adaptation(cfg, part, resume=True, progress=False)
    (part / "config.yaml").write_text((tmp_path / "whole" / "config.yaml").read_text())
    train_adaptation(cfg, part, resume=True, progress=False)
    a, b = SagEstimator.load(tmp_path / "whole" / "estimator.npz"), SagEstimator.load(part / "estimator.npz")
    for (wa, ba), (wb, bb) in zip(a.weights, b.weights):
        np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(ba, bb)


@pytest.mark.parametrize(("override", "match"), [
    ({"history": 0}, r"history = 0 must be an integer in \[1, 64\]"),
    ({"activation": "gelu"}, r"activation = 'gelu' is not one of \['relu', 'tanh'\]"),
    ({"env": {"backend": "analytic"}}, "needs backend: mujoco and a plant_distribution"),
    ({"validation_fraction": 0.7}, r"validation_fraction = 0.7 must be in \[0, 0.5\)"),
    ({"hidden": []}, "must be a non-empty list"),
    ({"check_quantile": 0.0}, r"check_quantile = 0.0 must be in \(0, 1\]"),
])
def test_adaptation_config_values_are_checked(override, match):
    with pytest.raises(AdaptationConfigError, match=match):
        AdaptationConfig(**{**TINY, **override})


def test_the_shipped_adaptation_config_loads_and_an_unknown_key_is_named(tmp_path):
    cfg = load_adaptation_config(DEFAULT_ADAPTATION_CONFIG)
    assert cfg.history == 8 and cfg.env["plant_distribution"]["design_probability"] == 0.3
    (tmp_path / "c.yaml").write_text("histroy: 3\n")
    with pytest.raises(AdaptationConfigError, match=r"unknown config keys \['histroy'\]"):
        load_adaptation_config(tmp_path / "c.yaml")
