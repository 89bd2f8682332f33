"""The backends' interfaces: both backends implement :class:`Backend` and :class:`BatchBackend` with the same
signatures, encoders and plants included, so the envs never branch on the backend."""

import inspect

import numpy as np
import pytest

from sph4_env.backends import AnalyticBackend, AnalyticBatch, Backend, BatchBackend, make_backend, make_batch
from sph4_env.backends.mujoco import MujocoBackend, MujocoBatch, MujocoMixture
from sph4_env.params import EnvParams


def _methods(protocol) -> list[str]:
    return [name for name, value in vars(protocol).items() if inspect.isfunction(value) and not name.startswith("_")]


def _parameters(cls, name: str) -> list[tuple[str, object]]:
    """A method's parameters as (name, default) pairs: names and defaults must agree, annotations may differ."""
    return [(p.name, p.default) for p in inspect.signature(getattr(cls, name)).parameters.values()]


@pytest.mark.parametrize("protocol, implementations", [
    (Backend, [AnalyticBackend, MujocoBackend]),
    (BatchBackend, [AnalyticBatch, MujocoBatch, MujocoMixture]),
], ids=["single", "batch"])
def test_every_backend_has_the_protocols_methods_with_its_signatures(protocol, implementations):
    methods = _methods(protocol)
    assert len(methods) >= 6
    for cls in implementations:
        for name in methods:
            assert hasattr(cls, name), (cls.__name__, name)
            assert _parameters(cls, name) == _parameters(protocol, name), (cls.__name__, name)


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_the_factories_build_objects_of_the_protocols(backend):
    params = EnvParams(backend=backend)
    single, batch = make_backend(params), make_batch(params, 3)
    assert isinstance(single, Backend) and single.name == backend
    assert isinstance(batch, BatchBackend) and batch.name == backend and batch.num_envs == 3
    mixture = make_batch(params, 4, [{}, {"servo_lag": 0.05}]) if backend == "mujoco" else None
    assert mixture is None or isinstance(mixture, BatchBackend)


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_a_backend_of_one_plant_declares_exact_encoders_and_that_plant(backend):
    params = EnvParams(backend=backend)
    single, batch = make_backend(params), make_batch(params, 3)
    assert single.encoder_noise.tolist() == [0.0] * 4 and single.observation_delay == 0
    noise, delay = batch.encoders()
    assert noise.shape == (4, 3) and not noise.any() and delay.tolist() == [0, 0, 0]
    noise, delay = batch.pool_encoders()
    assert noise.shape == (4, 1) and not noise.any() and delay.tolist() == [0]
    assert batch.pool_plants == [{}] and batch.plant_index.tolist() == [0, 0, 0] and batch.plants == [{}] * 3
    batch.assign(np.arange(3), np.zeros(3, dtype=int))  # its one plant: nothing moves
    with pytest.raises(ValueError, match="plant"):
        batch.assign(np.array([0]), np.array([1]))


def test_a_pool_reports_its_plants_and_their_encoders():
    ranges = {"plant_mass_scale": [0.8, 1.2], "encoder_noise_mm": [0.0, 0.2], "observation_delay": [0, 1]}
    pool = make_batch(EnvParams(backend="mujoco", plant_distribution={"ranges": ranges, "pool": 3, "seed": 1}), 4)
    plants = pool.pool_plants
    assert len(plants) == 3 and pool.plant_index.tolist() == [0] * 4
    pool.assign(np.array([0, 3]), np.array([2, 1]))
    pool.plant_index[:] = 0  # a copy: the pool keeps its own
    assert pool.plant_index.tolist() == [2, 0, 0, 1] and pool.plants == [plants[k] for k in (2, 0, 0, 1)]
    noise, delay = pool.encoders()
    pool_noise, pool_delay = pool.pool_encoders()
    assert pool_noise.shape == (4, 3) and pool_delay.shape == (3,)
    np.testing.assert_array_equal(noise, pool_noise[:, [2, 0, 0, 1]])
    np.testing.assert_array_equal(delay, pool_delay[[2, 0, 0, 1]])
    assert pool_delay.tolist() == [p.get("observation_delay", 0) for p in plants]
    assert pool_noise[1].tolist() == [p.get("encoder_noise_mm", 0.0) for p in plants]
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        pool.assign(np.array([0]), np.array([3]))


def test_a_mixture_keeps_sub_env_k_on_plant_k_mod_p():
    mixture = make_batch(EnvParams(backend="mujoco"), 5, [{}, {"servo_lag": 0.05, "encoder_noise_mm": 0.1}])
    # Each variant's plant fields (servo_lag is a design field: the variant's plant is its design's but for the noise)
    variant = {"encoder_noise_mm": 0.1}
    assert mixture.pool_plants == [{}, variant] and mixture.plants == [{}, variant, {}, variant, {}]
    assert mixture.plant_index.tolist() == [0, 1, 0, 1, 0]
    mixture.assign(np.array([1, 2]), np.array([1, 0]))
    with pytest.raises(ValueError, match="mod 2"):
        mixture.assign(np.array([1]), np.array([0]))
    for batch in (mixture, make_batch(EnvParams(backend="mujoco"), 2), make_batch(EnvParams(), 2)):
        with pytest.raises(ValueError, match="one plant per sub-env: 2 sub-envs, 1 plants"):
            batch.assign(np.array([0, 1]), np.array([0]))
    noise, delay = mixture.encoders()
    np.testing.assert_array_equal(noise, mixture.pool_encoders()[0][:, mixture.plant_index])
    assert noise[1].tolist() == [0.0, 0.1, 0.0, 0.1, 0.0] and not delay.any()
