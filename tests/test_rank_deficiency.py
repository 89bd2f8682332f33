"""The generic rank-deficiency analysis on models it knows nothing about: the lecture's arms, a
limited planar arm worked by hand, bad input, and the reach-envelope paper's 7-DOF fingertip model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from sph4_env.analysis.catalogue import find_singular_sets
from sph4_env.analysis.rank_deficiency import analyse
from sph4_env.analysis.reference_models import anthropomorphic_arm, planar_two_link

#: With pytest-xdist: one worker runs every test of the 7-DOF analysis (conftest's session fixture, ~40 s).
pytestmark = pytest.mark.xdist_group("fingertip")


def _constant_sets(sets):
    return {tuple(sorted((str(j), float(v)) for j, v in s.fixed.items())) for s in sets if not s.relations}


def test_planar_two_link_det_and_sets():
    phi, (t1, t2), limits = planar_two_link()
    a1, a2 = sp.symbols("a1 a2", positive=True)
    det = sp.Matrix(phi).jacobian([t1, t2]).det()
    assert sp.simplify(sp.trigsimp(det) - a1 * a2 * sp.sin(t2)) == 0  # the lecture's det J = a1 a2 s2
    sets = find_singular_sets(phi, [t1, t2], limits)
    assert _constant_sets(sets) == {(("theta2", 0.0),), (("theta2", math.pi),)}
    assert all(s.type == 1 and s.free == (t1,) for s in sets)


def test_planar_two_link_with_limits_by_hand():
    """θ2 ∈ [-90°, 90°], θ1 unlimited. Type 1: θ2 = 0 (θ2 = π is outside). Type 2 needs ≥ 2 free joints
    after removing a column, impossible here; type 3: θ2 at either limit leaves θ1 alone (1 < 2 rows)."""
    phi, (t1, t2), _ = planar_two_link()
    sets = find_singular_sets(phi, [t1, t2], {t1: None, t2: (-sp.pi / 2, sp.pi / 2)})
    by_type = {s.type: set() for s in sets}
    for s in sets:
        by_type[s.type].add(tuple(sorted((str(j), float(v)) for j, v in s.fixed.items())))
    assert by_type == {1: {(("theta2", 0.0),)}, 3: {(("theta2", -math.pi / 2),), (("theta2", math.pi / 2),)}}


def test_anthropomorphic_arm_elbow_and_shoulder():
    phi, (t1, t2, t3), limits = anthropomorphic_arm()
    a2, a3 = sp.symbols("a2 a3", positive=True)
    det = sp.trigsimp(sp.Matrix(phi).jacobian([t1, t2, t3]).det())
    shoulder = a2 * sp.cos(t2) + a3 * sp.cos(t2 + t3)
    assert sp.simplify(det + a2 * a3 * sp.sin(t3) * shoulder) == 0  # the lecture's det J_P
    sets = find_singular_sets(phi, [t1, t2, t3], limits)
    assert _constant_sets(sets) == {(("theta3", 0.0),), (("theta3", math.pi),)}  # elbow: s3 = 0
    relations = [s for s in sets if s.relations]
    assert len(relations) == 1 and relations[0].fixed == {} and relations[0].type == 1
    (rel,) = relations[0].relations
    # The shoulder relation, up to a constant factor: compare at random points.
    f = sp.lambdify((t2, t3, a2, a3), rel / shoulder)
    rng = np.random.default_rng(0)
    ratios = [f(*rng.uniform(-3, 3, 2), *rng.uniform(0.5, 2, 2)) for _ in range(20)]
    assert np.allclose(ratios, ratios[0])


def test_irrational_numbers_in_phi():
    """Numbers such as √3 or sin(7π/18) in Φ (a larger model's joint substituted at such an angle) are
    handled at 50 digits: the anthropomorphic arm with a2 = √3, a3 = cos(π/9) gives the elbow sets and the
    shoulder relation, as the symbolic arm does at those lengths."""
    phi, (t1, t2, t3), limits = anthropomorphic_arm()
    a2, a3 = sp.symbols("a2 a3", positive=True)
    numeric = [e.subs({a2: sp.sqrt(3), a3: sp.cos(sp.pi / 9)}) for e in phi]
    sets = find_singular_sets(numeric, [t1, t2, t3], limits)
    assert _constant_sets(sets) == {(("theta3", 0.0),), (("theta3", math.pi),)}
    (shoulder,) = [s for s in sets if s.relations]
    (rel,) = shoulder.relations
    expected = math.sqrt(3) * sp.cos(t2) + math.cos(math.pi / 9) * sp.cos(t2 + t3)
    f = sp.lambdify((t2, t3), rel / expected)
    rng = np.random.default_rng(1)
    ratios = [f(*rng.uniform(-3, 3, 2)) for _ in range(20)]
    assert np.allclose(ratios, ratios[0], rtol=1e-9)


def test_inert_joint_is_left_out():
    x, y, z, w = sp.symbols("x y z w")
    result = analyse([x, y, z], [x, y, z, w], {x: (0, 1), y: (0, 1), z: (0, 1), w: (0, 1)})
    assert result.inert_joints == (w,)
    # Three orthogonal slides: the Jacobian is the identity, never rank deficient; type 3 = one slide at
    # either limit, leaving two free joints for three coordinates (3 joints x 2 limits = 6 sets).
    assert len(result.sets) == 6
    assert all(s.type == 3 and len(s.fixed) == 1 and s.implied_by is None for s in result.sets)


@pytest.mark.parametrize("phi, joints, limits, match", [
    ([], [sp.Symbol("q")], None, "at least one"),
    ([sp.Symbol("q")], [sp.Symbol("q"), sp.Symbol("q")], None, "distinct"),
    ([sp.Symbol("q")], [sp.Symbol("q")], {sp.Symbol("p"): (0, 1)}, "not joints"),
    ([sp.Symbol("q")], [sp.Symbol("q")], {sp.Symbol("q"): (1, 0)}, "lower < upper"),
    ([sp.sin(sp.Symbol("q") / 2)], [sp.Symbol("q")], None, "trigonometric arguments"),
])
def test_bad_input(phi, joints, limits, match):
    with pytest.raises(ValueError, match=match):
        find_singular_sets(phi, joints, limits)


# ------------------------------------------------------------------ the reach-envelope paper's 7-DOF model
@pytest.fixture(scope="module")
def fingertip(fingertip_analysis):
    return fingertip_analysis


def _has(sets, wanted: dict, type_: int | None = None) -> bool:
    wanted = {str(k): float(v) for k, v in wanted.items()}
    for s in sets:
        got = {str(j): float(v) for j, v in s.fixed.items()}
        same = not s.relations and got.keys() == wanted.keys() and all(abs(got[k] - wanted[k]) < 1e-9 for k in got)
        if same and (type_ is None or s.type == type_):
            return True
    return False


def test_fingertip_named_sets(fingertip):
    """The sets the paper's body text names: s1, a1, a5 (either sign of q3, see note), b1, b2, c1."""
    pi = math.pi
    sets = fingertip.sets
    q3, q4, q5, q6, q7, q8 = sp.symbols("q3:9", real=True)
    assert fingertip.inert_joints == (sp.Symbol("q9", real=True),)
    assert _has(sets, {q6: 0, q7: 0, q8: 0}, type_=1)  # s1
    assert _has(sets, {q4: 2 * pi / 3, q5: 0, q7: 0, q8: 0})  # a1
    # a5: the text substitutes q3 = -π/2 but prints q3 = π/2; q3 is the base rotation, so both hold.
    assert _has(sets, {q3: -pi / 2, q5: -pi / 2, q7: 0, q8: 0}) and _has(sets, {q3: pi / 2, q5: -pi / 2, q7: 0, q8: 0})
    assert _has(sets, {q3: -pi / 2, q4: -11 * pi / 18, q7: 0, q8: 0})  # b1
    assert _has(sets, {q3: -pi / 2, q4: 2 * pi / 3, q7: 0, q8: 0})  # b2
    assert _has(sets, {q3: -pi / 2, q4: -11 * pi / 18, q5: -pi / 2, q8: 0})  # c1


def test_fingertip_every_set_consistent(fingertip):
    for s in fingertip.sets:
        assert s.type in (1, 2, 3)
        if s.implied_by is not None:
            parent = fingertip.sets[s.implied_by]
            assert parent.implied_by is None and set(parent.fixed) <= set(s.fixed)
