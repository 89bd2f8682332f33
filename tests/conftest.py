"""Test-wide setup: headless MuJoCo rendering, the normalized score's reference runs cached outside the user's
home, and the 7-DOF analysis shared by the tests that need it.

``import mujoco`` chooses its OpenGL backend from MUJOCO_GL once, so it must be set before any test
module imports mujoco (EGL works on these machines; `.ci/run` sets it too).
"""

import os
import tempfile

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# The reference runs of the normalized score (agents.evaluation.scores): one cache for the suite's workers and
# the commands they start, not ~/.cache (an entry is keyed by the code's fingerprint: a changed tree is a miss).
os.environ.setdefault("SPH4_SCORES_CACHE", os.path.join(tempfile.gettempdir(), f"sph4-scores-{os.getuid()}"))


@pytest.fixture(scope="session")
def fingertip_analysis():
    """The generic analysis of the reach-envelope paper's 7-DOF model (~45 s), shared by every test that needs it."""
    from sph4_env.analysis.rank_deficiency import analyse
    from sph4_env.analysis.reference_models import fingertip_7dof

    return analyse(*fingertip_7dof())


@pytest.fixture
def gymnasium_as_it_was():
    """Importing rl_zoo3 replaces Gymnasium's ``TimeLimit`` for the whole process (``rl_zoo3.gym_patches``: it adds
    ``info["TimeLimit.truncated"]``); put it back after the test, so the tests after it see Gymnasium's own."""
    import gymnasium as gym

    places = ((gym.wrappers, "TimeLimit"), (gym.wrappers.common, "TimeLimit"), (gym.envs.registration, "TimeLimit"))
    missing = object()
    saved = [getattr(module, name, missing) for module, name in places]
    yield
    for (module, name), value in zip(places, saved):
        if value is missing:
            if hasattr(module, name):
                delattr(module, name)
        else:
            setattr(module, name, value)
