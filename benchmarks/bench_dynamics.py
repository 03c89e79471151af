"""Speed of ``ContinuumRobot.forward_dynamics`` against a plain-numpy baseline (issue 2, §7).

Run: ``python benchmarks/bench_dynamics.py`` (~20 s). ``--cold`` adds a run in a subprocess
with an empty numba cache to time compilation from scratch (~25–60 s more, skipped when this
process had to compile anyway); ``--batch`` sets the batch size, default 10,000.

Prints, for the paper robot (N = 2):

* numba cache-load time (or compile time, when the cache is stale), and with ``--cold``
  the compile time from an empty cache;
* µs per call of ``forward_dynamics`` for one configuration (median of repeats), with the
  compiled kernel alone for the Python-wrapper overhead;
* µs per configuration for a batch of 10,000 random configurations;
* the same two figures for a straightforward baseline implemented below in plain numpy
  (16-node Gauss–Legendre quadrature, positions from the PCC formulas, Jacobians by central
  finite differences, Coriolis from finite differences of M, ``numpy.linalg.solve``),
  vectorised over the batch, its agreement with hrcr and the speed ratios;
* model build time for N = 2 and N = 10 and the cost per evaluation for N = 1…10;
* curvature coordinates with the exact rotational energy against the paper's angle model
  (issue 12: within 20 % of its speed): the compiled kernel per configuration for N = 2
  and N = 5, measured in this process, and the ratio.

The issue asks for the figures and the ratios; it sets no absolute targets. Batches of
≥ 256 configurations run on all of numba's threads (``numba.get_num_threads()``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numba
import numpy as np

_T0 = time.perf_counter()
try:
    import hrcr
except ImportError:  # running from a clone without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    import hrcr
_T_IMPORT = time.perf_counter() - _T0

from hrcr.dynamics.model import batch_forward  # noqa: E402
from hrcr.kinematics import to_curvature  # noqa: E402
from hrcr.params import RobotParams, paper  # noqa: E402

# --- plain numpy baseline ------------------------------------------------------------------


class NumpyBaseline:
    """The paper's model, written the straightforward way, vectorised over a batch (B, 2N).

    Mass points: 16 Gauss–Legendre nodes per section (line density ρ_P A_P + n_c ρ_S A_S)
    and the disks; positions from eq. 5–6 composed with 3×3 rotations; Jacobians by central
    finite differences (step 1e-5); M = Σ m JᵀJ + cables (eq. 19) + the printed rotational
    constants; h from the Christoffel symbols of ∂M/∂q by central differences of M (step
    1e-4); G = −Σ m Jᵀg + kθ; q̈ = numpy.linalg.solve(M, τ − h − G).
    """

    JAC_STEP = 1e-5
    MASS_STEP = 1e-4

    def __init__(self, params: RobotParams, nodes: int = 16) -> None:
        xi, wi = np.polynomial.legendre.leggauss(nodes)
        self.N = params.n_sections
        self.n = 2 * self.N
        self.s, self.m, self.mg, self.L = [], [], [], []
        rot, self.alpha, self.off, self.m_cable, self.k = [], [], [], [], []
        for sec in params.sections:
            L = sec.length
            line = sec.backbone.line_density + sec.n_cables * sec.cable.line_density
            line_g = sec.backbone.line_density + (
                sec.n_cables * sec.cable.line_density if params.cables_in_gravity else 0.0
            )
            disks = np.array(sec.disk_positions)
            self.s.append(np.concatenate([0.5 * L * (xi + 1), disks]))
            self.m.append(np.concatenate([0.5 * L * wi * line, np.full(disks.size, sec.disk_mass)]))
            self.mg.append(
                np.concatenate([0.5 * L * wi * line_g, np.full(disks.size, sec.disk_mass)])
            )
            self.L.append(L)
            rho_i = sec.backbone.density * sec.backbone.second_moment + (
                sec.n_cables * sec.cable.density * sec.cable.second_moment
            )
            rot += [rho_i * L / 3 + sec.disk_inertia * np.sum((disks / L) ** 2),
                    rho_i * L + sec.disk_inertia * disks.size]
            self.alpha.append(sec.cable_distance)
            self.off.append(np.array(sec.cable_offsets))
            self.m_cable.append(sec.cable.line_density * L)
            self.k.append(sec.stiffness)
        self.rot = np.diag(rot)
        self.k = np.array(self.k)
        self.g = np.array(params.gravity)
        self.damping = np.array(params.damping_vector)

    # positions of all mass points, (B, total points, 3)
    def positions(self, Q: np.ndarray) -> np.ndarray:
        B = Q.shape[0]
        R = np.broadcast_to(np.eye(3), (B, 3, 3))
        O = np.zeros((B, 3))
        out = []
        for i in range(self.N):
            th, ph, L = Q[:, 2 * i, None], Q[:, 2 * i + 1, None], self.L[i]
            s = np.append(self.s[i], L)  # the points, then the tip
            x = s * th / L
            small = np.abs(x) < 1e-4
            xs = np.where(small, 1.0, x)
            F = np.where(small, x / 2 - x**3 / 24, (1 - np.cos(x)) / xs)  # (1 − cos x)/x
            G = np.where(small, 1 - x**2 / 6, np.sin(x) / xs)  # sin x / x
            loc = s[None, :, None] * np.stack([np.cos(ph) * F, np.sin(ph) * F, G], axis=-1)
            world = O[:, None, :] + np.einsum("bij,bpj->bpi", R, loc)
            out.append(world[:, :-1])
            O = world[:, -1]
            c, sn = np.cos(ph[:, 0]), np.sin(ph[:, 0])
            ct, st = np.cos(th[:, 0]), np.sin(th[:, 0])
            z = np.zeros(B)
            Rzy = np.stack([np.stack([c * ct, -sn, c * st], -1),
                            np.stack([sn * ct, c, sn * st], -1),
                            np.stack([-st, z, ct], -1)], -2)
            R = R @ Rzy
        return np.concatenate(out, axis=1)

    def cables(self, Q: np.ndarray) -> np.ndarray:
        Phi = np.cumsum(Q[:, 1::2], axis=1)
        return np.concatenate(
            [self.L[i] - self.alpha[i] * Q[:, 2 * i, None]
             * np.cos(self.off[i][None, :] - Phi[:, i, None]) for i in range(self.N)], axis=1)

    def _jac(self, f, Q):
        h = self.JAC_STEP
        cols = []
        for k in range(self.n):
            e = np.zeros(self.n)
            e[k] = h
            cols.append((f(Q + e) - f(Q - e)) / (2 * h))
        return np.stack(cols, axis=-1)

    def mass_and_jac(self, Q):
        J = self._jac(self.positions, Q)  # (B, P, 3, n)
        Jc = self._jac(self.cables, Q)  # (B, Ccab, n)
        m = np.concatenate(self.m)
        mc = np.repeat(self.m_cable, [o.size for o in self.off])
        M = np.einsum("p,bpak,bpal->bkl", m, J, J) + np.einsum("c,bck,bcl->bkl", mc, Jc, Jc)
        return M + self.rot, J

    def mass(self, Q):
        return self.mass_and_jac(Q)[0]

    def forward_dynamics(self, Q, QD, TAU):
        Q = np.atleast_2d(Q)
        QD = np.atleast_2d(QD)
        TAU = np.atleast_2d(TAU)
        M, J = self.mass_and_jac(Q)
        G = -np.einsum("p,bpak,a->bk", np.concatenate(self.mg), J, self.g)
        G[:, 0::2] += self.k * Q[:, 0::2]
        eps = self.MASS_STEP
        dM = []
        for k in range(self.n):
            e = np.zeros(self.n)
            e[k] = eps
            dM.append((self.mass(Q + e) - self.mass(Q - e)) / (2 * eps))
        dM = np.stack(dM, axis=-1)  # [b, i, j, k] = ∂_k M_ij
        # h_i = Σ_jk (∂_k M_ij − ½ ∂_i M_jk) q̇_j q̇_k
        h = np.einsum("bijk,bj,bk->bi", dM, QD, QD) - 0.5 * np.einsum(
            "bjki,bj,bk->bi", dM, QD, QD
        )
        rhs = TAU - h - G - self.damping * QD
        return np.linalg.solve(M, rhs[..., None])[..., 0]


# --- timing helpers ------------------------------------------------------------------------


def median_time(fn, number: int, repeat: int, best: bool = False):
    """Median over ``repeat`` runs of the time per call of ``number`` calls, s
    (and the fastest run, if ``best``)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t) / number)
    if best:
        return float(np.median(times)), float(np.min(times))
    return float(np.median(times))


def random_states(rng, N, B, theta=(-2.5, 2.5)):
    Q = np.empty((B, 2 * N))
    Q[:, 0::2] = rng.uniform(*theta, size=(B, N))
    Q[:, 1::2] = rng.uniform(-np.pi, np.pi, size=(B, N))
    QD = rng.normal(0.0, 0.5, size=(B, 2 * N))
    TAU = rng.normal(0.0, 1.0, size=(B, 2 * N))
    return Q, QD, TAU


_COLD_SCRIPT = textwrap.dedent(
    """
    import time
    t0 = time.perf_counter()
    import numpy as np
    import hrcr
    t1 = time.perf_counter()
    r = hrcr.ContinuumRobot.paper()
    q = np.array([1.0, 0.2, 0.5, -0.3])
    r.forward_dynamics(q, q, 0.0)
    t2 = time.perf_counter()
    r.mass_matrix(q); r.coriolis_matrix(q, q); r.gravity(q); r.section_tips(q)
    r.jacobian(q); r.jacobian_dot_qd(q, q); r.backbone(q)
    t3 = time.perf_counter()
    print(t1 - t0, t2 - t1, t3 - t2)
    """
)


def cold_compile() -> tuple[float, float, float]:
    """(import, build + first forward_dynamics, rest of the API) in a fresh process with an
    empty numba cache directory: compilation from scratch."""
    pkg_parent = str(Path(hrcr.__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        env["PYTHONPATH"] = pkg_parent + os.pathsep + env.get("PYTHONPATH", "")
        out = subprocess.run([sys.executable, "-c", _COLD_SCRIPT], env=env, check=True,
                             capture_output=True, text=True).stdout
    a, b, c = (float(v) for v in out.split())
    return a, b, c


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=10_000, help="batch size (default 10000)")
    ap.add_argument("--cold", action="store_true",
                    help="also time compilation from an empty numba cache (subprocess)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    rng = np.random.default_rng(2024)
    print(f"hrcr {hrcr.__version__}, numpy {np.__version__}, {os.cpu_count()} CPUs, "
          f"Python {sys.version.split()[0]}")

    # --- compile / cache load --------------------------------------------------------------
    robot = hrcr.ContinuumRobot.paper()
    q1 = np.array([1.0, 0.2, 0.5, -0.3])
    t = time.perf_counter()
    robot.forward_dynamics(q1, q1, 0.0)
    t_first = time.perf_counter() - t
    stats = batch_forward.stats
    hits, misses = sum(stats.cache_hits.values()), sum(stats.cache_misses.values())
    print("\n== numba")
    what = "cache load" if hits and not misses else "compiled, cache was stale or empty"
    print(f"import hrcr: {_T_IMPORT:.2f} s; build N=2 + first forward_dynamics: {t_first:.2f} s "
          f"({what}; cache hits {hits}, misses {misses}, {stats.cache_path})")
    if not args.cold:
        print("(compilation from an empty cache: run with --cold)")
    if args.cold and not misses:
        ci, cb, cr = cold_compile()
        print(f"cold start, empty cache (subprocess): import {ci:.2f} s, build N=2 + first "
              f"forward_dynamics {cb:.2f} s (compilation), first call of the "
              f"rest of the API {cr:.2f} s")

    # --- one call --------------------------------------------------------------------------
    base = NumpyBaseline(robot.params)
    Q, QD, TAU = random_states(rng, 2, args.batch)
    q, qd, tau = Q[0], QD[0], TAU[0]
    robot.forward_dynamics(Q[:2], QD[:2], TAU[:2])  # compile/load the writable signature too
    one_api, one_api_min = median_time(lambda: robot.forward_dynamics(q, qd, tau), 2000, 7, True)
    Q1, QD1, TAU1 = (np.ascontiguousarray(a[:1]) for a in (Q, QD, TAU))
    batch_forward(Q1, QD1, TAU1, robot.arrays)
    one_kernel, one_kernel_min = median_time(
        lambda: batch_forward(Q1, QD1, TAU1, robot.arrays), 5000, 7, True)
    one_base = median_time(lambda: base.forward_dynamics(q, qd, tau), 30, 5)

    # --- batch -----------------------------------------------------------------------------
    B = args.batch
    robot.forward_dynamics(Q, QD, TAU)
    batch_api, batch_api_min = median_time(lambda: robot.forward_dynamics(Q, QD, TAU), 1, 5, True)
    batch_api, batch_api_min = batch_api / B, batch_api_min / B
    t = time.perf_counter()
    A_base = base.forward_dynamics(Q, QD, TAU)
    batch_base = (time.perf_counter() - t) / B

    # --- agreement -------------------------------------------------------------------------
    A = robot.forward_dynamics(Q, QD, TAU)
    err = np.linalg.norm(A_base - A, axis=1) / np.linalg.norm(A, axis=1)
    bent = np.all(np.abs(Q[:, 0::2]) > 0.3, axis=1)
    Mb = base.mass(Q[:200])
    Mh = robot.mass_matrix(Q[:200])
    errM = np.max(np.linalg.norm(Mb - Mh, axis=(1, 2)) / np.linalg.norm(Mh, axis=(1, 2)))

    print("\n== forward_dynamics, paper robot (N = 2)")
    print(f"{'':34s}{'hrcr':>12s}{'numpy baseline':>16s}{'ratio':>9s}")
    print(f"{'one call, µs':34s}{one_api * 1e6:12.2f}{one_base * 1e6:16.1f}"
          f"{one_base / one_api:9.0f}x")
    print(f"{'  compiled kernel alone, µs':34s}{one_kernel * 1e6:12.2f}")
    print(f"{'  fastest repeat: call / kernel':34s}{one_api_min * 1e6:12.2f}"
          f"{one_kernel_min * 1e6:16.2f}")
    print(f"{f'batch of {B}, µs per config':34s}{batch_api * 1e6:12.2f}{batch_base * 1e6:16.1f}"
          f"{batch_base / batch_api:9.0f}x   ({numba.get_num_threads()} threads)")
    print(f"{'  fastest repeat, µs per config':34s}{batch_api_min * 1e6:12.2f}")
    print("(medians; on a loaded machine compare the fastest repeats: `uptime` load "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    print(f"baseline vs hrcr: M max rel. error {errM:.1e}; q̈ rel. error median "
          f"{np.median(err):.1e}, max {err[bent].max():.1e} for |θ_i| > 0.3 "
          f"({bent.sum()} configs), max {err.max():.1e} over all")
    ok = errM < 1e-8 and err[bent].max() < 1e-5
    print("agreement to 1e-5:", "OK" if ok else "FAILED")

    # --- build times and scaling in N ------------------------------------------------------
    print("\n== model build (warm cache) and cost per evaluation vs N")
    for N in (2, 10):
        t = time.perf_counter()
        r = hrcr.ContinuumRobot(paper(N))
        r.forward_dynamics(np.ones(2 * N), np.ones(2 * N), 0.0)
        print(f"build N={N} + first call: {(time.perf_counter() - t) * 1e3:.1f} ms")
    print(f"{'N':>3s}{'µs/config (batch 2000)':>25s}{'µs/call':>10s}{'/N³ vs N=1':>12s}")
    ref = None
    for N in range(1, 11):
        r = hrcr.ContinuumRobot(paper(N))
        Qn, QDn, TAUn = random_states(rng, N, 2000)
        r.forward_dynamics(Qn, QDn, TAUn)
        per = median_time(lambda r=r, a=(Qn, QDn, TAUn): r.forward_dynamics(*a), 1, 3) / 2000
        one = median_time(lambda r=r, a=(Qn[0], QDn[0], TAUn[0]): r.forward_dynamics(*a), 300, 3)
        ref = per if ref is None else ref
        print(f"{N:3d}{per * 1e6:25.2f}{one * 1e6:10.2f}{per / ref / N**3:12.3f}")
    coordinates_ratio(rng)
    print(f"\ntotal benchmark time {time.perf_counter() - t_start:.1f} s")
    return 0 if ok else 1


def coordinates_ratio(rng, B: int = 2000) -> dict[int, tuple[float, float]]:
    """Compiled forward dynamics per configuration, the same configurations in each model:
    angles with the paper's rotational terms (the reproduction model, exact-moment
    evaluator), angles with the exact rotational energy (the same physics as curvature,
    evaluated in κ(q) and transformed by the chain rule) and curvature coordinates with
    the exact energy (exact translational moments, rotational sums over the quadrature
    nodes and disks). Prints and returns (curvature / angles-paper, curvature /
    angles-exact) per N."""
    from dataclasses import replace

    print("\n== curvature coordinates + exact rotational energy vs angles")
    print(f"{'N':>3s}{'angles+paper':>14s}{'angles+exact':>14s}{'curvature+exact':>17s}"
          f"{'ratio k/paper':>15s}{'ratio k/exact':>15s}   (µs per config)")
    out = {}
    for N in (2, 5):
        exact = replace(paper(N), rotational_ke="exact")
        models = (("ap", hrcr.ContinuumRobot(paper(N)), False),
                  ("ae", hrcr.ContinuumRobot(exact), False),
                  ("k", hrcr.ContinuumRobot(exact, "curvature"), True))
        Q, QD, TAU = random_states(rng, N, B, theta=(-1.5, 1.5))
        K = np.ascontiguousarray(to_curvature(Q))
        t = {}
        for name, r, kappa in models:
            X = K if kappa else Q
            batch_forward(X, QD, TAU, r.arrays)
            t[name] = median_time(
                lambda r=r, X=X, D=QD, T=TAU: batch_forward(X, D, T, r.arrays), 1, 7, True)[1] / B
        out[N] = (t["k"] / t["ap"], t["k"] / t["ae"])
        print(f"{N:3d}{t['ap'] * 1e6:14.2f}{t['ae'] * 1e6:14.2f}{t['k'] * 1e6:17.2f}"
              f"{out[N][0]:15.2f}{out[N][1]:15.2f}")
    print("(single thread, fastest of 7 repeats. Issue 12 asks for curvature within 20 % of "
          "the angle model. Both have exact translational moments in closed form; the "
          "curvature model adds the exact rotational energy, summed over the backbone's "
          "quadrature nodes and the disks)")
    return out


if __name__ == "__main__":
    raise SystemExit(main())
