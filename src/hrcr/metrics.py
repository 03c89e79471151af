"""Step and tracking metrics.

Step metrics use python-control's :func:`control.step_info` on the simulated data (with
``yfinal`` = the reference), measured on the change from the initial value:
overshoot (%), rise time (10–90 %), settling time (2 % and 5 % bands), the steady-state
error |q_d − q| at the end (degrees) and the peak |τ| (N·m). A response that never
settles (or never rises) reports ``None``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["result_step_metrics", "step_metrics", "tracking_metrics"]


def _none_if_nan(x: float) -> float | None:
    x = float(x)
    return None if not math.isfinite(x) else x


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
    import control

    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    y0 = float(y[0])
    step = float(target) - y0
    out: dict[str, float | None] = {}
    if step == 0.0:
        out.update(overshoot_pct=None, rise_time_s=None, settling_time_2pct_s=None,
                   settling_time_5pct_s=None)
    else:
        infos = {}
        for band in (0.02, 0.05):
            try:
                infos[band] = control.step_info(
                    y - y0, T=t, yfinal=step, SettlingTimeThreshold=band,
                    RiseTimeLimits=(0.1, 0.9),
                )
            except IndexError:  # never reached 10 % or 90 % of the step
                infos[band] = {"Overshoot": np.nan, "RiseTime": np.nan, "SettlingTime": np.nan}
        out["overshoot_pct"] = _none_if_nan(infos[0.02]["Overshoot"])
        out["rise_time_s"] = _none_if_nan(infos[0.02]["RiseTime"])
        out["settling_time_2pct_s"] = _none_if_nan(infos[0.02]["SettlingTime"])
        out["settling_time_5pct_s"] = _none_if_nan(infos[0.05]["SettlingTime"])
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
