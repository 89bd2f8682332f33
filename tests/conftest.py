"""Test-wide setup: headless MuJoCo rendering, and the 7-DOF analysis shared by the tests that need it.

``import mujoco`` chooses its OpenGL backend from MUJOCO_GL once, so it must be set before any test
module imports mujoco (EGL works on these machines; `.ci/run` sets it too).
"""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def fingertip_analysis():
    """The generic analysis of the reach-envelope paper's 7-DOF model (~45 s), shared by every test that needs it."""
    from sph4_env.analysis.rank_deficiency import analyse
    from sph4_env.analysis.reference_models import fingertip_7dof

    return analyse(*fingertip_7dof())
