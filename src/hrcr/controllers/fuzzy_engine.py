"""Mamdani fuzzy-logic controller core (paper section 5.2, Table 1).

The controller maps, per coordinate and independently, the tracking error
``e = q_d - q`` [rad] and its rate ``edot = qd_d - qd`` [rad/s] to an
acceleration command ``qdd_f`` [rad/s^2]::

    x = clip(k_e * e, -1, 1)          # normalised error
    v = clip(k_edot * edot, -1, 1)    # normalised error rate
    qdd_f = k_u * centroid(aggregate(x, v))

Inference is Mamdani: ``min`` for AND, clipping (``min``) implication, ``max``
aggregation and centroid defuzzification over the normalised output universe
[-1, 1].  The 25 rules are :data:`RULES` (Table 1 of the paper).

Membership functions (Fig. 6 of the paper is lost) are triangular partitions
of unity defined by five strictly increasing *peaks* per variable, see
:class:`FuzzySets`.  The end sets are shoulders (membership 1 from the universe
edge to the first/last peak).

The kernel :func:`flc_eval` computes the centroid *exactly*: the aggregated
output membership is piecewise linear, so all its breakpoints (set vertices,
clip points and intersections between pieces of different sets) are collected
and ``y * mu(y)`` and ``mu(y)`` are integrated in closed form on every linear
piece.  There is no discretised universe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np

from .._jit import njit

__all__ = [
    "EDOT_TERMS",
    "E_TERMS",
    "RULES",
    "U_TERMS",
    "FuzzySets",
    "flc_eval",
    "flc_eval_many",
    "flc_eval_ws",
    "flc_output",
    "membership",
    "peaks_to_trapezoids",
    "skfuzzy_reference",
]

#: Linguistic terms of the error input ``e`` (columns of Table 1).
E_TERMS: tuple[str, ...] = ("NB", "NM", "Z", "PM", "PB")
#: Linguistic terms of the error-rate input ``edot`` (rows of Table 1).
EDOT_TERMS: tuple[str, ...] = ("DB", "DM", "M", "IM", "IB")
#: Linguistic terms of the output acceleration, large negative ... large positive.
U_TERMS: tuple[str, ...] = ("L", "SL", "M", "SH", "H")

_L, _SL, _M, _SH, _H = range(5)

#: Rule base (Table 1): ``RULES[i, j]`` is the index into :data:`U_TERMS` of the
#: consequent of the rule "edot is EDOT_TERMS[i] AND e is E_TERMS[j]".
RULES: np.ndarray = np.array(
    [
        #  NB   NM   Z    PM   PB
        [_L, _L, _L, _M, _M],  # DB
        [_L, _SL, _SL, _SH, _SH],  # DM
        [_SL, _SL, _M, _SH, _SH],  # M
        [_SL, _SL, _SH, _SH, _H],  # IM
        [_M, _M, _H, _H, _H],  # IB
    ],
    dtype=np.int64,
)
RULES.setflags(write=False)

_N_TERMS = 5


def peaks_to_trapezoids(peaks: np.ndarray) -> np.ndarray:
    """Build the trapezoids of a triangular partition of unity on [-1, 1].

    Parameters
    ----------
    peaks : array_like, shape (5,)
        Strictly increasing peak positions in [-1, 1] (normalised units).

    Returns
    -------
    numpy.ndarray, shape (5, 4)
        Rows ``[a, b, c, d]`` (membership 0 outside ``[a, d]``, rising on
        ``[a, b]``, 1 on ``[b, c]``, falling on ``[c, d]``).  Interior sets are
        triangles ``[p[i-1], p[i], p[i], p[i+1]]``; the first set is the left
        shoulder ``[-1, -1, p[0], p[1]]`` and the last the right shoulder
        ``[p[3], p[4], 1, 1]``.
    """
    p = np.asarray(peaks, dtype=np.float64)
    n = p.size
    out = np.empty((n, 4), dtype=np.float64)
    for i in range(n):
        if i == 0:
            out[i] = (-1.0, -1.0, p[0], p[1])
        elif i == n - 1:
            out[i] = (p[n - 2], p[n - 1], 1.0, 1.0)
        else:
            out[i] = (p[i - 1], p[i], p[i], p[i + 1])
    return out


def _check_peaks(name: str, value: object) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be 5 strictly increasing finite values in [-1, 1]; got {value!r}"
        ) from None
    if (
        arr.shape != (_N_TERMS,)
        or not np.all(np.isfinite(arr))
        or np.any(arr < -1.0)
        or np.any(arr > 1.0)
        or np.any(np.diff(arr) <= 0.0)
    ):
        raise ValueError(
            f"{name} must be 5 strictly increasing finite values in [-1, 1]; got {value!r}"
        )
    return tuple(float(v) for v in arr)


def _check_gain(name: str, value: object, unit: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number > 0 [{unit}]; got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a finite number > 0 [{unit}]; got {value!r}")
    return v


@dataclass(frozen=True)
class FuzzySets:
    """Membership functions and scaling gains of the fuzzy controller.

    All three linguistic variables live on the normalised universe [-1, 1].
    Each is a triangular partition of unity given by five peaks (see
    :func:`peaks_to_trapezoids`); the end sets are shoulders.

    Parameters
    ----------
    e_peaks : tuple of float, length 5
        Peaks of the error terms NB, NM, Z, PM, PB (normalised, strictly
        increasing, in [-1, 1]).
    edot_peaks : tuple of float, length 5
        Peaks of the error-rate terms DB, DM, M, IM, IB (normalised, strictly
        increasing, in [-1, 1]).
    u_peaks : tuple of float, length 5
        Peaks of the output terms L, SL, M, SH, H (normalised, strictly
        increasing, in [-1, 1]).
    k_e : float
        Error scaling gain [1/rad], > 0: normalised error ``clip(k_e * e, -1, 1)``.
    k_edot : float
        Error-rate scaling gain [s/rad], > 0: normalised rate
        ``clip(k_edot * edot, -1, 1)``.
    k_u : float
        Output scaling gain [rad/s^2], > 0: ``qdd_f = k_u * centroid``.

    Raises
    ------
    ValueError
        If a field is out of its allowed range; the message names the field,
        the value and the range.

    Notes
    -----
    The output is exactly zero at ``e = edot = 0`` and the controller is
    exactly odd, ``FLC(-e, -edot) == -FLC(e, edot)``, whenever the three peak
    sets are symmetric about 0 with the middle peak at 0 (Table 1 is
    point-symmetric).
    """

    e_peaks: tuple[float, ...]
    edot_peaks: tuple[float, ...]
    u_peaks: tuple[float, ...]
    k_e: float
    k_edot: float
    k_u: float

    def __post_init__(self) -> None:
        for name in ("e_peaks", "edot_peaks", "u_peaks"):
            object.__setattr__(self, name, _check_peaks(name, getattr(self, name)))
        for name, unit in (("k_e", "1/rad"), ("k_edot", "s/rad"), ("k_u", "rad/s^2")):
            object.__setattr__(self, name, _check_gain(name, getattr(self, name), unit))

    @classmethod
    def symmetric(
        cls, a_e: float, a_edot: float, a_u: float, k_e: float, k_edot: float, k_u: float
    ) -> FuzzySets:
        """Symmetric sets with peaks ``(-1, -a, 0, a, 1)`` per variable.

        Parameters
        ----------
        a_e, a_edot, a_u : float
            Position of the medium peaks (NM/PM, DM/IM, SL/SH) in (0, 1),
            normalised units.
        k_e : float
            Error gain [1/rad].
        k_edot : float
            Error-rate gain [s/rad].
        k_u : float
            Output gain [rad/s^2].

        Returns
        -------
        FuzzySets
        """
        return cls(
            e_peaks=(-1.0, -a_e, 0.0, a_e, 1.0),
            edot_peaks=(-1.0, -a_edot, 0.0, a_edot, 1.0),
            u_peaks=(-1.0, -a_u, 0.0, a_u, 1.0),
            k_e=k_e,
            k_edot=k_edot,
            k_u=k_u,
        )

    @classmethod
    def paper_tuned(cls) -> FuzzySets:
        """Sets tuned to Table 4's FLC row (0 % overshoot, 1.02 s rise, 1.56 s settling).

        Returns
        -------
        FuzzySets
        """
        # Output of hrcr.controllers.fuzzy_tuning.tune() with its defaults (seed 0;
        # peaks rounded to a 1e-3 grid, gains to 4 significant digits; ~1 min).
        # On e'' = -FLC(e, e') for the theta1 step (0.001 deg -> 80 deg, RK4 1 ms,
        # control.step_info) it gives 0 % overshoot, 1.020 s rise (10-90 %),
        # 1.558 s settling (2 % band; 1.358 s in the 5 % band); Table 4: 0 %,
        # 1.02 s, 1.56 s.  The four study steps end within 1.2e-5 deg at 10 s.
        # Linearisation at the origin: qdd_f ~ 8.795 e + 7.161 edot.
        return cls(
            e_peaks=(-0.964, -0.804, 0.0, 0.804, 0.964),
            edot_peaks=(-0.995, -0.529, 0.0, 0.529, 0.995),
            u_peaks=(-0.939, -0.682, 0.0, 0.682, 0.939),
            k_e=1.6,
            k_edot=0.8571,
            k_u=14.47,
        )

    @cached_property
    def e_mf(self) -> np.ndarray:
        """Trapezoids ``[a, b, c, d]`` of the error terms, shape (5, 4), normalised."""
        return _readonly(peaks_to_trapezoids(np.asarray(self.e_peaks)))

    @cached_property
    def edot_mf(self) -> np.ndarray:
        """Trapezoids ``[a, b, c, d]`` of the error-rate terms, shape (5, 4), normalised."""
        return _readonly(peaks_to_trapezoids(np.asarray(self.edot_peaks)))

    @cached_property
    def u_mf(self) -> np.ndarray:
        """Trapezoids ``[a, b, c, d]`` of the output terms, shape (5, 4), normalised."""
        return _readonly(peaks_to_trapezoids(np.asarray(self.u_peaks)))

    def kernel_args(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float, float]:
        """Arguments following ``(e, edot)`` of :func:`flc_eval` / :func:`flc_eval_many`.

        Returns
        -------
        tuple
            ``(e_mf, edot_mf, u_mf, RULES, k_e, k_edot, k_u)``.
        """
        return (self.e_mf, self.edot_mf, self.u_mf, RULES, self.k_e, self.k_edot, self.k_u)

    @property
    def is_symmetric(self) -> bool:
        """Whether all three peak sets are exactly symmetric about 0."""
        return all(
            tuple(-p for p in reversed(pk)) == pk
            for pk in (self.e_peaks, self.edot_peaks, self.u_peaks)
        )


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------- kernel


@njit(cache=True, inline="always")
def _trap(x: float, a: float, b: float, c: float, d: float) -> float:
    """Trapezoidal membership of ``x`` for breakpoints ``a <= b <= c <= d``."""
    if x < a or x > d:
        return 0.0
    if x < b:
        return (x - a) / (b - a)
    if x <= c:
        return 1.0
    return (d - x) / (d - c)


@njit(cache=True, inline="always")
def _aggregate(
    y: float, u_mf: np.ndarray, lam: np.ndarray, active: np.ndarray, n_active: int
) -> float:
    """Aggregated (max of clipped) output membership at ``y``."""
    m = 0.0
    for q in range(n_active):
        k = active[q]
        mu = _trap(y, u_mf[k, 0], u_mf[k, 1], u_mf[k, 2], u_mf[k, 3])
        h = lam[k]
        if mu > h:
            mu = h
        if mu > m:
            m = mu
    return m


@njit(cache=True)
def flc_eval_ws(
    e: float,
    edot: float,
    e_mf: np.ndarray,
    edot_mf: np.ndarray,
    u_mf: np.ndarray,
    rules: np.ndarray,
    k_e: float,
    k_edot: float,
    k_u: float,
    fws: np.ndarray,
    iws: np.ndarray,
) -> float:
    """:func:`flc_eval` (same arguments, same result) with work arrays, for the hot path.

    ``fws`` (≥ 235 floats) and ``iws`` (≥ 26 ints) are scratch; on return ``iws[20]``
    holds the regime, an integer constant on each smooth piece of the output (it records
    the choice of every min and max of the inference).
    """
    x = k_e * e
    v = k_edot * edot
    if x != x or v != v:
        iws[20] = 0
        return np.nan
    x = min(max(x, -1.0), 1.0)
    v = min(max(v, -1.0), 1.0)

    for j in range(5):
        fws[0 + j] = _trap(x, e_mf[j, 0], e_mf[j, 1], e_mf[j, 2], e_mf[j, 3])
        fws[5 + j] = _trap(v, edot_mf[j, 0], edot_mf[j, 1], edot_mf[j, 2], edot_mf[j, 3])

    # Rule firing (min) and per-term clip level (max over rules). The regime (iws[20])
    # records every choice a min or max makes, and so identifies the smooth piece.
    for k in range(5):
        fws[10 + k] = 0.0
    regime = 0
    for k in range(5):
        iws[21 + k] = -1
    for i in range(5):
        wi = fws[5 + i]
        if wi <= 0.0:
            continue
        for j in range(5):
            w = fws[0 + j]
            if w <= 0.0:
                continue
            bit = 0
            if wi < w:
                w = wi
                bit = 1
            regime = regime * 53 + (5 * i + j) * 2 + bit
            k = rules[i, j]
            if w > fws[10 + k]:
                fws[10 + k] = w
                iws[21 + k] = 5 * i + j
    for k in range(5):
        regime = regime * 29 + iws[21 + k] + 1
    iws[20] = regime

    n_active = 0
    for k in range(5):
        if fws[10 + k] > 0.0:
            iws[n_active] = k
            n_active += 1
    if n_active == 0:
        return 0.0

    # Linear pieces of every clipped active set: mu = s*y + t on [lo, hi].
    n_pts = 0
    fws[75 + 0] = -1.0
    fws[75 + 1] = 0.0
    fws[75 + 2] = 1.0
    n_pts = 3
    n_pc = 0
    for q in range(n_active):
        k = iws[q]
        a = u_mf[k, 0]
        b = u_mf[k, 1]
        c = u_mf[k, 2]
        d = u_mf[k, 3]
        h = fws[10 + k]
        ya = a + h * (b - a)  # clip point on the rising edge
        yd = d - h * (d - c)  # clip point on the falling edge
        fws[75 + n_pts] = a
        fws[75 + n_pts + 1] = ya
        fws[75 + n_pts + 2] = yd
        fws[75 + n_pts + 3] = d
        n_pts += 4
        if b > a:
            fws[15 + n_pc] = 1.0 / (b - a)
            fws[30 + n_pc] = -a / (b - a)
            fws[45 + n_pc] = a
            fws[60 + n_pc] = ya
            iws[5 + n_pc] = k
            n_pc += 1
        fws[15 + n_pc] = 0.0
        fws[30 + n_pc] = h
        fws[45 + n_pc] = ya
        fws[60 + n_pc] = yd
        iws[5 + n_pc] = k
        n_pc += 1
        if d > c:
            fws[15 + n_pc] = -1.0 / (d - c)
            fws[30 + n_pc] = d / (d - c)
            fws[45 + n_pc] = yd
            fws[60 + n_pc] = d
            iws[5 + n_pc] = k
            n_pc += 1

    # Intersections between pieces of different sets (kinks of the max).
    for p1 in range(n_pc):
        for p2 in range(p1 + 1, n_pc):
            if iws[5 + p1] == iws[5 + p2]:
                continue
            ds = fws[15 + p1] - fws[15 + p2]
            if ds == 0.0:
                continue
            yi = (fws[30 + p2] - fws[30 + p1]) / ds
            lo = max(fws[45 + p1], fws[45 + p2])
            hi = min(fws[60 + p1], fws[60 + p2])
            if lo < yi < hi:
                fws[75 + n_pts] = yi
                n_pts += 1

    # Clip to the universe and insertion-sort.
    for i in range(n_pts):
        y = min(max(fws[75 + i], -1.0), 1.0)
        jj = i - 1
        while jj >= 0 and fws[75 + jj] > y:
            fws[75 + jj + 1] = fws[75 + jj]
            jj -= 1
        fws[75 + jj + 1] = y

    lam_v = fws[10:15]
    act_v = iws[0:5]
    # Exact integration, accumulated outward from y = 0 on each side so that a
    # mirrored input gives a bitwise mirrored sum (exact oddness, exact 0 at 0).
    iz = 0
    while fws[75 + iz] < 0.0:
        iz += 1
    area = 0.0
    mom_pos = 0.0
    mom_neg = 0.0
    y1 = fws[75 + iz]
    m1 = _aggregate(y1, u_mf, lam_v, act_v, n_active)
    for i in range(iz + 1, n_pts):
        y0 = y1
        m0 = m1
        y1 = fws[75 + i]
        if y1 <= y0:
            continue
        m1 = _aggregate(y1, u_mf, lam_v, act_v, n_active)
        w = y1 - y0
        area += 0.5 * w * (m0 + m1)
        mom_pos += w * (m0 * (2.0 * y0 + y1) + m1 * (y0 + 2.0 * y1))
    area_neg = 0.0
    y0 = fws[75 + iz]
    m0 = _aggregate(y0, u_mf, lam_v, act_v, n_active)
    for i in range(iz - 1, -1, -1):
        y1 = y0
        m1 = m0
        y0 = fws[75 + i]
        if y0 >= y1:
            continue
        m0 = _aggregate(y0, u_mf, lam_v, act_v, n_active)
        w = y1 - y0
        area_neg += 0.5 * w * (m0 + m1)
        mom_neg += w * (m0 * (2.0 * y0 + y1) + m1 * (y0 + 2.0 * y1))
    area += area_neg
    if area <= 0.0:
        return 0.0
    return k_u * ((mom_pos + mom_neg) / 6.0) / area


@njit(cache=True)
def flc_eval(
    e: float,
    edot: float,
    e_mf: np.ndarray,
    edot_mf: np.ndarray,
    u_mf: np.ndarray,
    rules: np.ndarray,
    k_e: float,
    k_edot: float,
    k_u: float,
) -> float:
    """Evaluate the Mamdani FLC for one coordinate (exact centroid).

    Parameters
    ----------
    e : float
        Error ``q_d - q`` [rad].
    edot : float
        Error rate ``qd_d - qd`` [rad/s].
    e_mf, edot_mf, u_mf : numpy.ndarray, shape (5, 4)
        Trapezoids ``[a, b, c, d]`` of the error, error-rate and output terms on
        the normalised universe [-1, 1]; ``a < b`` unless ``a == b == -1`` and
        ``c < d`` unless ``c == d == 1`` (memberships continuous inside (-1, 1));
        the input sets must cover [-1, 1].
    rules : numpy.ndarray of int, shape (5, 5)
        ``rules[i, j]`` = output term of "edot is term i AND e is term j".
    k_e : float
        Error gain [1/rad].
    k_edot : float
        Error-rate gain [s/rad].
    k_u : float
        Output gain [rad/s^2].

    Returns
    -------
    float
        Acceleration command ``qdd_f`` [rad/s^2]; NaN if an input is NaN.
    """
    return flc_eval_ws(e, edot, e_mf, edot_mf, u_mf, rules, k_e, k_edot, k_u,
                       np.empty(235), np.empty(26, dtype=np.int64))


@njit(cache=True)
def flc_eval_many(
    e: np.ndarray,
    edot: np.ndarray,
    e_mf: np.ndarray,
    edot_mf: np.ndarray,
    u_mf: np.ndarray,
    rules: np.ndarray,
    k_e: float,
    k_edot: float,
    k_u: float,
) -> np.ndarray:
    """Evaluate :func:`flc_eval` element-wise over two 1-D arrays of equal length.

    Parameters
    ----------
    e : numpy.ndarray, shape (n,)
        Errors [rad].
    edot : numpy.ndarray, shape (n,)
        Error rates [rad/s].
    e_mf, edot_mf, u_mf, rules, k_e, k_edot, k_u
        As in :func:`flc_eval`.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Acceleration commands [rad/s^2].
    """
    n = e.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = flc_eval(e[i], edot[i], e_mf, edot_mf, u_mf, rules, k_e, k_edot, k_u)
    return out


def flc_output(
    e: np.ndarray | float, edot: np.ndarray | float, sets: FuzzySets | None = None
) -> np.ndarray:
    """Vectorised FLC over arrays of any (broadcastable) shape.

    Parameters
    ----------
    e : array_like
        Errors ``q_d - q`` [rad].
    edot : array_like
        Error rates ``qd_d - qd`` [rad/s].
    sets : FuzzySets, optional
        Membership functions and gains; :meth:`FuzzySets.paper_tuned` if None.

    Returns
    -------
    numpy.ndarray
        Acceleration commands [rad/s^2] with the broadcast shape of the inputs.
    """
    if sets is None:
        sets = FuzzySets.paper_tuned()
    eb, vb = np.broadcast_arrays(
        np.asarray(e, dtype=np.float64), np.asarray(edot, dtype=np.float64)
    )
    flat = flc_eval_many(
        np.ascontiguousarray(eb).ravel(), np.ascontiguousarray(vb).ravel(), *sets.kernel_args()
    )
    return flat.reshape(eb.shape)


def membership(
    x: np.ndarray | float,
    which: Literal["e", "edot", "u"],
    sets: FuzzySets | None = None,
    normalised: bool = True,
) -> np.ndarray:
    """Sample the five membership functions of one variable (for plotting).

    Parameters
    ----------
    x : array_like
        Points at which to sample.  Normalised units if ``normalised`` is True;
        otherwise physical units (e [rad], edot [rad/s], u [rad/s^2]), scaled
        by the corresponding gain (and clipped to [-1, 1] for the inputs, as
        the controller does).
    which : {"e", "edot", "u"}
        The variable.
    sets : FuzzySets, optional
        :meth:`FuzzySets.paper_tuned` if None.
    normalised : bool, default True
        Interpretation of ``x``.

    Returns
    -------
    numpy.ndarray, shape (5,) + x.shape
        Memberships in [0, 1], terms in the order of :data:`E_TERMS`,
        :data:`EDOT_TERMS` or :data:`U_TERMS`.

    Raises
    ------
    ValueError
        If ``which`` is not one of "e", "edot", "u".
    """
    if sets is None:
        sets = FuzzySets.paper_tuned()
    if which == "e":
        mf, gain = sets.e_mf, sets.k_e
    elif which == "edot":
        mf, gain = sets.edot_mf, sets.k_edot
    elif which == "u":
        mf, gain = sets.u_mf, 1.0 / sets.k_u
    else:
        raise ValueError(f"which must be one of 'e', 'edot', 'u'; got {which!r}")
    xs = np.asarray(x, dtype=np.float64)
    if not normalised:
        xs = xs * gain
        if which != "u":
            xs = np.clip(xs, -1.0, 1.0)
    out = np.zeros((mf.shape[0], *xs.shape))
    for k, (a, b, c, d) in enumerate(mf):
        rise = np.ones_like(xs) if b == a else (xs - a) / (b - a)
        fall = np.ones_like(xs) if d == c else (d - xs) / (d - c)
        mu = np.clip(np.minimum(rise, fall), 0.0, 1.0)
        mu = np.where((xs < a) | (xs > d), 0.0, mu)
        out[k] = mu
    return out


def skfuzzy_reference(sets: FuzzySets | None = None, dx: float = 1e-3):
    """The same controller built with scikit-fuzzy, as an independent reference.

    Returns a ``skfuzzy.control.ControlSystemSimulation`` with inputs ``e`` (rad) and
    ``edot`` (rad/s) and output ``u`` (rad/s²), on universes of normalised step ``dx``.
    Used by the tests and the benchmark; needs the ``test`` extra (scikit-fuzzy, networkx).
    """
    import skfuzzy
    from skfuzzy import control as ctrl

    if sets is None:
        sets = FuzzySets.paper_tuned()
    grid = np.linspace(-1.0, 1.0, round(2.0 / dx) + 1)
    e_var = ctrl.Antecedent(grid / sets.k_e, "e")
    v_var = ctrl.Antecedent(grid / sets.k_edot, "edot")
    u_var = ctrl.Consequent(grid * sets.k_u, "u", defuzzify_method="centroid")
    for var, terms, mf, scale in (
        (e_var, E_TERMS, sets.e_mf, 1.0 / sets.k_e),
        (v_var, EDOT_TERMS, sets.edot_mf, 1.0 / sets.k_edot),
        (u_var, U_TERMS, sets.u_mf, sets.k_u),
    ):
        for name, abcd in zip(terms, mf, strict=True):
            var[name] = skfuzzy.trapmf(var.universe, abcd * scale)
    rules = [
        ctrl.Rule(v_var[EDOT_TERMS[i]] & e_var[E_TERMS[j]], u_var[U_TERMS[RULES[i, j]]])
        for i in range(5)
        for j in range(5)
    ]
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), clip_to_bounds=True, cache=False)

