"""References for the controllers, in configuration space (q_d, q̇_d, q̈_d).

:class:`Reference` is the interface the simulator uses: ``evaluate(t)`` returns the
desired configuration, velocity and acceleration at the times ``t``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .errors import show
from .kinematics import coordinates_code, tip_ik_path

__all__ = [
    "CirclePath",
    "ConicalHelixPath",
    "JointTrajectory",
    "Reference",
    "SinePath",
    "StepReference",
    "TaskPath",
    "WaypointPath",
    "joint_trajectory",
    "path_from_scenario",
    "task_reference",
]


class Reference(ABC):
    """A configuration-space reference q_d(t) with its exact derivatives."""

    #: number of coordinates
    n_q: int
    #: True when q_d, q̇_d, q̈_d do not depend on t (the simulator then keeps one row of
    #: them instead of one per step)
    constant: bool = False

    @abstractmethod
    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at times t (s): three (T, 2N) arrays (rad, rad/s, rad/s²)."""

    def describe(self) -> dict:
        """JSON-friendly description."""
        return {"reference": type(self).__name__}


class StepReference(Reference):
    """A constant target q_d (a step at t = 0), with zero velocity and acceleration.

    Parameters
    ----------
    target : (2N,) array, rad
    """

    def __init__(self, target: np.ndarray) -> None:
        tgt = np.asarray(target, dtype=np.float64)
        if tgt.ndim != 1 or tgt.shape[0] % 2 or not np.all(np.isfinite(tgt)):
            raise ValueError(
                f"target = {np.asarray(target).tolist()} is invalid: allowed is (2N,) finite rad"
            )
        self.target = tgt
        self.n_q = tgt.shape[0]

    @property
    def constant(self) -> bool:  # a subclass with its own evaluate may depend on t
        return type(self).evaluate is StepReference.evaluate

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = np.asarray(t, dtype=np.float64).reshape(-1).shape[0]
        q = np.broadcast_to(self.target, (T, self.n_q)).copy()
        z = np.zeros((T, self.n_q))
        return q, z, z.copy()

    def describe(self) -> dict:
        return {"reference": "step", "target_rad": self.target.tolist()}


# --- task-space paths --------------------------------------------------------------


class TaskPath(ABC):
    """A task-space path p(t) of the end tip with analytic derivatives (frame 0, m)."""

    duration: float

    @abstractmethod
    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (m), velocity (m/s) and acceleration (m/s²) at times t: (T, 3) each."""

    def describe(self) -> dict:
        """JSON-friendly description."""
        return {"path": type(self).__name__, "duration_s": self.duration}


def _check(name: str, value: float, lo: float = 0.0, strict: bool = True) -> float:
    v = float(value)
    ok = np.isfinite(v) and (v > lo if strict else v >= lo)
    if not ok:
        raise ValueError(
            f"{name} = {show(value)} is invalid: allowed range is "
            f"{'(' if strict else '['}{lo}, inf)"
        )
    return v


def _vec3(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(
            f"{name} = {np.asarray(value).tolist()} is invalid: allowed is 3 values (m)"
        )
    return v


class CirclePath(TaskPath):
    """A circle in the x–z plane traversed once at constant speed (paper §7.2: 50 mm, 6 s).

    p(t) = c + r·[cos(ψ), 0, sin(ψ)], ψ = ψ0 + 2πt/T.

    Parameters
    ----------
    center : (3,) m
    diameter : float, m
    duration : float, s — one revolution
    start_angle : float, rad — ψ0 (0: the point of largest x)
    """

    def __init__(self, center, diameter: float, duration: float, start_angle: float = 0.0):
        self.center = _vec3("center", center)
        self.radius = 0.5 * _check("diameter", diameter)
        self.duration = _check("duration", duration)
        self.start_angle = float(start_angle)

    def evaluate(self, t):
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        w = 2 * np.pi / self.duration
        psi = self.start_angle + w * t
        c, s, z = np.cos(psi), np.sin(psi), np.zeros_like(t)
        r = self.radius
        p = self.center + r * np.stack([c, z, s], -1)
        v = r * w * np.stack([-s, z, c], -1)
        a = -r * w * w * np.stack([c, z, s], -1)
        return p, v, a

    def describe(self):
        return {"path": "circle", "center_m": self.center.tolist(), "diameter_m": 2 * self.radius,
                "duration_s": self.duration}


class SinePath(TaskPath):
    """A sinusoid of ``n_waves`` full waves, inclined in the x–z plane (eq. 39–40).

    In its own axes X (along the path) and Y (across), X(t) = −L/2 + L·t/T and
    Y = A·sin(2π n X/L); rotated by the incline angle β in the x–z plane,
    [x, z] = [cos β·X − sin β·Y, sin β·X + cos β·Y] + centre (the paper writes eq. 39–40
    in x–y; the path lies in x–z).

    Parameters
    ----------
    center : (3,) m — the middle of the path
    length : float, m — L, the extent along the inclined axis
    amplitude : float, m — A
    n_waves : int — n (paper: 2)
    incline : float, rad — β (paper: 45°)
    duration : float, s — T
    """

    def __init__(self, center, length, amplitude, n_waves, incline, duration):
        self.center = _vec3("center", center)
        self.length = _check("length", length)
        self.amplitude = _check("amplitude", amplitude, strict=False)
        if not isinstance(n_waves, int | np.integer) or n_waves < 1:
            raise ValueError(
                f"n_waves = {show(n_waves)} is invalid: allowed range is integers >= 1"
            )
        self.n_waves = int(n_waves)
        self.incline = float(incline)
        self.duration = _check("duration", duration)

    def evaluate(self, t):
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        L, A, T = self.length, self.amplitude, self.duration
        k = 2 * np.pi * self.n_waves / L
        X = -L / 2 + L * t / T
        Xd = np.full_like(t, L / T)
        Y = A * np.sin(k * X)
        Yd = A * k * np.cos(k * X) * Xd
        Ydd = -A * k * k * np.sin(k * X) * Xd**2
        cb, sb = np.cos(self.incline), np.sin(self.incline)
        z0 = np.zeros_like(t)

        def rot(X_, Y_):
            return np.stack([cb * X_ - sb * Y_, z0, sb * X_ + cb * Y_], -1)

        return self.center + rot(X, Y), rot(Xd, Yd), rot(z0, Ydd)

    def describe(self):
        return {"path": "sine", "center_m": self.center.tolist(), "length_m": self.length,
                "amplitude_m": self.amplitude, "n_waves": self.n_waves,
                "incline_deg": float(np.rad2deg(self.incline)), "duration_s": self.duration}


class ConicalHelixPath(TaskPath):
    """A conical helix about a vertical axis through ``center`` (paper §7.2, 12 s).

    p(t) = c + [r(t)cos ψ, r(t)sin ψ, h·t/T], r(t) = r0 + (r1 − r0)t/T, ψ = 2π·turns·t/T.
    """

    def __init__(self, center, radius_start, radius_end, height, turns, duration):
        self.center = _vec3("center", center)
        self.r0 = _check("radius_start", radius_start, strict=False)
        self.r1 = _check("radius_end", radius_end, strict=False)
        self.height = float(height)
        self.turns = _check("turns", turns)
        self.duration = _check("duration", duration)

    def evaluate(self, t):
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        T = self.duration
        w = 2 * np.pi * self.turns / T
        psi = w * t
        r = self.r0 + (self.r1 - self.r0) * t / T
        rd = (self.r1 - self.r0) / T
        c, s = np.cos(psi), np.sin(psi)
        p = self.center + np.stack([r * c, r * s, self.height * t / T], -1)
        v = np.stack([rd * c - r * w * s, rd * s + r * w * c, np.full_like(t, self.height / T)], -1)
        a = np.stack([-2 * rd * w * s - r * w * w * c, 2 * rd * w * c - r * w * w * s,
                      np.zeros_like(t)], -1)
        return p, v, a

    def describe(self):
        return {"path": "helix", "center_m": self.center.tolist(), "radius_start_m": self.r0,
                "radius_end_m": self.r1, "height_m": self.height, "turns": self.turns,
                "duration_s": self.duration}


class WaypointPath(TaskPath):
    """A user path through waypoints, timed smoothly: a C² cubic spline (continuous
    acceleration) that starts and ends at rest.

    Parameters
    ----------
    points : (K, 3) m
    times : (K,) s, optional — strictly increasing, starting at 0; default: proportional
        to the cumulative chord length over ``duration``.
    duration : float, s — used when ``times`` is omitted
    """

    def __init__(self, points, times=None, duration: float | None = None):
        from scipy.interpolate import CubicSpline

        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2 or not np.all(np.isfinite(P)):
            raise ValueError(f"points has shape {P.shape}: allowed is (K >= 2, 3) finite m")
        if times is None:
            if duration is None:
                raise ValueError("duration is missing: give t_s in the file or duration_s")
            d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
            if d[-1] <= 0:
                raise ValueError("points are all equal: the path has zero length")
            times = d / d[-1] * _check("duration", duration)
        times = np.asarray(times, dtype=np.float64)
        if times.shape != (P.shape[0],) or times[0] != 0 or np.any(np.diff(times) <= 0):
            raise ValueError("t_s is invalid: allowed are strictly increasing times from 0 s")
        self.points, self.times = P, times
        self.duration = float(times[-1])
        self._s = CubicSpline(times, P, axis=0, bc_type="clamped")

    @classmethod
    def from_csv(cls, path, duration: float | None = None) -> WaypointPath:
        """Read a CSV with header ``x_m,y_m,z_m`` and optional ``t_s``, one waypoint a row.

        Raises ValueError naming the file (and the line) when it is missing, has no data
        rows, a malformed header, a short or non-numeric row, or invalid times.
        """
        import csv

        from .io import os_error_text

        where = f"waypoint file {path}"
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                rows = list(csv.reader(fh))
        except FileNotFoundError:
            raise ValueError(f"{where} does not exist") from None
        except IsADirectoryError:
            raise ValueError(f"{where} is a folder: allowed is a CSV file") from None
        except UnicodeDecodeError:
            raise ValueError(f"{where} is not UTF-8 text") from None
        except OSError as exc:
            raise ValueError(f"{where} cannot be read: {os_error_text(exc)}") from None
        except csv.Error as exc:
            raise ValueError(f"{where} is not valid CSV: {exc}") from None
        if not rows:
            raise ValueError(f"{where} is empty: allowed is a header x_m,y_m,z_m[,t_s] and "
                             ">= 2 waypoint rows")
        header = [h.strip() for h in rows[0]]
        allowed = {"x_m", "y_m", "z_m", "t_s"}
        if (not {"x_m", "y_m", "z_m"} <= set(header) or not set(header) <= allowed
                or len(set(header)) != len(header)):
            raise ValueError(
                f"{where}: header {header} is invalid: allowed columns are x_m,y_m,z_m[,t_s], "
                "each once"
            )
        data = []
        for line, r in enumerate(rows[1:], start=2):
            if not r or all(not v.strip() for v in r):
                continue
            if len(r) != len(header):
                raise ValueError(f"{where}, line {line}: {len(r)} values, the header has "
                                 f"{len(header)}")
            try:
                vals = [float(v) for v in r]
            except ValueError:
                raise ValueError(f"{where}, line {line}: {show(r)} is invalid: allowed are "
                                 "numbers") from None
            if not all(np.isfinite(vals)):
                raise ValueError(f"{where}, line {line}: {show(r)} is not finite")
            data.append(vals)
        if len(data) < 2:
            raise ValueError(f"{where} has {len(data)} waypoint row(s): allowed are >= 2 rows "
                             "below the header")
        arr = np.array(data, dtype=np.float64)
        col = {h: i for i, h in enumerate(header)}
        P = arr[:, [col["x_m"], col["y_m"], col["z_m"]]]
        times = arr[:, col["t_s"]] if "t_s" in col else None
        try:
            return cls(P, times, duration)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None

    def evaluate(self, t):
        t = np.clip(np.asarray(t, dtype=np.float64).reshape(-1), 0.0, self.duration)
        return self._s(t), self._s(t, 1), self._s(t, 2)

    def describe(self):
        return {"path": "waypoints", "n_points": int(self.points.shape[0]),
                "duration_s": self.duration}


def path_from_scenario(scenario) -> TaskPath:
    """The task-space path of a trajectory scenario."""
    p = scenario.path
    if scenario.kind == "circle":
        return CirclePath(p["center"], p["diameter"], p["duration"])
    if scenario.kind == "sine":
        return SinePath(p["center"], p["length"], p["amplitude"], p["n_waves"], p["incline"],
                        p["duration"])
    if scenario.kind == "helix":
        return ConicalHelixPath(p["center"], p["radius_start"], p["radius_end"], p["height"],
                                p["turns"], p["duration"])
    if scenario.kind == "csv":
        return WaypointPath.from_csv(p["file"], p.get("duration"))
    raise ValueError(f"scenario kind {scenario.kind!r} has no task-space path")


# --- task space → configuration space --------------------------------------------------


class JointTrajectory(Reference):
    """A configuration-space reference from a tip path by differential IK.

    q_d(t) is a quintic spline through configurations solved on a grid, so q̇_d and q̈_d
    are its exact derivatives (continuous to the 4th order).

    Attributes
    ----------
    path : TaskPath — the tip path it follows
    t_grid, q_grid : the solved samples
    ik_residual_m : float — the largest |tip(q_d) − p_d| on the grid
    """

    def __init__(self, path: TaskPath, t_grid: np.ndarray, q_grid: np.ndarray,
                 residual: float, method: str) -> None:
        from scipy.interpolate import make_interp_spline

        self.path = path
        self.t_grid = t_grid
        self.q_grid = q_grid
        self.n_q = q_grid.shape[1]
        self.ik_residual_m = float(residual)
        self.method = method
        self._s = make_interp_spline(t_grid, q_grid, k=5, axis=0)
        self._d1 = self._s.derivative(1)
        self._d2 = self._s.derivative(2)

    def evaluate(self, t):
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        T = self.t_grid[-1]
        bad = (t < -1e-12) | (t > T * (1 + 1e-12))
        if np.any(bad):
            raise ValueError(
                f"t = {float(t[np.argmax(bad)]):.6g} s is outside the path's time range "
                f"[0, {T:g}] s: the reference is not defined there (shorten t_final)"
            )
        return self._s(t), self._d1(t), self._d2(t)

    def describe(self) -> dict:
        return {"reference": "task_space", "ik": self.method,
                "ik_residual_m": self.ik_residual_m, **self.path.describe()}


#: λ of the damped least-squares IK steps Jᵀ(JJᵀ + λ²I)⁻¹r (m/rad)
IK_DAMPING = 1e-9


def solve_position_ik(robot, target: np.ndarray, q_guess: np.ndarray, *, tol: float = 1e-12,
                      max_iter: int = 100, planar: bool = False,
                      accept: float | None = 1e-7) -> tuple[np.ndarray, float]:
    """Newton/least-squares IK of the end tip from ``q_guess``: minimum-norm damped steps
    (least-squares ones for a single section), each coordinate moving at most
    :data:`hrcr.kinematics.IK_MAX_STEP` per iteration (:func:`hrcr.kinematics.tip_ik_path`).

    Parameters
    ----------
    robot : ContinuumRobot
    target : (3,) m — the desired end-tip position
    q_guess : (2N,) rad — start of the iterations
    tol : float, m — stop when the tip error is below it
    max_iter : int
    planar : bool — solve for θ_i only (φ_i kept as in ``q_guess``)
    accept : float or None, m — raise when the final error is above it (None: never
        raise; the caller must then check the returned error)

    Returns
    -------
    q : (2N,) rad
    err : float, m — the remaining tip error |tip(q) − target|

    Raises
    ------
    ValueError
        When the target is not 3 finite values, or the error stays above ``accept``
        (an unreachable target), naming the point and the residual.
    """
    p = np.asarray(target, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"target = {show(np.asarray(target).tolist())} is invalid: allowed is "
                         "3 finite values (m)")
    q = np.array(q_guess, dtype=np.float64)
    if q.shape != (robot.n_q,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q_guess = {show(q.tolist())} is invalid: allowed is {robot.n_q} "
                         "finite values (rad)")
    Q, E, _ = tip_ik_path(p.reshape(1, 3), q, robot.lengths, bool(planar), float(tol),
                          int(max_iter), int(max_iter), np.inf, IK_DAMPING,
                          coordinates_code(robot.coordinates))
    q, err = Q[0], float(E[0])
    if accept is not None and not err <= accept:
        raise ValueError(
            f"IK found no configuration for the tip point {np.round(p, 9).tolist()} m: "
            f"residual {err:.3g} m > {accept:g} m after {max_iter} iterations (the point is "
            "unreachable, or give a q_guess closer to it)"
        )
    return q, err


def task_reference(scenario, robot, *, rate_hz: float = 200.0, tol: float = 1e-7):
    """Configuration-space reference for a trajectory scenario (differential IK).

    Redundancy resolution: the end tip is followed with minimum-norm joint steps
    (pseudo-inverse, eq. 12) from the previous sample, a discrete version of
    q̇ = J⁺ṗ_d; planar paths in the x–z plane (circle, sine) keep φ_i = 0 and solve for
    θ_i only. Every sample is corrected to the path by Newton iterations, so there is
    no drift; q_d is continuous because each sample starts from the previous one.

    Raises ValueError naming the first unreachable time and point.
    """
    path = path_from_scenario(scenario)
    return joint_trajectory(robot, path, q_guess=scenario.path.get("q_guess"),
                            planar=scenario.kind in ("circle", "sine"), rate_hz=rate_hz,
                            tol=tol)


def joint_trajectory(robot, path: TaskPath, *, q_guess=None, planar: bool = False,
                     rate_hz: float = 200.0, tol: float = 1e-7) -> JointTrajectory:
    """Solve the IK of ``path`` on a grid and spline it (see :func:`task_reference`)."""
    T = path.duration
    n = max(int(np.ceil(T * rate_hz)), 8)
    t = np.linspace(0.0, T, n + 1)
    P, _, _ = path.evaluate(t)
    reach = float(np.sum(robot.lengths))
    far = np.linalg.norm(P, axis=1) > reach * (1 - 1e-12)
    if np.any(far):
        k = int(np.argmax(far))
        raise ValueError(
            f"path is outside the workspace: first unreachable point at t = {t[k]:.4g} s, "
            f"p = {np.round(P[k], 6).tolist()} m (farther than the robot's length {reach:g} m)"
        )
    if q_guess is None:
        q_guess = np.tile([0.5, 0.0], robot.n_sections)
    q = np.array(q_guess, dtype=np.float64)
    if q.shape != (robot.n_q,):
        raise ValueError(f"q_guess has {q.size} values: the robot has {robot.n_q} coordinates")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"q_guess = {show(q.tolist())} is invalid: allowed is {robot.n_q} "
                         "finite values (rad)")
    if planar:
        q[1::2] = 0.0
    # each sample from the previous one (60 iterations for the first, 12 after)
    Q, E, k = tip_ik_path(np.ascontiguousarray(P), q, robot.lengths, bool(planar), 1e-13, 60,
                          12, float(tol), IK_DAMPING, coordinates_code(robot.coordinates))
    if k <= n:
        raise ValueError(
            f"path is outside the workspace: first unreachable point at t = {t[k]:.4g} s, "
            f"p = {np.round(P[k], 6).tolist()} m (IK error {E[k]:.3g} m > {tol:g} m)"
        )
    worst = float(np.max(E))
    return JointTrajectory(path, t, Q, worst,
                           "min-norm differential IK" + (" (planar, φ = 0)" if planar else ""))
