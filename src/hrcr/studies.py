"""Running the paper's studies from scenario files: controllers, runs and summaries.

The CLI and the app call these functions; every number they show comes from here.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from . import paper_values
from .controllers import make
from .io import write_atomic
from .metrics import result_step_metrics
from .robot import ContinuumRobot
from .scenario import Scenario
from .simulate import Result, simulate
from .trajectories import StepReference

__all__ = [
    "format_table4",
    "pid_linear_theory",
    "run_scenario",
    "step_summary",
    "table4_rows",
    "write_step_outputs",
]

STEP_COORDS = ("theta1", "phi1", "theta2", "phi2")


def reference_for(scenario: Scenario, robot: ContinuumRobot):
    """The configuration-space reference and initial state of a scenario."""
    if scenario.kind == "step":
        return StepReference(scenario.step["q_target"]), scenario.step["q0"]
    from .trajectories import task_reference

    ref = task_reference(scenario, robot)
    return ref, None


def run_scenario(
    scenario: Scenario,
    controllers: Iterable[str] | None = None,
    *,
    robot: ContinuumRobot | None = None,
    gains: dict[str, dict] | None = None,
    progress: Callable[[str], None] | None = None,
    timings: dict | None = None,
) -> dict[str, Result]:
    """Simulate a scenario for each controller (the controllers' model: its robot; the
    plant: its ``[plant]``, by default the same robot; its ``[dob]`` on every controller).

    Parameters
    ----------
    scenario : Scenario
    controllers : names, optional — default: the scenario's list
    robot : ContinuumRobot, optional — default: built from ``scenario.robot``
    gains : {controller: kwargs}, optional — gains per controller, over the scenario's
        ``[controller.NAME]`` tables and the registry's defaults
    progress : callable, optional — called with each controller name after its run
    timings : dict, optional — filled with ``build_s`` and ``simulate_s``

    Returns
    -------
    {controller name: Result}
    """
    t0 = time.perf_counter()
    robot = robot or scenario.robot_model()
    plant = (robot if scenario.plant is None
             else ContinuumRobot(scenario.plant, robot.coordinates))
    reference, q0 = reference_for(scenario, robot)
    t1 = time.perf_counter()
    out = {}
    for name in controllers or scenario.controllers:
        ctrl = make(name, robot, **{**scenario.gains.get(name, {}), **(gains or {}).get(name, {})})
        if scenario.dob is not None:
            from .controllers.dob import with_dob

            ctrl = with_dob(ctrl, scenario.dob)
        out[name] = simulate(
            plant, ctrl, reference, t_final=scenario.t_final, dt=scenario.dt,
            q0=q0, torque_limit=scenario.torque_limit, loads=list(scenario.loads),
            sensor=scenario.sensor, actuation=scenario.actuation,
            meta={"scenario": scenario.name, "scenario_source": scenario.source},
        )
        if progress is not None:
            progress(name)
    if timings is not None:
        timings["build_s"] = timings.get("build_s", 0.0) + (t1 - t0)
        timings["simulate_s"] = timings.get("simulate_s", 0.0) + (time.perf_counter() - t1)
    return out


def step_summary(results: dict[str, Result]) -> dict[str, dict[str, dict]]:
    """``{controller: {coordinate: step metrics}}`` (the ``hrcr step --json`` document)."""
    return {name: result_step_metrics(res) for name, res in results.items()}


def pid_linear_theory(kp: float = 16.0, kd: float = 8.5, ki: float = 17.0) -> dict[str, float]:
    """Step metrics of the exact closed loop of the inverse-dynamics PID with a perfect
    model: q/q_d = (K_p s + K_i)/(s³ + K_d s² + K_p s + K_i), via python-control."""
    import control

    sys = control.tf([kp, ki], [1.0, kd, kp, ki])
    T = np.linspace(0, 20, 200001)
    _, y = control.step_response(sys, T)
    i2 = control.step_info(y, T, yfinal=1.0, SettlingTimeThreshold=0.02)
    i5 = control.step_info(y, T, yfinal=1.0, SettlingTimeThreshold=0.05)
    return {
        "overshoot_pct": float(i2["Overshoot"]),
        "rise_time_s": float(i2["RiseTime"]),
        "settling_time_2pct_s": float(i2["SettlingTime"]),
        "settling_time_5pct_s": float(i5["SettlingTime"]),
    }


def table4_rows(summary: dict) -> list[dict]:
    """Rows of ours-vs-paper for Table 4 (θ1), one per controller and metric."""
    rows = []
    for ctrl, paper in paper_values.TABLE4.items():
        if ctrl not in summary:
            continue
        m = summary[ctrl]["theta1"]
        for key, label in (
            ("overshoot_pct", "overshoot [%]"),
            ("rise_time_s", "rise time [s]"),
            ("settling_time_5pct_s", "settling time 5 % [s]"),
            ("settling_time_2pct_s", "settling time 2 % [s]"),
        ):
            pkey = "settling_time_s" if key.startswith("settling") else key
            rows.append(
                {"controller": ctrl, "metric": label, "ours": m[key], "paper": paper[pkey]}
            )
    return rows


def _fmt(v) -> str:
    return "never" if v is None else f"{v:.3g}"


def format_table4(summary: dict) -> str:
    """Plain-text table of our θ1 step metrics beside Table 4, with the notes."""
    lines = ["Step response of theta1 (section 7.1) — ours | paper (Table 4)"]
    lines.append(f"{'controller':<11} {'metric':<24} {'ours':>9} {'paper':>9}")
    for r in table4_rows(summary):
        lines.append(
            f"{r['controller']:<11} {r['metric']:<24} {_fmt(r['ours']):>9} {_fmt(r['paper']):>9}"
        )
    lt = pid_linear_theory()
    lines.append(
        "note: with the model in the controller equal to the plant, inverse-dynamics PID makes "
        "the loop exactly linear, ë + K_d ė + K_p e + K_i ∫e = 0; for 16 / 8.5 / 17 linear "
        f"theory gives {lt['overshoot_pct']:.1f} % overshoot, {lt['rise_time_s']:.2f} s rise, "
        f"{lt['settling_time_2pct_s']:.2f} s (2 %) / {lt['settling_time_5pct_s']:.2f} s (5 %) "
        "settling, so Table 4's PID row (28.4 %, 0.45 s) cannot be matched exactly; only its "
        "settling time agrees, under a 5 % band."
    )
    if "smc" in summary and "pid" in summary and "flc" in summary:
        s = {c: summary[c]["theta1"]["settling_time_5pct_s"] for c in ("pid", "flc", "smc")}
        if all(v is not None for v in s.values()):
            lines.append(
                f"SMC settling improvement (5 % band): {100 * (1 - s['smc'] / s['pid']):.1f} % "
                f"vs PID (paper 51 %), {100 * (1 - s['smc'] / s['flc']):.1f} % vs FLC "
                "(paper 10.3 %)"
            )
    return "\n".join(lines)


def write_step_outputs(results: dict[str, Result], out: Path, *, figures: bool = True) -> dict:
    """Write the step study's figures (Figs. 6–13), data (CSV/NPZ) and metrics JSON."""
    from .viz import figures as F

    out = Path(out)
    (out / "data").mkdir(parents=True, exist_ok=True)
    written: dict[str, str] = {}
    for name, res in results.items():
        res.save(out / "data" / f"step_{name}.npz")
        res.save(out / "data" / f"step_{name}.csv")
    summary = step_summary(results)
    write_atomic(out / "step_metrics.json", json.dumps(summary, indent=2).encode())
    if not figures:
        return written
    main = {k: v for k, v in results.items() if k in ("pid", "flc", "smc")}
    if main:
        written["fig09_responses"] = str(F.save(
            F.response_figure(main, "Step responses (Fig. 9)"), out / "fig09_step_responses.png"))
    for num, name in ((10, "pid"), (11, "flc"), (12, "smc")):
        if name in results:
            written[f"fig{num}"] = str(F.save(
                F.error_figure(results[name], f"{F.LABELS[name]}: error and error rate "
                               f"(Fig. {num})"), out / f"fig{num}_{name}_errors.png"))
    if "smc" in results:
        lam = np.asarray(results["smc"].meta["controller"]["lambda"])
        written["fig13"] = str(F.save(F.sliding_surface_figure(results["smc"], lam),
                                      out / "fig13_smc_sliding_surface.png"))
    if "flc" in results:
        from .controllers import FuzzySets

        d = results["flc"].meta["controller"]
        sets = FuzzySets(**{k: d[k] for k in ("e_peaks", "edot_peaks", "u_peaks", "k_e",
                                              "k_edot", "k_u")})
        written["fig06"] = str(F.save(F.membership_figure(sets), out / "fig06_flc_membership.png"))
        written["fig07"] = str(F.save(F.control_surface(sets), out / "fig07_flc_surface.png"))
    if "amouri_pid" in results:
        written["fig08"] = str(F.save(F.validation_figure(results["amouri_pid"]),
                                      out / "fig08_amouri_validation.png"))
    return written


def track_summary(results: dict[str, Result]) -> dict[str, dict[str, float]]:
    """``{controller: tracking metrics (mm)}`` (the ``hrcr track --json`` document)."""
    return {name: res.tracking_metrics() for name, res in results.items()}


def write_track_outputs(scenario: Scenario, results: dict[str, Result], out: Path,
                        robot: ContinuumRobot | None = None, *, figures: bool = True) -> dict:
    """Write a trajectory study's figures (Figs. 14–19), data and metrics."""
    from .viz import figures as F

    out = Path(out)
    (out / "data").mkdir(parents=True, exist_ok=True)
    robot = robot or scenario.robot_model()
    for name, res in results.items():
        res.save(out / "data" / f"{scenario.name}_{name}.npz")
        res.save(out / "data" / f"{scenario.name}_{name}.csv")
    write_atomic(out / f"{scenario.name}_metrics.json",
                 json.dumps(track_summary(results), indent=2).encode())
    written: dict[str, str] = {}
    if figures:
        written["path"] = str(F.save(F.tracking_figure(results, robot, scenario.title),
                                     out / f"{scenario.name}_path.png"))
        written["config"] = str(F.save(
            F.response_figure(results, f"{scenario.title}: configuration response"),
            out / f"{scenario.name}_configuration.png"))
        written["error"] = str(F.save(F.tip_error_figure(results, f"{scenario.title}: tip error"),
                                      out / f"{scenario.name}_tip_error.png"))
    return written


def workspace_samples(robot: ContinuumRobot, n: int = 20000, *, theta_max: float = np.pi,
                      seed: int = 0) -> np.ndarray:
    """Section tips for random configurations, θ_i ∈ [0, θ_max], φ_i ∈ (−π, π]:
    (n, N, 3) m (Fig. 4)."""
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n = {n!r} is invalid: allowed range is integers >= 1")
    rng = np.random.default_rng(seed)
    q = np.empty((n, robot.n_q))
    q[:, 0::2] = rng.uniform(0, theta_max, (n, robot.n_sections))
    q[:, 1::2] = rng.uniform(-np.pi, np.pi, (n, robot.n_sections))
    return robot.section_tips(q)
