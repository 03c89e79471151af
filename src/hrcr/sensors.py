"""What the controller sees: measurement noise, a control rate, a delay.

:class:`Sensor` describes the measurement chain between the plant and the controller.
The default is ideal (the controller sees the true q, q̇ at every integrator stage, as in
the paper). Any other setting makes the controller digital: it is sampled at
``rate_hz`` (default: once per plant step), each sample measures

    q_m = q + σ_q·n,   q̇_m = q̇ + σ_q̇·n   (n standard normal, seeded),

the controller acts on the measurement taken ``delay_samples`` samples earlier (before
that many samples exist, on the first), its τ is held until the next sample (zero-order
hold) and its internal states advance by forward Euler over the sample period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["Sensor", "SensorArrays"]


@dataclass(frozen=True)
class Sensor:
    """Measurement model of the closed loop.

    Parameters
    ----------
    noise_q : float or (2N,) sequence, rad — standard deviation of the noise on q (0: none)
    noise_qd : float or (2N,) sequence, rad/s — standard deviation of the noise on q̇
    rate_hz : float, optional — control rate, Hz; the plant step must divide its period
    delay_samples : int — the controller sees measurements this many samples old (≥ 0)
    seed : int — seed of the noise (runs with equal seeds see equal noise)
    """

    noise_q: float | tuple[float, ...] = 0.0
    noise_qd: float | tuple[float, ...] = 0.0
    rate_hz: float | None = None
    delay_samples: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("noise_q", "noise_qd"):
            v = getattr(self, name)
            arr = np.asarray(v, dtype=np.float64) if _numbers(v) else None
            if arr is None or arr.ndim > 1 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ValueError(f"Sensor.{name} = {v!r} is invalid: allowed is a number or "
                                 "one number per coordinate, each in [0, inf)")
            object.__setattr__(self, name, float(arr) if arr.ndim == 0 else
                               tuple(float(x) for x in arr))
        r = self.rate_hz
        if r is not None and not (_numbers(r) and np.ndim(r) == 0 and math.isfinite(r)
                                  and r > 0):
            raise ValueError(f"Sensor.rate_hz = {r!r} is invalid: allowed range is (0, inf) Hz")
        d = self.delay_samples
        if not (isinstance(d, int | np.integer) and not isinstance(d, bool) and 0 <= d <= 10**6):
            raise ValueError(f"Sensor.delay_samples = {d!r} is invalid: allowed range is "
                             "integers 0..1000000")
        s = self.seed
        if not (isinstance(s, int | np.integer) and not isinstance(s, bool) and 0 <= s < 2**32):
            raise ValueError(f"Sensor.seed = {s!r} is invalid: allowed range is integers "
                             "0..2**32-1")

    @property
    def ideal(self) -> bool:
        """True when the controller sees the true state continuously."""
        return (self.rate_hz is None and self.delay_samples == 0
                and not np.any(self.noise_q) and not np.any(self.noise_qd))

    def sigmas(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(σ_q, σ_q̇) broadcast to (n,) each."""
        out = []
        for name in ("noise_q", "noise_qd"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.ndim == 0:
                arr = np.full(n, float(arr))
            if arr.shape != (n,):
                raise ValueError(f"Sensor.{name} has {arr.size} values: the robot has {n} "
                                 "coordinates")
            out.append(arr)
        return out[0], out[1]

    def period_steps(self, dt: float) -> int:
        """The control period as a whole number of plant steps of ``dt`` (s)."""
        if self.rate_hz is None:
            return 1
        k = round(1.0 / (self.rate_hz * dt))
        if k < 1 or abs(k * dt * self.rate_hz - 1.0) > 1e-9:
            raise ValueError(f"Sensor.rate_hz = {self.rate_hz:g} Hz is invalid with dt = "
                             f"{dt:g} s: the control period must be a whole number of plant "
                             "steps")
        return int(k)

    def pack(self, n: int, dt: float) -> SensorArrays:
        sq, sqd = self.sigmas(n)
        return SensorArrays(np.int64(0 if self.ideal else 1), np.int64(self.period_steps(dt)),
                            np.int64(self.delay_samples), np.int64(self.seed), sq, sqd)

    def describe(self) -> dict:
        return {"noise_q_rad": self.noise_q, "noise_qd_rad_s": self.noise_qd,
                "rate_hz": self.rate_hz, "delay_samples": self.delay_samples,
                "seed": self.seed}


def _numbers(v) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, int | float | np.floating | np.integer):
        return True
    return isinstance(v, list | tuple | np.ndarray) and all(
        isinstance(x, int | float | np.floating | np.integer) and not isinstance(x, bool)
        for x in np.ravel(np.asarray(v, dtype=object)))


class SensorArrays(NamedTuple):
    """A :class:`Sensor` for the compiled loop."""

    sampled: np.int64  # 0: ideal continuous controller, 1: sampled
    period: np.int64  # plant steps per control sample
    delay: np.int64  # samples
    seed: np.int64
    sigma_q: np.ndarray  # (n,) rad
    sigma_qd: np.ndarray  # (n,) rad/s
