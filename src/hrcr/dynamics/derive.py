"""Symbolic derivation of the per-section PCC kernels (SymPy).

Everything the model needs from one section is derived here, once, with SymPy
(as the paper derived its model with MATLAB's symbolic toolbox), and printed as plain
Python into :mod:`hrcr.dynamics._generated`:

* ``point``: position of the backbone point at arc length ``s`` in the section's base
  frame (eq. 5), ``p = s·[cosφ·F(x), sinφ·F(x), G(x)]`` with ``x = s·θ/l``,
  ``F(x) = (1 − cos x)/x`` and ``G(x) = sin x/x``, and its first and second partial
  derivatives with respect to (θ, φ);
* ``frame``: rotation of the section tip frame ``R = Rz(φ)·Ry(θ)`` (eq. 3–4), the local
  angular-velocity Jacobian ``ω_j = vee(∂R/∂q_j · Rᵀ)`` and its partial derivatives;
* ``cable``: cable (secondary backbone) length of eq. 18,
  ``l_c = l − α·θ·cos(offset − Φ)`` with ``Φ = Σ_k≤i φ_k``, and its partials in (θ, Φ);
* the Taylor series of F, G and their first two derivatives, used near ``x = 0`` where
  the closed forms cancel (the straight configuration θ = 0 is exact, see ERRATA).

The sections are composed numerically (:mod:`hrcr.dynamics.model`): positions are never
differentiated by hand. Regenerate with ``python -m hrcr.dynamics.derive``; the test
suite fails when ``_generated.py`` is stale.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

GENERATED = Path(__file__).with_name("_generated.py")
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


def series_coefficients() -> dict[str, list[sp.Rational]]:
    """Taylor coefficients (ascending powers) of f0..f2 and g0..g2 about x = 0."""
    F = (1 - sp.cos(_x)) / _x
    G = sp.sin(_x) / _x
    out = {}
    for name, base in (("f", F), ("g", G)):
        for order in range(3):
            expr = sp.diff(base, _x, order)
            ser = sp.series(expr, _x, 0, SERIES_ORDER).removeO()
            poly = sp.Poly(sp.expand(ser), _x)
            coeffs = [poly.coeff_monomial(_x**k) for k in range(SERIES_ORDER)]
            out[f"{name}{order}"] = coeffs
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
) -> str:
    exprs = [e for _, group in outputs for e in group]
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("c"), optimizations="basic")
    printer = PythonCodePrinter({"standard": "python3"})

    def pr(e: sp.Expr) -> str:
        return printer.doprint(e).replace("math.", "")

    lines = ["@njit(cache=True, inline='always')", f"def {name}({', '.join(args)}):"]
    lines.append(f'    """{doc}"""')
    lines += ["    " + p for p in preamble]
    for sym, e in subs:
        lines.append(f"    {sym} = {pr(e)}")
    k = 0
    for out_name, group in outputs:
        for _ in range(len(group)):
            lines.append(f"    {out_name}[{k}] = {pr(reduced[k])}")
            k += 1
    lines.append("")
    return "\n".join(lines)


def generate() -> str:
    """Return the text of ``_generated.py``."""
    p, dp, ddp = point_kernel()
    R, om, dom = frame_kernel()
    lc, lgrad, lhess = cable_kernel()
    coeffs = series_coefficients()
    closed = closed_forms()
    printer = PythonCodePrinter({"standard": "python3"})

    head = [
        '"""Per-section PCC kernels generated by ``python -m hrcr.dynamics.derive``.',
        "",
        "Do not edit: regenerate. Shapes are flattened row-major: dp[3*2] is (axis, q_j),",
        "ddp[3*2*2] is (axis, q_j, q_k) with q = (θ, φ) of one section.",
        '"""',
        "",
        "# ruff: noqa",
        "from math import cos, sin, sqrt",
        "",
        "from numba import njit",
        "",
        f"SERIES_RADIUS = {SERIES_RADIUS!r}",
        "",
    ]
    body = []
    for name in ("f0", "f1", "f2", "g0", "g1", "g2"):
        c = coeffs[name]
        nz = [(k, v) for k, v in enumerate(c) if v != 0]
        step = 2
        k0 = nz[0][0]
        # Horner in x**2 starting at x**k0
        terms = [c[k] for k in range(k0, SERIES_ORDER, step)]
        horner = repr(float(terms[-1]))
        for t in reversed(terms[:-1]):
            horner = f"({float(t)!r} + x2 * {horner})"
        pre = "" if k0 == 0 else (" * x" if k0 == 1 else f" * x**{k0}")
        cf = printer.doprint(closed[name]).replace("math.", "")
        body += [
            "@njit(cache=True, inline='always')",
            f"def {name}(x):",
            f'    """{name}(x), derived closed form; Taylor series for |x| < SERIES_RADIUS."""',
            "    if abs(x) < SERIES_RADIUS:",
            "        x2 = x * x",
            f"        return {horner}{pre}",
            f"    return {cf}",
            "",
            "",
        ]
    # all six at once: one sin/cos pair per point (the hot path of the model)
    names = ("f0", "f1", "f2", "g0", "g1", "g2")
    sx, cx = sp.symbols("sx cx")
    series_lines, closed_lines = [], []
    for name in names:
        c = coeffs[name]
        k0 = next(k for k, v in enumerate(c) if v != 0)
        terms = [c[k] for k in range(k0, SERIES_ORDER, 2)]
        horner = repr(float(terms[-1]))
        for t in reversed(terms[:-1]):
            horner = f"({float(t)!r} + x2 * {horner})"
        pre = "" if k0 == 0 else (" * x" if k0 == 1 else f" * x**{k0}")
        series_lines.append(f"        {name.upper()} = {horner}{pre}")
        cf = closed[name].subs({sp.sin(_x): sx, sp.cos(_x): cx})
        closed_lines.append(f"        {name.upper()} = {printer.doprint(cf)}")
    body += [
        "@njit(cache=True, inline='always')",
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
    return "\n".join(head + body).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    """Regenerate ``_generated.py`` (or check it with ``--check``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the file is stale")
    args = ap.parse_args(argv)
    text = generate()
    if args.check:
        return 0 if GENERATED.read_text() == text else 1
    tmp = GENERATED.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(GENERATED)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
