"""Symbolic derivation of the per-section PCC kernels (SymPy).

Everything the model needs from one section is derived here, once, with SymPy
(as the paper derived its model with MATLAB's symbolic toolbox), and printed as plain
Python into two modules: the geometry that kinematics and dynamics share,
:mod:`hrcr._kernels` (points, frames, cables, in both coordinate systems), and the
dynamics' section moments, :mod:`hrcr.dynamics._generated`:

* ``point``: position of the backbone point at arc length ``s`` in the section's base
  frame (eq. 5), ``p = s·[cosφ·F(x), sinφ·F(x), G(x)]`` with ``x = s·θ/l``,
  ``F(x) = (1 − cos x)/x`` and ``G(x) = sin x/x``, and its first and second partial
  derivatives with respect to (θ, φ);
* ``frame``: rotation of the section tip frame ``R = Rz(φ)·Ry(θ)`` (eq. 3–4), the local
  angular-velocity Jacobian ``ω_j = vee(∂R/∂q_j · Rᵀ)`` and its partial derivatives;
* ``cable``: cable (secondary backbone) length of eq. 18,
  ``l_c = l − α·θ·cos(offset − Φ)`` with ``Φ = Σ_k≤i φ_k``, and its partials in (θ, Φ);
* the Taylor series of F, G and their first two derivatives, used near ``x = 0`` where
  the closed forms cancel (the straight configuration θ = 0 is exact, see ERRATA);
* the same point and frame in curvature coordinates κ = θ(cos Φ, sin Φ) of the untwisted
  (Webster–Jones) chain (:func:`point_kernel_k`, :func:`frame_kernel_k`), smooth at κ = 0;
* ``section_moments``: per-section sums over mass points from their moments (fast model).

Every output array's layout is emitted as named offsets (``PT_DP``, ``FR_W``,
``MO_DD``, …) so that hand-written code never indexes a kernel's output by a bare number.

The sections are composed numerically (:mod:`hrcr.dynamics.model`): positions are never
differentiated by hand. Regenerate both with ``python -m hrcr.dynamics.derive``; the
test suite fails when either is stale (``python src/hrcr/dynamics/derive.py`` runs without
importing the package).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

GENERATED = Path(__file__).with_name("_generated.py")
KERNELS = Path(__file__).resolve().parents[1] / "_kernels.py"
SERIES_ORDER = 18  # terms up to x**17; |x| < SERIES_RADIUS keeps truncation < 1e-19
SERIES_RADIUS = 0.5

_theta, _phi, _s, _l, _x = sp.symbols("theta phi s l x", real=True)
_alpha, _off, _Phi = sp.symbols("alpha offset Phi", real=True)
_F = sp.Function("F")
_G = sp.Function("G")


def _d_theta(expr: sp.Expr) -> sp.Expr:
    """∂/∂θ of an expression in (x, φ) where x = s·θ/l."""
    return sp.expand(_s / _l * sp.diff(expr, _x))


def _d_phi(expr: sp.Expr) -> sp.Expr:
    return sp.diff(expr, _phi)


def _rename_derivatives(expr: sp.Expr) -> sp.Expr:
    """Map F(x), F'(x), F''(x) (and G) onto the named helpers f0, f1, f2 (g0, g1, g2)."""
    repl = {}
    for name, fn in (("f", _F), ("g", _G)):
        for order in (2, 1):
            repl[sp.Derivative(fn(_x), (_x, order))] = sp.Symbol(f"{name}{order}")
        repl[fn(_x)] = sp.Symbol(f"{name}0")
    out = expr
    for order in (2, 1, 0):
        for fn in (_F, _G):
            key = fn(_x) if order == 0 else sp.Derivative(fn(_x), (_x, order))
            out = out.subs(key, repl[key])
    return out


def point_kernel() -> tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr]]:
    """Position (3), first partials (3×2) and second partials (3×2×2) of eq. 5."""
    p = [_s * sp.cos(_phi) * _F(_x), _s * sp.sin(_phi) * _F(_x), _s * _G(_x)]
    ops = (_d_theta, _d_phi)
    dp = [[ops[j](p[a]) for j in range(2)] for a in range(3)]
    ddp = [[[ops[k](dp[a][j]) for k in range(2)] for j in range(2)] for a in range(3)]
    flat = lambda nested: [e for e in sp.flatten(nested)]  # noqa: E731
    return (
        [_rename_derivatives(e) for e in p],
        [_rename_derivatives(e) for e in flat(dp)],
        [_rename_derivatives(e) for e in flat(ddp)],
    )


def _rz(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def _ry(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])


def frame_kernel() -> tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr]]:
    """Tip rotation R = Rz(φ)Ry(θ) (9, row-major), ω_j = vee(∂_jR Rᵀ) (3×2), ∂_kω_j (3×2×2)."""
    R = _rz(_phi) * _ry(_theta)
    qs = (_theta, _phi)
    omega = []
    for qj in qs:
        W = sp.simplify(sp.diff(R, qj) * R.T)
        omega.append([W[2, 1], W[0, 2], W[1, 0]])
    om = [[sp.simplify(omega[j][a]) for j in range(2)] for a in range(3)]
    dom = [[[sp.diff(om[a][j], qs[k]) for k in range(2)] for j in range(2)] for a in range(3)]
    return list(R), sp.flatten(om), sp.flatten(dom)


def cable_kernel() -> tuple[sp.Expr, list[sp.Expr], list[sp.Expr]]:
    """Cable length of eq. 18 in (θ, Φ): value, gradient (2) and Hessian (2×2)."""
    lc = _l - _alpha * _theta * sp.cos(_off - _Phi)
    v = (_theta, _Phi)
    grad = [sp.diff(lc, a) for a in v]
    hess = [sp.diff(lc, a, b) for a in v for b in v]
    return lc, grad, hess


# --- curvature coordinates: the untwisted chain in κ = θ(cos Φ, sin Φ) ------------------

_kx, _ky = sp.symbols("kx ky", real=True)
_w = sp.Symbol("w", real=True)
#: helpers of w = x², x = sθ/l: F̃ = (1 − cos x)/x², G = sin x/x, H̃ = (x − sin x)/x³ and
#: their derivatives with respect to w (all even in x, so smooth in κ)
W_HELPERS = ("FW0", "FW1", "FW2", "GW0", "GW1", "GW2", "HW0", "HW1")
W_SERIES_RADIUS = 4.0  # w below which the helpers use their Taylor series (|x| < 2)
W_SERIES_ORDER = 16  # terms in w: truncation < 1e-20 at w = 4
_WSYM = {name: sp.Symbol(name, real=True) for name in W_HELPERS}


def w_helper_forms() -> dict[str, tuple[sp.Expr, list[sp.Rational]]]:
    """Closed form (in x = √w) and Taylor coefficients (ascending powers of w) of each
    helper of :data:`W_HELPERS`."""
    x = sp.Symbol("x", positive=True)
    base = {"FW": (1 - sp.cos(x)) / x**2, "GW": sp.sin(x) / x, "HW": (x - sp.sin(x)) / x**3}
    out = {}
    for name in W_HELPERS:
        expr = base[name[:2]]
        ser = sp.series(expr, x, 0, 2 * W_SERIES_ORDER + 6).removeO()
        poly = sp.Poly(sp.expand(ser), x)
        coeffs = [poly.coeff_monomial(x ** (2 * k)) for k in range(W_SERIES_ORDER + 2)]
        for _ in range(int(name[2])):
            expr = sp.simplify(sp.diff(expr, x) / (2 * x))
            coeffs = [k * coeffs[k] for k in range(1, len(coeffs))]
        out[name] = (expr.subs(x, sp.Symbol("x")), coeffs[:W_SERIES_ORDER])
    return out


def _d_kappa(expr: sp.Expr, k: sp.Symbol, dw: sp.Expr) -> sp.Expr:
    """∂/∂k of an expression in (kx, ky) and the w-helpers, where ∂w/∂k = ``dw``."""
    out = sp.diff(expr, k)
    for name in W_HELPERS:
        nxt = name[:2] + str(int(name[2]) + 1)
        d = sp.diff(expr, _WSYM[name])
        if d != 0:
            if nxt not in _WSYM:
                raise ValueError(f"derivative of {name} is not a helper")
            out += d * _WSYM[nxt] * dw
    return sp.expand(out)


def point_kernel_k() -> tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr]]:
    """Backbone point in curvature coordinates, in the section's untwisted base frame:
    ``p = [kx·(s²/l)F̃(w), ky·(s²/l)F̃(w), s·G(w)]``, w = (s/l)²(kx² + ky²) — eq. 5 with
    κ = θ(cos Φ, sin Φ) — with first (3×2) and second (3×2×2) partials in (kx, ky)."""
    c = _s**2 / _l
    p = [_kx * c * _WSYM["FW0"], _ky * c * _WSYM["FW0"], _s * _WSYM["GW0"]]
    ks = (_kx, _ky)
    dws = [2 * (_s / _l) ** 2 * k for k in ks]
    dp = [[_d_kappa(p[a], ks[j], dws[j]) for j in range(2)] for a in range(3)]
    ddp = [[[_d_kappa(dp[a][j], ks[m], dws[m]) for m in range(2)] for j in range(2)]
           for a in range(3)]
    return p, sp.flatten(dp), sp.flatten(ddp)


def _hat(v) -> sp.Matrix:
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def frame_kernel_k() -> tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr]]:
    """Tip rotation of the untwisted section, Rz(Φ)Ry(θ)Rz(−Φ) = exp([r×]) with rotation
    vector r = (−ky, kx, 0) (Rodrigues: I + G[r×] + F̃[r×]², w = θ²); its angular-velocity
    Jacobian ω = J_l(r)ṙ, J_l = I + F̃[r×] + H̃[r×]² (3×2), and the partials (3×2×2)."""
    r = sp.Matrix([-_ky, _kx, 0])
    K = _hat(r)
    R = sp.eye(3) + _WSYM["GW0"] * K + _WSYM["FW0"] * K * K
    Jl = sp.eye(3) + _WSYM["FW0"] * K + _WSYM["HW0"] * K * K
    cols = [Jl * sp.Matrix([0, 1, 0]), Jl * sp.Matrix([-1, 0, 0])]
    ks = (_kx, _ky)
    dws = [2 * k for k in ks]
    om = [[sp.expand(cols[j][a]) for j in range(2)] for a in range(3)]
    dom = [[[_d_kappa(om[a][j], ks[m], dws[m]) for m in range(2)] for j in range(2)]
           for a in range(3)]
    return [sp.expand(e) for e in R], sp.flatten(om), sp.flatten(dom)


# --- section moments: the per-section kernel in the bending-plane frame -------------------

#: basis of the section's scalar shape functions (see :func:`bending_frame_vectors`)
_f = sp.symbols("f1:7", real=True)
#: powers of σ = s/l and of 1/θ in f_i = l·σ^a·X(σθ) = l·P_i(σθ)/θ^k (X = F, G, F', ...)
_BASIS = (("f0", 1, 1), ("g0", 1, 1), ("f1", 2, 2), ("g1", 2, 2), ("f2", 3, 3), ("g2", 3, 3))
MOMENT_RADIUS = 1.5  # |θ| below which the integrals use their Taylor series
MOMENT_ORDER = 26  # series terms (θ**0 … θ**25): truncation < 1e-16 relative at |θ| = 1.5;
# the closed forms are accurate to ~1e-14 relative from there on
#: curvature coordinates: the basis f_i = l·σ^a·H(σ²θ²) (H a w-helper, σ = s/l) in which
#: the untwisted section's point vectors are polynomials (see base_frame_vectors_k)
_BASIS_K = (("FW0", 2), ("GW0", 1), ("FW1", 4), ("GW1", 3), ("FW2", 6), ("GW2", 5))
MOMENT_RADIUS_K = 3.0  # |κ| below which the curvature integrals use their Taylor series
MOMENT_ORDER_K = 36  # terms: truncation < 2e-15 relative at |κ| = 3, where the closed
# forms are accurate to ~4e-15 relative (both checked against mpmath in the tests)


def bending_frame_vectors() -> dict[str, sp.Matrix]:
    """The kernel's point vectors in the bending-plane frame Rz(φ)ᵀ, in the basis f1…f6.

    f1 = sF(x), f2 = sG(x), f3 = (s²/l)F'(x), f4 = (s²/l)G'(x), f5 = (s³/l²)F''(x),
    f6 = (s³/l²)G''(x), with x = sθ/l. Derived from :func:`point_kernel` (not typed).
    """
    p, dp, ddp = point_kernel()
    Rz = _rz(_phi)
    F0, F1, F2, G0, G1, G2 = sp.symbols("f0 f1 f2 g0 g1 g2")
    sub = {F0: _f[0] / _s, G0: _f[1] / _s, F1: _f[2] * _l / _s**2, G1: _f[3] * _l / _s**2,
           F2: _f[4] * _l**2 / _s**3, G2: _f[5] * _l**2 / _s**3}

    def to_b(vec):
        return sp.simplify(Rz.T * sp.Matrix(vec).subs(sub))

    return _kernel_vectors(p, dp, ddp, ("dth", "dph"), to_b)


def _kernel_vectors(p, dp, ddp, names, convert) -> dict[str, sp.Matrix]:
    """The point vectors p, d_j (named ``names``) and dd{jk} of a point kernel's flat
    outputs (layout POINT_LAYOUT), each through ``convert``."""
    out = {"p": convert(p)}
    for j, name in enumerate(names):
        out[name] = convert([dp[2 * a + j] for a in range(3)])
    for j in range(2):
        for k in range(2):
            out[f"dd{j}{k}"] = convert([ddp[4 * a + 2 * j + k] for a in range(3)])
    return out


def moment_kernel() -> tuple[list[str], list[sp.Expr]]:
    """Per-section sums over mass points, as linear functions of the moments K.

    For unit mass points with bending-frame position p, derivatives d_θ, d_φ and bias
    acceleration b = a + α×p + ω×(ω×p) + 2ω×ṗ + E (E = Σ ∂²p q̇ q̇) the outputs are
    Σ p (3), Σ ppᵀ (6), Σ d_j (6), Σ p×d_j (6), Σ d_j·d_k (3), Σ b (3), Σ p×b (3),
    Σ d_j·b (2) — polynomials of degree ≤ 2 in f1…f6, so Σ over the points is the same
    polynomial with f_i → K[i] and f_i f_j → K[ij], 1 → K[0] (mass). Gravity uses its
    own first moments Kg: Σ p (3), Σ d_j·g (2), Σ p·g (1).
    """
    v = bending_frame_vectors()
    return _moment_sums(v["p"], (v["dth"], v["dph"]), v, sp.symbols("thd phd", real=True))


def base_frame_vectors_k() -> dict[str, sp.Matrix]:
    """Curvature coordinates: the kernel's point vectors in the section's untwisted base
    frame, in the basis f1…f6 of :data:`_BASIS_K` (polynomials in f, kx, ky).

    f1 = s²F̃(w)/l, f2 = sG(w), f3 = s⁴F̃′(w)/l³, f4 = s³G′(w)/l², f5 = s⁶F̃″(w)/l⁵,
    f6 = s⁵G″(w)/l⁴ (f_i = l·σ^a·H(σ²θ²), σ = s/l), derived from :func:`point_kernel_k`.
    """
    p, dp, ddp = point_kernel_k()
    sub = {_WSYM[name]: _f[i] * _l ** (a - 1) / _s**a for i, (name, a) in enumerate(_BASIS_K)}

    def vec(exprs):
        out = sp.Matrix([sp.expand(e.subs(sub)) for e in exprs])
        if out.free_symbols - {*_f, _kx, _ky}:
            raise ValueError("a point vector is not a polynomial in the basis")
        return out

    return _kernel_vectors(p, dp, ddp, ("dkx", "dky"), vec)


def moment_kernel_k() -> tuple[list[str], list[sp.Expr]]:
    """:func:`moment_kernel` in curvature coordinates: the same sums (layout MO_*) in the
    section's untwisted base frame, with d_j = ∂p/∂κ_j and rates (κ̇x, κ̇y), from the moments
    K of the basis :data:`_BASIS_K`; the coefficients are polynomials in (kx, ky)."""
    v = base_frame_vectors_k()
    args, exprs = _moment_sums(v["p"], (v["dkx"], v["dky"]), v,
                               sp.symbols("kxd kyd", real=True))
    return args[:2] + ["kx", "ky"] + args[2:], exprs


def _moment_sums(p, d, v, rates) -> tuple[list[str], list[sp.Expr]]:
    """The outputs of :func:`moment_kernel` for point vectors p, d = (d_0, d_1), second
    partials v["dd{jk}"] and rate symbols (q̇_0, q̇_1), linearised in the moments."""
    d0, d1 = d
    r0, r1 = rates
    a = sp.Matrix(sp.symbols("a0:3", real=True))
    al = sp.Matrix(sp.symbols("al0:3", real=True))
    w = sp.Matrix(sp.symbols("w0:3", real=True))
    g = sp.Matrix(sp.symbols("g0:3", real=True))
    pd = d0 * r0 + d1 * r1
    E = (v["dd00"] * r0 * r0 + (v["dd01"] + v["dd10"]) * r0 * r1 + v["dd11"] * r1 * r1)
    b = a + al.cross(p) + w.cross(w.cross(p)) + 2 * w.cross(pd) + E
    outs = list(p)
    outs += [p[i] * p[j] for i in range(3) for j in range(i, 3)]
    outs += list(d0) + list(d1)
    outs += list(p.cross(d0)) + list(p.cross(d1))
    outs += [d0.dot(d0), d0.dot(d1), d1.dot(d1)]
    outs += list(b) + list(p.cross(b)) + [d0.dot(b), d1.dot(b)]
    gouts = list(p) + [d0.dot(g), d1.dot(g), p.dot(g)]
    K = sp.symbols("K0:28")
    Kg = sp.symbols("Kg0:7")
    pairs = [(i, j) for i in range(6) for j in range(i, 6)]

    def linearize(expr, first, second, mass):
        poly = sp.Poly(sp.expand(expr), *_f)
        res = 0
        for mon, coeff in poly.terms():
            deg = [k for k, e in enumerate(mon) for _ in range(e)]
            if not deg:
                res += coeff * mass
            elif len(deg) == 1:
                res += coeff * first[deg[0]]
            else:
                if second is None:
                    raise ValueError("second moment in a gravity term")
                res += coeff * second[pairs.index((deg[0], deg[1]))]
        return res

    exprs = [linearize(e, K[1:7], K[7:28], K[0]) for e in outs]
    exprs += [linearize(e, Kg[1:7], None, Kg[0]) for e in gouts]
    return ["K", "Kg", str(r0), str(r1), *map(str, a), *map(str, al), *map(str, w),
            *map(str, g)], exprs


def backbone_integrals() -> tuple[list[sp.Expr], list[list[sp.Rational]]]:
    """∫₀¹ φ_i dσ and ∫₀¹ φ_i φ_j dσ (i ≤ j) with φ_i = f_i/l, closed forms in θ and their
    Taylor coefficients (from the series of F, G and their derivatives)."""
    u = sp.Symbol("u", real=True)
    F = (1 - sp.cos(u)) / u
    G = sp.sin(u) / u
    base = {"f0": F, "g0": G, "f1": sp.diff(F, u), "g1": sp.diff(G, u),
            "f2": sp.diff(F, u, 2), "g2": sp.diff(G, u, 2)}
    # P_i(u) = u^k X(u): a trig polynomial; φ_i = P_i(σθ)/θ^k
    P = [(sp.simplify(u**k * base[name]), k) for name, _, k in _BASIS]
    coeffs = series_coefficients(MOMENT_ORDER)
    ser = [coeffs[name] for name, _, _ in _BASIS]  # X(x) = Σ c_m x^m
    powers = [a for _, a, _ in _BASIS]  # φ_i = σ^a Σ c_m (σθ)^m
    return _basis_integrals(u, P, ser, powers, MOMENT_ORDER)


def backbone_integrals_k() -> tuple[list[sp.Expr], list[list[sp.Rational]]]:
    """:func:`backbone_integrals` of the curvature basis :data:`_BASIS_K`: φ_i = f_i/l =
    σ^a H(σ²θ²) = P_i(σθ)/θ^a with P_i(u) = u^a H(u²), θ = |κ|."""
    u = sp.Symbol("u", positive=True)
    forms = w_helper_forms()
    P, ser, powers = [], [], []
    for name, a in _BASIS_K:
        expr = forms[name][0].subs(sp.Symbol("x"), u)
        P.append((sp.simplify(u**a * expr), a))
        poly = sp.Poly(sp.expand(sp.series(expr, u, 0, MOMENT_ORDER_K + 2).removeO()), u)
        ser.append([poly.coeff_monomial(u**k) for k in range(MOMENT_ORDER_K)])
        powers.append(a)
    return _basis_integrals(u, P, ser, powers, MOMENT_ORDER_K)


def _basis_integrals(u, P, ser, powers, order):
    """Closed forms ∫₀^θ Π P_i(u) du / θ^(Σk+1) and Taylor coefficients (``order`` terms in
    θ) of the first (6) and second (21) moments of a basis φ_i = P_i(σθ)/θ^k_i =
    σ^a_i Σ_m c_m (σθ)^m (``P``: (P_i, k_i); ``ser``: the c_m; ``powers``: the a_i)."""
    closed, series = [], []
    items = [(i,) for i in range(6)] + [(i, j) for i in range(6) for j in range(i, 6)]
    for it in items:
        num = sp.expand(sp.Mul(*[P[i][0] for i in it]))
        k = sum(P[i][1] for i in it)
        closed.append(sp.integrate(num, (u, 0, _theta)) / _theta ** (k + 1))
        # series: ∫₀¹ σ^(Σa) Π(Σ_m c_m σ^m θ^m) dσ = Σ_n θ^n C_n / (Σa + n + 1)
        A = sum(powers[i] for i in it)
        prod = [sp.Integer(1)] + [sp.Integer(0)] * (order - 1)
        for i in it:
            c = ser[i] + [0] * order
            prod = [sum(prod[m] * c[n - m] for m in range(n + 1)) for n in range(order)]
        series.append([sp.Rational(prod[n]) / (A + n + 1) for n in range(order)])
    return closed, series


def series_coefficients(order: int = SERIES_ORDER) -> dict[str, list[sp.Rational]]:
    """Taylor coefficients (ascending powers, ``order`` terms) of f0..f2 and g0..g2."""
    F = (1 - sp.cos(_x)) / _x
    G = sp.sin(_x) / _x
    out = {}
    for name, base in (("f", F), ("g", G)):
        for der in range(3):
            expr = sp.diff(base, _x, der)
            ser = sp.series(expr, _x, 0, order).removeO()
            poly = sp.Poly(sp.expand(ser), _x)
            coeffs = [poly.coeff_monomial(_x**k) for k in range(order)]
            out[f"{name}{der}"] = coeffs
    return out


def closed_forms() -> dict[str, sp.Expr]:
    """Closed forms of f0..f2 and g0..g2, used for |x| ≥ SERIES_RADIUS."""
    F = (1 - sp.cos(_x)) / _x
    G = sp.sin(_x) / _x
    out = {}
    for name, base in (("f", F), ("g", G)):
        for order in range(3):
            out[f"{name}{order}"] = sp.simplify(sp.diff(base, _x, order))
    return out


def _emit_function(
    name: str,
    args: list[str],
    outputs: list[tuple[str, list[sp.Expr]]],
    preamble: list[str],
    doc: str,
    returns: bool = False,
) -> str:
    """A compiled function computing ``outputs`` (common subexpressions first): written
    into its output arrays, or, with ``returns``, returned as one tuple of scalars (no
    array round trip on a hot path)."""
    exprs = [e for _, group in outputs for e in group]
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c"), optimizations="basic")
    printer = PythonCodePrinter({"standard": "python3"})

    def pr(e: sp.Expr) -> str:
        return printer.doprint(e).replace("math.", "")

    lines = ["@njit(cache=True)", f"def {name}({', '.join(args)}):"]
    lines.append(f'    """{doc}"""')
    lines += ["    " + p for p in preamble]
    for sym, e in subs:
        lines.append(f"    {sym} = {pr(e)}")
    if returns:
        lines.append("    return (" + ", ".join(pr(e) for e in reduced) + ")")
        lines.append("")
        return "\n".join(lines)
    k = 0
    for out_name, group in outputs:
        for _ in range(len(group)):
            lines.append(f"    {out_name}[{k}] = {pr(reduced[k])}")
            k += 1
    lines.append("")
    return "\n".join(lines)


def _horner(coeffs: list, var: str, var2: str) -> str:
    """Python text of Σ c_k var**k for a series of definite parity, as Horner in var2."""
    nz = [k for k, c in enumerate(coeffs) if c != 0]
    k0 = nz[0]
    if any((k - k0) % 2 for k in nz):
        raise ValueError("series without definite parity")
    terms = [coeffs[k] for k in range(k0, len(coeffs), 2)]
    text = repr(float(terms[-1]))
    for t in reversed(terms[:-1]):
        text = f"({float(t)!r} + {var2} * {text})"
    return text + ("" if k0 == 0 else (f" * {var}" if k0 == 1 else f" * {var}**{k0}"))


#: output layouts: (constant, length, meaning) in order; generate() emits the offsets
POINT_LAYOUT = (("PT_P", 3, "p (m)"), ("PT_DP", 6, "∂p/∂q_j, (axis, j)"),
                ("PT_DDP", 12, "∂²p/∂q_j∂q_k, (axis, j, k)"))
FRAME_LAYOUT = (("FR_R", 9, "R, row-major"), ("FR_W", 6, "ω_j = vee(∂_jR Rᵀ), (axis, j)"),
                ("FR_DW", 12, "∂ω_j/∂q_k, (axis, j, k)"))
CABLE_LAYOUT = (("CB_L", 1, "l_c (m)"), ("CB_GRAD", 2, "∂l_c/∂(θ, Φ)"),
                ("CB_HESS", 4, "∂²l_c, (θ, Φ)×(θ, Φ)"))
MOMENT_LAYOUT = (("MO_P", 3, "Σ p"), ("MO_PP", 6, "Σ ppᵀ, upper triangle row by row"),
                 ("MO_D", 6, "Σ d_j, (j, axis)"), ("MO_PXD", 6, "Σ p × d_j, (j, axis)"),
                 ("MO_DD", 3, "Σ d_j·d_k: θθ, θφ, φφ"), ("MO_B", 3, "Σ b"),
                 ("MO_PXB", 3, "Σ p × b"), ("MO_DB", 2, "Σ d_j·b"),
                 ("MO_GP", 3, "Σ m_g p"), ("MO_GD", 2, "Σ m_g d_j·g"),
                 ("MO_GPG", 1, "Σ m_g p·g"))
INTEGRAL_LAYOUT = (("BI_FIRST", 6, "∫ φ_i dσ"), ("BI_SECOND", 21, "∫ φ_i φ_j dσ, i ≤ j"))
K_LAYOUT = (("K_MASS", 1, "mass (kg)"), ("K_FIRST", 6, "Σ m f_i"),
            ("K_SECOND", 21, "Σ m f_i f_j, i ≤ j"))


def _layout_lines(prefix: str, layout) -> list[str]:
    lines = [f"# layout of {prefix}"]
    k = 0
    for name, size, what in layout:
        lines.append(f"{name} = {k}  # {size}: {what}")
        k += size
    size_name = layout[0][0].split("_")[0] + "_SIZE"
    lines += [f"{size_name} = {k}", ""]
    return lines


def _estrin(coeffs: list, powers: list[str]) -> str:
    """Python text of Σ c_k w**k by Estrin's scheme: halves (low + w^m·high, m the largest
    power of two below the length) down to pairs c_k + c_{k+1}·w. ``powers[j]`` names
    w**(2**j). Its dependency chain is log₂(length) multiply-adds long, where Horner's is
    the length: the helpers' eight series then overlap (fgh_w 61 → 30 ns)."""
    if len(coeffs) == 1:
        return repr(float(coeffs[0]))
    j = (len(coeffs) - 1).bit_length() - 1
    m = 1 << j
    low = _estrin(coeffs[:m], powers)
    high = _estrin(coeffs[m:], powers)
    return f"({low} + {powers[j]} * {high})"


#: the helpers a cross-section's frame takes (section_frame_kh, cross_section_frame)
W_FRAME_HELPERS = ("FW0", "FW1", "GW0", "HW0", "HW1")


def _w_helper_function(printer) -> list[str]:
    forms = w_helper_forms()
    series, closed = [], []
    sx, cx, xs = sp.symbols("sx cx x")
    powers = ["w", "w2", "w4", "w8", "w16", "w32"]
    n_pow = (W_SERIES_ORDER - 1).bit_length()
    for j in range(1, n_pow):
        series.append(f"        {powers[j]} = {powers[j - 1]} * {powers[j - 1]}")
    for name in W_HELPERS:
        expr, coeffs = forms[name]
        series.append(f"        {name} = {_estrin(list(coeffs), powers)}")
        cf = expr.subs({sp.sin(xs): sx, sp.cos(xs): cx})
        closed.append(f"        {name} = {printer.doprint(cf)}")
    return [
        "@njit(cache=True)",
        "def fgh_w(w):",
        '    """(F̃, F̃′, F̃″, G, G′, G″, H̃, H̃′)(w) of w = x² ≥ 0 (′ = d/dw): F̃ = (1 − cos x)/x²,',
        "    G = sin x/x, H̃ = (x − sin x)/x³; Taylor series in w for w < W_SERIES_RADIUS.\"\"\"",
        "    if w < W_SERIES_RADIUS:",
        *series,
        "    else:",
        "        x = sqrt(w)",
        "        sx = sin(x)",
        "        cx = cos(x)",
        *closed,
        f"    return {', '.join(W_HELPERS)}",
        "",
        "",
    ]


def generate_kernels() -> str:
    """Return the text of ``hrcr/_kernels.py`` (the shared PCC geometry)."""
    p, dp, ddp = point_kernel()
    R, om, dom = frame_kernel()
    lc, lgrad, lhess = cable_kernel()
    pk, dpk, ddpk = point_kernel_k()
    Rk, omk, domk = frame_kernel_k()
    coeffs = series_coefficients()
    closed = closed_forms()
    printer = PythonCodePrinter({"standard": "python3"})

    head = [
        '"""Per-section PCC kernels generated by ``python -m hrcr.dynamics.derive``.',
        "",
        "The geometry that kinematics and dynamics share, in the paper's angles q = (θ, φ)",
        "of one section (twisted frames, eq. 3–5) and in curvature coordinates",
        "κ = (kx, ky) = θ(cos Φ, sin Φ) of the untwisted chain. Do not edit: regenerate.",
        "Outputs are flattened row-major; their layouts are the named offsets below.",
        '"""',
        "",
        "# ruff: noqa",
        "from math import cos, sin, sqrt",
        "",
        "from ._jit import njit",
        "",
        f"SERIES_RADIUS = {SERIES_RADIUS!r}",
        f"W_SERIES_RADIUS = {W_SERIES_RADIUS!r}",
        "",
        *_layout_lines("section_point / section_point_k", POINT_LAYOUT),
        *_layout_lines("section_frame / section_frame_k", FRAME_LAYOUT),
        *_layout_lines("cable_length", CABLE_LAYOUT),
        "",
    ]
    body = []
    for name in ("f0", "f1", "f2", "g0", "g1", "g2"):
        horner = _horner(coeffs[name], "x", "x2")
        cf = printer.doprint(closed[name]).replace("math.", "")
        body += [
            "@njit(cache=True)",
            f"def {name}(x):",
            f'    """{name}(x), derived closed form; Taylor series for |x| < SERIES_RADIUS."""',
            "    if abs(x) < SERIES_RADIUS:",
            "        x2 = x * x",
            f"        return {horner}",
            f"    return {cf}",
            "",
            "",
        ]
    # all six at once: one sin/cos pair per point (the hot path of the model)
    names = ("f0", "f1", "f2", "g0", "g1", "g2")
    sx, cx = sp.symbols("sx cx")
    series_lines, closed_lines = [], []
    for name in names:
        series_lines.append(f"        {name.upper()} = {_horner(coeffs[name], 'x', 'x2')}")
        cf = closed[name].subs({sp.sin(_x): sx, sp.cos(_x): cx})
        closed_lines.append(f"        {name.upper()} = {printer.doprint(cf)}")
    body += [
        "@njit(cache=True)",
        "def fg_all(x):",
        '    """(f0, f1, f2, g0, g1, g2)(x) with one sin/cos evaluation."""',
        "    if abs(x) < SERIES_RADIUS:",
        "        x2 = x * x",
        *series_lines,
        "    else:",
        "        sx = sin(x)",
        "        cx = cos(x)",
        *closed_lines,
        "    return F0, F1, F2, G0, G1, G2",
        "",
        "",
    ]
    body += _w_helper_function(printer)
    pre_point = ["x = s * theta / l", "F0, F1, F2, G0, G1, G2 = fg_all(x)"]
    ren = {sp.Symbol(f"{n}{o}"): sp.Symbol(f"{n.upper()}{o}") for n in "fg" for o in range(3)}
    body.append(
        _emit_function(
            "section_point",
            ["theta", "phi", "s", "l", "out"],
            [("out", [e.subs(ren) for e in (*p, *dp, *ddp)])],
            pre_point,
            "Point at arc length s (m) of a section of length l (m), base frame; "
            "out[0:3] = p, out[3:9] = ∂p/∂(θ,φ) (3×2), out[9:21] = ∂²p (3×2×2).",
        )
    )
    body.append("")
    body.append(
        _emit_function(
            "section_frame",
            ["theta", "phi", "out"],
            [("out", [*R, *om, *dom])],
            [],
            "out[0:9] = Rz(φ)Ry(θ), out[9:15] = ω Jacobian (3×2), out[15:27] = its partials.",
        )
    )
    body.append("")
    body.append(
        _emit_function(
            "cable_length",
            ["theta", "Phi", "l", "alpha", "offset", "out"],
            [("out", [lc, *lgrad, *lhess])],
            [],
            "Eq. 18 cable length; out = [l_c, ∂θ, ∂Φ, ∂θθ, ∂θΦ, ∂Φθ, ∂ΦΦ].",
        )
    )
    body.append("")
    helpers = ", ".join(W_HELPERS)
    body.append(
        _emit_function(
            "section_point_kh",
            ["kx", "ky", "s", "l", *W_HELPERS, "out"],
            [("out", [*pk, *dpk, *ddpk])],
            [],
            "section_point_k with the helpers fgh_w(w), w = (s/l)²|κ|², given.",
        )
    )
    body.append("")
    body.append(
        _emit_function(
            "section_frame_kh",
            ["kx", "ky", *W_HELPERS, "out"],
            [("out", [*Rk, *omk, *domk])],
            [],
            "section_frame_k with the helpers fgh_w(w), w = |κ|², given.",
        )
    )
    body.append("")
    # a cross-section's frame as the exact rotational energy needs it, returned as
    # scalars: its tangent t = R e_z, the ω Jacobian and Σ_jk ∂ω_j/∂κ_k κ̇_j κ̇_k per axis
    kxd, kyd = sp.symbols("kxd kyd", real=True)
    kd = (kxd, kyd)
    quads = [sp.expand(sum(domk[4 * a + 2 * j + m] * kd[j] * kd[m] for j in range(2)
                           for m in range(2))) for a in range(3)]
    body.append(
        _emit_function(
            "cross_section_frame",
            ["kx", "ky", "kxd", "kyd", *W_FRAME_HELPERS],
            [("", [Rk[2], Rk[5], Rk[8], *omk, *quads])],
            [],
            "(t, ω, β): the tangent t = R e_z of section_frame_kh's frame (3), its ω "
            "Jacobian\n    (3×2, (axis, j)) and Σ_jk ∂ω_j/∂κ_k κ̇_j κ̇_k per axis (3), "
            "as scalars; the\n    helpers of fgh_w(w), w = |κ|², given.",
            returns=True,
        )
    )
    body += [
        "",
        "@njit(cache=True)",
        "def section_point_k(kx, ky, s, l, out):",
        '    """Point at arc length s (m) of a section of length l (m) with bending vector',
        "    κ = (kx, ky) (rad), untwisted base frame; layout of section_point with q = κ.\"\"\"",
        f"    {helpers} = fgh_w((s / l) ** 2 * (kx * kx + ky * ky))",
        f"    section_point_kh(kx, ky, s, l, {helpers}, out)",
        "",
        "",
        "@njit(cache=True)",
        "def section_frame_k(kx, ky, out):",
        '    """Untwisted tip frame exp([(−ky, kx, 0)×]) = Rz(Φ)Ry(θ)Rz(−Φ) of bending vector',
        "    κ (rad); layout of section_frame with q = κ. The frame at arc length s is",
        "    section_frame_k(κ·s/l), whose helpers are those of section_point_k at s.\"\"\"",
        f"    {helpers} = fgh_w(kx * kx + ky * ky)",
        f"    section_frame_kh(kx, ky, {helpers}, out)",
    ]
    return "\n".join(head + body).rstrip() + "\n"


def generate() -> str:
    """Return the text of ``dynamics/_generated.py`` (the fast model's section moments)."""
    printer = PythonCodePrinter({"standard": "python3"})
    head = [
        '"""Section-moment kernels of the fast model, generated by',
        "``python -m hrcr.dynamics.derive``. Do not edit: regenerate. The geometry kernels",
        "(points, frames, cables) are in :mod:`hrcr._kernels`.",
        '"""',
        "",
        "# ruff: noqa",
        "from math import cos, sin, sqrt",
        "",
        "from .._jit import njit",
        "",
        f"MOMENT_RADIUS = {MOMENT_RADIUS!r}",
        f"MOMENT_RADIUS_K = {MOMENT_RADIUS_K!r}",
        "",
        *_layout_lines("backbone_integrals", INTEGRAL_LAYOUT),
        *_layout_lines("the moments K of section_moments (Kg: mass and first moments)",
                       K_LAYOUT),
        *_layout_lines("section_moments", MOMENT_LAYOUT),
        "",
    ]
    body = [_emit_backbone_integrals(printer), ""]
    margs, mexprs = moment_kernel()
    if len(mexprs) != sum(n for _, n, _ in MOMENT_LAYOUT):
        raise ValueError("MOMENT_LAYOUT does not match moment_kernel()")
    K = sp.symbols("K0:28")
    Kg = sp.symbols("Kg0:7")
    ren = {**{k: sp.Symbol(f"K[{i}]") for i, k in enumerate(K)},
           **{k: sp.Symbol(f"Kg[{i}]") for i, k in enumerate(Kg)}}
    body.append(
        _emit_function(
            "section_moments",
            [*margs, "out"],
            [("out", [e.xreplace(ren) for e in mexprs])],
            [],
            "Sums over a section's mass points from its moments K (bending-plane frame); "
            "layout MO_* above, see hrcr.dynamics.derive.moment_kernel.",
        )
    )
    body += ["", _emit_backbone_integrals(printer, "backbone_integrals_k",
                                          backbone_integrals_k(), "MOMENT_RADIUS_K",
                                          "κ"), ""]
    kargs, kexprs = moment_kernel_k()
    body.append(
        _emit_function(
            "section_moments_k",
            [*kargs, "out"],
            [("out", [e.xreplace(ren) for e in kexprs])],
            [],
            "Curvature coordinates: sums over a section's mass points from the moments K "
            "of the basis f_i = l·σ^a·H(σ²|κ|²) (the section's untwisted base frame); "
            "layout MO_* above (d_j = ∂p/∂κ_j), see hrcr.dynamics.derive.moment_kernel_k.",
        )
    )
    return "\n".join(head + body).rstrip() + "\n"


def generate_all() -> dict[Path, str]:
    """Every generated file and its text."""
    return {KERNELS: generate_kernels(), GENERATED: generate()}


def _emit_backbone_integrals(printer, name: str = "backbone_integrals",
                             integrals=None, radius: str = "MOMENT_RADIUS",
                             what: str = "θ") -> str:
    """Code of ``name(theta, out)``: the 27 dimensionless integrals (by default the angle
    basis's; ``integrals``: (closed forms, series) of another basis)."""
    closed, series = backbone_integrals() if integrals is None else integrals
    lines = [
        "@njit(cache=True)",
        f"def {name}(theta, out):",
        '    """∫₀¹ φ_i dσ (out[0:6]) and ∫₀¹ φ_i φ_j dσ, i ≤ j (out[6:27]); series for',
        f'    |{what}| < {radius}, derived closed forms elsewhere."""',
        f"    if abs(theta) < {radius}:",
        "        t2 = theta * theta",
    ]
    for idx, coeffs in enumerate(series):
        lines.append(f"        out[{idx}] = {_horner(coeffs, 'theta', 't2')}")
    lines.append("        return")
    st, ct = sp.symbols("st ct")
    exprs = [sp.expand(e).subs({sp.sin(_theta): st, sp.cos(_theta): ct}) for e in closed]
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c"), optimizations="basic")
    lines += ["    st = sin(theta)", "    ct = cos(theta)"]
    for sym, e in subs:
        lines.append(f"    {sym} = {printer.doprint(e)}")
    for idx, e in enumerate(reduced):
        lines.append(f"    out[{idx}] = {printer.doprint(e)}")
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Regenerate ``hrcr/_kernels.py`` and ``hrcr/dynamics/_generated.py`` (or check them
    with ``--check``).

    SymPy's output order depends on Python's hash seed, so the generator always runs
    with ``PYTHONHASHSEED=0`` (re-executing itself if needed): the text is reproducible.
    This file imports nothing from hrcr, so ``python src/hrcr/dynamics/derive.py`` also
    works when the package cannot be imported (generated files out of step with the
    code that uses them); the re-execution runs it that way.
    """
    if os.environ.get("PYTHONHASHSEED") != "0":
        import subprocess
        import sys

        env = {**os.environ, "PYTHONHASHSEED": "0"}
        argv = sys.argv[1:] if argv is None else argv
        cmd = [sys.executable, str(Path(__file__).resolve()), *argv]
        return subprocess.run(cmd, env=env, check=False).returncode
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a file is stale")
    args = ap.parse_args(argv)
    texts = generate_all()
    if args.check:
        stale = [p for p, t in texts.items() if not p.exists() or p.read_text() != t]
        return 1 if stale else 0
    for path, text in texts.items():
        tmp = path.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
