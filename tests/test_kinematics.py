"""Kinematics against independent truth: the paper's printed matrices and Table 2, finite differences,
round trips, hand-derived minors and numpy's own linear algebra."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sph4_env import kinematics as kin
from sph4_env.arm import PAPER_ARM, ArmSpec

RNG_SEED = 20261212
PROPERTY = settings(max_examples=200, deadline=None)
# inverse_pose cannot separate q2 from q4 at q3 = 90°; the round trip stays this far (rad) away from it.
SINGULAR_BAND = 1e-3


def random_joints(rng: np.random.Generator, shape: tuple[int, ...], spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Uniform joints inside the spec's box, shape (*shape, 4)."""
    return spec.lower_array + rng.random(shape + (4,)) * spec.range_array


def angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a - b wrapped into (-π, π]."""
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


# ---------------------------------------------------------------------------------------------- DH, eq. 1–5
def test_dh_matrix_is_rz_tz_tx_rx():
    rng = np.random.default_rng(RNG_SEED)
    theta, d, a, alpha = rng.uniform(-4, 4, 4)

    def rz(t):
        return np.array(
            [[math.cos(t), -math.sin(t), 0, 0], [math.sin(t), math.cos(t), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
        )

    def rx(t):
        return np.array(
            [[1, 0, 0, 0], [0, math.cos(t), -math.sin(t), 0], [0, math.sin(t), math.cos(t), 0], [0, 0, 0, 1]]
        )

    def trans(x, z):
        T = np.eye(4)
        T[0, 3], T[2, 3] = x, z
        return T

    expected = rz(theta) @ trans(0, d) @ trans(a, 0) @ rx(alpha)
    np.testing.assert_allclose(kin.dh_matrix(theta, d, a, alpha), expected, atol=1e-14)


def test_dh_matrix_broadcasts():
    theta = np.linspace(0, 1, 6).reshape(2, 3)
    T = kin.dh_matrix(theta, 5.0, np.zeros((1, 3)), math.pi / 2)
    assert T.shape == (2, 3, 4, 4)
    np.testing.assert_allclose(T[1, 2], kin.dh_matrix(theta[1, 2], 5.0, 0.0, math.pi / 2))
    with pytest.raises(ValueError, match="do not broadcast"):
        kin.dh_matrix(np.zeros(2), np.zeros(3), 0.0, 0.0)
    with pytest.raises(ValueError, match=r"alpha = nan rad is not finite"):
        kin.dh_matrix(0.0, 0.0, 0.0, float("nan"))


def printed_links(q: np.ndarray, spec: ArmSpec = PAPER_ARM) -> list[np.ndarray]:
    """T_1^0 … T_4^3 exactly as printed in the paper (eq. 1–4)."""
    q1, q2, q3, q4 = q
    c1, s1, c3, s3 = math.cos(q1), math.sin(q1), math.cos(q3), math.sin(q3)
    return [
        np.array([[c1, -s1, 0, 0], [s1, c1, 0, 0], [0, 0, 1, spec.d1], [0, 0, 0, 1]]),
        np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, q2], [0, 0, 0, 1]]),
        np.array([[-s3, 0, c3, 0], [c3, 0, s3, 0], [0, 1, 0, 0], [0, 0, 0, 1]]),
        np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, q4 + spec.d4], [0, 0, 0, 1]]),
    ]


def printed_pose(q: np.ndarray, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """T_4^0 exactly as printed in the paper (eq. 5)."""
    q1, q2, q3, q4 = q
    c1, s1, c3, s3 = math.cos(q1), math.sin(q1), math.cos(q3), math.sin(q3)
    r = q4 + spec.d4
    return np.array(
        [
            [-c1 * s3, s1, c1 * c3, r * c1 * c3],
            [-s1 * s3, -c1, s1 * c3, r * s1 * c3],
            [c3, 0, s3, r * s3 + q2 + spec.d1],
            [0, 0, 0, 1],
        ]
    )


@pytest.mark.parametrize("spec", [PAPER_ARM, ArmSpec(d1=12.5, d4=50.0)], ids=["paper", "d1=12.5,d4=50"])
def test_dh_table_and_pose_match_printed_matrices(spec):
    rng = np.random.default_rng(RNG_SEED)
    qs = random_joints(rng, (20,), spec)
    table = kin.dh_table(qs, spec=spec)
    poses = kin.forward_pose(qs, spec=spec)
    assert table.shape == (20, 4, 4, 4) and poses.shape == (20, 4, 4)
    for q, links, pose in zip(qs, table, poses, strict=True):
        for i, printed in enumerate(printed_links(q, spec)):
            np.testing.assert_allclose(links[i], printed, atol=1e-12, err_msg=f"T_{i + 1}^{i}")
        np.testing.assert_allclose(pose, printed_pose(q, spec), atol=1e-12)


def test_dh_parameters_table():
    q = np.array([0.1, 20.0, 0.3, 40.0])
    theta, d, a, alpha = kin.dh_parameters(q)
    np.testing.assert_allclose(theta, [0.1, 0.0, 0.3 + math.pi / 2, 0.0])
    np.testing.assert_allclose(d, [PAPER_ARM.d1, 20.0, 0.0, 40.0 + PAPER_ARM.d4])
    np.testing.assert_array_equal(a, 0.0)
    np.testing.assert_allclose(alpha, [0.0, math.pi / 2, math.pi / 2, 0.0])


# ---------------------------------------------------------------------------------------------- FK
@pytest.mark.parametrize("shape", [(), (5,), (2, 3)])
def test_forward_equals_pose_translation(shape):
    rng = np.random.default_rng(RNG_SEED)
    q = random_joints(rng, shape)
    x = kin.forward(q)
    assert x.shape == shape + (3,) and x.dtype == np.float64
    np.testing.assert_allclose(x, kin.forward_pose(q)[..., :3, 3], rtol=0, atol=1e-12)


def test_forward_accepts_any_finite_joints():
    # FK is a pure function: joints outside the limits still have a tip position.
    q = np.array([-7.0, -50.0, 4.0, 900.0])
    np.testing.assert_allclose(kin.forward(q), printed_pose(q)[:3, 3], atol=1e-12)


def test_single_and_batched_paths_give_identical_bits():
    rng = np.random.default_rng(RNG_SEED)
    q = random_joints(rng, (64,))
    x, J = kin.forward(q), kin.jacobian(q)
    for i in range(len(q)):
        np.testing.assert_array_equal(kin.forward(q[i]), x[i])
        np.testing.assert_array_equal(kin.jacobian(q[i]), J[i])
        np.testing.assert_array_equal(kin.forward(list(q[i])), x[i])


def test_forward_returns_fresh_array():
    q = np.array([0.1, 10.0, 0.2, 30.0])
    a = kin.forward(q)
    a[:] = 0.0
    assert kin.forward(q)[0] != 0.0


def test_other_link_lengths_are_read_from_the_spec():
    q = np.array([0.4, 100.0, 0.3, 50.0])
    spec = ArmSpec(d1=10.0, d4=50.0)
    r = q[3] + 50.0
    expected = [r * math.cos(0.4) * math.cos(0.3), r * math.sin(0.4) * math.cos(0.3), r * math.sin(0.3) + 100 + 10]
    np.testing.assert_allclose(kin.forward(q, spec=spec), expected, atol=1e-12)
    np.testing.assert_allclose(kin.forward(q[None], spec=spec)[0], expected, atol=1e-12)


# Paper, Table 2, first printed case: q_initial = [100°, 120, 110°, 30] -> q_goal = [10°, 40, -15°, 120].
# Columns: x_p, y_p, z_p (path point), q1 (deg), q2 (mm), q3 (deg), q4 (mm), x_t, y_t, z_t (FK of the joints).
TABLE2_CASE1 = np.array(
    [
        [3.5635, -20.2094, 206.3816, 100.0000, 120, 110.0000, 30.0000, 3.5635, -20.2094, 206.3816],
        [17.4759, -15.6725, 188.8611, 318.1140, 112, 63.3923, 22.4118, 17.4759, -15.6725, 188.8611],
        [31.3883, -11.1356, 171.3407, 340.4669, 104, 48.2694, 20.0355, 31.3883, -11.1356, 171.3407],
        [45.3007, -6.5987, 153.8202, 351.7123, 96, 31.2875, 23.5693, 45.3007, -6.5987, 153.8202],
        [59.2132, -2.0618, 136.2998, 358.0058, 88, 17.1639, 32.0107, 59.2132, -2.0618, 136.2998],
        [73.1256, 2.4751, 118.7794, 1.9386, 80, 6.8422, 43.6923, 73.1256, 2.4751, 118.7794],
        [87.0380, 7.0120, 101.2589, 4.6060, 72, -0.4863, 57.3231, 87.0380, 7.0120, 101.2589],
        [100.9504, 11.5489, 83.7385, 6.5264, 64, -5.7668, 72.1257, 100.9504, 11.5489, 83.7385],
        [114.8628, 16.0859, 66.2180, 7.9721, 56, -9.6791, 87.6586, 114.8628, 16.0859, 66.2180],
        [128.7753, 20.6228, 48.6976, 9.0984, 48, -12.6631, 103.6675, 128.7753, 20.6228, 48.6976],
        [142.6877, 25.1597, 31.1771, 10.0000, 40, -15.0000, 120.0000, 142.6877, 25.1597, 31.1771],
    ]
)
PRINTED_HALF_UNIT = 5e-5  # half of the last printed digit (1e-4 deg, 1e-4 mm); q2 steps of 8 mm are exact


def table2_joints() -> np.ndarray:
    return ArmSpec.from_paper_joints(TABLE2_CASE1[:, 3:7])


def test_table2_endpoints_fk_to_printed_decimals():
    # The first and last rows are q_initial and q_goal themselves: their joints are exact, so FK must
    # reproduce the printed coordinates to the printed 4 decimals.
    for row in (0, -1):
        x = kin.forward(table2_joints()[row])
        np.testing.assert_allclose(x, TABLE2_CASE1[row, 7:10], rtol=0, atol=6e-5)


def test_table2_all_rows_fk_within_printed_rounding():
    # Intermediate rows print joints rounded to 1e-4 deg / 1e-4 mm, which alone moves the tip by up to
    # ~1.3e-4 mm at these reaches. The bound is the printed rounding of x_t plus that propagated through J.
    q = table2_joints()
    dq = np.array([math.radians(PRINTED_HALF_UNIT), 0.0, math.radians(PRINTED_HALF_UNIT), PRINTED_HALF_UNIT])
    bound = PRINTED_HALF_UNIT + np.abs(kin.jacobian(q)) @ dq + 1e-9
    err = np.abs(kin.forward(q) - TABLE2_CASE1[:, 7:10])
    assert (err <= bound).all(), (err, bound)
    # and the printed x_t equals the printed path point x_p (the path is tracked exactly)
    np.testing.assert_array_equal(TABLE2_CASE1[:, 7:10], TABLE2_CASE1[:, 0:3])


def test_table2_path_points_are_the_straight_line():
    # eq. 21 with n_d = 10 subintervals: x_k = x_initial + (x_goal - x_initial) k / 10.
    x0, x1 = kin.forward(table2_joints()[[0, -1]])
    t = np.arange(11)[:, None] / 10
    np.testing.assert_allclose(TABLE2_CASE1[:, 0:3], x0 + (x1 - x0) * t, rtol=0, atol=6e-5)


def test_table2_joints_recovered_by_inverse_position():
    q_printed = table2_joints()
    x = TABLE2_CASE1[:, 0:3]
    for i, q in enumerate(q_printed):
        branch = "front" if q[2] <= math.pi / 2 else "back"
        sol = kin.inverse_position(x[i], q[1], branch=branch)
        assert sol.reachable
        assert abs(math.degrees(angle_diff(sol.q[0], q[0]))) < 3e-4
        assert abs(math.degrees(sol.q[2] - q[2])) < 3e-4
        assert abs(sol.q[3] - q[3]) < 2e-4
        assert sol.q[1] == q[1]


# ---------------------------------------------------------------------------------------------- Jacobian
@pytest.mark.parametrize("spec", [PAPER_ARM, ArmSpec(d1=5.0, d4=80.0)], ids=["paper", "d4=80"])
def test_jacobian_matches_central_differences(spec):
    rng = np.random.default_rng(RNG_SEED)
    q = random_joints(rng, (500,), spec)
    h = 1e-6
    J = kin.jacobian(q, spec=spec)
    assert J.shape == (500, 3, 4)
    for j in range(4):
        step = np.zeros(4)
        step[j] = h
        fd = (kin.forward(q + step, spec=spec) - kin.forward(q - step, spec=spec)) / (2 * h)
        # round-off of the difference quotient is ~eps * |x| / h ≈ 2e-7 mm per unit step
        np.testing.assert_allclose(J[..., j], fd, rtol=1e-6, atol=1e-6, err_msg=f"column q{j + 1}")


def test_jacobian_matches_printed_eq20():
    q = np.array([0.7, 12.0, -0.4, 66.0])
    r, c1, s1, c3, s3 = q[3] + PAPER_ARM.d4, math.cos(q[0]), math.sin(q[0]), math.cos(q[2]), math.sin(q[2])
    printed = [[-r * s1 * c3, 0, -r * c1 * s3, c1 * c3], [r * c1 * c3, 0, -r * s1 * s3, s1 * c3], [0, 1, r * c3, s3]]
    np.testing.assert_allclose(kin.jacobian(q), printed, atol=1e-12)


# ---------------------------------------------------------------------------------------------- manipulability
def test_manipulability_closed_form_matches_numpy_det():
    rng = np.random.default_rng(RNG_SEED)
    q = random_joints(rng, (1000,))
    J = kin.jacobian(q)
    det = np.linalg.det(J @ np.swapaxes(J, -1, -2))
    assert det.min() > 0  # random draws stay clear of q3 = 90°, where numpy's det is all round-off
    np.testing.assert_allclose(kin.manipulability(q), np.sqrt(det), rtol=1e-9)
    # the product of the singular values is the same volume, and accurate near the singularity too
    q[:10, 2] = math.pi / 2 + np.linspace(-1e-6, 1e-6, 10)
    sv = np.linalg.svd(kin.jacobian(q), compute_uv=False)
    np.testing.assert_allclose(kin.manipulability(q), sv.prod(axis=-1), rtol=1e-8, atol=1e-8)


def test_manipulability_minors_by_hand():
    # Cauchy–Binet: det(J Jᵀ) = sum of squared 3×3 minors; the minors themselves as derived in the docstring.
    rng = np.random.default_rng(RNG_SEED)
    for q in random_joints(rng, (50,)):
        J = kin.jacobian(q)
        r, c3, s3 = q[3] + PAPER_ARM.d4, math.cos(q[2]), math.sin(q[2])
        minors = {
            (0, 1, 2): -r * r * c3 * s3,
            (0, 1, 3): r * c3 * c3,
            (0, 2, 3): r * r * c3,
            (1, 2, 3): 0.0,
        }
        for cols, value in minors.items():
            assert np.linalg.det(J[:, cols]) == pytest.approx(value, rel=1e-9, abs=1e-9)
        assert kin.manipulability(q) ** 2 == pytest.approx(sum(v * v for v in minors.values()), rel=1e-12)


def test_manipulability_zero_at_vertical_arm():
    q = np.array([[0.3, 100.0, math.pi / 2, 0.0], [5.0, 0.0, math.pi / 2, 400.0]])
    np.testing.assert_allclose(kin.manipulability(q), 0.0, atol=1e-10)
    np.testing.assert_allclose(kin.min_singular_value(q), 0.0, atol=1e-10)
    assert (kin.manipulability(np.array([0.3, 100.0, 0.2, 0.0])) > 1.0).all()


@pytest.mark.parametrize("shape", [(), (7,), (2, 5)])
def test_min_singular_value_matches_svd(shape):
    rng = np.random.default_rng(RNG_SEED)
    q = random_joints(rng, shape)
    sv = kin.min_singular_value(q)
    assert np.shape(sv) == shape
    J = kin.jacobian(q).reshape(-1, 3, 4)
    expected = np.array([np.linalg.svd(j, compute_uv=False).min() for j in J]).reshape(shape)
    np.testing.assert_allclose(sv, expected, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------- inverse: properties
def joint_strategy(spec: ArmSpec = PAPER_ARM, *, avoid_vertical: bool = True):
    """Draws (4,) joint vectors inside the spec's box, q3 kept SINGULAR_BAND away from 90°."""
    q3 = st.floats(spec.lower[2], spec.upper[2])
    if avoid_vertical:
        q3 = q3.filter(lambda v: abs(v - math.pi / 2) > SINGULAR_BAND)
    return st.tuples(
        st.floats(spec.lower[0], spec.upper[0]),
        st.floats(spec.lower[1], spec.upper[1]),
        q3,
        st.floats(spec.lower[3], spec.upper[3]),
    ).map(np.array)


@PROPERTY
@given(joint_strategy())
def test_inverse_pose_round_trip(q):
    q_back = kin.inverse_pose(kin.forward_pose(q))
    assert abs(angle_diff(q_back[0], q[0])) < 1e-9
    assert PAPER_ARM.lower[0] <= q_back[0] < PAPER_ARM.lower[0] + 2 * math.pi
    np.testing.assert_allclose(q_back[1:], q[1:], rtol=0, atol=1e-8)


@PROPERTY
@given(joint_strategy())
def test_inverse_position_round_trip(q):
    branch = "front" if q[2] <= math.pi / 2 else "back"
    sol = kin.inverse_position(kin.forward(q), q[1], branch=branch)
    assert sol.q.shape == (4,) and sol.reachable.shape == ()
    assert bool(sol.reachable)
    assert abs(angle_diff(sol.q[0], q[0])) < 1e-9
    assert sol.q[1] == q[1]
    np.testing.assert_allclose(sol.q[2:], q[2:], rtol=0, atol=1e-9)


@PROPERTY
@given(
    joint_strategy(avoid_vertical=False),
    st.floats(PAPER_ARM.lower[1], PAPER_ARM.upper[1]),
    st.sampled_from(kin.BRANCHES),
)
def test_forward_of_inverse_position_is_identity(q, q2, branch):
    # Any q2 and either branch: the joints may leave their limits, but they still place the tip at x.
    x = kin.forward(q)
    sol = kin.inverse_position(x, q2, branch=branch)
    assert np.isfinite(sol.q).all()
    np.testing.assert_allclose(kin.forward(sol.q), x, rtol=0, atol=1e-9)


def test_inverse_position_batched_round_trip():
    rng = np.random.default_rng(RNG_SEED)
    q = random_joints(rng, (4, 250))
    q[..., 2] = np.where(np.abs(q[..., 2] - math.pi / 2) < SINGULAR_BAND, 0.0, q[..., 2])
    x = kin.forward(q)
    front = kin.inverse_position(x, q[..., 1], branch="front")
    back = kin.inverse_position(x, q[..., 1], branch="back")
    is_front = q[..., 2] <= math.pi / 2
    q_ik = np.where(is_front[..., None], front.q, back.q)
    assert q_ik.shape == (4, 250, 4)
    assert np.where(is_front, front.reachable, back.reachable).all()
    np.testing.assert_allclose(angle_diff(q_ik[..., 0], q[..., 0]), 0.0, atol=1e-9)
    np.testing.assert_allclose(q_ik[..., 1:], q[..., 1:], atol=1e-9)
    # the other branch needs q3 beyond its range (below -75° is never reachable from the back)
    assert not back.reachable[is_front & (q[..., 2] < 0)].any()


def test_inverse_pose_batched_with_other_spec():
    spec = ArmSpec(d1=12.0, d4=45.0, lower=(-math.pi, 0.0, -1.0, 0.0), upper=(math.pi, 300.0, 2.5, 250.0))
    rng = np.random.default_rng(RNG_SEED)
    q = random_joints(rng, (3, 100), spec)
    q[..., 2] = np.where(np.abs(q[..., 2] - math.pi / 2) < SINGULAR_BAND, 0.0, q[..., 2])
    q_back = kin.inverse_pose(kin.forward_pose(q, spec=spec), spec=spec)
    assert ((q_back[..., 0] >= -math.pi) & (q_back[..., 0] < math.pi)).all()
    np.testing.assert_allclose(q_back, q, atol=1e-8)


def test_inverse_pose_q3_at_180_degrees():
    q = np.array([1.0, 50.0, math.pi, 100.0])
    q_back = kin.inverse_pose(kin.forward_pose(q))
    np.testing.assert_allclose(q_back, q, atol=1e-9)
    # a pose whose r33 rounds to -0.0 still maps to +180° (inside the range), not to -180°
    T = kin.forward_pose(q)
    T[2, 2] = -0.0
    assert kin.inverse_pose(T)[2] == pytest.approx(math.pi)


def test_non_continuous_q1_is_shifted_into_its_range_when_possible():
    spec = ArmSpec(
        lower=(math.radians(90), 0.0, math.radians(-75), 0.0),
        upper=(math.radians(400), 400.0, math.pi, 400.0),
        continuous=(False, False, False, False),
    )
    sol = kin.inverse_position(np.array([0.0, -100.0, 30.0]), 0.0, spec=spec)  # azimuth -90° ≡ 270°
    assert sol.q[0] == pytest.approx(math.radians(270))
    assert sol.reachable
    sol = kin.inverse_position(np.array([100.0, 1.0, 30.0]), 0.0, spec=spec)  # ~0.57° ≡ 360.57°, in range
    assert sol.q[0] == pytest.approx(2 * math.pi + math.atan2(1, 100))
    # an angle already inside a range wider than 360° is kept, not moved to another representative
    wide = ArmSpec(
        lower=(math.radians(-200), 0.0, -1.0, 0.0),
        upper=(math.radians(200), 400.0, 3.0, 400.0),
        continuous=(False, False, False, False),
    )
    x = np.array([-100.0, 1.0, 30.0])  # azimuth ~179.4°, also reachable as ~-180.6°
    assert kin.inverse_position(x, 0.0, spec=wide).q[0] == pytest.approx(math.atan2(1.0, -100.0))


# ---------------------------------------------------------------------------------------------- inverse: details
def test_inverse_position_branches_and_broadcasting():
    x = np.array([[100.0, 0.0, 130.0], [0.0, 50.0, 30.0]])
    front = kin.inverse_position(x, np.array([[0.0], [100.0]]))  # q2 (2, 1) with x (2, 3) -> (2, 2)
    assert front.q.shape == (2, 2, 4) and front.reachable.shape == (2, 2)
    q = kin.inverse_position(np.array([100.0, 0.0, 130.0]), 0.0).q
    np.testing.assert_allclose(q, [0.0, 0.0, math.atan2(100, 100), math.hypot(100, 100) - 30], atol=1e-12)
    back = kin.inverse_position(np.array([100.0, 0.0, 130.0]), 0.0, branch="back")
    np.testing.assert_allclose(back.q, [math.pi, 0.0, math.pi - math.atan2(100, 100), math.hypot(100, 100) - 30])
    assert front.reachable.all() and back.reachable


def test_inverse_position_on_the_z_axis():
    x = np.array([0.0, 0.0, 250.0])
    front = kin.inverse_position(x, 100.0)
    back = kin.inverse_position(x, 100.0, branch="back")
    assert front.q[0] == PAPER_ARM.lower[0]
    assert back.q[0] == pytest.approx(PAPER_ARM.lower[0] + math.pi)
    assert front.q[2] == pytest.approx(math.pi / 2) and back.q[2] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(kin.forward(front.q), x, atol=1e-12)
    np.testing.assert_allclose(kin.forward(back.q), x, atol=1e-12)
    spec = ArmSpec(lower=(-math.pi, 0.0, math.radians(-75), 0.0), upper=(math.pi, 400.0, math.pi, 400.0))
    assert kin.inverse_position(x, 100.0, spec=spec).q[0] == -math.pi
    assert kin.inverse_position(x, 100.0, spec=spec, branch="back").q[0] == pytest.approx(0.0)
    # exactly at the q3 pivot: finite, q4 = -d4, unreachable
    pivot = kin.inverse_position(np.array([0.0, 0.0, 130.0]), 100.0)
    assert np.isfinite(pivot.q).all() and pivot.q[3] == -PAPER_ARM.d4 and not pivot.reachable


def test_unreachable_points_are_flagged_with_reasons():
    x = np.array(
        [
            [20.0, 0.0, 130.0],  # 20 mm from the pivot at q2 = 100: q4 = -10 mm
            [500.0, 0.0, 130.0],  # 500 mm away: q4 = 470 mm
            [10.0, 0.0, 30.0],  # far below the pivot at q2 = 100: q3 ≈ -84°
            [100.0, 0.0, 230.0],  # reachable
        ]
    )
    sol = kin.inverse_position(x, 100.0)
    np.testing.assert_array_equal(sol.reachable, [False, False, False, True])
    assert np.isfinite(sol.q).all()
    assert sol.q[0, 3] == pytest.approx(-10.0) and sol.q[1, 3] == pytest.approx(470.0)
    reasons = kin.unreachable_reason(sol)
    assert reasons.shape == (4,)
    assert reasons[0] == "q4 = -10 mm < 0 mm: point closer than d4 + q4_min = 30 mm to the q3 pivot at this q2"
    assert reasons[1] == "q4 = 470 mm > 400 mm: point farther than d4 + q4_max = 430 mm from the q3 pivot at this q2"
    assert reasons[2].startswith("q3 = -84.") and "< -75°" in reasons[2]
    assert reasons[3] == ""
    # back branch of a point below the pivot: q3 beyond 180°
    back = kin.inverse_position(np.array([100.0, 0.0, 100.0]), 100.0, branch="back")
    assert not back.reachable
    assert "q3 = 196.699° > 180°" in kin.unreachable_reason(back)[()]
    # q2 outside its range is reported too; several joints are joined by "; "
    both = kin.unreachable_reason(kin.inverse_position(np.array([20.0, 0.0, 480.0]), 450.0))
    assert both[()].startswith("q2 = 450 mm > 400 mm") and "; q4 = " in both[()]
    # a plain joint array works as well
    assert kin.unreachable_reason(np.array([0.0, 0.0, 0.0, -1.0]))[()].startswith("q4 = -1 mm < 0 mm")


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "func", [kin.forward, kin.jacobian, kin.forward_pose, kin.manipulability, kin.min_singular_value, kin.dh_table]
)
@pytest.mark.parametrize("shape", [(4,), (3, 4)])
def test_non_finite_joints_rejected(func, shape):
    q = np.full(shape, 10.0)
    q[..., 3] = np.inf
    with pytest.raises(ValueError, match=r"joint q4 = inf is not finite \(allowed range \[0 mm, 400 mm\]\)"):
        func(q)
    q[..., 3] = 1.0
    q[..., 0] = np.nan
    with pytest.raises(ValueError, match=r"joint q1 = nan is not finite"):
        func(q)


@pytest.mark.parametrize("func", [kin.forward, kin.jacobian, kin.forward_pose, kin.manipulability])
@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 5)), 1.0])
def test_wrong_joint_shape_rejected(func, bad):
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 4\)"):
        func(bad)


def test_bad_branch_rejected():
    with pytest.raises(ValueError, match=r"branch = 'left' is not one of \['front', 'back'\]"):
        kin.inverse_position(np.array([100.0, 0.0, 100.0]), 0.0, branch="left")


def test_inverse_position_bad_input():
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 3\)"):
        kin.inverse_position(np.zeros(4), 0.0)
    with pytest.raises(ValueError, match=r"x\[1\] = nan mm is not finite"):
        kin.inverse_position(np.array([1.0, np.nan, 2.0]), 0.0)
    with pytest.raises(ValueError, match=r"q2 = inf mm is not finite"):
        kin.inverse_position(np.array([1.0, 1.0, 2.0]), np.inf)
    with pytest.raises(ValueError, match="does not broadcast"):
        kin.inverse_position(np.zeros((3, 3)), np.zeros(2))


def test_inverse_pose_rejects_vertical_arm():
    q = np.array([[0.3, 100.0, 0.2, 50.0], [0.3, 100.0, math.pi / 2, 50.0]])
    with pytest.raises(ValueError, match=r"at batch index \[1\].*q3 = 90°.*q2 and the extension q4"):
        kin.inverse_pose(kin.forward_pose(q))
    with pytest.raises(ValueError, match="cannot be separated"):
        kin.inverse_pose(kin.forward_pose(q[1]))


def test_inverse_pose_rejects_bad_shape_and_nan():
    with pytest.raises(ValueError, match=r"T must have shape \(\.\.\., 4, 4\), got \(3, 4\)"):
        kin.inverse_pose(np.zeros((3, 4)))
    T = kin.forward_pose(np.array([0.3, 100.0, 0.2, 50.0]))
    T[0, 3] = np.nan
    with pytest.raises(ValueError, match=r"T\[0, 3\] = nan is not finite"):
        kin.inverse_pose(T)
