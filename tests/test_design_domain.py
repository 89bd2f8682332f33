"""The designs a learned module is trained over: their draw, the timestep rule, the box's inside and outside, the
design as the module's input, and the tracker that refuses or hands over a design outside its box only."""

from __future__ import annotations

import numpy as np
import pytest

from agents.trackers.design_domain import DesignDistribution, design_timestep, design_vector
from agents.trackers.learned import FEATURES, LATENT, EstimatorError, LearnedAdaptiveTracker, SagEstimator
from agents.training.adaptation import AdaptationConfig, AdaptationConfigError, training_envs
from sph4_env.params import EnvParams

BOX = {"ranges": {"servo_lag": [0.0125, 0.0625], "arm_mass": [0.25, 0.9], "force_margin": [1.8, 3.5]},
       "designs": 6, "seed": 3}
PLANTS = {"ranges": {"plant_mass_scale": [0.5, 2.0], "plant_lag_scale": [0.8, 2.0]}, "pool": 12, "seed": 0}


def _design(**options) -> dict:
    return EnvParams(backend="mujoco", mujoco_options=options or None).design()


def test_the_default_design_is_ones_and_a_field_moves_its_own_input():
    np.testing.assert_array_equal(design_vector(_design()), np.ones(7))
    v = design_vector(_design(servo_lag=0.05, rod_mass=0.15))
    np.testing.assert_allclose(v, [2.0, 1, 1, 1, 0.5, 1, 1])


@pytest.mark.parametrize(("lag", "fraction", "timestep"), [(0.025, 0.8, 0.01), (0.0238, 0.8, 0.005),
                                                            (0.015, 1.0, 0.005), (0.0125, 0.8, 0.005),
                                                            (0.009, 1.0, 0.0025), (0.06, 0.8, 0.01)])
def test_the_timestep_is_the_coarsest_the_fastest_servo_allows(lag, fraction, timestep):
    assert design_timestep(lag, fraction) == timestep
    assert lag * fraction >= 2 * timestep - 1e-12


def test_the_draw_is_seeded_inside_the_box_with_its_timesteps():
    box = DesignDistribution(**BOX)
    designs = box.draw(0.8)
    assert designs == DesignDistribution(**BOX).draw(0.8) and len(designs) == 6
    for d in designs:
        for name, (low, high) in box.ranges.items():
            assert low <= d[name] <= high
        assert d["timestep"] == design_timestep(d["servo_lag"], 0.8)
    rejected = DesignDistribution(**{**BOX, "designs": 2}).draw(0.8, lambda d: d["servo_lag"] < 0.03)
    assert all(d["servo_lag"] < 0.03 for d in rejected)


def test_inside_and_outside_the_box():
    box, trained = DesignDistribution(**BOX), _design()
    assert box.outside(_design(), trained, 0.8) == ""
    assert box.outside(_design(servo_lag=0.05, arm_mass=0.3), trained, 0.8) == ""
    assert box.outside(_design(servo_lag=0.015, timestep=0.005), trained, 0.8) == ""
    assert box.outside(_design(servo_lag=0.1), trained, 0.8) == "servo_lag 0.1 (trained: 0.0125-0.0625)"
    assert box.outside(_design(servo_lag=0.05, timestep=0.005), trained, 0.8).startswith("timestep 0.005 (trained: 0.01")
    assert box.outside(_design(rod_mass=0.5), trained, 0.8) == "rod_mass 0.5 (trained: 0.3)"


@pytest.mark.parametrize(("option", "match"), [
    ({"ranges": {"plant_mass_scale": [1, 2]}}, "'plant_mass_scale' is not a design field a distribution can range over; those are"),
    ({"ranges": {"servo_lag": [0.05, 0.01]}}, r"servo_lag = \[0.05, 0.01\] must be two finite numbers, 0 < low <= high"),
    ({"ranges": {"servo_lag": [0.01, 0.05]}, "designs": 0}, "designs = 0 must be an integer >= 1"),
    ({"ranges": {"servo_lag": [0.01, 0.05]}, "colour": "red"}, r"unknown keys \['colour'\]"),
])
def test_a_bad_box_is_refused_naming_the_value(option, match):
    with pytest.raises(ValueError, match=match):
        DesignDistribution.from_option(option)


def test_the_training_envs_share_the_sub_envs_out_over_the_designs():
    cfg = AdaptationConfig(env={"backend": "mujoco", "plant_distribution": PLANTS}, n_envs=15, design_distribution=BOX,
                           steps_per_round=20, history=2, hidden=[8], epochs=1)
    envs = training_envs(cfg)
    assert [n for _, n, _ in envs] == [3, 3, 3, 2, 2, 2] and [i for *_, i in envs] == list(range(6))
    designs = DesignDistribution(**BOX).draw(0.8)
    for (env, _, i), design in zip(envs, designs):
        assert env["mujoco_options"] == design and env["plant_distribution"]["pool"] == 4
        assert env["plant_distribution"]["seed"] == i
    with pytest.raises(AdaptationConfigError, match="n_envs = 4 must be >= design_distribution designs = 6"):
        AdaptationConfig(env={"backend": "mujoco", "plant_distribution": PLANTS}, n_envs=4, design_distribution=BOX)


def _box_estimator(history: int = 2) -> SagEstimator:
    """A constant estimator (the design's (1, 0)) whose file says it was trained over BOX, with the design input."""
    n_in = history * FEATURES + 7
    weights = [(np.zeros((n_in, 4)), np.zeros(4)), (np.zeros((4, LATENT)), np.zeros(LATENT))]
    meta = {"config": {"env": {"backend": "mujoco", "plant_distribution": PLANTS}, "design_distribution": BOX}}
    return SagEstimator(weights, np.zeros(n_in), np.ones(n_in), np.array([1.0, 0.0]), np.ones(LATENT), history,
                        meta=meta, design_inputs=7)


def test_the_tracker_takes_a_design_inside_its_box_and_hands_over_one_outside():
    est = _box_estimator()
    inside = LearnedAdaptiveTracker(EnvParams(backend="mujoco", mujoco_options={"servo_lag": 0.05}), estimator=est)
    assert inside.handed_over is None
    np.testing.assert_array_equal(inside.inputs.design, design_vector(_design(servo_lag=0.05)))
    row = inside.inputs.push(np.zeros((1, 4)), np.zeros((1, 4)))
    assert row.shape == (1, 2 * FEATURES + 7) and np.all(row[0, -7:] == inside.inputs.design)
    params = EnvParams(backend="mujoco", mujoco_options={"servo_lag": 0.1})
    with pytest.warns(UserWarning, match=r"servo_lag 0.1 \(trained: 0.0125-0.0625\)"):
        outside = LearnedAdaptiveTracker(params, estimator=est)
    assert outside.handed_over is not None
    with pytest.raises(EstimatorError, match="servo_lag 0.1"):
        LearnedAdaptiveTracker(params, estimator=est, outside_design="refuse")


def test_the_shipped_designs_module_knows_its_box_and_its_check():
    from agents.trackers.learned import CHECK_A_EDGES, DEFAULT_DESIGNS_ESTIMATOR, DEFAULT_ESTIMATOR

    box_module, specialist = SagEstimator.load(DEFAULT_DESIGNS_ESTIMATOR), SagEstimator.load(DEFAULT_ESTIMATOR)
    assert box_module.design_inputs == 7 and specialist.design_inputs == 0
    assert box_module.trained_designs().ranges["servo_lag"] == (0.0125, 0.0625) and specialist.trained_designs() is None
    for module in (box_module, specialist):
        thresholds = module.meta["check"]["thresholds_mm"]
        assert len(thresholds) == len(CHECK_A_EDGES) - 1 and all(t is None or t > 0 for t in thresholds)
    assert box_module.outside(_design(servo_lag=0.05, turret_mass=3.0)) == ""
    assert specialist.outside(_design(servo_lag=0.05)) == "servo_lag 0.05 (trained: 0.025)"
