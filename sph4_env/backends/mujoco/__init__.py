"""MuJoCo backend: the spherical arm as a dynamic model, built in code with ``mujoco.MjSpec`` from the
:class:`~sph4_env.arm.ArmSpec` and driven by integrated-velocity servos (masses, gravity, servo lag).

One module per concern:

=======================  ==========================================================================================
module                   what it holds
=======================  ==========================================================================================
:mod:`.params`           constants (timestep, control period, SI conversion, colours) and :class:`.MujocoParams`
:mod:`.model`            the spec and the model (:func:`.build_spec`, :func:`.build_model`); the model, its servos
                         and their tuning are documented there
:mod:`.sag`              the servos' static gravity sag (:class:`.GravitySag`)
:mod:`.backend`          the single env's backend (:class:`.MujocoBackend`)
:mod:`.batch`            the vector env's batch of one model (:class:`.MujocoBatch`)
:mod:`.plants`           batches over several plants (:class:`.MujocoMixture`, :class:`.MujocoPool`)
:mod:`.render`           offscreen frames (:class:`.MujocoRenderer`, :class:`.RenderingUnavailableError`)
=======================  ==========================================================================================

Every public name is importable from here (``from sph4_env.backends.mujoco import MujocoBackend``). Units at the
interface: joints [rad, mm, rad, mm], Cartesian mm; SI inside MuJoCo. Importing this package imports ``mujoco``
(``import sph4_env`` does not: :func:`sph4_env.backends.make_backend` imports it when a MuJoCo backend is made).
"""

from ...arm import DEFAULT_JOINT_SPEEDS
from .backend import MujocoBackend
from .batch import MujocoBatch
from .model import build_model, build_spec
from .params import DEFAULT_CONTROL_PERIOD, DEFAULT_PARAMS, DEFAULT_TIMESTEP, TIP_SITE, MujocoParams
from .plants import MujocoMixture, MujocoPool
from .render import MujocoRenderer, RenderingUnavailableError
from .sag import GravitySag

__all__ = [
    "DEFAULT_CONTROL_PERIOD",
    "DEFAULT_JOINT_SPEEDS",
    "DEFAULT_PARAMS",
    "DEFAULT_TIMESTEP",
    "TIP_SITE",
    "GravitySag",
    "MujocoBackend",
    "MujocoBatch",
    "MujocoMixture",
    "MujocoParams",
    "MujocoPool",
    "MujocoRenderer",
    "RenderingUnavailableError",
    "build_model",
    "build_spec",
]
