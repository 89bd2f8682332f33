"""The Robotics Toolbox model of the arm (sph4_env.analysis.robotics_toolbox, the reference of scripts/bench.py's part
``generator``): built from the ArmSpec, its fkine equals :func:`sph4_env.kinematics.forward`, its position-only IK
lands on the point, and the bench part reports its figures, or ``null`` for them when roboticstoolbox-python is
absent.

roboticstoolbox-python is the optional ``bench`` extra: the tests that need it skip, only when importing it
raises ImportError; everything else (a broken install included) fails as usual."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sph4_env import kinematics
from sph4_env.analysis import robotics_toolbox
from sph4_env.arm import PAPER_ARM, ArmSpec

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"

#: A spec unlike the paper's in every number, so a constant copied from PAPER_ARM into the model would show.
OTHER_ARM = ArmSpec.from_paper_units(d1=52.5, d4=17.0, lower=(-90.0, 10.0, -60.0, 5.0), upper=(270.0, 250.0, 170.0, 320.0))

BENCH_ARGS = ["--only", "generator", "--json", "--repeat", "1", "--batch", "4", "--min-time", "0.001"]


def run_bench(env: dict | None = None) -> tuple[dict, str]:
    """``scripts/bench.py`` with BENCH_ARGS: its JSON object (stdout) and its table (stderr)."""
    proc = subprocess.run([sys.executable, str(SCRIPTS / "bench.py"), *BENCH_ARGS], capture_output=True, text=True,
                          timeout=300, check=True, env={**os.environ, **(env or {})})
    return json.loads(proc.stdout), proc.stderr


def require_rtb():
    return pytest.importorskip("roboticstoolbox", reason="roboticstoolbox-python (the bench extra) is not installed",
                               exc_type=ImportError)


def random_q(spec: ArmSpec, n: int, seed: int) -> np.ndarray:
    return spec.lower_array + np.random.default_rng(seed).random((n, 4)) * spec.range_array


@pytest.mark.parametrize("spec", [PAPER_ARM, OTHER_ARM], ids=["paper", "other"])
def test_rtb_fkine_equals_forward(spec):
    require_rtb()
    robot = robotics_toolbox.rtb_model(spec)
    assert robot.n == 4 and [link.isprismatic for link in robot.links] == [False, True, False, True]
    q = random_q(spec, 500, seed=1)
    np.testing.assert_allclose(robotics_toolbox.rtb_fkine_mm(robot, q), kinematics.forward(q, spec=spec), rtol=0, atol=1e-9)
    # The whole pose, not only the tip: RTB's frame 4 is the package's T_4^0.
    poses = np.asarray(robot.fkine(q * robotics_toolbox.rtb_joint_scale()).A)
    np.testing.assert_allclose(poses[:, :3, :3], kinematics.forward_pose(q, spec=spec)[:, :3, :3], rtol=0, atol=1e-12)


@pytest.mark.parametrize("spec", [PAPER_ARM, OTHER_ARM], ids=["paper", "other"])
def test_rtb_joint_limits_come_from_the_spec(spec):
    require_rtb()
    qlim = np.asarray(robotics_toolbox.rtb_model(spec).qlim)  # (2, 4), RTB units
    scale = robotics_toolbox.rtb_joint_scale()
    widen = np.where(spec.continuous, 2 * math.pi, 0.0)  # q1 is continuous: no stop for RTB to enforce
    np.testing.assert_allclose(qlim[0], (spec.lower_array - widen) * scale, rtol=0, atol=1e-15)
    np.testing.assert_allclose(qlim[1], (spec.upper_array + widen) * scale, rtol=0, atol=1e-15)


def test_rtb_position_only_ik_reaches_the_point():
    require_rtb()
    spec = PAPER_ARM
    robot = robotics_toolbox.rtb_model(spec)
    scale = robotics_toolbox.rtb_joint_scale()
    q_goal, q_start = random_q(spec, 2, seed=2)
    pose = np.eye(4)
    pose[:3, 3] = kinematics.forward(q_goal, spec=spec) * 1e-3
    tol = 0.5 * (robotics_toolbox.RTB_TIP_TOL_MM * 1e-3) ** 2
    mask = np.array(robotics_toolbox.RTB_POSITION_MASK)
    for sol in (robot.ik_LM(pose, q0=q_start * scale, mask=mask, tol=tol),
                robot.ikine_LM(pose, q0=q_start * scale, mask=mask, tol=tol, seed=0)):
        assert sol.success
        tip = kinematics.forward(np.asarray(sol.q) / scale, spec=spec)
        assert np.linalg.norm(tip - kinematics.forward(q_goal, spec=spec)) <= 1.01 * robotics_toolbox.RTB_TIP_TOL_MM


def test_bench_generator_with_rtb():
    require_rtb()
    result, table = run_bench()
    assert result["generator_points_per_s"] > 0 and result["generator_single_points_per_s"] > 0
    assert result["rtb_fkine_max_error_mm"] <= 1e-9
    assert result["rtb_points"] > 0
    for stem in ("ikine_lm", "ik_lm", "ets_ik_lm"):
        assert result[f"rtb_{stem}_points_per_s"] > 0
        assert 0 <= result[f"rtb_{stem}_success_fraction"] <= 1
    assert result["generator_over_rtb_ik_lm"] > 0 and result["generator_over_rtb_ikine_lm"] > 0
    assert "rtb_ik_lm_points_per_s" in table


def test_bench_generator_without_rtb(tmp_path):
    """Runs everywhere: with roboticstoolbox hidden the part still reports the generator and nulls the rest."""
    hidden = tmp_path / "roboticstoolbox"  # first on the path: `import roboticstoolbox` raises ImportError
    hidden.mkdir()
    (hidden / "__init__.py").write_text('raise ImportError("roboticstoolbox hidden by the test")\n')
    result, table = run_bench({"PYTHONPATH": str(tmp_path)})
    assert result["generator_points_per_s"] > 0
    rtb_keys = [k for k in result if k.startswith("rtb_")]
    # the fkine check, the point count, and speed / success / tip error of each of the three solvers
    assert len(rtb_keys) == 2 + 3 * 3 and all(result[k] is None for k in rtb_keys), rtb_keys
    assert "generator_over_rtb_ik_lm" not in result
    assert "roboticstoolbox-python not installed" in table
