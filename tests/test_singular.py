"""The arm's singular-set catalogue: hand-derived minors, independent numerical rank checks, the
shipped file against a fresh derivation, the paper's sets, the CLI and the proximity measure."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest
import sympy as sp

from sph4_env.analysis.catalogue import arm_model
from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.kinematics import jacobian
from sph4_env.singular import (
    CATALOGUE_FILE,
    PAPER_SETS,
    PAPER_TYPES,
    catalogue,
    derive_catalogue,
)

DEG = math.pi / 180


@pytest.fixture(scope="module")
def cat():
    return catalogue(PAPER_ARM)


def _by_fixed(cat):
    return {tuple(sorted(s.fixed_paper_units().items())): (i, s) for i, s in enumerate(cat.sets)}


# ------------------------------------------------------------------ independent truth: the minors by hand
def test_minors_of_eq20_match_hand_derivation():
    """The four 3x3 minors of eq. 20, with r = q4 + d4: ±r²c3s3, ±r c3², ±r² c3 and 0 (derived by hand:
    J1 = r c3 e_t, J2 = e_z, J3 = r(-s3 e_r + c3 e_z), J4 = c3 e_r + s3 e_z)."""
    phi, (q1, q2, q3, q4), _ = arm_model(PAPER_ARM)
    jac = sp.Matrix(phi).jacobian([q1, q2, q3, q4])
    r = q4 + 30
    c3, s3 = sp.cos(q3), sp.sin(q3)
    expected = {(0, 1, 2): r**2 * c3 * s3, (0, 1, 3): r * c3**2, (0, 2, 3): r**2 * c3, (1, 2, 3): 0}
    for cols, hand in expected.items():
        minor = sp.trigsimp(jac[:, list(cols)].det())
        assert sp.simplify(minor - hand) == 0 or sp.simplify(minor + hand) == 0, (cols, minor)


def test_type1_is_q3_90_and_contradicts_paper(cat):
    """All minors vanish at c3 = 0 (q3 = 90° is inside [-75°, 180°]); the paper's S(1) = ∅ is wrong."""
    type1 = [s for s in cat.sets if s.type == 1]
    assert [s.fixed_paper_units() for s in type1] == [{"q3": 90.0}]
    assert type1[0].implied_by is None
    q = np.array([[a, 100.0, math.pi / 2, b] for a in (0.3, 2.0, 5.0) for b in (0.0, 123.0, 400.0)])
    sv = np.linalg.svd(jacobian(q), compute_uv=False)
    assert np.all(sv[:, -1] < 1e-9 * sv[:, 0])


def test_every_paper_set_found_and_classified(cat):
    table = _by_fixed(cat)
    for label, fixed in PAPER_SETS.items():
        _, s = table[tuple(sorted(fixed.items()))]
        assert s.paper == label
        if label in ("p1", "p2"):  # the paper's S(2): contained in the type-1 set q3 = 90°
            assert cat.sets[s.implied_by].fixed_paper_units() == {"q3": 90.0}
        else:
            assert s.type == PAPER_TYPES[label] == 3 and s.implied_by is None


def test_sets_the_paper_missed(cat):
    """q3 = 0 with q4 at either limit: J2 ∥ J3 and J4 is locked, so no radial motion is possible."""
    missed = {tuple(sorted(s.fixed_paper_units().items())) for s in cat.minimal_sets() if s.paper is None}
    assert missed == {(("q3", 90.0),), (("q3", 0.0), ("q4", 0.0)), (("q3", 0.0), ("q4", 400.0))}
    for s in cat.minimal_sets():
        if s.paper is None and s.type == 2:
            assert s.fixed_paper_units()["q4"] in (0.0, 400.0)


def test_minimal_union_lists_nothing_twice(cat):
    keys = [tuple(sorted(s.fixed.items())) for s in cat.sets]
    assert len(keys) == len(set(keys))
    for s in cat.sets:
        if s.implied_by is not None:
            parent = cat.sets[s.implied_by]
            assert parent.implied_by is None
            assert set(parent.fixed.items()) < set(s.fixed.items())


# ------------------------------------------------------------------ independent truth: numerical rank
def _reduced_min_sv(q: np.ndarray, at_limit: list[int]) -> np.ndarray:
    keep = [j for j in range(4) if j not in at_limit]
    sv = np.linalg.svd(jacobian(q)[..., keep], compute_uv=False)
    return sv[..., -1] / sv[..., 0] if len(keep) >= 3 else np.zeros(q.shape[:-1])


def test_every_set_is_rank_deficient_numerically(cat):
    """kinematics.jacobian (eq. 20 in numpy, not the sympy model) loses rank on every catalogued set."""
    rng = np.random.default_rng(0)
    for s in cat.sets:
        q = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, size=(50, 4))
        for j, v in s.fixed.items():
            q[:, j] = v
        assert (s.type == 1) == (not s.at_limit)
        assert np.all(_reduced_min_sv(q, list(s.at_limit)) < 1e-9), s


@pytest.mark.parametrize("joint", [1, 2, 3])
@pytest.mark.parametrize("upper", [False, True])
def test_limit_faces_are_full_rank_away_from_the_catalogue(cat, joint, upper):
    """Completeness on each limit face: the reduced Jacobian is rank deficient only near catalogued sets."""
    rng = np.random.default_rng(joint + 10 * upper)
    q = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, size=(4000, 4))
    q[:, joint] = (PAPER_ARM.upper_array if upper else PAPER_ARM.lower_array)[joint]
    ratio = _reduced_min_sv(q, [joint])
    dist = cat.distance(q)
    # Away from every set (distance > 0.02) the reduced Jacobian keeps full rank.
    assert np.all(ratio[dist > 0.02] > 1e-4)


def test_interior_is_full_rank_away_from_q3_90(cat):
    rng = np.random.default_rng(1)
    q = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, size=(20000, 4))
    ratio = _reduced_min_sv(q, [])
    near = np.abs(q[:, 2] - math.pi / 2) < 0.01
    assert np.all(ratio[~near] > 1e-5) and np.all(ratio[near] < 2e-2)


# ------------------------------------------------------------------ shipped data, CLI
def test_shipped_catalogue_equals_fresh_derivation():
    shipped = json.loads(resources.files("sph4_env").joinpath("data", CATALOGUE_FILE).read_text())
    assert derive_catalogue(PAPER_ARM).to_json() == shipped


def test_cli_json_schema():
    out = subprocess.run([sys.executable, "-m", "sph4_env.singular", "--json"], capture_output=True, text=True,
                         check=True).stdout
    data = json.loads(out)
    assert set(data) == {"sets"}
    for s in data["sets"]:
        assert set(s) == {"type", "fixed", "paper", "implied_by"}
        assert s["type"] in (1, 2, 3)
        assert all(k in ("q1", "q2", "q3", "q4") and isinstance(v, float) for k, v in s["fixed"].items())
        assert s["implied_by"] is None or isinstance(s["implied_by"], int)
    assert {"type": 1, "fixed": {"q3": 90.0}, "paper": None, "implied_by": None} in data["sets"]


def test_cli_table_runs():
    out = subprocess.run([sys.executable, "-m", "sph4_env.singular"], capture_output=True, text=True,
                         check=True).stdout
    assert "q3 = 90" in out and "p14" in out and "not implied" in out


def test_other_spec_changes_catalogue():
    narrow = ArmSpec.from_paper_units(d1=30, d4=30, lower=(0, 0, -75, 0), upper=(360, 300, 80, 300))
    c = catalogue(narrow)
    fixed = [s.fixed_paper_units() for s in c.minimal_sets()]
    assert {"q3": 90.0} not in fixed  # q3 = 90° lies outside this arm's range
    assert {"q2": 300.0, "q4": 300.0} in fixed and {"q3": 80.0, "q4": 0.0} in fixed


# ------------------------------------------------------------------ proximity
def test_distance_zero_on_every_set_and_matches_brute_force(cat):
    rng = np.random.default_rng(2)
    q = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, size=(500, 4))
    for s in cat.minimal_sets():
        on = q[:10].copy()
        for j, v in s.fixed.items():
            on[:, j] = v
        assert np.allclose(cat.distance(on), 0.0, atol=1e-12)
    # Brute force: the distance to a set is a minimum over points of the set; sample its free joints.
    rng_scale = PAPER_ARM.range_array
    for qi in q[:20]:
        best = math.inf
        for s in cat.minimal_sets():
            d2 = 0.0
            for j, v in s.fixed.items():
                d = qi[j] - v
                if PAPER_ARM.continuous[j]:
                    d = math.remainder(d, 2 * math.pi)
                d2 += (d / rng_scale[j]) ** 2
            best = min(best, math.sqrt(d2))
        assert cat.distance(qi) == pytest.approx(best, abs=1e-12)
        assert cat.distance_single(qi) == pytest.approx(best, abs=1e-12)
        assert cat.distance_single(list(qi)) == pytest.approx(best, abs=1e-12)


def test_distance_shapes_and_bounds(cat):
    rng = np.random.default_rng(3)
    q = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, size=(2, 3, 4))
    d = cat.distance(q)
    assert d.shape == (2, 3) and np.all((d >= 0) & (d <= 0.7))
    assert np.all(cat.nearest(q) < len(cat.sets))


@pytest.mark.parametrize("bad, match", [
    ([0.0, 0.0, math.nan, 0.0], "q3"),
    ([0.0, 500.0, 0.0, 0.0], r"q2 = 500 mm is outside the allowed range \[0 mm, 400 mm\]"),
    ([0.0, 0.0, 0.0], "shape"),
])
def test_distance_rejects_bad_input(cat, bad, match):
    with pytest.raises(ValueError, match=match):
        cat.distance(np.array(bad))


def test_distance_single_rejects_nan(cat):
    with pytest.raises(ValueError, match="not finite"):
        cat.distance_single([0.0, math.inf, 0.0, 0.0])
