"""The robustness study: the paper's controllers, with and without a disturbance observer,
under model mismatch, unknown loads, disturbances, noise and delay.

The paper's headline is that the SMC "outperforms … in terms of robustness", with a
settling time 51 % shorter than the PID's and 10.3 % shorter than the FLC's (Table 4) —
measured with the controller's model equal to the plant and no disturbance. This study
reruns that comparison under each uncertainty of the built-in sweeps
(:func:`hrcr.sweep.builtin_sweeps`: plant mass and stiffness ±30 %, an unknown tip
payload 0–200 g, a constant and a sinusoidal disturbance torque, sensor noise, a control
delay of 1–5 ms, and the fidelity gap: a plant with 2 arcs per section,
:mod:`hrcr.fidelity`), on the §7.1 step and the §7.2 paths, in angle and in curvature
coordinates, and reports

- per controller (and with the DOB): the median and 95th percentile of the θ1 settling
  time (5 % band) on the step and of the RMS tip error (after 1 s) on the paths — a run
  that fails counts as never settling / infinite error, so a percentile that falls on a
  failure reads "∞" — and the failure rate (a run fails when it diverges, when a step
  coordinate never settles into its 5 % band, or when a path's RMS error after 1 s
  exceeds the sweep's ``fail_rms_mm``);
- one sentence per claim: does the SMC keep its settling-time advantage over the PID
  and the FLC under each uncertainty?

Every run goes through :func:`hrcr.sweep.run_sweep`, so the study scales with its
backends and resumes where it stopped.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import paper_values
from .sweep import builtin_sweeps, load_spec, run_label, run_sweep

__all__ = ["claims", "failure_sentence", "format_robustness", "robustness_study",
           "robustness_tables"]

#: the sample size of ``hrcr reproduce``'s robustness section (its time budget)
REPRODUCE_SAMPLES = 1
#: the default sample size of ``hrcr robustness``
DEFAULT_SAMPLES = 8


def _scale_t(spec, t_scale: float):
    """The spec with every scenario's duration scaled (multiples of 10 ms)."""
    if t_scale == 1.0:
        return spec
    scen = []
    for name, doc, base in spec.scenarios:
        d = dict(doc)
        t = float(d.get("t_final_s", 1.0))
        d["t_final_s"] = max(0.01, round(t * t_scale / 0.01) * 0.01)
        scen.append((name, d, base))
    return replace(spec, scenarios=tuple(scen), _cache={})


def robustness_study(
    out: str | Path,
    *,
    uncertainties: Sequence[str] | None = None,
    n_samples: int = DEFAULT_SAMPLES,
    scenarios: Sequence[str] | None = ("step", "circle"),
    coordinates: Sequence[str] = ("angles", "curvature"),
    seeds: Sequence[int] | None = None,
    t_scale: float = 1.0,
    backend: str = "threads",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    replace_stale: bool = False,
) -> dict:
    """Run the robustness study; one Parquet table per uncertainty in ``out``.

    Parameters
    ----------
    out : folder — ``<uncertainty>.parquet`` (resumable: a rerun skips finished rows)
    uncertainties : names of built-in sweeps (default all of :func:`builtin_sweeps`)
    n_samples : samples per uncertainty (Latin hypercube, the sweep's seed)
    scenarios : which of each sweep's scenarios to run (default the step and the circle;
        None: all four)
    coordinates : ``angles`` and/or ``curvature`` (a sweep of the plant's arcs, the
        ``fidelity`` gap, runs in curvature coordinates only: skipped without them)
    seeds : noise seeds (default the sweep's)
    t_scale : scale every duration (0 < s ≤ 1; tests use less)
    backend, workers, scheduler : as :func:`hrcr.sweep.run_sweep`
    progress : called as ``progress(uncertainty, done, total)``
    replace_stale : move tables in ``out`` that another spec or hrcr version wrote aside
        (renamed ``….stale-<digest>``) instead of refusing them (``hrcr reproduce``,
        ``hrcr robustness``; :func:`hrcr.sweep.run_sweep`)

    Returns
    -------
    dict — ``{"tables": {uncertainty: rows}, "files": {...}, "n_samples": ...}``, the
    input of :func:`robustness_tables`.
    """
    if not (isinstance(n_samples, int) and n_samples >= 1):
        raise ValueError(f"n_samples = {n_samples!r} is invalid: allowed range is integers "
                         ">= 1")
    if not 0 < t_scale <= 1:
        raise ValueError(f"t_scale = {t_scale!r} is invalid: allowed range is (0, 1]")
    bad = [c for c in coordinates if c not in ("angles", "curvature")]
    if bad or not coordinates:
        raise ValueError(f"coordinates = {list(coordinates)!r} is invalid: allowed are angles, "
                         "curvature")
    names = list(uncertainties or builtin_sweeps())
    out = Path(out)
    tables, files = {}, {}
    for name in names:
        spec = load_spec(name)
        keep = spec.scenarios if scenarios is None else tuple(
            s for s in spec.scenarios if s[0] in scenarios)
        if not keep:
            raise ValueError(f"scenarios = {list(scenarios or [])!r} is invalid: the sweep "
                             f"{name!r} has {[s[0] for s in spec.scenarios]}")
        coords = tuple(coordinates)
        if spec.fine_plant:  # a plant with more arcs runs in curvature coordinates only
            coords = tuple(c for c in coords if c == "curvature")
            if not coords:
                continue
        spec = replace(spec, scenarios=keep, n_samples=n_samples, coordinates=coords,
                       seeds=tuple(seeds) if seeds is not None else spec.seeds, _cache={})
        spec = _scale_t(spec, t_scale)
        path = out / f"{name}.parquet"
        cb = (lambda d, n, name=name: progress(name, d, n)) if progress else None
        table = run_sweep(spec, path, backend=backend, workers=workers, scheduler=scheduler,
                          progress=cb, replace_stale=replace_stale)
        tables[name] = table.to_pylist()
        files[name] = str(path)
    return {"tables": tables, "files": files, "n_samples": n_samples,
            "coordinates": list(coordinates), "t_scale": t_scale}


def _pct(values: list[float], q: float) -> float:
    """Percentile with failures as +inf (nearest-rank, so ∞ stays ∞)."""
    if not values:
        return math.nan
    v = np.sort(np.asarray(values, dtype=float))
    k = min(len(v) - 1, max(0, math.ceil(q / 100.0 * len(v)) - 1))
    return float(v[k])


def robustness_tables(study: dict) -> dict:
    """Medians, 95th percentiles and failure rates per uncertainty and controller label.

    Returns
    -------
    {uncertainty: {label: {"settling_median_s", "settling_p95_s", "rms_median_mm",
    "rms_p95_mm", "failure_rate", "failure_rate_curvature", "runs"}}} — settling time of
    θ1 (5 % band) on the step, RMS tip error after 1 s on the paths, in angle coordinates;
    a failed run counts as ∞; labels are ``pid``, ``pid+dob``, …
    """
    out: dict[str, dict] = {}
    for name, rows in study["tables"].items():
        per: dict[str, dict] = {}
        labels = sorted({run_label(r["controller"], r["dob"]) for r in rows},
                        key=lambda k: ("+dob" in k, k))
        for lab in labels:
            mine = [r for r in rows if run_label(r["controller"], r["dob"]) == lab]
            ang = [r for r in mine if r["coordinates"] == "angles"]
            cur = [r for r in mine if r["coordinates"] == "curvature"]
            st = [math.inf if r["failed"] or r["theta1.settling_time_5pct_s"] is None
                  else r["theta1.settling_time_5pct_s"] for r in ang if r["kind"] == "step"]
            rms = [math.inf if r["failed"] or r["rms_error_after_1s_mm"] is None
                   else r["rms_error_after_1s_mm"] for r in ang if r["kind"] != "step"]
            per[lab] = {
                "runs": len(mine),
                "settling_median_s": _pct(st, 50), "settling_p95_s": _pct(st, 95),
                "rms_median_mm": _pct(rms, 50), "rms_p95_mm": _pct(rms, 95),
                "failure_rate": float(np.mean([r["failed"] for r in ang])) if ang else math.nan,
                "failure_rate_curvature": (float(np.mean([r["failed"] for r in cur]))
                                           if cur else math.nan),
            }
        out[name] = per
    return out


def _improvement(a: float, b: float) -> float:
    """1 − a/b in %, nan when either is ∞ or missing."""
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return math.nan
    return 100.0 * (1.0 - a / b)


def claims(tables: dict) -> list[str]:
    """One sentence per uncertainty and claim: the SMC's median settling-time advantage
    over the PID (paper 51 %) and the FLC (paper 10.3 %), without and with the DOB.

    The advantage is 1 − median(SMC)/median(other) of the θ1 settling time (5 % band); it
    "holds" when at least 80 % of the paper's figure, "shrinks" when smaller but positive,
    "reverses" when the other controller settles first."""
    imp = paper_values.SETTLING_IMPROVEMENT_PCT
    lines = []
    for name, per in tables.items():
        for suffix, how in (("", "without DOB"), ("+dob", "with the DOB on every controller")):
            s = per.get("smc" + suffix, {}).get("settling_median_s", math.nan)
            parts = []
            for other, paper in (("pid", imp["smc_vs_pid"]), ("flc", imp["smc_vs_flc"])):
                o = per.get(other + suffix, {}).get("settling_median_s", math.nan)
                v = _improvement(s, o)
                if math.isnan(v):
                    why = ("the SMC's" if not math.isfinite(s) else f"the {other.upper()}'s")
                    parts.append(f"vs {other.upper()}: not measurable ({why} median run "
                                 "fails or never settles)")
                else:
                    verdict = ("holds" if v >= paper * 0.8 else
                               "shrinks" if v > 0 else "reverses")
                    parts.append(f"vs {other.upper()} {v:.1f} % (paper {paper:g} %: "
                                 f"{verdict})")
            lines.append(f"{name}, {how}: median θ1 settling-time advantage of the SMC "
                         + "; ".join(parts) + ".")
    return lines


def failure_sentence(tables: dict) -> str:
    """Where each controller fails in most runs, without and with the DOB (angles)."""
    parts = []
    for suffix, how in (("", "Without a DOB"), ("+dob", "With the DOB")):
        bad, fine = [], []
        for c in ("pid", "flc", "smc"):
            where = [name for name, per in tables.items()
                     if per.get(c + suffix, {}).get("failure_rate", 0.0) >= 0.5]
            if where:
                bad.append(f"the {c.upper()} under {', '.join(where)}")
            else:
                fine.append(f"the {c.upper()}")
        if not bad:
            parts.append(f"{how}, no controller fails in most runs of any uncertainty.")
            continue
        tail = f"; {' and '.join(fine)} in none" if fine else ""
        parts.append(f"{how}, most runs fail for " + "; ".join(bad) + tail + ".")
    return (" ".join(parts) + " (The SMC and the FLC have no integral action: a constant "
            "model error or torque leaves them a steady-state error, which the DOB "
            "removes.)")


def _fmt(v: float, f: str = ".3g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return "∞" if math.isinf(v) else format(v, f)


def table_rows(tables: dict) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the study's table (one row per uncertainty and controller)."""
    header = ["uncertainty", "controller", "settling median s", "settling p95 s",
              "RMS median mm", "RMS p95 mm", "failed (angles)", "failed (curvature)"]
    rows = []
    for name, per in tables.items():
        for lab, e in per.items():
            rows.append([name, lab, _fmt(e["settling_median_s"]), _fmt(e["settling_p95_s"]),
                         _fmt(e["rms_median_mm"]), _fmt(e["rms_p95_mm"]),
                         _fmt(100 * e["failure_rate"], ".0f") + " %",
                         _fmt(100 * e["failure_rate_curvature"], ".0f") + " %"])
    return header, rows


def format_robustness(tables: dict) -> str:
    """Plain-text table and claims of the study."""
    header, rows = table_rows(tables)
    w = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
         for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w[i]) for i, h in enumerate(header))]
    lines += ["  ".join(c.ljust(w[i]) for i, c in enumerate(r)) for r in rows]
    lines.append("")
    lines += claims(tables)
    lines.append(failure_sentence(tables))
    return "\n".join(lines)
