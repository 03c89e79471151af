"""The result of a closed-loop run: named time series, metrics, plots and file I/O."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import show
from .io import os_error_text, write_atomic

__all__ = ["FIELDS", "ArrayField", "Result"]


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
    q_plant, qd_plant : (T, 2N_plant) rad, rad/s or None — a plant with more arcs than the
        controller's model (:mod:`hrcr.fidelity`): its state, coordinates named in
        ``plant_coordinates``; q, q̇ are then the controller's coordinates of it (the
        sections' Σκ), and ``tips`` the plant's physical section tips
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
    q_plant: np.ndarray | None = None
    qd_plant: np.ndarray | None = None
    plant_coordinates: list[str] = field(default_factory=list)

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

    def _present(self) -> list[ArrayField]:
        return [f for f in FIELDS if getattr(self, f.name) is not None]

    def check(self, source: str = "result") -> Result:
        """Check the arrays' shapes against each other; ValueError naming the array."""
        T = np.shape(self.t)[0] if np.ndim(self.t) == 1 else None
        if T is None:
            raise ValueError(f"{source}: array 't' has shape {np.shape(self.t)}: expected (T,)")
        for f in self._present():
            arr = np.asarray(getattr(self, f.name))
            want = f.expected_shape(self, T)
            if arr.shape != want:
                raise ValueError(f"{source}: array {f.name!r} has shape {arr.shape}: expected "
                                 f"{want} ({f.layout} layout, T = {T} rows)")
        for attr in NAME_LISTS:
            names = getattr(self, attr)
            if not all(isinstance(n, str) for n in names):
                raise ValueError(f"{source}: {attr} = {show(names)} is invalid: allowed are "
                                 "strings")
        return self

    def save(self, path: str | Path) -> Path:
        """Save as ``.npz`` (everything) or ``.csv`` (one row per time, named columns).

        The arrays saved are the fields of :data:`FIELDS` that are not None; a CSV also
        stores the row count, the array shapes and the names in its first line, so a
        truncated or edited file is refused on :meth:`load`. Raises ValueError naming the
        path when it cannot be written.
        """
        path = Path(path)
        if path.suffix == ".npz":
            import io
            import zipfile

            self.check()
            arrays = {
                **{f.name: np.asarray(getattr(self, f.name), dtype=np.float64)
                   for f in self._present()},
                **{attr: np.array(getattr(self, attr), dtype=str) for attr in NAME_LISTS},
                "meta": np.array(json.dumps(self.meta)),
                "status": np.array(self.status),
                "message": np.array(self.message),
                "hrcr_result": np.array(FORMAT_VERSION),
            }
            # np.savez_compressed's layout (one .npy per array in a deflated zip) at zlib
            # level 1: a third of its time (level 6), files ~10 % larger
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
                for name, arr in arrays.items():
                    with zf.open(name + ".npy", "w", force_zip64=True) as fh:
                        np.lib.format.write_array(fh, arr, allow_pickle=False)
            write_atomic(path, buf.getvalue())
        elif path.suffix == ".csv":
            write_atomic(path, self.to_csv().encode())
        else:
            raise ValueError(f"path suffix {path.suffix!r} is invalid: allowed are .npz, .csv")
        return path

    def csv_columns(self) -> tuple[list[str], np.ndarray]:
        """Column names and the (T, K) table of :meth:`to_csv`."""
        self.check()
        for attr in NAME_LISTS:
            names = getattr(self, attr)
            for n in names:
                if not n or any(ch in n for ch in ',"\n\r#') or n != n.strip():
                    raise ValueError(
                        f"{attr} name {n!r} cannot be written to CSV: allowed are non-empty "
                        "names without commas, quotes, '#', line breaks or outer spaces "
                        "(save as .npz instead)"
                    )
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"{attr} has duplicate names {dup}: CSV columns must be "
                                 "distinct (save as .npz instead)")
        T = len(self.t)
        cols: list[str] = []
        blocks = []
        for f in self._present():
            cols += f.columns(self)
            blocks.append(np.asarray(getattr(self, f.name), dtype=np.float64).reshape(T, -1)
                          if T else np.zeros((0, f.width(self))))
        return cols, np.hstack(blocks)

    def _layout(self) -> dict:
        return {
            "hrcr_result": FORMAT_VERSION,
            "rows": len(self.t),
            "arrays": {f.name: list(np.shape(getattr(self, f.name))[1:])
                       for f in self._present()},
            **{attr: list(getattr(self, attr)) for attr in NAME_LISTS},
        }

    def to_csv(self) -> str:
        """The result as CSV text with a header row; a leading ``# {json}`` line holds the
        metadata (``meta``) and the layout (row count, array shapes, names)."""
        import io

        cols, table = self.csv_columns()
        buf = io.StringIO()
        buf.write("# " + json.dumps({**self._layout(), "meta": self.meta, "status": self.status,
                                     "message": self.message}) + "\n")
        buf.write(",".join(cols) + "\n")
        if len(table):
            buf.write(_csv_rows(table))
        return buf.getvalue()

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Load a result written by :meth:`save` (``.npz`` or ``.csv``).

        Raises ValueError naming the file when it is missing, not an hrcr result, or
        truncated (fewer rows than its header records).
        """
        path = Path(path)
        if path.suffix not in (".npz", ".csv"):
            raise ValueError(f"path suffix {path.suffix!r} is invalid: allowed are .npz, .csv")
        if not path.exists():
            raise ValueError(f"result file {path} does not exist")
        if path.is_dir():
            raise ValueError(f"result file {path} is a folder: allowed is a .npz or .csv file")
        where = f"result file {path}"
        try:
            res = cls._load_npz(path) if path.suffix == ".npz" else cls._load_csv(path, where)
        except _NotResult as exc:
            raise ValueError(f"{where} is not an hrcr result ({exc})") from None
        except OSError as exc:
            raise ValueError(f"{where} cannot be read: {os_error_text(exc)}") from None
        return res.check(where)

    @classmethod
    def _load_npz(cls, path: Path) -> Result:
        import zipfile
        import zlib

        if not zipfile.is_zipfile(path):
            raise _NotResult("not an NPZ archive")
        try:
            with np.load(path, allow_pickle=False) as d:
                keys = set(d.files)
                need = {f.name for f in FIELDS if not f.optional} | {
                    "state_names", "coordinates", "meta"}
                if not need <= keys:
                    raise _NotResult(f"missing arrays {sorted(need - keys)}")
                arrays = {f.name: d[f.name] for f in FIELDS if f.name in keys}
                for k, a in arrays.items():
                    if a.dtype.kind not in "fiu":
                        raise _NotResult(f"array {k!r} holds {a.dtype} values, not numbers")
                meta = json.loads(str(d["meta"]))
                return cls(
                    **arrays,
                    **{attr: [str(s) for s in d[attr]] for attr in NAME_LISTS if attr in keys},
                    meta=meta if isinstance(meta, dict) else {},
                    status=str(d["status"]) if "status" in keys else "ok",
                    message=str(d["message"]) if "message" in keys else "",
                )
        except _NotResult:
            raise
        except (ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise _NotResult(f"unreadable archive: {type(exc).__name__}") from None

    @classmethod
    def _load_csv(cls, path: Path, where: str) -> Result:
        try:
            with open(path, encoding="utf-8") as fh:
                first = fh.readline()
                header = fh.readline().rstrip("\n").split(",")
                body = fh.read()
        except UnicodeDecodeError:
            raise _NotResult("not UTF-8 text") from None
        if not first.startswith("# {"):
            raise _NotResult("its first line is not the '# {...}' layout line")
        try:
            info = json.loads(first[2:])
            rows = int(info["rows"])
            shapes = {k: tuple(int(n) for n in v) for k, v in info["arrays"].items()}
            names = {attr: [str(c) for c in info[attr]] for attr in NAME_LISTS
                     if attr in info or attr != "plant_coordinates"}
            meta = info.get("meta", {})
            status = str(info.get("status", "ok"))
            message = str(info.get("message", ""))
        except (ValueError, KeyError, TypeError, AttributeError):
            raise _NotResult("its first line is not an hrcr layout line") from None
        fields = {f.name: f for f in FIELDS}
        unknown = sorted(set(shapes) - set(fields))
        missing = sorted(f.name for f in FIELDS if not f.optional and f.name not in shapes)
        if unknown or missing:
            raise _NotResult(f"unknown arrays {unknown}" if unknown else
                             f"missing arrays {missing}")
        if rows < 0 or any(n < 0 for v in shapes.values() for n in v) or \
                sum(int(np.prod(v, dtype=float)) for v in shapes.values()) > 10**6:
            raise _NotResult("its layout line has impossible sizes")
        # a shell with zero rows gives the column names of the layout
        shell = cls(**{f.name: None for f in FIELDS}, **names)
        present = [f for f in FIELDS if f.name in shapes]
        for f in present:
            setattr(shell, f.name, np.zeros((0, *shapes[f.name])))
        expected = [c for f in present for c in f.columns(shell)]
        if header != expected:
            raise ValueError(f"{where}: its header row does not match its layout line "
                             "(edited or not written by hrcr)")
        lines = [ln for ln in body.splitlines() if ln.strip()]
        if len(lines) != rows:
            raise ValueError(f"{where} has {len(lines)} data rows, its first line records "
                             f"{rows}: the file is truncated or was edited")
        try:
            table = np.loadtxt(lines, delimiter=",", ndmin=2) if rows else \
                np.zeros((0, len(expected)))
        except ValueError as exc:
            raise ValueError(f"{where}: a data row is malformed ({exc})") from None
        if table.shape[1] != len(expected):
            raise ValueError(f"{where}: rows have {table.shape[1]} columns: expected "
                             f"{len(expected)} (the file is truncated or was edited)")
        out = {}
        k = 0
        for f in present:
            w = int(np.prod(shapes[f.name], dtype=int))
            out[f.name] = table[:, k:k + w].reshape((rows, *shapes[f.name]))
            k += w
        return cls(**out, **names,
                   meta=meta if isinstance(meta, dict) else {}, status=status, message=message)


def _csv_rows(table: np.ndarray) -> str:
    """The rows of a (T, K) float64 table as CSV text, each value the shortest decimal
    that reads back to the same float (pyarrow's writer: about 2× faster than
    ``np.savetxt(fmt="%.17g")``, which the rows of a 10 s run at 1 ms took 80 ms)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    out = pa.BufferOutputStream()
    cols = {f"c{k}": np.ascontiguousarray(table[:, k]) for k in range(table.shape[1])}
    pacsv.write_csv(pa.table(cols), out, pacsv.WriteOptions(include_header=False))
    return out.getvalue().to_pybytes().decode("ascii")


class _NotResult(Exception):
    """Internal: the file is not an hrcr result (the reason is the message)."""


FORMAT_VERSION = 2


@dataclass(frozen=True)
class ArrayField:
    """One array of a :class:`Result`, as saved to NPZ and CSV.

    Attributes
    ----------
    name : str — the Result attribute
    layout : str — ``time`` (T,); ``named`` (T, K) with K names in ``names`` (an
        attribute: one of :data:`NAME_LISTS`); ``points`` (T, P, 3), columns
        ``<label><p>_<x|y|z><unit>``; ``xyz`` (T, 3), columns ``<label><x|y|z><unit>``;
        ``indexed`` (T, K), columns ``<label><k><unit>`` (k = 1…K)
    label, unit : str — CSV column prefix and suffix
    names : str — for ``named``: the attribute holding the column names
    optional : bool — may be None (not saved then)
    """

    name: str
    layout: str
    label: str = ""
    unit: str = ""
    names: str = ""
    optional: bool = False

    def width(self, res: Result) -> int:
        arr = getattr(res, self.name)
        return int(np.prod(np.shape(arr)[1:], dtype=int))

    def expected_shape(self, res: Result, T: int) -> tuple[int, ...]:
        arr = np.asarray(getattr(res, self.name))
        if self.layout == "time":
            return (T,)
        if self.layout == "named":
            return (T, len(getattr(res, self.names)))
        if self.layout == "points":
            return (T, arr.shape[1] if arr.ndim == 3 else -1, 3)
        if self.layout == "indexed":
            return (T, arr.shape[1] if arr.ndim == 2 else -1)
        return (T, 3)

    def columns(self, res: Result) -> list[str]:
        if self.layout == "time":
            return [f"{self.label}{self.unit}"]
        if self.layout == "named":
            return [f"{self.label}{n}{self.unit}" for n in getattr(res, self.names)]
        if self.layout == "points":
            P = np.shape(getattr(res, self.name))[1]
            return [f"{self.label}{i + 1}_{a}{self.unit}" for i in range(P) for a in "xyz"]
        if self.layout == "indexed":
            K = np.shape(getattr(res, self.name))[1]
            return [f"{self.label}{i + 1}{self.unit}" for i in range(K)]
        return [f"{self.label}{a}{self.unit}" for a in "xyz"]


#: The arrays of a Result, in file order. A new time series (a measured signal, a load)
#: is one more dataclass field (default None) and one more entry here.
FIELDS: tuple[ArrayField, ...] = (
    ArrayField("t", "time", "t", "_s"),
    ArrayField("q", "named", "q_", "_rad", "coordinates"),
    ArrayField("qd", "named", "qd_", "_rad_s", "coordinates"),
    ArrayField("q_ref", "named", "q_ref_", "_rad", "coordinates"),
    ArrayField("qd_ref", "named", "qd_ref_", "_rad_s", "coordinates"),
    ArrayField("qdd_ref", "named", "qdd_ref_", "_rad_s2", "coordinates"),
    ArrayField("tau", "named", "tau_", "_N_m", "coordinates"),
    ArrayField("states", "named", "state_", "", "state_names"),
    ArrayField("tips", "points", "tip", "_m"),
    ArrayField("tip_ref", "xyz", "ref_tip_", "_m", optional=True),
    ArrayField("q_meas", "named", "q_meas_", "_rad", "coordinates", optional=True),
    ArrayField("qd_meas", "named", "qd_meas_", "_rad_s", "coordinates", optional=True),
    ArrayField("tau_ext", "named", "tau_ext_", "_N_m", "coordinates", optional=True),
    ArrayField("tensions", "indexed", "tension_cable", "_N", optional=True),
    ArrayField("cable_lengths", "indexed", "length_cable", "_m", optional=True),
    ArrayField("cable_speeds", "indexed", "speed_cable", "_m_s", optional=True),
    ArrayField("q_plant", "named", "q_plant_", "_rad", "plant_coordinates", optional=True),
    ArrayField("qd_plant", "named", "qd_plant_", "_rad_s", "plant_coordinates", optional=True),
)
#: the name lists of a Result (column names of its ``named`` arrays)
NAME_LISTS = ("coordinates", "state_names", "plant_coordinates")
#: names of the arrays every result has (the non-optional :data:`FIELDS`)
Result._ARRAYS = tuple(f.name for f in FIELDS if not f.optional)
