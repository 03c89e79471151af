"""The result of a closed-loop run: named time series, metrics, plots and file I/O."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .io import write_atomic

__all__ = ["Result"]


# --- result --------------------------------------------------------------------------


@dataclass
class Result:
    """Time series of one closed-loop run (all SI: s, rad, rad/s, N·m, m).

    Attributes
    ----------
    t : (T,) s
    q, qd : (T, 2N) rad, rad/s
    q_ref, qd_ref, qdd_ref : (T, 2N) — the reference q_d, q̇_d, q̈_d
    tau : (T, 2N) N·m — applied torque
    states : (T, S) — controller states (``state_names``)
    tips : (T, N, 3) m — section tips
    meta : dict — controller, robot, scenario and integrator description
    tip_ref : (T, 3) m or None — desired end-tip path (trajectory runs)
    status : str — ``"ok"``, or ``"diverged"`` (a run of a batch, or
        ``simulate(on_divergence="return")``) with the reason in ``message``
    q_meas, qd_meas : (T, 2N) or None — what the controller saw (a non-ideal sensor)
    tau_ext : (T, 2N) N·m or None — Σ J_kᵀF_k + τ_d of the loads (payload weight excluded)
    tensions, cable_lengths, cable_speeds : (T, C) N, m, m/s or None — tension actuation
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    tau: np.ndarray
    states: np.ndarray
    tips: np.ndarray
    state_names: list[str] = field(default_factory=list)
    coordinates: list[str] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    tip_ref: np.ndarray | None = None
    status: str = "ok"
    message: str = ""
    q_meas: np.ndarray | None = None
    qd_meas: np.ndarray | None = None
    tau_ext: np.ndarray | None = None
    tensions: np.ndarray | None = None
    cable_lengths: np.ndarray | None = None
    cable_speeds: np.ndarray | None = None

    #: arrays saved only when present
    _OPTIONAL = ("tip_ref", "q_meas", "qd_meas", "tau_ext", "tensions", "cable_lengths",
                 "cable_speeds")

    def tension_metrics(self) -> dict:
        """Peak and RMS tension, time at a limit (:func:`hrcr.actuation.tension_metrics`)."""
        from .actuation import tension_metrics

        if self.tensions is None:
            raise ValueError("this result has no tensions (run with actuation mode tension)")
        act = self.meta.get("actuation", {})
        return tension_metrics(self.t, self.tensions, act.get("f_min_N", 0.0),
                               act.get("f_max_N", float("inf")))

    @property
    def ok(self) -> bool:
        """True unless the run diverged."""
        return self.status == "ok"

    @property
    def tip_error(self) -> np.ndarray:
        """|tip − desired tip| over time, (T,) m (trajectory runs only)."""
        if self.tip_ref is None:
            raise ValueError("this result has no desired tip path (tip_ref)")
        return np.linalg.norm(self.tip - self.tip_ref, axis=-1)

    def tracking_metrics(self) -> dict:
        """Tip tracking error metrics in mm (:func:`hrcr.metrics.tracking_metrics`)."""
        from .metrics import tracking_metrics

        if self.tip_ref is None:
            raise ValueError("this result has no desired tip path (tip_ref)")
        return tracking_metrics(self.t, self.tip, self.tip_ref)

    @property
    def e(self) -> np.ndarray:
        """Configuration error e = q_d − q (eq. 28), (T, 2N) rad."""
        return self.q_ref - self.q

    @property
    def edot(self) -> np.ndarray:
        """Error rate ė = q̇_d − q̇, (T, 2N) rad/s."""
        return self.qd_ref - self.qd

    @property
    def tip(self) -> np.ndarray:
        """End-tip positions, (T, 3) m."""
        return self.tips[:, -1, :]

    def metrics(self) -> dict:
        """Step metrics per coordinate (:func:`hrcr.metrics.step_metrics`)."""
        from .metrics import result_step_metrics

        return result_step_metrics(self)

    def plot(self, ax=None):
        """Plot q and q_d over time (matplotlib); returns the figure."""
        from .viz.figures import plot_result

        return plot_result(self, ax=ax)

    # --- I/O ---------------------------------------------------------------------------
    _ARRAYS = ("t", "q", "qd", "q_ref", "qd_ref", "qdd_ref", "tau", "states", "tips")

    def save(self, path: str | Path) -> Path:
        """Save as ``.npz`` (everything) or ``.csv`` (one row per time, named columns)."""
        path = Path(path)
        if path.suffix == ".npz":
            import io

            buf = io.BytesIO()
            np.savez_compressed(
                buf,
                **{k: getattr(self, k) for k in self._ARRAYS},
                state_names=np.array(self.state_names, dtype=str),
                coordinates=np.array(self.coordinates, dtype=str),
                meta=np.array(json.dumps(self.meta)),
                status=np.array(self.status),
                message=np.array(self.message),
                **{k: getattr(self, k) for k in self._OPTIONAL if getattr(self, k) is not None},
            )
            write_atomic(path, buf.getvalue())
        elif path.suffix == ".csv":
            write_atomic(path, self.to_csv().encode())
        else:
            raise ValueError(f"path suffix {path.suffix!r} is invalid: allowed are .npz, .csv")
        return path

    def csv_columns(self) -> tuple[list[str], np.ndarray]:
        """Column names and the (T, K) table of :meth:`to_csv`."""
        cols = ["t_s"]
        blocks = [self.t[:, None]]
        for label, arr, unit in (
            ("q", self.q, "rad"),
            ("qd", self.qd, "rad_s"),
            ("q_ref", self.q_ref, "rad"),
            ("qd_ref", self.qd_ref, "rad_s"),
            ("qdd_ref", self.qdd_ref, "rad_s2"),
            ("tau", self.tau, "N_m"),
        ):
            cols += [f"{label}_{c}_{unit}" for c in self.coordinates]
            blocks.append(arr)
        cols += [f"state_{s}" for s in self.state_names]
        blocks.append(self.states)
        N = self.tips.shape[1]
        cols += [f"tip{i + 1}_{a}_m" for i in range(N) for a in "xyz"]
        blocks.append(self.tips.reshape(len(self.t), -1))
        if self.tip_ref is not None:
            cols += [f"ref_tip_{a}_m" for a in "xyz"]
            blocks.append(self.tip_ref)
        return cols, np.hstack(blocks)

    def to_csv(self) -> str:
        """The result as CSV text with a header row; metadata as a leading # comment."""
        import io

        cols, table = self.csv_columns()
        buf = io.StringIO()
        buf.write("# " + json.dumps(self.meta) + "\n")
        np.savetxt(buf, table, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
        return buf.getvalue()

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Load a result written by :meth:`save` (``.npz`` or ``.csv``)."""
        path = Path(path)
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as d:
                arrays = {k: d[k] for k in cls._ARRAYS}
                return cls(
                    **arrays,
                    state_names=[str(s) for s in d["state_names"]],
                    coordinates=[str(s) for s in d["coordinates"]],
                    meta=json.loads(str(d["meta"])),
                    status=str(d["status"]) if "status" in d else "ok",
                    message=str(d["message"]) if "message" in d else "",
                    **{k: d[k] for k in cls._OPTIONAL if k in d},
                )
        if path.suffix == ".csv":
            with open(path) as fh:
                meta = json.loads(fh.readline()[1:].strip())
                header = fh.readline().strip().split(",")
            table = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
            col = {c: i for i, c in enumerate(header)}
            coords = [c[len("q_"): -len("_rad")] for c in header if c.startswith("q_")
                      and not c.startswith("q_ref") and c.endswith("_rad")]

            def block(label: str, unit: str) -> np.ndarray:
                return table[:, [col[f"{label}_{c}_{unit}"] for c in coords]]

            states = [c[len("state_"):] for c in header if c.startswith("state_")]
            tip_cols = [c for c in header if c.startswith("tip")]
            ref_cols = [c for c in header if c.startswith("ref_tip_")]
            return cls(
                t=table[:, col["t_s"]],
                q=block("q", "rad"),
                qd=block("qd", "rad_s"),
                q_ref=block("q_ref", "rad"),
                qd_ref=block("qd_ref", "rad_s"),
                qdd_ref=block("qdd_ref", "rad_s2"),
                tau=block("tau", "N_m"),
                states=table[:, [col[f"state_{s}"] for s in states]].reshape(len(table), -1),
                tips=table[:, [col[c] for c in tip_cols]].reshape(len(table), -1, 3),
                state_names=states,
                coordinates=coords,
                meta=meta,
                tip_ref=table[:, [col[c] for c in ref_cols]] if ref_cols else None,
            )
        raise ValueError(f"path suffix {path.suffix!r} is invalid: allowed are .npz, .csv")
