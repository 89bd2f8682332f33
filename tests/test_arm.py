"""ArmSpec: construction, unit conversion, validation messages, and that its numbers reach the kinematics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sph4_env import kinematics as kin
from sph4_env.arm import LIMIT_TOLERANCE, PAPER_ARM, ArmSpec

PAPER_LOWER = (0.0, 0.0, -75.0, 0.0)  # deg, mm, deg, mm (the paper's joint constraints)
PAPER_UPPER = (360.0, 400.0, 180.0, 400.0)


def test_paper_arm_numbers():
    assert PAPER_ARM.d1 == 30.0 and PAPER_ARM.d4 == 30.0
    lower, upper = PAPER_ARM.paper_limits()
    np.testing.assert_allclose(lower, PAPER_LOWER, atol=1e-12)
    np.testing.assert_allclose(upper, PAPER_UPPER, atol=1e-12)
    assert PAPER_ARM.continuous == (True, False, False, False)
    assert PAPER_ARM.max_reach == 430.0


def test_from_paper_units_round_trip_equals_paper_arm():
    spec = ArmSpec.from_paper_units(d1=30.0, d4=30.0, lower=PAPER_LOWER, upper=PAPER_UPPER)
    assert spec == PAPER_ARM
    again = ArmSpec.from_paper_units(
        d1=spec.d1,
        d4=spec.d4,
        lower=tuple(spec.paper_limits()[0]),
        upper=tuple(spec.paper_limits()[1]),
        continuous=spec.continuous,
    )
    assert again == PAPER_ARM


def test_joint_unit_conversion_round_trip():
    q_paper = np.array([[100.0, 120.0, 110.0, 30.0], [10.0, 40.0, -15.0, 120.0]])
    q = ArmSpec.from_paper_joints(q_paper)
    np.testing.assert_allclose(q[0], [math.radians(100), 120, math.radians(110), 30])
    np.testing.assert_allclose(ArmSpec.to_paper_units(q), q_paper, rtol=0, atol=1e-12)
    assert ArmSpec.to_paper_units(q) is not q


def test_spec_is_frozen_and_arrays_read_only():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PAPER_ARM.d1 = 10.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        PAPER_ARM.lower_array[0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"d1": -1.0}, r"d1 = -1.0 mm must be finite and >= 0"),
        ({"d4": -0.5}, r"d4 = -0.5 mm must be finite and >= 0"),
        ({"d4": math.nan}, r"d4 = nan mm must be finite"),
        ({"lower": (0.0, 100.0, -1.0, 0.0), "upper": (6.0, 100.0, 3.0, 400.0)}, r"joint q2: limits \[100 mm, 100 mm\]"),
        ({"lower": (0.0, 0.0, 2.0, 0.0), "upper": (6.0, 400.0, 1.0, 400.0)}, r"joint q3: .*lower < upper"),
        ({"lower": (0.0, 0.0, 0.0)}, r"lower must have 4 entries"),
        ({"continuous": (True, True, False, False)}, r"joint q2 is prismatic and cannot be continuous"),
        ({"upper": (7.0, 400.0, math.pi, 400.0)}, r"continuous joint q1: reporting range wider than 360°"),
        ({"upper": (6.0, math.inf, math.pi, 400.0)}, r"joint q2: .*must be finite"),
    ],
)
def test_invalid_specs_raise(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ArmSpec(**kwargs)


def test_validate_joints_messages_name_joint_value_and_range():
    ok = np.array([1.0, 100.0, 0.5, 10.0])
    out = PAPER_ARM.validate_joints(ok)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, ok)

    with pytest.raises(ValueError) as err:
        PAPER_ARM.validate_joints(np.array([1.0, 100.0, math.radians(200.0), 10.0]))
    assert str(err.value) == "q: joint q3 = 200° is outside the allowed range [-75°, 180°]"

    with pytest.raises(ValueError) as err:
        PAPER_ARM.validate_joints(np.array([[1.0, 100.0, 0.5, 10.0], [1.0, -5.0, 0.5, 10.0]]), name="q_goal")
    assert str(err.value) == "q_goal: joint q2 = -5 mm is outside the allowed range [0 mm, 400 mm]"

    with pytest.raises(ValueError) as err:
        PAPER_ARM.validate_joints(np.array([1.0, 100.0, 0.5, 401.0]))
    assert str(err.value) == "q: joint q4 = 401 mm is outside the allowed range [0 mm, 400 mm]"

    with pytest.raises(ValueError) as err:
        PAPER_ARM.validate_joints(np.array([1.0, np.nan, 0.5, 10.0]))
    assert str(err.value) == "q: joint q2 = nan is not finite (allowed range [0 mm, 400 mm])"

    with pytest.raises(ValueError) as err:
        PAPER_ARM.validate_joints(np.array([-np.inf, 0.0, 0.5, 10.0]), check_limits=False)
    assert str(err.value) == "q: joint q1 = -inf is not finite (allowed range [0°, 360°] (continuous))"

    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 4\) .* got \(3,\)"):
        PAPER_ARM.validate_joints(np.zeros(3))
    with pytest.raises(ValueError, match=r"got \(\)"):
        PAPER_ARM.validate_joints(1.0)


def test_validate_joints_tolerance_and_continuous_joint():
    # round-off just outside a stop is accepted as at the stop; q1 (continuous) is never range-checked
    PAPER_ARM.validate_joints(np.array([0.0, 400.0 + LIMIT_TOLERANCE / 2, math.radians(-75.0), 0.0]))
    PAPER_ARM.validate_joints(np.array([-20.0, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="joint q2"):
        PAPER_ARM.validate_joints(np.array([0.0, 400.0 + 10 * LIMIT_TOLERANCE, 0.0, 0.0]))
    # without the limit check any finite value passes
    PAPER_ARM.validate_joints(np.array([0.0, -1e6, 10.0, 1e6]), check_limits=False)


def test_wrap_continuous_joint_only():
    q = np.array([[-0.5, 10.0, -0.5, 10.0], [7.0, 10.0, 4.0, 10.0]])
    w = PAPER_ARM.wrap(q)
    np.testing.assert_allclose(w[:, 0], [2 * math.pi - 0.5, 7.0 - 2 * math.pi])
    np.testing.assert_array_equal(w[:, 1:], q[:, 1:])
    assert w is not q


def test_other_lengths_change_the_tip():
    q = np.array([0.4, 100.0, 0.3, 50.0])
    long_arm = ArmSpec(d4=50.0)
    x_paper, x_long = kin.forward(q), kin.forward(q, spec=long_arm)
    # 20 mm more reach along the arm's direction, nothing else
    direction = np.array([math.cos(0.4) * math.cos(0.3), math.sin(0.4) * math.cos(0.3), math.sin(0.3)])
    np.testing.assert_allclose(x_long - x_paper, 20.0 * direction, atol=1e-12)
    assert long_arm.max_reach == 450.0
    high_base = ArmSpec(d1=55.0)
    np.testing.assert_allclose(kin.forward(q, spec=high_base) - x_paper, [0.0, 0.0, 25.0], atol=1e-12)
    np.testing.assert_allclose(kin.forward_pose(q, spec=long_arm)[:3, 3], x_long, atol=1e-12)
