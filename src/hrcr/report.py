"""The reproduction study: every run of the paper, a report beside the paper's numbers.

:func:`reproduce` runs the step study (with Amouri et al.'s PID for the model
validation of §6), the three task-space paths with every controller and the workspace,
then writes ``report.md``, ``report.html``, ``summary.json`` (metrics and provenance),
the figures and ``data/`` (time series, CSV and NPZ).
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import __version__, paper_values
from .errors import show
from .io import write_atomic
from .params import robot_to_dict
from .robot import ContinuumRobot
from .scenario import Scenario, load_scenario
from .studies import (
    cable_study,
    draw_inline,
    pid_linear_theory,
    run_scenario,
    step_summary,
    table4_rows,
    tension_mode_step,
    track_summary,
    workspace_samples,
    write_step_outputs,
    write_track_outputs,
)
from .viz.pool import FigurePool, default_workers

__all__ = ["Report", "reproduce"]

PATHS = ("circle", "sine", "helix")
#: progress ticks of :func:`reproduce`: 4 step runs, 3 × 3 path runs, the cable study,
#: the workspace, the figures (waiting for the drawing processes), the PCC accuracy and
#: the robustness section
N_STAGES = 18


class Report:
    """A document built once and rendered to Markdown and HTML."""

    def __init__(self, title: str) -> None:
        self.title = title
        self.blocks: list[tuple[str, object]] = []

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", (level, text)))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        self.blocks.append(("table", (header, rows)))

    def img(self, path: str, caption: str) -> None:
        self.blocks.append(("img", (path, caption)))

    def markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for kind, val in self.blocks:
            if kind == "h":
                level, text = val
                out += ["#" * (level + 1) + " " + text, ""]
            elif kind == "p":
                out += [str(val), ""]
            elif kind == "table":
                header, rows = val
                out.append("| " + " | ".join(header) + " |")
                out.append("|" + "---|" * len(header))
                out += ["| " + " | ".join(r) + " |" for r in rows]
                out.append("")
            elif kind == "img":
                path, cap = val
                out += [f"![{cap}]({path})", "", f"*{cap}*", ""]
        return "\n".join(out)

    def html(self) -> str:
        e = html.escape
        out = [
            "<!DOCTYPE html><html><head><meta charset='utf-8'>",
            f"<title>{e(self.title)}</title>",
            "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45}"
            "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
            "padding:3px 8px;text-align:right}th{background:#eee}img{max-width:100%}"
            "figcaption{font-style:italic;color:#444}</style></head><body>",
            f"<h1>{e(self.title)}</h1>",
        ]
        for kind, val in self.blocks:
            if kind == "h":
                level, text = val
                out.append(f"<h{level + 1}>{e(text)}</h{level + 1}>")
            elif kind == "p":
                out.append(f"<p>{e(str(val))}</p>")
            elif kind == "table":
                header, rows = val
                out.append("<table><tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr>")
                out += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows]
                out.append("</table>")
            elif kind == "img":
                path, cap = val
                out.append(f"<figure><img src='{e(path)}' alt='{e(cap)}'>"
                           f"<figcaption>{e(cap)}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out)


def _f(v, fmt: str = ".3g") -> str:
    return "never" if v is None else format(v, fmt)


def _run_all(out: Path, t_scale: float, figures: bool, tick, timings: dict, draw):
    """The runs of :func:`reproduce`, with their data and figures (drawn by ``draw``)."""

    def scaled(sc: Scenario) -> Scenario:
        if t_scale == 1.0:
            return sc
        step = 0.01  # a multiple of every controller's default dt
        return sc.with_duration(max(step, round(sc.t_final * t_scale / step) * step))

    # --- step study + model validation ---------------------------------------------
    step_sc = scaled(load_scenario("step"))
    robot = ContinuumRobot(step_sc.robot)

    # --- workspace: queued first (the costliest figure; it needs no run) -----------------
    t0 = time.perf_counter()
    if figures:
        draw("workspace_figure", (workspace_samples(robot, 20000), robot.params.gravity),
             out / "fig04_workspace.png")
    timings["plot_s"] += time.perf_counter() - t0
    tick("workspace")
    step_res = run_scenario(step_sc, robot=robot, timings=timings,
                            progress=lambda n: tick(f"step/{n}"))
    t0 = time.perf_counter()
    step_figs = write_step_outputs(step_res, out, figures=figures, draw=draw)
    timings["plot_s"] += time.perf_counter() - t0
    summary_step = step_summary(step_res)

    # --- trajectories ------------------------------------------------------------------
    track = {}
    track_res = {}
    track_figs = {}
    scenarios = {"step": step_sc}
    for name in PATHS:
        sc = scaled(load_scenario(name))
        scenarios[name] = sc
        res = run_scenario(sc, robot=robot, timings=timings,
                           progress=lambda n, name=name: tick(f"{name}/{n}"))
        t0 = time.perf_counter()
        track_figs[name] = write_track_outputs(sc, res, out, robot, figures=figures, draw=draw)
        timings["plot_s"] += time.perf_counter() - t0
        track[name] = track_summary(res)
        track_res[name] = res

    # --- cables: the tensions the runs need, and the step in tension mode -------------
    t0 = time.perf_counter()
    all_res = {"step": {k: v for k, v in step_res.items() if k != "amouri_pid"}}
    all_res.update(track_res)
    cables = {"f_min_N": 1.0, "routing": "through",
              "needed": cable_study(all_res, robot, f_min=1.0),
              "tension_step": tension_mode_step(step_sc, robot, step_res, f_min=1.0)}
    timings["simulate_s"] += time.perf_counter() - t0

    tick("cables; drawing the figures" if figures else "cables")
    return (summary_step, step_res, step_sc, robot, step_figs, track, track_figs, scenarios,
            cables)


def reproduce(
    out: str | Path,
    *,
    t_scale: float = 1.0,
    figures: bool = True,
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
    robustness_samples: int | None = None,
    pool: FigurePool | None = None,
    before: Callable[[str], None] | None = None,
) -> dict:
    """Run the whole study and write the report into ``out``.

    Parameters
    ----------
    out : folder
    t_scale : float — scale every scenario's duration (1 = the paper's; tests use less)
    figures : bool — write figures (the report refers to them)
    progress : callable — called with a label after each of the :data:`N_STAGES` stages
    workers : int, optional — processes that draw the figures (default
        :func:`default_workers`; 1 draws them in this process)
    robustness_samples : samples per uncertainty of the robustness section (default
        :data:`hrcr.robustness.REPRODUCE_SAMPLES`, on the step in angle coordinates; 0
        leaves the section out)
    pool : FigurePool, optional — drawing processes the caller started earlier (their
        start-up then overlaps the caller's; ``workers`` is ignored); closed on return
    before : callable, optional — called with ``"pcc"`` and ``"adaptive"`` before the
        PCC comparison and the robustness section (the CLI waits there for the process
        that compiles their kernels on a cold cache, :mod:`hrcr._warm`)

    Returns
    -------
    dict — the summary written to ``summary.json`` (plus ``timings_s``).
    """
    if not 0 < t_scale <= 1:
        raise ValueError(f"t_scale = {show(t_scale)} is invalid: allowed range is (0, 1]")
    out = Path(out)
    t_start = time.perf_counter()
    timings = {"build_s": 0.0, "simulate_s": 0.0, "plot_s": 0.0}
    tick = progress or (lambda label: None)
    wait = before or (lambda step: None)
    if pool is not None and not figures:
        pool.close()
        pool = None
    if pool is None:
        pool = FigurePool((workers or default_workers()) if figures else 1)
    try:
        (summary_step, step_res, step_sc, _robot, step_figs, track, track_figs, scenarios,
         cables) = _run_all(out, t_scale, figures, tick, timings, pool)
        # the drawing processes go on with the queued figures while this one computes the
        # PCC accuracy and the robustness section; they are waited for at the end
        t0 = time.perf_counter()
        wait("pcc")
        timings["wait_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        pcc = pcc_accuracy(out if figures else None, draw=pool)
        timings["pcc_s"] = time.perf_counter() - t0
        tick("how good is PCC")

        # --- robustness (issue 10): a small sample of every uncertainty ------------------
        from .robustness import REPRODUCE_SAMPLES, robustness_study, robustness_tables

        n_rob = REPRODUCE_SAMPLES if robustness_samples is None else int(robustness_samples)
        robust = None
        if n_rob > 0:
            pool.warm_here()  # the runs release the GIL: matplotlib loads meanwhile
            t0 = time.perf_counter()
            wait("adaptive")
            timings["wait_s"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            study = robustness_study(out / "robustness", n_samples=n_rob,
                                     scenarios=("step",), coordinates=("angles",), seeds=(0,),
                                     t_scale=t_scale, replace_stale=True)
            robust = robustness_tables(study)
            timings["robustness_s"] = time.perf_counter() - t0
            tick("robustness")
        t0 = time.perf_counter()
        pool.wait()
        timings["plot_s"] += time.perf_counter() - t0
    except BaseException:
        pool.abort()  # the run failed: the figures still queued are not drawn
        raise
    finally:
        pool.close()
    tick("figures" if figures else "report")

    summary = {
        "provenance": {
            "hrcr_version": __version__,
            "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "t_scale": t_scale,
            "robot": robot_to_dict(step_sc.robot),
            "scenarios": {k: v.source for k, v in scenarios.items()},
            "paper": "Modeling and Trajectory Tracking Control for a Multi-Section Continuum "
                     "Manipulator (Table 3 robot, ERRATA choices)",
        },
        "step": summary_step,
        "controllers": {name: res.meta["controller"] for name, res in step_res.items()},
        "pid_linear_theory": pid_linear_theory(),
        "tracking": track,
        "cables": cables,
        "pcc_accuracy": pcc,
        "robustness": robust,
        "paper_values": {
            "table4": paper_values.TABLE4,
            "sine_smc_max_error_mm": paper_values.SINE_SMC_MAX_ERROR_MM,
            "settling_improvement_pct": paper_values.SETTLING_IMPROVEMENT_PCT,
        },
    }
    timings["total_s"] = time.perf_counter() - t_start
    summary["timings_s"] = timings
    write_atomic(out / "summary.json", json.dumps(summary, indent=2).encode())
    rep = _build_report(summary, step_figs, track_figs, figures, out)
    write_atomic(out / "report.md", rep.markdown().encode())
    write_atomic(out / "report.html", rep.html().encode())
    return summary


def _cable_section(rep: Report, summary: dict) -> None:
    """Beyond the paper: the cable tensions behind its generalised torques."""
    cab = summary.get("cables")
    if not cab:
        return
    rep.h(1, "Beyond the paper: the cable tensions these torques need")
    rep.p(f"The paper's controllers output generalised torques; its robot pulls cables. Each "
          f"run's τ(t) is allocated to the six cables (`routing = \"{cab['routing']}\"`: a "
          f"distal cable runs through the proximal disks; least-norm tensions ≥ "
          f"{cab['f_min_N']:g} N of pretension, no upper limit, `hrcr.actuation.allocate`). "
          "'Not exact' counts the samples where no set of pulls makes τ — at θ = 0 no "
          "tension makes a φ torque in the paper's angle coordinates. The kilonewtons come "
          "from the paper preset's 7 kg backbone per section (ERRATA, Table 3).")
    rows = []
    for scen, per in cab["needed"].items():
        for ctrl, m in per.items():
            rows.append([scen, ctrl, _f(m["peak_N"]), _f(m["rms_N"]),
                         f"{100 * m['inexact_fraction']:.2g} %", _f(m["max_residual_nm"])])
    rep.table(["run", "controller", "peak N", "RMS N", "not exact", "max residual N·m"], rows)
    rows = []
    for ctrl, m in cab["tension_step"].items():
        for key, label in (("overshoot_pct", "overshoot %"), ("rise_time_s", "rise s"),
                           ("settling_time_5pct_s", "settling 5 % s")):
            rows.append([ctrl, label, _f(m["torque"][key]), _f(m["tension"][key])])
        rows.append([ctrl, "largest deviation of q, rad", "", _f(m["max_q_difference_rad"])])
    rep.p("The step of §7.1 run in tension mode (the plant receives −(∂l/∂q)ᵀf of the "
          "allocated tensions) beside the torque-mode run:")
    rep.table(["controller", "θ1 metric", "torque mode", "tension mode"], rows)


def _rel(path: str | Path, out: Path) -> str:
    import os

    return os.path.relpath(Path(path), out)


def _build_report(summary: dict, step_figs: dict, track_figs: dict, figures: bool,
                  out: Path) -> Report:
    rep = Report("hrcr reproduction of “Modeling and Trajectory Tracking Control for a "
                 "Multi-Section Continuum Manipulator”")
    prov = summary["provenance"]
    rep.p(f"hrcr {prov['hrcr_version']}, {prov['date']}, Python {prov['python']}. Robot: the "
          "paper() preset (Table 3 exactly, E_S = E_P, gravity as eq. 22 is printed, see "
          "ERRATA). All controllers use the same model as the plant. Durations scaled by "
          f"{prov['t_scale']:g}.")
    # --- Table 4 -------------------------------------------------------------------------
    rep.h(1, "Step response (§7.1, Table 4)")
    step = summary["step"]
    rows = [[r["controller"], r["metric"], _f(r["ours"]), _f(r["paper"])]
            for r in table4_rows(step)]
    rep.table(["controller", "θ1 metric", "ours", "paper (Table 4)"], rows)
    lt = summary["pid_linear_theory"]
    pid1 = step.get("pid", {}).get("theta1", {})
    rep.p(
        "PID: with inverse dynamics and the plant's own model the loop is exactly linear, "
        "ë + K_d ė + K_p e + K_i ∫e = 0, whatever the robot; for K_p, K_d, K_i = 16, 8.5, 17 "
        f"linear theory gives {lt['overshoot_pct']:.1f} % overshoot, {lt['rise_time_s']:.2f} s "
        f"rise, {lt['settling_time_2pct_s']:.2f} s (2 %) and {lt['settling_time_5pct_s']:.2f} s "
        f"(5 %) settling; our simulation gives {_f(pid1.get('overshoot_pct'))} %, "
        f"{_f(pid1.get('rise_time_s'))} s and {_f(pid1.get('settling_time_5pct_s'))} s (5 %). "
        "Table 4's 28.4 % and 0.45 s cannot be reached by this law with these gains, and "
        "only its settling time (2.85 s) agrees, under a 5 % band. The paper's simulation "
        "must differ in something it does not state."
    )
    rep.p(
        "FLC: the paper's membership functions (Fig. 6) are lost. Ours are triangular sets on "
        "normalised universes with scaling gains, tuned by the re-runnable procedure in "
        "hrcr.controllers.fuzzy_tuning to Table 4's row (its settling time under a 2 % "
        "band); the match is by construction, not a validation. Note that the paper's PID "
        "settling time agrees with a 5 % band and its FLC's with a 2 % band: Table 4 does "
        "not say which band it used."
    )
    smc = summary.get("controllers", {}).get("smc")
    if smc and "smc" in step:
        lam, mu, d0 = smc["lambda"][0], smc["mu"][0], smc["delta0"][0]
        m = step["smc"]["theta1"]
        rep.p(
            f"SMC (λ = {lam:g}, μ = {mu:g}, δ(0) = {d0:g} rad/s): once on the sliding surface "
            f"the error decays as e^(−λt), so the 10–90 % rise time cannot be much below "
            f"ln 9 / λ = {np.log(9) / lam:.2f} s plus the reaching phase; we get "
            f"{_f(m['rise_time_s'])} s against the paper's "
            f"{paper_values.TABLE4['smc']['rise_time_s']:g} s, and a 5 % settling time of "
            f"{_f(m['settling_time_5pct_s'])} s against "
            f"{paper_values.TABLE4['smc']['settling_time_s']:g} s. δ(0) is not given in the "
            "paper; between 0.01 and 1 rad/s it changes these figures by a few hundredths of "
            "a second."
        )
    if all(c in step for c in ("pid", "flc", "smc")):
        s5 = {c: step[c]["theta1"]["settling_time_5pct_s"] for c in ("pid", "flc", "smc")}
        s2 = {c: step[c]["theta1"]["settling_time_2pct_s"] for c in ("pid", "flc", "smc")}
        imp = paper_values.SETTLING_IMPROVEMENT_PCT

        def pct(a, b):
            return "n/a" if a is None or b is None else f"{100 * (1 - a / b):.1f} %"

        rep.table(
            ["SMC settling-time improvement", "ours (5 % band)", "ours (2 % band)", "paper"],
            [["vs PID", pct(s5["smc"], s5["pid"]), pct(s2["smc"], s2["pid"]),
              f"{imp['smc_vs_pid']:g} %"],
             ["vs FLC", pct(s5["smc"], s5["flc"]), pct(s2["smc"], s2["flc"]),
              f"{imp['smc_vs_flc']:g} %"]],
        )
        rep.p("The abstract's 51 % and 10.3 % are 1 − 1.40/2.85 and 1 − 1.40/1.56 from Table 4. "
              "Ours follow from our settling times: the PID's is set by linear theory and the "
              "FLC's by its tuning, so the differences above carry over.")
    coords = ("theta1", "phi1", "theta2", "phi2")
    rows = []
    for ctrl, per in step.items():
        for c in coords:
            m = per[c]
            rows.append([ctrl, c, _f(m["overshoot_pct"]), _f(m["rise_time_s"]),
                         _f(m["settling_time_2pct_s"]), _f(m["settling_time_5pct_s"]),
                         _f(m["steady_state_error_deg"], ".2g"), _f(m["peak_torque_Nm"])])
    rep.p("All coordinates:")
    rep.table(["controller", "coordinate", "overshoot %", "rise s", "settling 2 % s",
               "settling 5 % s", "final error °", "peak |τ| N·m"], rows)
    if figures:
        for key, cap in (
            ("fig09_responses", "Fig. 9: step responses of θ1, θ2, φ1, φ2"),
            ("fig10", "Fig. 10: PID error and error rate"),
            ("fig11", "Fig. 11: FLC error and error rate"),
            ("fig12", "Fig. 12: SMC error and error rate"),
            ("fig13", "Fig. 13: SMC sliding surface and boundary layer"),
            ("fig06", "Fig. 6: FLC membership functions (ours; the paper's are lost)"),
            ("fig07", "Fig. 7: FLC control surface"),
        ):
            if key in step_figs:
                rep.img(_rel(step_figs[key], out), cap)
    # --- validation ------------------------------------------------------------------------
    rep.h(1, "Model validation with Amouri et al.'s PID (§6, Fig. 8)")
    if "amouri_pid" in step:
        m = step["amouri_pid"]
        rep.p(
            "Amouri et al.'s gains (Table 2: k_p = 2.8, k_i = 0.004, k_d = 0.38) run as the "
            "inverse-dynamics PID on the same step. Their comparison data (Fig. 8) is lost, so "
            "only our response is reported: θ1 reaches "
            f"{_f(m['theta1']['overshoot_pct'])} % overshoot, rise {_f(m['theta1']['rise_time_s'])}"
            f" s, final error {_f(m['theta1']['steady_state_error_deg'], '.2g')}°."
        )
        if figures and "fig08" in step_figs:
            rep.img(_rel(step_figs["fig08"], out), "Fig. 8: θ_i and φ_i under Amouri et al.'s PID")
    # --- tracking -------------------------------------------------------------------------
    rep.h(1, "Trajectory tracking (§7.2, Figs. 14–19)")
    rep.p("Paths (the paper omits centres and sizes; our choices are in the scenario files): "
          "a 50 mm circle in the x–z plane in 6 s; two waves of a sinusoid inclined 45° in "
          "the x–z plane (100 mm, ±10 mm, 10 s); a conical helix from its apex (3 turns, "
          "0→50 mm, 100 mm rise, 12 s). References: each sample solved by minimum-norm "
          "(pseudo-inverse, eq. 12) Newton steps from the previous one, splined so that q̇_d, "
          "q̈_d are exact derivatives (they satisfy eq. 11 and 13 with the path's velocity "
          "and acceleration); the robot starts at rest on the path's first point.")
    rows = []
    for name, per in summary["tracking"].items():
        for ctrl, m in per.items():
            rows.append([name, ctrl, _f(m["rms_error_mm"]), _f(m["max_error_mm"]),
                         _f(m["final_error_mm"]), _f(m["rms_error_after_1s_mm"]),
                         _f(m["max_error_after_1s_mm"])])
    rep.table(["path", "controller", "RMS mm", "max mm", "final mm", "RMS after 1 s mm",
               "max after 1 s mm"], rows)
    sine = summary["tracking"].get("sine", {}).get("smc")
    if sine:
        ok = sine["max_error_mm"] < paper_values.SINE_SMC_MAX_ERROR_MM
        rep.table(["claim", "paper", "ours"],
                  [["SMC error on the sinusoid", f"< {paper_values.SINE_SMC_MAX_ERROR_MM} mm",
                    f"max {sine['max_error_mm']:.3g} mm (after 1 s: "
                    f"{sine['max_error_after_1s_mm']:.3g} mm) — "
                    f"{'agrees' if ok else 'does not agree'}"]])
    rep.p("The FLC has no feed-forward of q̈_d (eq. 32), so it lags on every path; the PID's "
          "overshoot from the initial velocity mismatch decays within its settling time; the "
          "SMC tracks best, as in the paper. Absolute figures depend on the unstated path "
          "sizes and speeds.")
    if figures:
        for name, figs in track_figs.items():
            for key, cap in (("path", "3D path with the backbone and a magnified view"),
                             ("config", "configuration response"), ("error", "tip error")):
                if key in figs:
                    rep.img(_rel(figs[key], out), f"{name}: {cap}")
        rep.img("fig04_workspace.png", "Fig. 4: workspace of each section's tip")
    _cable_section(rep, summary)
    if "pcc_accuracy" in summary:
        _pcc_accuracy_section(rep, summary["pcc_accuracy"])
    # --- robustness ---------------------------------------------------------------------------
    if summary.get("robustness"):
        from .robustness import claims, failure_sentence, table_rows

        rob = summary["robustness"]
        runs = next(iter(rob.values()))["pid"]["runs"]
        rep.h(1, "Robustness under model mismatch and disturbances (issue 10)")
        rep.p("Every run above uses a controller model equal to the plant. Here the model "
              "stays nominal while the plant changes (mass, stiffness ±30 %, an unknown "
              "0–200 g tip payload), a disturbance torque acts on θ1 and θ2 (constant "
              "−1…1 N·m, or sinusoidal 0–1 N·m at 0.2–2 Hz), or the controller is digital "
              "with sensor noise (200 Hz) or a 1–5 ms delay (1 kHz) — on the §7.1 step, "
              "each controller without and with the generalised-momentum disturbance "
              "observer (DOB, 10 Hz). This is a preview, not a distribution: "
              f"{runs} run{'' if runs == 1 else 's'} per uncertainty and "
              "controller (Latin hypercube; the sample is sized to this report's time "
              "budget); `hrcr robustness` runs 8 samples per uncertainty, on the paths and "
              "in curvature coordinates too. Settling: θ1, 5 % band; a failed run (diverged, "
              "or a coordinate that never settles into its band) counts as ∞.")
        header, rows = table_rows(rob)
        keep = [0, 1, 2, 3, 6]
        rep.table([header[i] for i in keep], [[r[i] for i in keep] for r in rows])
        if runs < 5:
            rep.p(f"With {runs} run{'' if runs == 1 else 's'} per case, each sentence below "
                  "describes those runs, not the uncertainty: read them as a check that the "
                  "study runs, and `hrcr robustness` for the answer.")
        for line in claims(rob):
            rep.p(line)
        rep.p(failure_sentence(rob))
    # --- timing -----------------------------------------------------------------------------
    t = summary["timings_s"]
    rep.h(1, "Run time")
    rob_t = (f", PCC accuracy {t['pcc_s']:.2f} s" if "pcc_s" in t else "") + (
        f", robustness section {t['robustness_s']:.2f} s" if "robustness_s" in t else "")
    rep.p(f"model build and references {t['build_s']:.2f} s, simulation {t['simulate_s']:.2f} s, "
          f"figures {t['plot_s']:.2f} s{rob_t}, total {t['total_s']:.2f} s.")
    return rep


# --- how good is PCC for this robot (issue 13) ----------------------------------------------


def pcc_accuracy(out: Path | None = None, arcs: tuple[int, ...] = (1, 2, 5, 10), *,
                 draw: Callable[[str, tuple, Path], str] | None = None) -> dict:
    """The PCC statics against the Cosserat rod for the paper's robot with a consistent
    backbone (``paper_consistent(2)``: the literal preset cannot hold its own weight),
    hanging as a horizontal cantilever under its own weight with slack cables
    (:func:`hrcr.cosserat.compare_pcc`). Writes ``fig_pcc_validation.png`` into ``out``
    when given, by ``draw`` (as :func:`hrcr.studies.write_step_outputs`'s; default
    here and now). About a second."""
    from .cosserat import compare_pcc
    from .params import paper_consistent

    t0 = time.perf_counter()
    cmp = compare_pcc(paper_consistent(2), 0.0, arcs=arcs)
    kappa = np.hypot(cmp.cosserat.curvature[:, 0], cmp.cosserat.curvature[:, 1])
    d = {"preset": "paper_consistent(2)", "tensions_N": 0.0,
         "base_curvature_rad_m": float(kappa[0]), **cmp.to_dict()}
    if out is not None:
        k = 5 if 5 in arcs else arcs[-1]
        (draw or draw_inline)("pcc_validation_figure", (cmp, (1, k)),
                              Path(out) / "fig_pcc_validation.png")
        d["figure"] = "fig_pcc_validation.png"
    d["time_s"] = time.perf_counter() - t0
    return d


def _pcc_accuracy_section(rep: Report, d: dict) -> None:
    rep.h(1, "How good is PCC for this robot")
    rows = d["rows"]
    L = d["length_m"]
    rep.p(
        f"Robot: the {d['preset']} preset (Table 3 with A_P consistent with I_P; the "
        "literal paper() backbone weighs 7 kg per section and cannot hold itself up), a "
        f"horizontal cantilever of length {L:g} m under its own weight, cables slack. The "
        "reference is a Cosserat (Kirchhoff) rod with the same stiffness, weights and disks "
        "(hrcr.cosserat; `hrcr validate` for other loads). With cables alone and no gravity "
        "PCC is exact; under gravity the curvature falls from "
        f"{d.get('base_curvature_rad_m', float('nan')):.3g} rad/m at the base to 0 at the tip, "
        "which one constant-curvature arc per section cannot follow."
    )
    rep.table(["arcs per section", "PCC tip error mm", "% of length"],
              [[str(r["arcs_per_section"]), f"{r['error_mm']:.2f}",
                f"{r['error_percent_of_length']:.2f}"] for r in rows])
    rep.p("The paper's model (1 arc per section) is the first row; one arc per disk interval "
          "(5 per section) is `paper_consistent(arcs_per_section=5)`.")
    if "figure" in d:
        rep.img(d["figure"], "PCC backbones (1 and 5 arcs per section) and the Cosserat rod")
