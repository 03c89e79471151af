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
from .errors import show
from .io import write_atomic
from .metrics import result_step_metrics
from .robot import ContinuumRobot
from .scenario import Scenario
from .simulate import DEFAULT_MEMORY_LIMIT, Result, default_step, simulate
from .simulate import run_memory as sim_run_memory
from .trajectories import StepReference

__all__ = [
    "cable_study",
    "check_scenario",
    "format_table4",
    "pid_linear_theory",
    "prepare",
    "run_scenario",
    "step_summary",
    "table4_rows",
    "tension_mode_step",
    "write_step_outputs",
    "write_track_outputs",
]

STEP_COORDS = ("theta1", "phi1", "theta2", "phi2")


def reference_for(scenario: Scenario, robot: ContinuumRobot):
    """The configuration-space reference and initial state of a scenario."""
    if scenario.kind == "step":
        return StepReference(scenario.step["q_target"]), scenario.step["q0"]
    from .trajectories import task_reference

    ref = task_reference(scenario, robot)
    return ref, None


#: the largest run :func:`run_scenario` starts (bytes): :func:`hrcr.simulate.simulate`'s limit
MAX_RUN_BYTES = DEFAULT_MEMORY_LIMIT


def run_memory(n_q: int, n_states: int, t_final: float, dt: float, refine: int = 8) -> float:
    """Bytes a closed-loop RK4 run allocates (:func:`hrcr.simulate.run_memory`, the
    estimate ``simulate`` itself checks), for ``n_states`` states per coordinate."""
    steps = int(round(t_final / dt))
    return float(sim_run_memory(n_q, n_q // 2, n_states * n_q, steps, 1, refine))


def check_run_size(scenario: Scenario, dt: float, n_q: int, n_states: int = 2) -> None:
    """Refuse a run that would need more than :data:`MAX_RUN_BYTES` before allocating it,
    naming the scenario, ``t_final_s``, ``dt_s`` and the memory it would need."""
    need = run_memory(n_q, n_states, scenario.t_final, dt)
    if need > MAX_RUN_BYTES:
        steps = scenario.t_final / dt
        raise ValueError(
            f"scenario {scenario.source or scenario.name}: t_final_s = {scenario.t_final:g} "
            f"with dt_s = {dt:g} is {steps:.3g} steps and would need about "
            f"{need / 2**30:.3g} GiB of memory (the limit is {MAX_RUN_BYTES / 2**30:g} GiB): "
            "shorten t_final_s or take a larger dt_s"
        )


def scenario_step(scenario: Scenario, controller, plant: ContinuumRobot | None = None
                  ) -> float:
    """The RK4 step of a scenario's run (s): its ``dt_s`` (or the controller's default),
    fitted to the run's disturbance observer (on ``controller``), sensor rate, finer
    ``plant`` and duration by :func:`hrcr.simulate.default_step` — as a sweep of the
    scenario steps its runs."""
    return default_step(controller, scenario.sensor, plant, base=scenario.dt,
                        t_final=scenario.t_final)


def check_scenario(scenario: Scenario, controllers: Iterable[str] | None = None, *,
                   robot: ContinuumRobot | None = None,
                   gains: dict[str, dict] | None = None) -> dict:
    """Build the controllers of a run and refuse it if it would not fit in memory
    (:func:`check_run_size`), before anything is compiled or allocated.

    Returns ``{name: controller}``.
    """
    robot = robot or scenario.robot_model()
    names = list(controllers or scenario.controllers)
    ctrls = {name: make(name, robot, **{**scenario.gains.get(name, {}),
                                        **(gains or {}).get(name, {})}) for name in names}
    for ctrl in ctrls.values():
        if scenario.dob is not None:
            from .controllers.dob import with_dob

            ctrl = with_dob(ctrl, scenario.dob)
        check_run_size(scenario, scenario_step(scenario, ctrl), robot.n_q,
                       len(ctrl.state_names) + (1 if scenario.dob is not None else 0))
    return ctrls


def prepare(robot: ContinuumRobot, controllers: Iterable[str] = ("pid", "flc", "smc"), *,
            progress: Callable[[str], None] | None = None) -> None:
    """Load (on the first run: compile) the closed-loop kernels for these controllers,
    with a two-step run each, so that the runs that follow are timed on their own."""
    ref = StepReference(np.zeros(robot.n_q))
    for name in dict.fromkeys(controllers):
        ctrl = make(name, robot)
        simulate(robot, ctrl, ref, t_final=2 * ctrl.default_dt, q0=np.full(robot.n_q, 1e-3))
        if progress is not None:
            progress(name)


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
    ctrls = check_scenario(scenario, controllers, robot=robot, gains=gains)
    reference, q0 = reference_for(scenario, robot)
    t1 = time.perf_counter()
    out = {}
    for name, ctrl in ctrls.items():
        if scenario.dob is not None:
            from .controllers.dob import with_dob

            ctrl = with_dob(ctrl, scenario.dob)
        out[name] = simulate(
            plant, ctrl, reference, t_final=scenario.t_final,
            dt=scenario_step(scenario, ctrl, plant),
            q0=q0, torque_limit=scenario.torque_limit, loads=list(scenario.loads),
            sensor=scenario.sensor, actuation=scenario.actuation, method=scenario.method,
            rtol=scenario.rtol, atol=scenario.atol,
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
    model: q/q_d = (K_p s + K_i)/(s³ + K_d s² + K_p s + K_i), its step response sampled
    every 0.1 ms over 20 s and measured as python-control's ``step_info`` does
    (:func:`hrcr.metrics.step_info`).

    The response is the partial-fraction sum y(t) = 1 + Σ_i r_i e^{p_i t} over the three
    poles p_i (residues r_i = (K_p p_i + K_i) / (p_i Π_{j≠i}(p_i − p_j))), vectorised;
    ``control.step_response`` (a 200,000-step loop, 0.7 s) when poles nearly coincide
    (their residues grow as 1/gap², so the sum loses digits).
    ``tests/test_studies.py`` holds the two equal.
    """
    from .metrics import step_info

    T = np.linspace(0, 20, 200001)
    y = _pid_step_response(kp, kd, ki, T)
    if y is None:
        import control

        _, y = control.step_response(control.tf([kp, ki], [1.0, kd, kp, ki]), T)
    os2, rise, s2 = step_info(T, y, 1.0, 0.02)
    _, _, s5 = step_info(T, y, 1.0, 0.05)
    return {
        "overshoot_pct": os2,
        "rise_time_s": rise,
        "settling_time_2pct_s": s2,
        "settling_time_5pct_s": s5,
    }


def _pid_step_response(kp: float, kd: float, ki: float, T: np.ndarray) -> np.ndarray | None:
    """Unit step response of (K_p s + K_i)/(s³ + K_d s² + K_p s + K_i) at times T (s) by
    partial fractions; None when two poles are within 1e-3 (relative) of each other or
    one is at 0 (the sum is then ill-conditioned)."""
    p = np.roots([1.0, kd, kp, ki])
    scale = max(1.0, float(np.max(np.abs(p))))
    gaps = [abs(p[i] - p[j]) for i in range(3) for j in range(i + 1, 3)]
    if min(gaps) < 1e-3 * scale or np.min(np.abs(p)) < 1e-9 * scale:
        return None
    y = np.ones_like(T, dtype=complex)
    for i in range(3):
        den = p[i] * np.prod([p[i] - p[j] for j in range(3) if j != i])
        y += (kp * p[i] + ki) / den * np.exp(p[i] * T)
    return y.real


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


def draw_inline(builder: str, args: tuple, path: Path) -> str:
    """Draw figure ``builder`` of :mod:`hrcr.viz.figures` with ``args`` and save it as PNG
    at ``path``, in this process (the default ``draw`` of the writers below)."""
    from .viz.figures import draw_figure

    return draw_figure(builder, args, path)


def write_step_outputs(results: dict[str, Result], out: Path, *, figures: bool = True,
                       draw: Callable[[str, tuple, Path], str] = draw_inline) -> dict:
    """Write the step study's figures (Figs. 6–13), data (CSV/NPZ) and metrics JSON.

    ``draw(builder, args, path)`` draws one figure (default: here and now; the report
    passes a pool of processes) and returns the path it writes.
    """
    from .viz.figures import LABELS

    out = Path(out)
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
        written["fig09_responses"] = draw("response_figure", (main, "Step responses (Fig. 9)"),
                                          out / "fig09_step_responses.png")
    for num, name in ((10, "pid"), (11, "flc"), (12, "smc")):
        if name in results:
            written[f"fig{num}"] = draw(
                "error_figure",
                (results[name], f"{LABELS[name]}: error and error rate (Fig. {num})"),
                out / f"fig{num}_{name}_errors.png")
    if "smc" in results:
        lam = np.asarray(results["smc"].meta["controller"]["lambda"])
        written["fig13"] = draw("sliding_surface_figure", (results["smc"], lam),
                                out / "fig13_smc_sliding_surface.png")
    if "flc" in results:
        from .controllers import FuzzySets

        d = results["flc"].meta["controller"]
        sets = FuzzySets(**{k: d[k] for k in ("e_peaks", "edot_peaks", "u_peaks", "k_e",
                                              "k_edot", "k_u")})
        written["fig06"] = draw("membership_figure", (sets,), out / "fig06_flc_membership.png")
        # the surface is computed here, where the compiled FLC is loaded: a drawing
        # process then never starts numba (half a second of its own)
        from .controllers.fuzzy_engine import flc_output
        from .viz.figures import surface_grid

        U = flc_output(*surface_grid(sets, 61), sets)
        written["fig07"] = draw("control_surface", (sets, 61, U), out / "fig07_flc_surface.png")
    if "amouri_pid" in results:
        written["fig08"] = draw("validation_figure", (results["amouri_pid"],),
                                out / "fig08_amouri_validation.png")
    written.update(_inputs_figures(results, out, "step"))
    return written


def _inputs_figures(results: dict[str, Result], out: Path, prefix: str) -> dict[str, str]:
    """One figure per run that has measured signals, loads or tensions to show."""
    from .viz import figures as F

    written = {}
    for name, res in results.items():
        if res.q_meas is not None or res.tau_ext is not None or res.tensions is not None:
            written[f"inputs_{name}"] = str(F.save(
                F.inputs_figure(res, f"{prefix} / {name}: sensor, loads, tensions"),
                out / f"{prefix}_{name}_inputs.png"))
    return written


def track_summary(results: dict[str, Result]) -> dict[str, dict[str, float]]:
    """``{controller: tracking metrics (mm)}`` (the ``hrcr track --json`` document)."""
    return {name: res.tracking_metrics() for name, res in results.items()}


def write_track_outputs(scenario: Scenario, results: dict[str, Result], out: Path,
                        robot: ContinuumRobot | None = None, *, figures: bool = True,
                        draw: Callable[[str, tuple, Path], str] = draw_inline) -> dict:
    """Write a trajectory study's figures (Figs. 14–19), data and metrics (``draw``: see
    :func:`write_step_outputs`)."""
    out = Path(out)
    robot = robot or scenario.robot_model()
    for name, res in results.items():
        res.save(out / "data" / f"{scenario.name}_{name}.npz")
        res.save(out / "data" / f"{scenario.name}_{name}.csv")
    write_atomic(out / f"{scenario.name}_metrics.json",
                 json.dumps(track_summary(results), indent=2).encode())
    written: dict[str, str] = {}
    if figures:
        from .viz.figures import tracking_backbones

        written["path"] = draw("tracking_figure", (results, robot, scenario.title,
                                                   tracking_backbones(results, robot)),
                               out / f"{scenario.name}_path.png")
        written["config"] = draw(
            "response_figure", (results, f"{scenario.title}: configuration response"),
            out / f"{scenario.name}_configuration.png")
        written["error"] = draw("tip_error_figure", (results, f"{scenario.title}: tip error"),
                                out / f"{scenario.name}_tip_error.png")
        written.update(_inputs_figures(results, out, scenario.name))
    return written


def workspace_samples(robot: ContinuumRobot, n: int = 20000, *, theta_max: float = np.pi,
                      seed: int = 0, progress: Callable[[int], None] | None = None,
                      chunk: int = 10_000) -> np.ndarray:
    """Section tips for random configurations, θ_i ∈ [0, θ_max], φ_i ∈ (−π, π]:
    (n, N, 3) m (Fig. 4). ``progress`` is called with the number of samples done after
    each ``chunk`` (the samples do not depend on it)."""
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ValueError(f"n = {show(n)} is invalid: allowed range is integers >= 1")
    rng = np.random.default_rng(seed)
    q = np.empty((n, robot.n_q))
    q[:, 0::2] = rng.uniform(0, theta_max, (n, robot.n_sections))
    q[:, 1::2] = rng.uniform(-np.pi, np.pi, (n, robot.n_sections))
    tips = np.empty((n, robot.n_sections, 3))
    for k in range(0, n, chunk):
        tips[k:k + chunk] = robot.section_tips(q[k:k + chunk])
        if progress is not None:
            progress(min(k + chunk, n))
    return tips


def cable_study(results: dict[str, dict[str, Result]], robot: ContinuumRobot, *,
                f_min: float = 1.0, routing: str = "through") -> dict:
    """The cable tensions the paper's torque-mode runs need (cable-actuation issue §4).

    For every run, τ(t) at q(t) is allocated (:func:`hrcr.actuation.allocate`, least-norm,
    f ≥ ``f_min``, no upper limit): the peak and RMS tension, and the share of samples at
    which no set of pulls makes τ (the allocation is not exact: at θ = 0 no tension makes
    a φ torque, so a cable "would have to push" or the torque is lost), with the largest
    residual.

    Parameters
    ----------
    results : {scenario: {controller: Result}}
    robot : the robot of the runs

    Returns
    -------
    {scenario: {controller: {"peak_N", "rms_N", "inexact_fraction", "max_residual_nm"}}}
    """
    from .actuation import allocate

    out: dict = {}
    for scen, per in results.items():
        out[scen] = {}
        for name, res in per.items():
            a = allocate(robot, res.q, res.tau, f_min=f_min, routing=routing)
            scale = max(1.0, float(np.abs(res.tau).max()))
            inexact = np.asarray(a.residual) > 1e-9 * scale
            out[scen][name] = {
                "peak_N": float(a.tensions.max()),
                "rms_N": float(np.sqrt(np.mean(a.tensions**2))),
                "inexact_fraction": float(np.mean(inexact)),
                "max_residual_nm": float(np.max(a.residual)),
            }
    return out


def tension_mode_step(scenario: Scenario, robot: ContinuumRobot, torque_results:
                      dict[str, Result], *, f_min: float = 1.0) -> dict:
    """The step study run in tension mode beside its torque-mode results: θ1 metrics of
    both and the peak tension, per controller (pid, flc, smc)."""
    from dataclasses import replace

    from .actuation import Actuation

    sc = replace(scenario, actuation=Actuation("tension", f_min=f_min))
    names = [n for n in ("pid", "flc", "smc") if n in torque_results]
    ten = run_scenario(sc, names, robot=robot)
    out = {}
    for name in names:
        out[name] = {
            "torque": result_step_metrics(torque_results[name])["theta1"],
            "tension": result_step_metrics(ten[name])["theta1"],
            "peak_tension_N": float(ten[name].tensions.max()),
            "max_q_difference_rad": float(np.abs(ten[name].q - torque_results[name].q).max()),
        }
    return out
