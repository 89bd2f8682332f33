"""Exact singular sets of a position map Φ(q) with joint limits (Abdel-Malek's rank-deficiency method).

This is the generic engine behind :func:`sph4_env.analysis.catalogue.find_singular_sets`; it knows nothing about
the spherical arm. The method (the reach-envelope paper, section 3; the straight-path paper, eq. 15–17):

* **Type 1** — no joint held at a limit: every m×m minor of the m×n Jacobian Φ_q vanishes
  (m = len(Φ), usually 3).
* **Type 2** — a set K of joints held at limits: their columns are removed and every m×m minor of the
  reduced Jacobian Φ_q* vanishes (dim null(Φ_q*ᵀ) ≥ 1). K runs over every combination of limits that
  leaves at least m free joints.
* **Type 3** — a combination of limits that leaves only m − 1 free joints: the reduced Jacobian cannot
  have rank m, whatever the free joints do.

How the minors are solved (exactly, with sympy's sparse polynomial rings):

1. Each revolute joint θ is replaced by the pair (C, S) = (cos θ, sin θ) with C² + S² = 1, each
   prismatic joint stays a polynomial variable, so Φ_q becomes a matrix of polynomials over ℚ.
   Floats in Φ are turned into rationals (``nsimplify``), so "30.0" is exactly 30.
2. The solution set of {all minors = 0} is split recursively: take a minor that is not identically zero
   on the current branch, factor it over ℚ (modulo C² + S² = 1) and branch on each factor.
   A factor in one joint only has finitely many roots: for a revolute joint they are found through the
   half-angle substitution t = tan(θ/2) (plus θ = π, which t misses), exactly when the coefficients are
   rational and to 50 digits otherwise; roots outside the joint's limits are dropped; each root is
   substituted and the branch continues. One-joint factors are split off as contents (gcds of small
   polynomials); a full multivariate factorisation is done only when no minor splits that way. A factor
   in two or more joints is kept as a *relation* (for example the anthropomorphic arm's shoulder
   singularity a2 c2 + a3 c23 = 0); it is dropped when it has no real zero inside the joint box (no sign
   change over 4096 samples and no Gauss–Newton projection onto it that lands inside the box). Whether
   another minor vanishes on a relation is proved by exact division when possible and otherwise checked
   numerically at 64 points projected onto the relation (relative 1e-9): a Gröbner basis in a dozen
   generators takes sympy minutes per branch. After two relations the remaining minors are reported
   as further relations and the set is marked ``complete=False``. A branch ends when every minor
   vanishes on it; it is one singular set: the joints held at limits, the joints solved for, the
   relations, and the free rest.
3. Values that are not rational (the cosine of −75°, a root of a cubic) enter the polynomials as extra
   symbols with a 50-digit numerical value; a polynomial whose coefficients all evaluate to zero at that
   precision counts as zero. Factors that contain only the model's own parameters (link lengths left as
   symbols) are assumed non-zero: the analysis is for generic parameter values.
4. The sets are de-duplicated (when the same set is found by several analyses it keeps the type of the
   analysis in which it needs no coincidence: type 1 before type 3 before type 2), sorted, and each set
   contained in another, smaller reported set (fewer constraints) is marked ``implied_by`` that set, so
   the union is the non-implied sets and nothing is listed twice unmarked.

Every reported constant-coordinate set is finally re-checked in floats with a Jacobian differentiated
afresh from Φ (not the polynomial form): at random values of its free joints the reduced Jacobian must
be rank deficient, or the analysis raises — a failed check is a bug, never a finding.

Joints that do not appear in Φ at all (the 7-DOF model's q9) have a zero Jacobian column: they are left
out of the analysis and reported in :attr:`Analysis.inert_joints`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ._sympy import mpmath
from ._sympy import sympy as sp

ring = sp.polys.rings.ring

__all__ = ["Analysis", "SingularSet", "analyse", "exact_number"]

_PREC = 50  # decimal digits for every non-rational constant
_ZERO = mpmath.mpf("1e-30")  # |value| below this (relative) counts as zero at _PREC digits
_ANGLE_TOL = 1e-10  # rad or length unit: a root this close to a limit is that limit
_MAX_RELATIONS = 2  # relations per branch before the remaining minors are reported as relations


@dataclass(frozen=True)
class SingularSet:
    """One singular set: a family of configurations where the (reduced) Jacobian loses rank.

    Attributes:
        type: 1 (no joint at a limit), 2 (joints at limits, reduced Jacobian rank deficient) or
            3 (so many joints at limits that too few free joints remain).
        fixed: Joint symbol -> constant value (a sympy number, or a float where the value is only
            known numerically), for every joint that is constant on the set: the joints held at limits
            and the joints the rank condition solved for.
        at_limit: The joints held at a limit (their Jacobian columns removed in the analysis).
        relations: Expressions in the free joints that vanish on the set (empty for sets of constant
            coordinates only).
        free: The joints that stay free on the set.
        implied_by: Index (in the returned list) of a reported set with fewer constraints that contains
            this one, or ``None`` when the set is part of the minimal union.
        complete: ``False`` when the relation splitting gave up and ``relations`` lists remaining
            minors that were not solved further (the set is still singular, but may be reducible).
    """

    type: int
    fixed: Mapping[sp.Symbol, sp.Expr | float]
    at_limit: tuple[sp.Symbol, ...]
    relations: tuple[sp.Expr, ...]
    free: tuple[sp.Symbol, ...]
    implied_by: int | None = None
    complete: bool = True

    def describe(self) -> str:
        """A one-line human-readable description, e.g. ``type 2: q3 = pi/2, q4 = 0 [q4 at limit]``."""
        parts = [f"{j} = {v}" for j, v in self.fixed.items()]
        parts += [f"{r} = 0" for r in self.relations]
        text = f"type {self.type}: " + (", ".join(parts) if parts else "everywhere")
        if self.at_limit:
            text += " [" + ", ".join(str(j) for j in self.at_limit) + " at limit]"
        if self.implied_by is not None:
            text += f" (implied by #{self.implied_by})"
        return text


@dataclass
class Analysis:
    """Result of :func:`analyse`: the sets plus bookkeeping useful for reports."""

    sets: list[SingularSet]
    joints: tuple[sp.Symbol, ...]
    inert_joints: tuple[sp.Symbol, ...]
    systems_solved: int = 0
    branches: int = 0
    stats: dict = field(default_factory=dict)


# ============================================================================================ model set-up
@dataclass
class _Joint:
    symbol: sp.Symbol
    revolute: bool
    lower: sp.Expr | None
    upper: sp.Expr | None
    lower_f: float | None = None
    upper_f: float | None = None


def exact_number(value) -> sp.Expr:
    """Sympify a limit; floats become rationals or rational multiples of π where they are exactly that."""
    value = sp.sympify(value)
    if value.is_Float:
        f = float(value)
        as_pi = sp.nsimplify(f / math.pi, rational=True, tolerance=1e-13)
        if as_pi.q <= 720 and abs(float(as_pi) * math.pi - f) < 1e-12:
            return as_pi * sp.pi
        return sp.nsimplify(f, rational=True, tolerance=1e-15)
    return value


class _Model:
    """Φ turned into polynomials over ℚ, with the ring, the joints and their limits."""

    def __init__(self, phi: Sequence, joints: Sequence[sp.Symbol], limits: Mapping | None):
        phi = [sp.nsimplify(sp.sympify(e), rational=True) for e in phi]
        if not phi:
            raise ValueError("phi must contain at least one expression")
        joints = list(joints)
        if len(set(joints)) != len(joints) or not all(isinstance(j, sp.Symbol) for j in joints):
            raise ValueError(f"joints must be distinct sympy Symbols, got {joints!r}")
        limits = dict(limits or {})
        unknown = set(limits) - set(joints)
        if unknown:
            raise ValueError(f"limits name symbols that are not joints: {sorted(map(str, unknown))}")
        expanded = [sp.expand(sp.expand_trig(e)) for e in phi]
        self.rows = len(phi)

        sin_cos = {}
        for e in expanded:
            for f in e.atoms(sp.sin, sp.cos):
                sin_cos.setdefault(f.args[0], set()).add(f)
        active, inert = [], []
        for j in joints:
            args = [a for a in sin_cos if a.has(j)]
            if any(a != j for a in args):
                raise ValueError(f"joint {j} appears in trigonometric arguments {args} that are not {j} alone; "
                                 "expand them (sin(2q) is fine, sin(q/2) or sin(q*k) with symbolic k is not)")
            revolute = bool(args)
            if not any(e.has(j) for e in expanded):
                inert.append(j)
                continue
            lim = limits.get(j)
            if lim is None:
                jl = _Joint(j, revolute, None, None)
            else:
                lo, hi = (exact_number(v) for v in lim)
                if not float(lo) < float(hi):
                    raise ValueError(f"joint {j}: limits ({lo}, {hi}) must satisfy lower < upper")
                jl = _Joint(j, revolute, lo, hi, float(lo), float(hi))
            active.append(jl)
        self.joints = active
        self.inert = tuple(inert)
        self.params = sorted((set().union(*(e.free_symbols for e in expanded)) - set(joints)), key=str)

        # Ring generators: per revolute joint S, C (value) and KS, KC (an irrational value it was fixed to);
        # per prismatic joint P and K. S before C so that lex-division by S²+C²-1 rewrites S² as 1 - C².
        names, self.var_gens, self.const_gens = [], {}, {}
        for i, jl in enumerate(active):
            if jl.revolute:
                names += [f"S_{i}", f"C_{i}", f"KS_{i}", f"KC_{i}"]
            else:
                names += [f"P_{i}", f"K_{i}"]
        names += [f"A_{k}" for k in range(len(self.params))]
        # Irrational numbers in Φ (sin(7π/18), √3: a joint of a larger model substituted at such an angle)
        # become constant generators N_k with 50-digit values, handled like a joint fixed at an irrational
        # angle (KS/KC): zero tests at 50 digits, never an exact rational approximation.
        jac = sp.Matrix(phi).jacobian([jl.symbol for jl in active])
        jac_entries = [[sp.expand(sp.expand_trig(jac[r, c])) for r in range(self.rows)] for c in range(len(active))]
        numbers = sorted({a for col in jac_entries for e in col for a in e.atoms(sp.Function, sp.Pow, sp.NumberSymbol)
                          if a.is_number and not a.is_Rational}, key=sp.default_sort_key)
        names += [f"N_{k}" for k in range(len(numbers))]
        self.R, *gens = ring(names, sp.QQ, sp.polys.orderings.lex)
        g = dict(zip(names, gens))
        self.param_gens = [g[f"A_{k}"] for k in range(len(self.params))]
        self.numbers = {g[f"N_{k}"]: mpmath.mpf(sp.N(a, _PREC)) for k, a in enumerate(numbers)}
        self.circles = []
        for i, jl in enumerate(active):
            if jl.revolute:
                self.var_gens[i] = (g[f"S_{i}"], g[f"C_{i}"])
                self.const_gens[i] = (g[f"KS_{i}"], g[f"KC_{i}"])
                self.circles += [g[f"S_{i}"] ** 2 + g[f"C_{i}"] ** 2 - 1, g[f"KS_{i}"] ** 2 + g[f"KC_{i}"] ** 2 - 1]
            else:
                self.var_gens[i] = (g[f"P_{i}"],)
                self.const_gens[i] = (g[f"K_{i}"],)
        self.gen_index = {gen: k for k, gen in enumerate(gens)}
        self.var_gen_owner = {self.gen_index[x]: i for i, xs in self.var_gens.items() for x in xs}
        self.const_gen_owner = {self.gen_index[x]: i for i, xs in self.const_gens.items() for x in xs}
        self.param_gen_idx = {self.gen_index[x] for x in self.param_gens}
        self.factor_cache: dict = {}
        self.content_rng = np.random.default_rng(5)
        rng = np.random.default_rng(3)
        self.param_values = {g: float(rng.uniform(0.7, 1.9)) for g in self.param_gens}
        self.small_rings: dict = {}

        # Expression symbols -> ring generators.
        sym_map = {}
        self.expr_of_gen = {}
        for i, jl in enumerate(active):
            if jl.revolute:
                s_sym, c_sym = sp.Symbol(f"S_{i}"), sp.Symbol(f"C_{i}")
                sym_map[sp.sin(jl.symbol)] = s_sym
                sym_map[sp.cos(jl.symbol)] = c_sym
            else:
                sym_map[jl.symbol] = sp.Symbol(f"P_{i}")
        for k, p in enumerate(self.params):
            sym_map[p] = sp.Symbol(f"A_{k}")
        for k, a in enumerate(numbers):
            sym_map[a] = sp.Symbol(f"N_{k}")
        self.columns = []
        for c in range(len(active)):
            col = []
            for r in range(self.rows):
                e = jac_entries[c][r].xreplace(sym_map)
                # Kept raw (not reduced modulo C² + S² = 1): determinants of raw entries keep the
                # product structure that factorisation needs; reduction comes after, factor by factor.
                col.append(self.R.from_expr(e) if e != 0 else self.R.zero)
            self.columns.append(col)

    # ------------------------------------------------------------------ polynomial helpers
    def normal(self, p):
        """Normal form modulo S² + C² − 1 (every S and KS to degree ≤ 1)."""
        return p.rem(self.circles) if p else p

    def joints_of(self, p) -> set[int]:
        """Active joint indices whose variable generators occur in ``p``."""
        out = set()
        for monom in p.itermonoms():
            for k, e in enumerate(monom):
                if e and k in self.var_gen_owner:
                    out.add(self.var_gen_owner[k])
        return out

    def has_params(self, p) -> bool:
        return any(monom[k] for monom in p.itermonoms() for k in self.param_gen_idx)

    def to_expr(self, p, consts: Mapping) -> sp.Expr:
        """Ring element -> sympy expression in the joint symbols (constants by their numeric values)."""
        rep = {}
        for i, jl in enumerate(self.joints):
            if jl.revolute:
                s, c = self.var_gens[i]
                rep[sp.Symbol(str(s))] = sp.sin(jl.symbol)
                rep[sp.Symbol(str(c))] = sp.cos(jl.symbol)
            else:
                rep[sp.Symbol(str(self.var_gens[i][0]))] = jl.symbol
        for gen, value in consts.items():
            rep[sp.Symbol(str(gen))] = sp.Float(value, 20)
        for k, p_sym in enumerate(self.params):
            rep[sp.Symbol(f"A_{k}")] = p_sym
        return p.as_expr().xreplace(rep)


# ============================================================================================ branch state
@dataclass
class _Branch:
    limit_cols: frozenset[int]  # joints held at limits (columns removed)
    fixed: dict[int, sp.Expr]  # joint index -> exact (or Float) value
    consts: dict  # constant generator -> mpmath value
    subs: dict  # ring generator -> rational value or constant generator (applied to every polynomial)
    relations: list = field(default_factory=list)
    complete: bool = True


def _apply(model: _Model, p, br: _Branch, normal: bool = True):
    """Apply a branch's substitutions to a polynomial, optionally reduce it, and clean zero coefficients."""
    for gen, value in br.subs.items():
        if p.degree(gen) > 0:
            p = p.subs(gen, model.R.domain.convert(value)) if isinstance(value, sp.Rational) else p.compose(gen, value)
    if normal:
        p = model.normal(p)
    return _clean(model, p, br.consts)


def _clean(model: _Model, p, consts: Mapping):
    """Drop groups of terms whose constant coefficients evaluate to zero at 50 digits."""
    if not p or not consts:
        return p
    const_idx = [model.gen_index[g] for g in consts]
    groups: dict[tuple, list] = {}
    for monom, coeff in p.terms():
        key = tuple(0 if k in const_idx else e for k, e in enumerate(monom))
        groups.setdefault(key, []).append((monom, coeff))
    keep = {}
    gens = model.R.gens
    for key, terms in groups.items():
        if not any(monom[k] for monom, _ in terms for k in const_idx):
            keep.update(terms)
            continue
        value, scale = mpmath.mpf(0), mpmath.mpf(0)
        for monom, coeff in terms:
            t = mpmath.mpf(coeff.numerator) / coeff.denominator
            for k in const_idx:
                if monom[k]:
                    t *= consts[gens[k]] ** monom[k]
            value += t
            scale += abs(t)
        if abs(value) > _ZERO * max(scale, 1):
            keep.update(terms)
    return model.R(keep) if keep else model.R.zero


def _split_one_joint(model: _Model, p) -> tuple[list, object]:
    """Split ``p`` into factors that each involve one joint only, and the rest.

    For each joint, the gcd of ``p``'s coefficients viewed as polynomials in that joint's generators
    (its content) is the product of all of ``p``'s factors in that joint alone; gcds of these small
    polynomials cost far less than a multivariate factorisation. Returns ``([(joint, factor)], rest)``.
    """
    pieces = []
    rest = p
    for joint in sorted(model.joints_of(p)):
        idx = [model.gen_index[g] for g in model.var_gens[joint]]
        if len(model.joints_of(rest)) <= 1:
            if model.joints_of(rest) == {joint} and not model.has_params(rest):
                pieces.append((joint, rest))
                rest = model.R.one
            break
        small = _small_ring(model, idx)
        groups: dict[tuple, dict] = {}
        for monom, c in rest.terms():
            key = tuple(0 if k in idx else e for k, e in enumerate(monom))
            groups.setdefault(key, {})[tuple(monom[k] for k in idx)] = c
        if any(list(t) == [(0,) * len(idx)] for t in groups.values()):
            continue  # some coefficient is a constant in this joint: no factor in this joint alone
        # gcd of two random integer combinations of the coefficients = their gcd with high probability;
        # the exact division below confirms it (and the sequential gcd is the fallback).
        polys = [small(t) for t in groups.values()]
        rng = model.content_rng
        combos = [sum((int(rng.integers(1, 1000)) * q for q in polys), small.zero) for _ in range(2)]
        content = combos[0].gcd(combos[1])
        if content.is_ground:
            continue
        factor = _lift(model, content, idx)
        quotient, remainder = rest.div(factor)
        if remainder:  # the random combination was unlucky: sequential gcd of all coefficients
            content = None
            for q in sorted(polys, key=len):
                content = q if content is None else content.gcd(q)
                if content.is_ground:
                    break
            if content.is_ground:
                continue
            factor = _lift(model, content, idx)
            quotient = rest.exquo(factor)
        pieces.append((joint, factor))
        rest = quotient
    return pieces, rest


def _small_ring(model: _Model, idx: Sequence[int]):
    """The (cached) polynomial ring over only the model's generators ``idx``."""
    key = tuple(idx)
    small = model.small_rings.get(key)
    if small is None:
        small = model.small_rings[key] = ring([str(model.R.gens[k]) for k in idx], sp.QQ, sp.polys.orderings.lex)[0]
    return small


def _lift(model: _Model, q, idx: Sequence[int]):
    """A polynomial of a small ring over the generators ``idx`` back into the model's ring."""
    width = len(model.R.gens)
    terms = {}
    for monom, c in q.terms():
        full = [0] * width
        for k, e in zip(idx, monom):
            full[k] = e
        terms[tuple(full)] = c
    return model.R(terms)


def _factors(model: _Model, p) -> list:
    """Irreducible factors of ``p`` over ℚ (multiplicities dropped), computed in the smallest ring.

    sympy factors in a dense recursive representation whose cost grows with every generator of the
    ring, used or not; the model's ring has four generators per revolute joint, so each polynomial is
    moved to a ring of only the generators it uses, factored there, and moved back. Results are cached.
    """
    cached = model.factor_cache.get(p)
    if cached is not None:
        return cached
    used = sorted({k for monom in p.itermonoms() for k, e in enumerate(monom) if e})
    if not used:
        return []
    small = _small_ring(model, used)
    q = small({tuple(monom[k] for k in used): c for monom, c in p.terms()})
    out = [_lift(model, f, used) for f, _mult in q.factor_list()[1]]
    model.factor_cache[p] = out
    return out


def _eval_float(p, point: Mapping[int, float]) -> float:
    """Evaluate a ring element at a point given as generator index -> float."""
    total = 0.0
    for monom, coeff in p.terms():
        term = float(coeff)
        for k, e in enumerate(monom):
            if e:
                term *= point[k] ** e
        total += term
    return total


def _det(rows: list[list]):
    """Determinant of a small square matrix of ring elements (Laplace expansion, m ≤ 4 in practice)."""
    m = len(rows)
    if m == 1:
        return rows[0][0]
    if m == 2:
        return rows[0][0] * rows[1][1] - rows[0][1] * rows[1][0]
    if m == 3:
        a, b, c = rows
        return (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
    total = rows[0][0].ring.zero
    for k in range(m):
        if rows[0][k]:
            term = rows[0][k] * _det([r[:k] + r[k + 1:] for r in rows[1:]])
            total = total + term if k % 2 == 0 else total - term
    return total


# ============================================================================================ roots
def _angle_from_t(t) -> sp.Expr:
    return 2 * sp.atan(t)


def _roots_in_range(model: _Model, factor, joint: int, consts: Mapping) -> list[tuple[sp.Expr, float, object]]:
    """Real roots of a one-joint factor inside the joint's limits.

    Returns ``(exact_or_float_value, float_value, t_or_None)`` per root; for revolute joints ``t`` is the
    exact half-angle tangent when it is rational (so cos/sin are rational), else ``None``.
    """
    jl = model.joints[joint]
    const_syms = {sp.Symbol(str(g)): v for g, v in consts.items()}
    expr = factor.as_expr()
    t = sp.Symbol("t")
    candidates: list[tuple[sp.Expr, object]] = []  # (value, exact t or None)
    if jl.revolute:
        s_gen, c_gen = model.var_gens[joint]
        s_sym, c_sym = sp.Symbol(str(s_gen)), sp.Symbol(str(c_gen))
        deg = sp.Poly(expr, s_sym, c_sym).total_degree()
        num = sp.expand(sp.cancel(expr.subs({s_sym: 2 * t / (1 + t**2), c_sym: (1 - t**2) / (1 + t**2)})
                                  * (1 + t**2) ** deg))
        at_pi = expr.subs({s_sym: 0, c_sym: -1})
        if _is_zero_const(at_pi, const_syms):
            candidates.append((sp.pi, None))
        for root, exact in _real_roots(num, t, const_syms):
            candidates.append((_angle_from_t(root) if exact else 2 * mpmath.atan(root), root if exact else None))
    else:
        (p_gen,) = model.var_gens[joint]
        for root, exact in _real_roots(expr, sp.Symbol(str(p_gen)), const_syms):
            candidates.append((root, root if exact else None))

    out = []
    for value, t_exact in candidates:
        fv = float(value)
        shifts = [0.0]
        if jl.revolute and jl.lower_f is not None:
            k_lo = math.floor((jl.lower_f - fv) / (2 * math.pi)) - 1
            shifts = [2 * math.pi * k for k in range(k_lo, k_lo + 4)]
        for shift in shifts:
            v = fv + shift
            if jl.lower_f is not None and not (jl.lower_f - _ANGLE_TOL <= v <= jl.upper_f + _ANGLE_TOL):
                continue
            k = round(shift / (2 * math.pi)) if jl.revolute else 0
            if isinstance(value, mpmath.mpf):
                exact_value = sp.Float(value + 2 * mpmath.pi * k, 20)
            else:
                exact_value = value + 2 * sp.pi * k
            if jl.lower_f is not None:  # snap onto a limit it touches
                if abs(v - jl.lower_f) < _ANGLE_TOL:
                    exact_value, v = jl.lower, jl.lower_f
                elif abs(v - jl.upper_f) < _ANGLE_TOL:
                    exact_value, v = jl.upper, jl.upper_f
            out.append((exact_value, v, t_exact))
    # Unique by value.
    uniq = {}
    for item in out:
        uniq.setdefault(round(item[1], 9), item)
    return list(uniq.values())


def _is_zero_const(expr: sp.Expr, const_syms: Mapping) -> bool:
    expr = sp.sympify(expr)
    if expr == 0:
        return True
    if expr.free_symbols - set(const_syms):
        return False
    value = mpmath.mpf(sp.N(expr.xreplace({k: sp.Float(v, _PREC) for k, v in const_syms.items()}), _PREC))
    return abs(value) < _ZERO


def _real_roots(num: sp.Expr, x: sp.Symbol, const_syms: Mapping) -> list[tuple[object, bool]]:
    """Real roots of a univariate polynomial; exact when its coefficients are rational."""
    num = sp.expand(num)
    if num == 0:
        return []
    if num.free_symbols - {x} - set(const_syms):
        raise ValueError("internal: non-univariate factor passed to _real_roots")
    if not (num.free_symbols & set(const_syms)):
        poly = sp.Poly(num, x, domain=sp.QQ)
        if poly.degree() <= 0:
            return []
        return [(r, True) for r in sorted(set(poly.real_roots()), key=float)]
    # Coefficients with irrational constants: numeric at 50 digits.
    subs = {k: sp.Float(v, _PREC) for k, v in const_syms.items()}
    poly = sp.Poly(num.xreplace(subs), x)
    coeffs = [mpmath.mpf(sp.N(c, _PREC)) for c in poly.all_coeffs()]
    while coeffs and abs(coeffs[0]) < _ZERO * max(1, max(abs(c) for c in coeffs)):
        coeffs = coeffs[1:]
    if len(coeffs) <= 1:
        return []
    roots = mpmath.polyroots(coeffs, maxsteps=200, extraprec=200)
    out = []
    for r in roots:
        r = mpmath.mpc(r)
        if abs(r.imag) < mpmath.mpf("1e-20") * max(1, abs(r)):
            out.append((mpmath.mpf(r.real), False))
    return out


# ============================================================================================ relations
def _relation_feasible(model: _Model, f, br: _Branch, rng: np.random.Generator) -> bool:
    """Does a multi-joint factor have a real zero inside the joint box? (sign change on 4096 samples)

    Exact real-root certification of a multivariate trigonometric polynomial is out of reach in general;
    a sign change of a continuous function on a connected box proves a zero (so "feasible" is a proof up
    to sampling luck), and a factor whose sampled minimum of |f| is tiny is kept too.
    """
    if model.has_params(f):
        return True  # symbolic lengths: generic, assume the relation is realisable
    joints = sorted(model.joints_of(f))
    n = 4096
    values = {}
    for i in joints:
        jl = model.joints[i]
        lo = jl.lower_f if jl.lower_f is not None else -math.pi if jl.revolute else -1e3
        hi = jl.upper_f if jl.upper_f is not None else math.pi if jl.revolute else 1e3
        x = rng.uniform(lo, hi, n)
        x[:2] = (lo, hi)
        if jl.revolute:
            s, c = model.var_gens[i]
            values[s], values[c] = np.sin(x), np.cos(x)
        else:
            values[model.var_gens[i][0]] = x
    total = np.zeros(n)
    gens = model.R.gens
    for monom, coeff in f.terms():
        term = np.full(n, float(coeff))
        for k, e in enumerate(monom):
            if e:
                g = gens[k]
                term = term * (values[g] ** e if g in values else float(br.consts[g]) ** e)
        total += term
    scale = np.abs(total).max()
    return bool(total.min() <= 0 <= total.max() or np.abs(total).min() < 1e-9 * max(scale, 1.0))


def _vanishes_on(model: _Model, g, relations: list, br: _Branch | None = None) -> bool:
    """Does ``g`` vanish wherever all ``relations`` (and C² + S² = 1) hold?

    First exactly: division by the relations and the circle identities leaving no remainder proves it.
    Otherwise numerically (a Gröbner basis in a dozen generators takes minutes in sympy): points are
    projected onto the relations' zero set inside the joint box by Gauss–Newton, and ``g`` must vanish
    (relative 1e-9) at every one of them. ``False`` only makes the caller split the branch further.
    """
    if not relations:
        return not g
    if not g.rem(list(relations) + model.circles):
        return True
    points = _points_on(model, relations, br)
    if points is None:
        return False
    values = _eval_at_angles(model, g, points, br)
    scale = max(_term_scale(g, model, points, br), 1e-300)
    return bool(np.all(np.abs(values) <= 1e-9 * scale))


def _free_joints(model: _Model, polys: Sequence) -> list[int]:
    return sorted(set().union(*(model.joints_of(p) for p in polys)))


def _eval_at_angles(model: _Model, p, points: Mapping[int, np.ndarray], br: _Branch | None) -> np.ndarray:
    """Evaluate a ring element at joint values (joint index -> array of angles or lengths)."""
    n = len(next(iter(points.values())))
    vals = {}
    for i, x in points.items():
        if model.joints[i].revolute:
            s_gen, c_gen = model.var_gens[i]
            vals[model.gen_index[s_gen]], vals[model.gen_index[c_gen]] = np.sin(x), np.cos(x)
        else:
            vals[model.gen_index[model.var_gens[i][0]]] = x
    for g, v in (br.consts.items() if br else ()):
        vals[model.gen_index[g]] = np.full(n, float(v))
    for g, v in model.param_values.items():  # symbolic lengths: one generic value each
        vals[model.gen_index[g]] = np.full(n, v)
    total = np.zeros(n)
    for monom, coeff in p.terms():
        term = np.full(n, float(coeff))
        for k, e in enumerate(monom):
            if e:
                term = term * vals[k] ** e
        total += term
    return total


def _term_scale(p, model: _Model, points, br) -> float:
    """Largest absolute term of ``p`` over the points (a scale for relative zero tests)."""
    gens = model.R.gens
    best = 0.0
    for monom, coeff in p.terms():
        single = model.R({monom: coeff})
        best = max(best, float(np.abs(_eval_at_angles(model, single, points, br)).max()))
    del gens
    return best


def _points_on(model: _Model, relations: list, br: _Branch | None, n: int = 64):
    """Up to ``n`` points of the joint box on the relations' zero set (Gauss–Newton from random starts)."""
    joints = _free_joints(model, relations)
    if not joints:
        return None
    rng = np.random.default_rng(11)
    lo = np.array([model.joints[i].lower_f if model.joints[i].lower_f is not None else -math.pi for i in joints])
    hi = np.array([model.joints[i].upper_f if model.joints[i].upper_f is not None else math.pi for i in joints])
    x = rng.uniform(lo, hi, size=(n, len(joints)))
    h = 1e-7
    for _ in range(40):
        pts = {i: x[:, k] for k, i in enumerate(joints)}
        f = np.stack([_eval_at_angles(model, r, pts, br) for r in relations], axis=1)  # (n, r)
        jac = np.empty((n, len(relations), len(joints)))
        for k, i in enumerate(joints):
            shifted = dict(pts)
            shifted[i] = x[:, k] + h
            fk = np.stack([_eval_at_angles(model, r, shifted, br) for r in relations], axis=1)
            jac[:, :, k] = (fk - f) / h
        x = x - np.einsum("nij,nj->ni", np.linalg.pinv(jac), f)
    pts = {i: x[:, k] for k, i in enumerate(joints)}
    f = np.stack([_eval_at_angles(model, r, pts, br) for r in relations], axis=1)
    scale = max(max(_term_scale(r, model, pts, br) for r in relations), 1e-300)
    ok = np.all(np.abs(f) < 1e-10 * scale, axis=1) & np.all((x >= lo - 1e-9) & (x <= hi + 1e-9), axis=1)
    if ok.sum() < 3:
        return None
    # Points for every active joint (the others random, they are free on the branch).
    out = {}
    for i, jl in enumerate(model.joints):
        if i in joints:
            out[i] = x[ok, joints.index(i)]
        else:
            lo_i = jl.lower_f if jl.lower_f is not None else -math.pi
            hi_i = jl.upper_f if jl.upper_f is not None else math.pi
            out[i] = rng.uniform(lo_i, hi_i, int(ok.sum()))
    return out


# ============================================================================================ solving
class _Solver:
    def __init__(self, model: _Model):
        self.model = model
        self.rng = np.random.default_rng(20240)
        self.branches = 0

    def minors(self, br: _Branch, enough: int | None = None) -> list:
        """The minors of the branch's reduced Jacobian that do not vanish on the branch.

        Substitutes into the Jacobian entries first (small polynomials) and takes determinants after.
        Without relations, a float evaluation at random points screens the minors first: a minor that is
        clearly non-zero at a point is a non-zero polynomial, so only the ``enough`` simplest of those are
        expanded symbolically; minors that look zero are expanded to confirm they vanish exactly.
        """
        model, m = self.model, self.model.rows
        cols = [c for c in range(len(model.joints)) if c not in br.limit_cols]
        entries = {c: [_apply(model, e, br, normal=False) for e in model.columns[c]] for c in cols}
        combos = list(itertools.combinations(cols, m))
        if not br.relations and enough is not None:
            nonzero = self._screen(entries, combos, br)
            size = {c: sum(len(e) for e in entries[c]) for c in cols}
            ranked = sorted((combo for combo, nz in zip(combos, nonzero) if nz), key=lambda k: sum(size[c] for c in k))
            if ranked:  # otherwise all look zero: every minor is expanded below to confirm it
                combos = ranked[:enough]
        out, seen = [], set()
        for combo in combos:
            rows = [[entries[c][r] for c in combo] for r in range(m)]
            raw = _det(rows)
            d = _clean(model, model.normal(raw), br.consts)
            if d and br.relations and _vanishes_on(model, d, br.relations, br):
                continue
            if d:
                key = d.monic()
                if key not in seen:
                    seen.add(key)
                    out.append((raw, d))
        return out

    def _screen(self, entries: dict, combos: list, br: _Branch) -> list[bool]:
        """Per column combination: is its minor visibly non-zero at one of two random points?"""
        model = self.model
        gens = model.R.gens
        result = np.zeros(len(combos), dtype=bool)
        for _ in range(2):
            point = {}
            for i, jl in enumerate(model.joints):
                lo = jl.lower_f if jl.lower_f is not None else -math.pi
                hi = jl.upper_f if jl.upper_f is not None else math.pi
                x = float(self.rng.uniform(lo, hi))
                if jl.revolute:
                    point[gens.index(model.var_gens[i][0])] = math.sin(x)
                    point[gens.index(model.var_gens[i][1])] = math.cos(x)
                else:
                    point[gens.index(model.var_gens[i][0])] = x
            for g in model.param_gens:
                point[gens.index(g)] = float(self.rng.uniform(0.5, 2.0))
            for g, v in br.consts.items():
                point[gens.index(g)] = float(v)
            values = {c: np.array([_eval_float(e, point) for e in col]) for c, col in entries.items()}
            for k, combo in enumerate(combos):
                mat = np.stack([values[c] for c in combo], axis=1)
                scale = np.prod([max(np.linalg.norm(values[c]), 1e-300) for c in combo])
                if abs(np.linalg.det(mat)) > 1e-8 * scale:
                    result[k] = True
        return list(result)

    def solve(self, br: _Branch) -> list[_Branch]:
        self.branches += 1
        for r in br.relations:  # a relation left in one joint only fixes that joint: solve it first
            joints = self.model.joints_of(r)
            if len(joints) == 1 and not self.model.has_params(r):
                (joint,) = joints
                rest = _Branch(br.limit_cols, br.fixed, br.consts, br.subs, [x for x in br.relations if x is not r])
                out = []
                for value, fv, t_exact in _roots_in_range(self.model, r, joint, br.consts):
                    child = self._fix(rest, joint, value, fv, t_exact)
                    if child is not None:
                        out += self.solve(child)
                return out
        minors = self.minors(br, enough=len(self.model.joints) ** 3)
        if not minors:
            return [br]
        # Factor minors cheapest first; stop at one whose factors each involve one joint only (finitely
        # many roots to branch on); otherwise take the one with the fewest multi-joint factors.
        minors.sort(key=lambda pair: len(pair[1].terms()))
        best = None
        for raw, _reduced in minors:
            factors = self._useful_factors(raw, br)
            if factors is None:  # this minor is non-zero everywhere on the branch: no solution
                return []
            score = (sum(kind != "root" for kind, _, _ in factors), len(factors))
            if best is None or score < best[0]:
                best = (score, factors, raw)
            if not score[0]:
                break
        if best[0][0]:  # no minor splits into one-joint factors only: factor the best one completely
            best = (best[0], self._useful_factors(best[2], br, full=True), best[2])
            if best[1] is None:
                return []
        out = []
        for kind, f, joint in best[1]:
            if kind == "root":
                for value, fv, t_exact in _roots_in_range(self.model, f, joint, br.consts):
                    child = self._fix(br, joint, value, fv, t_exact)
                    if child is not None:
                        out += self.solve(child)
            else:
                if len(br.relations) >= _MAX_RELATIONS:
                    out.append(_Branch(br.limit_cols, dict(br.fixed), dict(br.consts), dict(br.subs),
                                       br.relations + [d for _, d in minors], complete=False))
                    break
                if not _relation_feasible(self.model, f, br, self.rng) or \
                        _points_on(self.model, br.relations + [f], br) is None:
                    continue  # no real zero of the relation(s) inside the joint box
                out += self.solve(_Branch(br.limit_cols, dict(br.fixed), dict(br.consts), dict(br.subs),
                                          br.relations + [f]))
        return out

    def _useful_factors(self, p, br: _Branch, full: bool = False):
        """Factors of ``p`` worth branching on: ('root', f, joint), ('relation', f, None), or — unless
        ``full`` — one ('pending', rest, None) standing for the not yet factored multi-joint part.

        The one-joint factors are split off cheaply as contents (gcds of small polynomials); a full
        multivariate factorisation (the expensive step) is done only with ``full``. Factors with no joint
        variables are constants or parameter-only (assumed non-zero). Returns ``None`` when no factor can
        vanish (p is non-zero on the whole branch).
        """
        model = self.model
        out, seen = [], set()

        def add_one_joint(pieces):
            for joint, g in pieces:
                reduced = _clean(model, model.normal(g), br.consts)
                for f in _factors(model, reduced) if model.joints_of(reduced) else ():
                    if f.monic() not in seen and model.joints_of(f):
                        seen.add(f.monic())
                        out.append(("root", f, joint))

        # Raw determinant first (C, S independent: the product structure is intact), then the rest is
        # reduced modulo C² + S² = 1 and split again: the zero set on the circle is the union of the pieces'.
        pieces, rest = _split_one_joint(model, p)
        add_one_joint(pieces)
        rest = _clean(model, model.normal(rest), br.consts)
        if rest and model.joints_of(rest) and not model.has_params(rest):
            pieces, rest = _split_one_joint(model, rest)
            add_one_joint(pieces)
        if rest and model.joints_of(rest):
            if not full:
                out.append(("pending", rest, None))
            else:
                for f in _factors(model, rest):
                    joints = model.joints_of(f)
                    if not joints or f.monic() in seen:
                        continue
                    seen.add(f.monic())
                    if len(joints) == 1 and not model.has_params(f):
                        out.append(("root", f, next(iter(joints))))
                    else:
                        out.append(("relation", f, None))
        return out or None

    def _fix(self, br: _Branch, joint: int, value, fv: float, t_exact) -> _Branch | None:
        """A child branch with ``joint`` fixed to ``value``."""
        model = self.model
        jl = model.joints[joint]
        fixed, consts, subs = dict(br.fixed), dict(br.consts), dict(br.subs)
        fixed[joint] = value
        if jl.revolute:
            s_gen, c_gen = model.var_gens[joint]
            exact_cs = None
            if t_exact is not None and sp.sympify(t_exact).is_Rational:
                t = sp.Rational(t_exact)
                exact_cs = (2 * t / (1 + t**2), (1 - t**2) / (1 + t**2))
            elif t_exact is None and isinstance(value, sp.Basic) and not isinstance(value, sp.Float):
                c_val, s_val = sp.cos(value), sp.sin(value)
                if c_val.is_Rational and s_val.is_Rational:
                    exact_cs = (s_val, c_val)
            if exact_cs is not None:
                subs[s_gen], subs[c_gen] = sp.Rational(exact_cs[0]), sp.Rational(exact_cs[1])
            else:
                ks, kc = model.const_gens[joint]
                mp_value = mpmath.mpf(sp.N(value, _PREC)) if isinstance(value, sp.Basic) else mpmath.mpf(value)
                consts[ks], consts[kc] = mpmath.sin(mp_value), mpmath.cos(mp_value)
                subs[s_gen], subs[c_gen] = ks, kc
        else:
            (p_gen,) = model.var_gens[joint]
            if isinstance(value, sp.Basic) and value.is_Rational:
                subs[p_gen] = sp.Rational(value)
            else:
                (k,) = model.const_gens[joint]
                consts[k] = mpmath.mpf(sp.N(value, _PREC)) if isinstance(value, sp.Basic) else mpmath.mpf(value)
                subs[p_gen] = k
        child = _Branch(br.limit_cols, fixed, consts, subs, [])
        for r in br.relations:
            r2 = _apply(model, r, child)
            if not r2:
                continue
            if not model.joints_of(r2) and not model.has_params(r2):
                return None  # a relation became a non-zero constant: the branch has no solution
            child.relations.append(r2)
        return child

    def limit_branch(self, combo: Sequence[tuple[int, bool]]) -> _Branch:
        """Root branch with the given joints held at their (upper if flag else lower) limits."""
        br = _Branch(frozenset(i for i, _ in combo), {}, dict(self.model.numbers), {}, [])
        for i, upper in combo:
            jl = self.model.joints[i]
            value = jl.upper if upper else jl.lower
            br = self._fix(br, i, value, float(value), None)
            assert br is not None  # a root branch has no relations to contradict
        return br


def analyse(phi: Sequence, joints: Sequence[sp.Symbol], limits: Mapping | None = None) -> Analysis:
    """Run the complete type 1/2/3 analysis; see :func:`sph4_env.analysis.catalogue.find_singular_sets`."""
    with mpmath.workdps(_PREC):  # local precision: the caller's mpmath context is left as it was
        return _analyse(phi, joints, limits)


def _analyse(phi: Sequence, joints: Sequence[sp.Symbol], limits: Mapping | None) -> Analysis:
    model = _Model(phi, joints, limits)
    solver = _Solver(model)
    m, n = model.rows, len(model.joints)
    limited = [i for i, jl in enumerate(model.joints) if jl.lower is not None]
    raw: list[tuple[int, _Branch]] = []
    systems = 0

    if n < m:  # fewer joints than coordinates: rank < m everywhere
        raw.append((1, _Branch(frozenset(), {}, dict(model.numbers), {}, [])))
    else:
        for k in range(n - m + 1):  # k joints at limits, n - k >= m free
            for subset in itertools.combinations(limited, k):
                for uppers in itertools.product((False, True), repeat=k):
                    root = solver.limit_branch(list(zip(subset, uppers)))
                    systems += 1
                    raw += [(1 if k == 0 else 2, br) for br in solver.solve(root)]
        k3 = n - (m - 1)  # type 3: exactly m - 1 free joints remain
        if 1 <= k3 <= len(limited):
            for subset in itertools.combinations(limited, k3):
                for uppers in itertools.product((False, True), repeat=k3):
                    raw.append((3, solver.limit_branch(list(zip(subset, uppers)))))
                    systems += 1

    sets = _finalise(model, raw)
    _verify(model, phi, sets)
    return Analysis(sets=sets, joints=tuple(jl.symbol for jl in model.joints), inert_joints=model.inert,
                    systems_solved=systems, branches=solver.branches)


# ============================================================================================ post-processing
def _finalise(model: _Model, raw: list[tuple[int, _Branch]]) -> list[SingularSet]:
    preference = {1: 0, 3: 1, 2: 2}
    unique: dict[tuple, tuple[int, SingularSet]] = {}
    for kind, br in raw:
        joints = model.joints
        fixed = {joints[i].symbol: br.fixed[i] for i in sorted(br.fixed)}
        relations = tuple(model.to_expr(r, br.consts) for r in br.relations)
        free = tuple(jl.symbol for i, jl in enumerate(joints) if i not in br.fixed)
        s = SingularSet(type=kind, fixed=fixed, at_limit=tuple(joints[i].symbol for i in sorted(br.limit_cols)),
                        relations=relations, free=free, complete=br.complete)
        key = _key(model, s)
        if key not in unique or preference[kind] < preference[unique[key][0]]:
            unique[key] = (kind, s)
    sets = [s for _, s in unique.values()]
    order = {jl.symbol: i for i, jl in enumerate(model.joints)}
    sets.sort(key=lambda s: (s.type, len(s.fixed) + len(s.relations),
                             [(order[j], float(v)) for j, v in s.fixed.items()], [str(r) for r in s.relations]))
    result = []
    for idx, s in enumerate(sets):
        parent = None
        for jdx, a in enumerate(sets):
            if jdx == idx or not _contains(model, a, s):
                continue
            if parent is None or _size(a) < _size(sets[parent]):
                parent = jdx
        result.append(SingularSet(s.type, s.fixed, s.at_limit, s.relations, s.free, parent, s.complete))
    # Point implied sets at a non-implied container where there is one (containment is transitive).
    final = []
    for s in result:
        p = s.implied_by
        while p is not None and result[p].implied_by is not None:
            p = result[p].implied_by
        final.append(SingularSet(s.type, s.fixed, s.at_limit, s.relations, s.free, p, s.complete))
    return final


def _verify(model: _Model, phi: Sequence, sets: list[SingularSet], samples: int = 3) -> None:
    """Independent float check of every constant-coordinate set: the reduced Jacobian is rank deficient.

    Evaluates Φ_q (differentiated afresh from ``phi``, not from the polynomial form) at random values of
    the free joints; a set whose reduced Jacobian has full numerical rank means a bug, not a finding.
    """
    joints = [jl.symbol for jl in model.joints]
    params = model.params
    jac = sp.lambdify(joints + params, sp.Matrix(list(phi)).jacobian(joints), "numpy")
    rng = np.random.default_rng(7)
    for s in sets:
        if s.relations:
            continue
        keep = [i for i, j in enumerate(joints) if j not in s.at_limit]
        for _ in range(samples):
            values = []
            for jl in model.joints:
                if jl.symbol in s.fixed:
                    values.append(float(s.fixed[jl.symbol]))
                else:
                    lo = jl.lower_f if jl.lower_f is not None else -math.pi
                    hi = jl.upper_f if jl.upper_f is not None else math.pi
                    values.append(float(rng.uniform(lo, hi)))
            values += [float(rng.uniform(0.5, 2.0)) for _ in params]
            mat = np.array(jac(*values), dtype=float)[:, keep]
            sv = np.linalg.svd(mat, compute_uv=False) if mat.shape[1] else np.zeros(1)
            if mat.shape[1] >= model.rows and sv[-1] > 1e-9 * max(sv[0], 1.0):
                raise RuntimeError(f"internal error: reported set is not rank deficient: {s.describe()}")


def _size(s: SingularSet) -> int:
    return len(s.fixed) + len(s.relations)


def _value_key(model: _Model, joint: sp.Symbol, value) -> float:
    v = float(value)
    jl = next(j for j in model.joints if j.symbol == joint)
    if jl.revolute and jl.lower is None:
        v = math.remainder(v, 2 * math.pi)
        if abs(v + math.pi) < 1e-9:
            v = math.pi
    return round(v, 9)


def _relation_key(expr: sp.Expr) -> str:
    """A canonical text for a relation, up to its sign (no ``simplify``: that takes seconds each)."""
    expanded = sp.expand(expr)
    negated = sp.expand(-expr)
    return min(str(expanded), str(negated))


def _key(model: _Model, s: SingularSet) -> tuple:
    return (tuple((str(j), _value_key(model, j, v)) for j, v in s.fixed.items()),
            tuple(sorted(_relation_key(r) for r in s.relations)))


def _contains(model: _Model, a: SingularSet, b: SingularSet) -> bool:
    """Is set ``b`` a proper subset of set ``a`` (a has fewer constraints)?"""
    if _size(a) >= _size(b):
        return False
    for j, v in a.fixed.items():
        if j not in b.fixed or _value_key(model, j, b.fixed[j]) != _value_key(model, j, v):
            return False
    b_keys = {_relation_key(rb) for rb in b.relations}
    for r in a.relations:  # each of a's relations must vanish on b: identically, or be one of b's
        r_on_b = sp.expand(r.subs({j: v for j, v in b.fixed.items()}))
        if r_on_b != 0 and _relation_key(r_on_b) not in b_keys:
            return False
    return True
