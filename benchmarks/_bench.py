"""Shared pieces of the benchmarks: timing, and the model-evaluation loops used as the
in-process baselines (each benchmark prints its figures as ratios against them)."""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

try:
    import hrcr  # noqa: F401
except ImportError:  # running from a clone without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hrcr._borrow import borrowed, keep_alive
from hrcr.dynamics.model import eval_fast_ws, forward_dynamics_ws, make_fast_workspace


def best(fn, repeat: int = 5) -> tuple[float, float]:
    """(fastest, median) wall time of ``repeat`` calls of ``fn``, s."""
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out), statistics.median(out)


@njit(cache=True)
def _model_work(n):
    """M (n, n), h, G, q̈ (n,) and the evaluator's work space."""
    return np.empty((n, n)), np.empty(n), np.empty(n), np.empty(n), make_fast_workspace(n)


@njit(cache=True)
def _eval_rows(Q, QD, A, M, h, G, ws, reps):
    acc = 0.0
    for k in range(Q.shape[0]):
        for _ in range(reps):
            acc += eval_fast_ws(Q[k], QD[k], A, M, h, G, ws)
    return acc


@njit(cache=True)
def eval_loop(Q, QD, A, reps=1):
    """``reps`` evaluations of M, h, G (``eval_fast_ws``) at each row of (Q, QD), every
    array borrowed as the closed loop borrows its arrays (:mod:`hrcr._borrow`: no atomic
    reference counting, which would cost this machine ~10-15 % of an evaluation)."""
    M, h, G, _, ws = _model_work(Q.shape[1])
    acc = _eval_rows(borrowed(Q), borrowed(QD), borrowed(A), borrowed(M), borrowed(h),
                     borrowed(G), borrowed(ws), reps)
    keep_alive(M, h, G, ws)
    return acc


@njit(cache=True)
def _fd_rows(Q, QD, TAU, A, M, h, G, qdd, ws, reps):
    acc = 0.0
    for k in range(Q.shape[0]):
        for _ in range(reps):
            forward_dynamics_ws(Q[k], QD[k], TAU[k], A, M, h, G, qdd, ws)
            acc += qdd[0]
    return acc


@njit(cache=True)
def fd_loop(Q, QD, TAU, A, reps=1):
    """``reps`` forward-dynamics solves (``forward_dynamics_ws``) at each row, every array
    borrowed (as :func:`eval_loop`)."""
    M, h, G, qdd, ws = _model_work(Q.shape[1])
    acc = _fd_rows(borrowed(Q), borrowed(QD), borrowed(TAU), borrowed(A), borrowed(M),
                   borrowed(h), borrowed(G), borrowed(qdd), borrowed(ws), reps)
    keep_alive(M, h, G, qdd, ws)
    return acc
