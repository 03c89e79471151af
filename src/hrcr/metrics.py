"""Step and tracking metrics.

Step metrics are python-control's :func:`control.step_info` on the simulated data (with
``yfinal`` = the reference), measured on the change from the initial value:
overshoot (%), rise time (10–90 %), settling time (2 % and 5 % bands), the steady-state
error |q_d − q| at the end (degrees) and the peak |τ| (N·m). A response that never
settles (or never rises) reports ``None``.

:func:`step_info` computes python-control's three figures with the same operations on
the same samples (``tests/test_metrics.py`` holds them equal, bit for bit, on random and
on simulated responses): importing python-control takes about 1.2 s, a call of its
``step_info`` about 0.13 ms, and a sweep measures 8 of them per run.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["result_step_metrics", "step_info", "step_metrics", "tracking_metrics"]


def _none_if_nan(x: float) -> float | None:
    x = float(x)
    return None if not math.isfinite(x) else x


def step_info(t: np.ndarray, y: np.ndarray, yfinal: float, band: float = 0.02,
              rise_limits: tuple[float, float] = (0.1, 0.9)) -> tuple[float, float, float]:
    """Overshoot (%), rise time (s) and settling time (s) of a response, as
    :func:`control.step_info` defines them for time-series data.

    Parameters
    ----------
    t : (T,) s
    y : (T,) response (any unit), starting from 0
    yfinal : float — the final value (nonzero; same unit as y)
    band : float — settling band, a fraction of ``yfinal``
    rise_limits : (lo, hi) — fractions of ``yfinal`` between which the rise is timed

    Returns
    -------
    (overshoot_pct, rise_time_s, settling_time_s): the rise time is T[first sample at
    ≥ hi·yfinal] − T[first at ≥ lo·yfinal] (in the direction of ``yfinal``), the settling
    time the first sample after the last one with |y/yfinal − 1| ≥ band, the overshoot
    100·(|max(sgn·y)| − |yfinal|)/|yfinal| when positive, else 0. All three are NaN when
    the response never reaches a rise limit (python-control raises ``IndexError``
    there); the settling time alone is NaN when the last sample is outside the band.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    yf = np.float64(yfinal)
    if not (math.isfinite(yf) and yf != 0.0) or t.shape != y.shape or t.ndim != 1 or not len(t):
        raise ValueError(f"step_info needs a finite nonzero yfinal (got {float(yf)!r}) and "
                         f"t, y of one equal (T,) shape (got {t.shape}, {y.shape})")
    sgn = np.sign(yf)
    lo = sgn * (y - rise_limits[0] * yf) >= 0
    hi = sgn * (y - rise_limits[1] * yf) >= 0
    if not (lo.any() and hi.any()):
        return math.nan, math.nan, math.nan
    rise = float(t[int(np.argmax(hi))] - t[int(np.argmax(lo))])
    outside = np.abs(y / yf - 1) >= band
    settled = 0 if not outside.any() else len(y) - int(np.argmax(outside[::-1]))
    settling = float(t[settled]) if settled < len(t) else math.nan
    dy = np.abs((sgn * y).max()) - np.abs(yf)
    overshoot = float(np.abs(100.0 * dy / yf)) if dy > 0 else 0.0
    return overshoot, rise, settling


def step_metrics(
    t: np.ndarray,
    y: np.ndarray,
    target: float,
    *,
    tau: np.ndarray | None = None,
) -> dict[str, float | None]:
    """Metrics of one step response y(t) toward ``target`` (same unit as y, rad).

    Parameters
    ----------
    t : (T,) s
    y : (T,) response, rad
    target : float — the reference q_d, rad
    tau : (T,) N·m, optional — torque on this coordinate, for the peak torque

    Returns
    -------
    dict with ``overshoot_pct``, ``rise_time_s``, ``settling_time_2pct_s``,
    ``settling_time_5pct_s``, ``steady_state_error_deg``, ``peak_torque_Nm``.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    y0 = float(y[0])
    step = float(target) - y0
    out: dict[str, float | None] = {}
    if step == 0.0:
        out.update(overshoot_pct=None, rise_time_s=None, settling_time_2pct_s=None,
                   settling_time_5pct_s=None)
    else:
        os2, rise, s2 = step_info(t, y - y0, step, 0.02)
        _, _, s5 = step_info(t, y - y0, step, 0.05)
        out["overshoot_pct"] = _none_if_nan(os2)
        out["rise_time_s"] = _none_if_nan(rise)
        out["settling_time_2pct_s"] = _none_if_nan(s2)
        out["settling_time_5pct_s"] = _none_if_nan(s5)
    out["steady_state_error_deg"] = float(np.rad2deg(abs(float(target) - y[-1])))
    out["peak_torque_Nm"] = None if tau is None else float(np.max(np.abs(tau)))
    return out


def result_step_metrics(result) -> dict[str, dict[str, float | None]]:
    """:func:`step_metrics` for every coordinate of a step :class:`~hrcr.simulate.Result`."""
    out = {}
    for j, name in enumerate(result.coordinates):
        out[name] = step_metrics(result.t, result.q[:, j], result.q_ref[-1, j],
                                 tau=result.tau[:, j])
    return out


def tracking_metrics(
    t: np.ndarray, tip: np.ndarray, tip_ref: np.ndarray, *, after: float = 1.0
) -> dict[str, float]:
    """Task-space tracking error of the end tip, in millimetres.

    Parameters
    ----------
    t : (T,) s
    tip, tip_ref : (T, 3) m — actual and desired tip positions
    after : float — start (s) of the window for the ``*_after_1s`` figures

    Returns
    -------
    dict with ``rms_error_mm``, ``max_error_mm``, ``final_error_mm``,
    ``rms_error_after_1s_mm``, ``max_error_after_1s_mm``.
    """
    err = 1e3 * np.linalg.norm(np.asarray(tip) - np.asarray(tip_ref), axis=-1)
    late = err[np.asarray(t) >= after]
    if late.size == 0:
        late = err[-1:]
    return {
        "rms_error_mm": float(np.sqrt(np.mean(err**2))),
        "max_error_mm": float(np.max(err)),
        "final_error_mm": float(err[-1]),
        "rms_error_after_1s_mm": float(np.sqrt(np.mean(late**2))),
        "max_error_after_1s_mm": float(np.max(late)),
    }
