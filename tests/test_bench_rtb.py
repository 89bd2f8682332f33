"""The Robotics Toolbox model of scripts/bench.py (part ``generator``): built from the ArmSpec, its fkine equals
:func:`sph4_env.kinematics.forward`, its position-only IK lands on the point, and the part reports its figures,
or ``null`` for them when roboticstoolbox-python is absent.

roboticstoolbox-python is the optional ``bench`` extra: the tests that need it skip, only when importing it
raises ImportError; everything else (a broken install included) fails as usual."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from _scripts import load_script

from sph4_env import kinematics
from sph4_env.arm import PAPER_ARM, ArmSpec

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"

#: A spec unlike the paper's in every number, so a constant copied from PAPER_ARM into the model would show.
OTHER_ARM = ArmSpec.from_paper_units(d1=52.5, d4=17.0, lower=(-90.0, 10.0, -60.0, 5.0), upper=(270.0, 250.0, 170.0, 320.0))

BENCH_ARGS = ["--only", "generator", "--json", "--repeat", "1", "--batch", "4", "--min-time", "0.001"]


def load_bench():
    """``scripts/bench.py`` as a module (imported once)."""
    return load_script("bench")


def require_rtb():
    return pytest.importorskip("roboticstoolbox", reason="roboticstoolbox-python (the bench extra) is not installed",
                               exc_type=ImportError)


def random_q(spec: ArmSpec, n: int, seed: int) -> np.ndarray:
    return spec.lower_array + np.random.default_rng(seed).random((n, 4)) * spec.range_array


@pytest.mark.parametrize("spec", [PAPER_ARM, OTHER_ARM], ids=["paper", "other"])
def test_rtb_fkine_equals_forward(spec):
    require_rtb()
    bench = load_bench()
    robot = bench.rtb_model(spec)
    assert robot.n == 4 and [link.isprismatic for link in robot.links] == [False, True, False, True]
    q = random_q(spec, 500, seed=1)
    np.testing.assert_allclose(bench.rtb_fkine_mm(robot, q), kinematics.forward(q, spec=spec), rtol=0, atol=1e-9)
    # The whole pose, not only the tip: RTB's frame 4 is the package's T_4^0.
    poses = np.asarray(robot.fkine(q * bench.rtb_joint_scale()).A)
    np.testing.assert_allclose(poses[:, :3, :3], kinematics.forward_pose(q, spec=spec)[:, :3, :3], rtol=0, atol=1e-12)


@pytest.mark.parametrize("spec", [PAPER_ARM, OTHER_ARM], ids=["paper", "other"])
def test_rtb_joint_limits_come_from_the_spec(spec):
    require_rtb()
    bench = load_bench()
    qlim = np.asarray(bench.rtb_model(spec).qlim)  # (2, 4), RTB units
    scale = bench.rtb_joint_scale()
    widen = np.where(spec.continuous, 2 * math.pi, 0.0)  # q1 is continuous: no stop for RTB to enforce
    np.testing.assert_allclose(qlim[0], (spec.lower_array - widen) * scale, rtol=0, atol=1e-15)
    np.testing.assert_allclose(qlim[1], (spec.upper_array + widen) * scale, rtol=0, atol=1e-15)


def test_rtb_position_only_ik_reaches_the_point():
    require_rtb()
    bench = load_bench()
    spec = PAPER_ARM
    robot = bench.rtb_model(spec)
    scale = bench.rtb_joint_scale()
    q_goal, q_start = random_q(spec, 2, seed=2)
    pose = np.eye(4)
    pose[:3, 3] = kinematics.forward(q_goal, spec=spec) * 1e-3
    tol = 0.5 * (bench.RTB_TIP_TOL_MM * 1e-3) ** 2
    mask = np.array(bench.RTB_POSITION_MASK)
    for sol in (robot.ik_LM(pose, q0=q_start * scale, mask=mask, tol=tol),
                robot.ikine_LM(pose, q0=q_start * scale, mask=mask, tol=tol, seed=0)):
        assert sol.success
        tip = kinematics.forward(np.asarray(sol.q) / scale, spec=spec)
        assert np.linalg.norm(tip - kinematics.forward(q_goal, spec=spec)) <= 1.01 * bench.RTB_TIP_TOL_MM


def test_bench_generator_with_rtb(capsys):
    require_rtb()
    result = load_bench().main(BENCH_ARGS)
    assert result["generator_points_per_s"] > 0 and result["generator_single_points_per_s"] > 0
    assert result["rtb_fkine_max_error_mm"] <= 1e-9
    assert result["rtb_points"] > 0
    for stem in ("ikine_lm", "ik_lm", "ets_ik_lm"):
        assert result[f"rtb_{stem}_points_per_s"] > 0
        assert 0 <= result[f"rtb_{stem}_success_fraction"] <= 1
    assert result["generator_over_rtb_ik_lm"] > 0 and result["generator_over_rtb_ikine_lm"] > 0
    assert "rtb_ik_lm_points_per_s" in capsys.readouterr().err


def test_bench_generator_without_rtb(monkeypatch, capsys):
    """Runs everywhere: with roboticstoolbox hidden the part still reports the generator and nulls the rest."""
    monkeypatch.setitem(sys.modules, "roboticstoolbox", None)  # makes `import roboticstoolbox` raise ImportError
    bench = load_bench()
    result = bench.main(BENCH_ARGS)
    assert result["generator_points_per_s"] > 0
    for key, _ in bench._rtb_keys():
        assert key in result and result[key] is None, key
    assert "generator_over_rtb_ik_lm" not in result
    err = capsys.readouterr().err
    assert "roboticstoolbox-python not installed" in err
