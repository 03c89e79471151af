"""Command-line interface. Thin: parses arguments and calls the library."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["main"]

STEP_TARGET_DEG = (80.0, 90.0, 110.0, 180.0)


def model_summary(robot) -> str:
    """Text summary of a robot: masses, stiffness, M and G at the §7.1 step target."""

    lines = [f"hrcr robot model: {robot.n_sections} sections, {robot.n_q} coordinates"]
    lines.append(
        f"{'section':>7} {'length m':>9} {'backbone kg':>12} {'cables kg':>10} "
        f"{'disks kg':>9} {'total kg':>9} {'k N·m/rad':>10}"
    )
    for i, s in enumerate(robot.params.sections, 1):
        bb = s.backbone.line_density * s.length
        cb = s.n_cables * s.cable.line_density * s.length
        dk = s.n_disks * s.disk_mass
        lines.append(
            f"{i:>7} {s.length:>9.4g} {bb:>12.5g} {cb:>10.4g} {dk:>9.4g} {s.mass:>9.5g} "
            f"{s.stiffness:>10.4g}"
        )
    lines.append(f"total mass {robot.mass:.5g} kg; gravity {robot.params.gravity} m/s²")
    if robot.n_sections == 2:
        q = np.deg2rad(STEP_TARGET_DEG)
        label = "q = [80°, 90°, 110°, 180°] (step target of §7.1)"
    else:
        q = np.tile(np.deg2rad([80.0, 90.0]), robot.n_sections)
        label = "q = [80°, 90°] per section"
    with np.printoptions(precision=6, suppress=False, linewidth=110):
        lines.append(f"at {label}:")
        lines.append("M(q) [kg·m²] =")
        lines.append(str(robot.mass_matrix(q)))
        lines.append(f"G(q) [N·m] (gravity + elastic) = {robot.gravity(q)}")
        lines.append(f"  elastic part = {robot.elastic(q)}")
        lines.append(f"section tips [m] =\n{robot.section_tips(q)}")
    return "\n".join(lines)


def _robot_from_args(args):
    from .params import load_robot
    from .robot import ContinuumRobot

    if getattr(args, "robot", None):
        return ContinuumRobot(load_robot(args.robot))
    preset = getattr(args, "preset", "paper")
    n = getattr(args, "sections", 2)
    if preset == "paper_consistent":
        return ContinuumRobot.paper_consistent(n)
    return ContinuumRobot.paper(n)


def _add_robot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="robot parameter file (TOML); default: the paper() preset")
    p.add_argument(
        "--preset", choices=["paper", "paper_consistent"], default="paper", help="robot preset"
    )
    p.add_argument("--sections", type=int, default=2, help="number of sections of the preset")


def _cmd_model(args) -> int:
    print(model_summary(_robot_from_args(args)))
    return 0


def _progress(total: int, desc: str, quiet: bool):
    """A tqdm progress bar on stderr (disabled with ``quiet``)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="run", disable=quiet, file=sys.stderr, leave=False)


def _cmd_step(args) -> int:
    import json

    from .scenario import load_scenario
    from .studies import format_table4, run_scenario, step_summary, write_step_outputs

    sc = load_scenario(args.scenario)
    ctrls = args.controller or list(sc.controllers)
    bar = _progress(len(ctrls), "step study", args.json)
    results = run_scenario(sc, ctrls, progress=lambda name: bar.update(1))
    bar.close()
    summary = step_summary(results)
    out = args.out if args.out else (None if args.json else "hrcr-out/step")
    if out:
        written = write_step_outputs(results, Path(out), figures=not args.no_figures)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(format_table4(summary))
    print(f"\nwrote {len(written)} figures and the data to {out}/")
    return 0


def _cmd_track(args) -> int:
    import json

    from .scenario import load_scenario
    from .studies import run_scenario, track_summary, write_track_outputs

    sc = load_scenario(args.path)
    ctrls = list(sc.controllers) if args.controller in (None, "all") else [args.controller]
    robot = sc.robot_model()
    bar = _progress(len(ctrls), f"{sc.name} tracking", args.json)
    results = run_scenario(sc, ctrls, robot=robot, progress=lambda name: bar.update(1))
    bar.close()
    summary = track_summary(results)
    out = args.out if args.out else (None if args.json else f"hrcr-out/{sc.name}")
    if out:
        write_track_outputs(sc, results, Path(out), robot, figures=not args.no_figures)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{sc.title}: end-tip tracking error [mm]")
    cols = ("rms_error_mm", "max_error_mm", "final_error_mm", "rms_error_after_1s_mm",
            "max_error_after_1s_mm")
    print(f"{'controller':<11}" + "".join(f"{c[:-3]:>22}" for c in cols))
    for name, m in summary.items():
        print(f"{name:<11}" + "".join(f"{m[c]:>22.4g}" for c in cols))
    print(f"\nwrote figures and data to {out}/")
    return 0


def _cmd_workspace(args) -> int:
    from .studies import workspace_samples
    from .viz.figures import save, workspace_figure

    robot = _robot_from_args(args)
    tips = workspace_samples(robot, args.samples)
    out = Path(args.out or "hrcr-out/workspace")
    path = save(workspace_figure(tips), out / "fig04_workspace.png")
    r = np.linalg.norm(tips, axis=-1)
    for i in range(robot.n_sections):
        print(f"section {i + 1} tip: distance from base {r[:, i].min():.3f}–{r[:, i].max():.3f} m,"
              f" z {tips[:, i, 2].min():.3f}–{tips[:, i, 2].max():.3f} m")
    print(f"wrote {path}")
    return 0


def _cmd_reproduce(args) -> int:
    import time

    t0 = time.perf_counter()
    from .report import reproduce
    from .robot import ContinuumRobot

    ContinuumRobot.paper().forward_dynamics([0.1, 0, 0.1, 0], [0, 0, 0, 0], [0, 0, 0, 0])
    startup = time.perf_counter() - t0
    bar = _progress(15, "reproduce", False)
    summary = reproduce(args.out, t_scale=args.t_scale, figures=not args.no_figures,
                        progress=lambda label: (bar.set_postfix_str(label), bar.update(1)))
    bar.close()
    t = summary["timings_s"]
    print(f"wrote {args.out}/report.md, report.html, summary.json, figures and data/")
    print(f"time: startup (imports and compiled-code cache; compilation on a cold cache) "
          f"{startup:.2f} s, model build and "
          f"references {t['build_s']:.2f} s, simulation {t['simulate_s']:.2f} s, figures "
          f"{t['plot_s']:.2f} s; total {time.perf_counter() - t0:.2f} s")
    return 0


def _cmd_animate(args) -> int:
    from .robot import ContinuumRobot
    from .viz.animation import render_animation

    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        if not str(args.out or "").lower().endswith(".gif"):
            print("hrcr: error: MP4 export needs imageio-ffmpeg: pip install 'hrcr[video]'",
                  file=sys.stderr)
            return 2
    if args.result:
        from .simulate import Result
        from .viz.animation import robot_for_result

        res = Result.load(args.result)
        robot = ContinuumRobot(_params_from_file(args.robot)) if args.robot else \
            robot_for_result(res)
        name = Path(args.result).stem
    else:
        from .scenario import load_scenario
        from .simulate import DivergenceError
        from .studies import run_scenario

        sc = load_scenario(args.scenario)
        robot = ContinuumRobot(_params_from_file(args.robot), sc.coordinates) if args.robot \
            else sc.robot_model()
        try:
            res = run_scenario(sc, [args.controller], robot=robot)[args.controller]
        except DivergenceError as exc:
            print(f"hrcr: error: {exc}", file=sys.stderr)
            return 1
        name = f"{sc.name}_{args.controller}"
    out = Path(args.out or f"hrcr-out/{name}.mp4")
    render_animation(robot, res, out, fps=args.fps, speed=args.speed, dpi=args.dpi,
                     progress=not args.quiet)
    print(f"wrote {out}")
    return 0


def _params_from_file(path):
    from .params import load_robot

    return load_robot(path)


def _cmd_app(args) -> int:
    try:
        import dash  # noqa: F401
        import plotly  # noqa: F401

        from .app.server import run
    except ImportError as exc:
        print(f"hrcr: error: the app needs its extra ({exc.name} is missing): "
              "pip install 'hrcr[app]'", file=sys.stderr)
        return 2
    url = f"http://{args.host}:{args.port}/"
    print(f"hrcr app on {url} (Ctrl+C stops it)")
    if args.open:
        import threading
        import webbrowser

        threading.Timer(1.0, webbrowser.open, (url,)).start()
    run(host=args.host, port=args.port, debug=args.debug)
    return 0


# --- hrcr statics (issue 9) ---------------------------------------------------------------


def _floats(text: str, name: str, count: int | None = None) -> list[float]:
    """Comma-separated numbers; ValueError naming the option otherwise."""
    try:
        vals = [float(v) for v in text.split(",") if v.strip() != ""]
    except ValueError:
        raise ValueError(f"{name} = {text!r} is invalid: allowed is comma-separated numbers"
                         ) from None
    if not vals or (count is not None and len(vals) != count):
        want = f"{count} comma-separated numbers" if count else "comma-separated numbers"
        raise ValueError(f"{name} = {text!r} is invalid: allowed is {want}")
    return vals


def _cmd_statics(args) -> int:
    import json

    from .statics import equilibrium

    robot = _robot_from_args(args)
    C = robot.n_cables
    f = _floats(args.tensions_N, "--tensions-N")
    if len(f) == 1:
        f = f * C
    if len(f) != C:
        raise ValueError(f"--tensions-N has {len(f)} values: allowed is 1 or C = {C} (one per "
                         "cable, ordered by section then hole)")
    F = _floats(args.tip_load_N, "--tip-load-N", 3) if args.tip_load_N else None
    q0 = np.deg2rad(_floats(args.q0_deg, "--q0-deg", robot.n_q)) if args.q0_deg else None
    eq = equilibrium(robot, f, tip_force=F, routing=args.routing, q0=q0)
    out = eq.to_dict()
    if args.plot:
        from .viz.cables import statics_figure
        from .viz.figures import save

        save(statics_figure(robot, eq.q, eq.tensions, routing=args.routing, tip_force=F),
             args.plot)
        out["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"static equilibrium ({args.routing} routing, {C} cables, tensions {f} N"
          + (f", tip load {F} N" if F else "") + ")")
    for i in range(robot.n_sections):
        print(f"  section {i + 1}: theta = {out['q_deg'][2 * i]:9.4f} deg, "
              f"phi = {out['q_deg'][2 * i + 1]:9.4f} deg")
    print("  tip [m] = [" + ", ".join(f"{v:.6f}" for v in eq.tip) + "]")
    print(f"  residual {eq.residual:.3g} N·m (relative {eq.relative_residual:.3g}), "
          f"{'stable' if eq.stable else 'UNSTABLE'}, {eq.iterations} Newton iterations")
    if args.plot:
        print(f"wrote {args.plot}")
    return 0


def _add_statics_parser(sub) -> None:
    p = sub.add_parser("statics", help="static equilibrium under cable tensions and a tip load")
    _add_robot_args(p)
    p.add_argument("--tensions-N", required=True,
                   help="cable tensions in N: one value for all, or C comma-separated values "
                        "ordered by section then hole")
    p.add_argument("--tip-load-N", help="tip force fx,fy,fz in N (frame 0)")
    p.add_argument("--routing", choices=["through", "paper"], default="through",
                   help="cable routing (default through: distal cables run through the "
                        "proximal disks)")
    p.add_argument("--q0-deg", help="Newton start, 2N comma-separated angles in degrees")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", help="draw the robot with its cables to this PNG file")
    p.set_defaults(func=_cmd_statics)


# --- hrcr sweep and hrcr robustness (issue 10) -----------------------------------------


def _backend_args(args) -> dict:
    """run_sweep's backend keywords from --backend/--workers/--scheduler/--dask-local."""
    if args.scheduler and args.dask_local:
        raise ValueError("--scheduler and --dask-local are exclusive: give one")
    if args.dask_local is not None and args.dask_local < 1:
        raise ValueError(f"--dask-local = {args.dask_local} is invalid: allowed range is "
                         "integers >= 1 (workers)")
    if args.scheduler or args.dask_local:
        return {"backend": "dask", "scheduler": args.scheduler, "workers": args.dask_local}
    return {"backend": args.backend, "workers": args.workers}


def _add_backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=["threads", "processes"], default="threads",
                   help="local backend (default threads: numba's threads in this process)")
    p.add_argument("--workers", type=int, help="processes of the processes backend")
    p.add_argument("--scheduler", help="run on a Dask cluster: its scheduler tcp://HOST:PORT")
    p.add_argument("--dask-local", type=int, metavar="N",
                   help="run on a Dask LocalCluster of N worker processes")


def _cmd_sweep(args) -> int:
    import json

    from .sweep import format_summary, load_spec, read_table, run_sweep, summarize

    if args.summary:
        table, meta = read_table(args.summary)
        summary = summarize(table)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            print(f"{args.summary}: {table.num_rows} runs ({meta['source']})")
            print(format_summary(summary))
        if not args.no_plot:
            from .sweep import plot_summary

            png = Path(args.plot or Path(args.summary).with_suffix(".png"))
            plot_summary(table, png)
            if not args.json:
                print(f"wrote {png}")
        return 0
    if not args.spec:
        raise ValueError("hrcr sweep needs a SPEC.toml (or --summary FILE.parquet)")
    spec = load_spec(args.spec)
    backend = _backend_args(args)
    out = Path(args.out or f"hrcr-out/sweeps/{spec.name}.parquet")
    bar = _progress(len(spec.runs()), f"sweep {spec.name}", args.quiet)

    def tick(done, total):
        bar.n = done
        bar.refresh()

    table = run_sweep(spec, out, chunk_size=args.chunk_size, overwrite=args.overwrite,
                      progress=tick, **backend)
    bar.close()
    failed = sum(table.column("failed").to_pylist())
    print(f"wrote {out}: {table.num_rows} runs, {failed} failed")
    return 0


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="parameter sweep from a spec file to a Parquet table")
    p.add_argument("spec", nargs="?", help="sweep spec (TOML), or a built-in name (mass, "
                   "stiffness, payload, disturbance_constant, disturbance_sine, noise, delay)")
    p.add_argument("--out", help="output .parquet (default hrcr-out/sweeps/<name>.parquet); "
                   "a rerun resumes it")
    p.add_argument("--chunk-size", type=int, help="runs per task (default the spec's)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an output written by another spec")
    _add_backend_args(p)
    p.add_argument("--summary", metavar="FILE", help="summarise a sweep's table instead: "
                   "distributions per controller and box plots")
    p.add_argument("--plot", help="box-plot PNG of --summary (default FILE with .png)")
    p.add_argument("--no-plot", action="store_true", help="--summary without the plot")
    p.add_argument("--json", action="store_true", help="--summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)


def _cmd_robustness(args) -> int:
    import json

    from .robustness import format_robustness, robustness_study, robustness_tables

    names = args.uncertainty or None
    scen = None if args.scenarios == "all" else [s for s in args.scenarios.split(",") if s]
    out = Path(args.out or "hrcr-out/robustness")
    backend = _backend_args(args)
    if not (isinstance(args.samples, int) and args.samples >= 1):
        raise ValueError(f"--samples = {args.samples} is invalid: allowed range is integers "
                         ">= 1 (n_samples per uncertainty)")
    bar = _progress(0, "robustness", args.json or args.quiet)

    def tick(name, done, total):
        bar.set_description(f"robustness {name}")
        bar.total = total
        bar.n = done
        bar.refresh()

    study = robustness_study(out, uncertainties=names, n_samples=args.samples, scenarios=scen,
                             coordinates=args.coordinates.split(","), progress=tick,
                             **backend)
    bar.close()
    tables = robustness_tables(study)
    if args.json:
        print(json.dumps(tables, indent=2, default=str))
        return 0
    print(format_robustness(tables))
    print(f"\ntables in {out}/")
    return 0


def _add_robustness_parser(sub) -> None:
    from .robustness import DEFAULT_SAMPLES

    p = sub.add_parser("robustness", help="the controllers (with and without DOB) under "
                       "model mismatch, payload, disturbances, noise and delay")
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                   help=f"samples per uncertainty (default {DEFAULT_SAMPLES})")
    p.add_argument("--uncertainty", action="append",
                   help="run only this uncertainty (repeatable; default all built-in sweeps)")
    p.add_argument("--scenarios", default="step,circle",
                   help="comma-separated scenarios of each sweep, or 'all' (default "
                        "step,circle)")
    p.add_argument("--coordinates", default="angles,curvature",
                   help="angles, curvature or both (default angles,curvature)")
    p.add_argument("--out", help="folder of the tables (default hrcr-out/robustness)")
    _add_backend_args(p)
    p.add_argument("--json", action="store_true", help="print the tables as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_robustness)


def build_parser() -> argparse.ArgumentParser:
    """The ``hrcr`` argument parser."""
    from .controllers import controller_names

    ap = argparse.ArgumentParser(prog="hrcr", description="Hyper-redundant continuum robots")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("model", help="print the robot model summary")
    _add_robot_args(p)
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("step", help="the step study of section 7.1 (Table 4, Figs. 6-13)")
    p.add_argument("--json", action="store_true", help="print only the metrics as JSON")
    p.add_argument("--out", help="output folder for figures and data (default hrcr-out/step)")
    p.add_argument("--scenario", default="step", help="scenario name or TOML file")
    p.add_argument("--controller", action="append", choices=controller_names(),
                   help="run only this controller (repeatable)")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.set_defaults(func=_cmd_step)

    p = sub.add_parser("track", help="task-space tracking (section 7.2, Figs. 14-19)")
    p.add_argument("path", help="circle, sine, helix, or a scenario TOML file")
    p.add_argument("--controller", default="all", choices=[*controller_names(), "all"],
                   help="controller to run (default all of the scenario's)")
    p.add_argument("--json", action="store_true", help="print only the metrics as JSON")
    p.add_argument("--out", help="output folder (default hrcr-out/<path>)")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.set_defaults(func=_cmd_track)

    p = sub.add_parser("workspace", help="sample and plot the workspace (Fig. 4)")
    _add_robot_args(p)
    p.add_argument("--samples", type=int, default=20000)
    p.add_argument("--out", help="output folder (default hrcr-out/workspace)")
    p.set_defaults(func=_cmd_workspace)

    p = sub.add_parser("reproduce", help="run the whole study and write the report")
    p.add_argument("--out", default="hrcr-out/reproduce", help="output folder")
    p.add_argument("--t-scale", type=float, default=1.0,
                   help="scale all durations (0 < s <= 1) for a quick look")
    p.add_argument("--no-figures", action="store_true")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("animate", help="3D animation of a run as MP4 or GIF")
    p.add_argument("scenario", nargs="?", default="step",
                   help="scenario name (step, circle, sine, helix) or TOML file")
    p.add_argument("--controller", default="smc", choices=controller_names(),
                   help="controller (default smc)")
    p.add_argument("--result", help="animate a saved result (.npz or .csv) instead")
    p.add_argument("--robot", help="robot parameter file (TOML) of the run")
    p.add_argument("--out", help="output .mp4 or .gif (default hrcr-out/<name>.mp4)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="playback speed factor (default 1: real time)")
    p.add_argument("--dpi", type=int, default=100, help="resolution (default 100: 1200x640)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_animate)

    _add_statics_parser(sub)
    _add_sweep_parser(sub)
    _add_robustness_parser(sub)

    p = sub.add_parser("app", help="the interactive web app (local)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8050, help="port (default 8050)")
    p.add_argument("--open", action="store_true", help="open it in the default browser")
    p.add_argument("--debug", action="store_true", help="Dash debug mode")
    p.set_defaults(func=_cmd_app)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hrcr`` command."""
    ap = build_parser()
    args = ap.parse_args(argv)
    from .simulate import DivergenceError

    try:
        return int(args.func(args) or 0)
    except (ValueError, DivergenceError) as exc:
        print(f"hrcr: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
