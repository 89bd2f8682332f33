"""Test-wide setup: headless MuJoCo rendering.

``import mujoco`` chooses its OpenGL backend from MUJOCO_GL once, so it must be set before any test
module imports mujoco (EGL works on these machines; `.ci/run` sets it too).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
