"""The rank-deficiency analysis applied to the spherical arm: its position map and its singular sets.

:func:`find_singular_sets` is the generic entry point (any position map Φ(q) as sympy expressions; the engine
is :mod:`sph4_env.analysis.rank_deficiency`). :func:`arm_model` writes the arm's Φ(q) (eq. 19) exactly, and
:func:`arm_singular_sets` runs the analysis on it; :func:`sph4_env.singular.derive_catalogue` turns the result
into the :class:`~sph4_env.singular.Catalogue` the env reads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..arm import JOINT_NAMES, PAPER_ARM, ArmSpec
from ._sympy import sympy as sp
from .rank_deficiency import analyse, exact_number

__all__ = ["ArmSet", "arm_model", "arm_singular_sets", "find_singular_sets"]


def find_singular_sets(phi: Sequence, joints: Sequence, limits: Mapping | None = None) -> list:
    """Every singular set of a position map Φ(q) with joint limits, by Jacobian rank deficiency.

    Args:
        phi: The position vector Φ(q) as a sequence of sympy expressions (usually three: x, y, z; a
            planar arm may give two). Revolute joints enter through ``sin``/``cos`` of the joint symbol
            (sums such as ``cos(q2 + q3)`` and multiples such as ``sin(2*q)`` are expanded); prismatic
            joints enter polynomially. Other free symbols are parameters (link lengths), assumed generic.
        joints: The joint symbols, in order.
        limits: Joint symbol -> ``(lower, upper)`` (radians for revolute joints; floats that are exact
            multiples of π are recognised as such), or ``None`` / absent for an unlimited or continuous
            joint (it is never held at a limit; its solutions are reported in (−π, π]).

    Returns:
        A list of :class:`~sph4_env.analysis.rank_deficiency.SingularSet`, each with ``.type`` (1, 2 or 3),
        ``.fixed`` (joint symbol -> sympy number or float), ``.at_limit``, ``.relations``, ``.free`` and
        ``.implied_by`` (index of a reported set with fewer constraints that contains it, else ``None``).
        Sorted by type, then by the number of constraints.

    Raises:
        ValueError: for empty ``phi``, repeated or non-Symbol joints, limits naming non-joints, empty
            ranges, or joints inside trigonometric arguments other than the joint itself.

    Joints that do not appear in ``phi`` are left out (their Jacobian column is zero); use
    :func:`sph4_env.analysis.rank_deficiency.analyse` to get them listed with run statistics.
    """
    return analyse(phi, joints, limits).sets


def arm_model(spec: ArmSpec = PAPER_ARM):
    """The arm's Φ(q) (eq. 19) as sympy expressions with exact numbers, its joint symbols and limits.

    Lengths become rationals and angle limits exact multiples of π where they are (−75° -> −5π/12).
    Continuous joints get ``None`` (no limit to hold them at).
    """
    q1, q2, q3, q4 = joints = sp.symbols(" ".join(JOINT_NAMES), real=True)
    d1, d4 = (sp.nsimplify(v, rational=True) for v in (spec.d1, spec.d4))
    reach = q4 + d4
    phi = [reach * sp.cos(q1) * sp.cos(q3), reach * sp.sin(q1) * sp.cos(q3), reach * sp.sin(q3) + q2 + d1]
    limits = {
        j: None if spec.continuous[i] else (exact_number(spec.lower[i]), exact_number(spec.upper[i]))
        for i, j in enumerate(joints)
    }
    return phi, list(joints), limits


@dataclass(frozen=True)
class ArmSet:
    """One singular set of the arm as the analysis finds it (internal units).

    Attributes:
        type: 1, 2 or 3 (see :mod:`sph4_env.analysis.rank_deficiency`).
        fixed: Joint index (0-based) -> value, rad (revolute) or mm (prismatic).
        exact: Joint name -> the exact value as sympy prints it (``'pi/2'``, ``'400'``).
        implied_by: Index of a set with fewer constraints that contains this one, else ``None``.
        at_limit: Joint indices held at a limit in the analysis that found the set.
    """

    type: int
    fixed: dict[int, float]
    exact: dict[str, str]
    implied_by: int | None
    at_limit: tuple[int, ...]


def arm_singular_sets(spec: ArmSpec = PAPER_ARM) -> list[ArmSet]:
    """Every singular set of the arm of ``spec`` (about a tenth of a second); each fixes joints to constants.

    Raises:
        RuntimeError: if the analysis finds a set given by a relation between joints (none exists for this
            arm's geometry: it would be a new finding to look at).
    """
    phi, joints, limits = arm_model(spec)
    index = {j: i for i, j in enumerate(joints)}
    sets = []
    for s in find_singular_sets(phi, joints, limits):
        if s.relations:
            raise RuntimeError(f"unexpected relation set for the arm: {s.describe()}")
        sets.append(ArmSet(s.type, {index[j]: float(v) for j, v in s.fixed.items()},
                           {str(j): str(v) for j, v in s.fixed.items()}, s.implied_by,
                           tuple(index[j] for j in s.at_limit)))
    return sets
