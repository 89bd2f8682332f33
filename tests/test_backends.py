"""The backends' interfaces: both backends implement :class:`Backend` and :class:`BatchBackend` with the same
signatures, so the envs never branch on the backend."""

import inspect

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
