"""Command-line interface. Thin: parses arguments and calls the library."""

from __future__ import annotations

import argparse
import math
import re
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


# --- argument types: a wrong option value is an ``hrcr: error:`` line, exit 2 ----------


def _int_in(lo: int, hi: int, what: str):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is invalid: allowed are {what} {lo}..{hi}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{v} is invalid: allowed range is {lo}..{hi}")
        return v

    return parse


def _float_in(lo: float, hi: float, *, open_low: bool = True):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed is a number") \
                from None
        ok = math.isfinite(v) and (v > lo if open_low else v >= lo) and v <= hi
        if not ok:
            rng = f"{'(' if open_low else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"{text} is invalid: allowed range is {rng}")
        return v

    return parse


def _add_robot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="robot parameter file (TOML); default: the paper() preset")
    p.add_argument(
        "--preset", choices=["paper", "paper_consistent"], default="paper",
        help="robot preset when no --robot file is given (default paper)",
    )
    p.add_argument("--sections", type=_int_in(1, 100, "integers"), default=2,
                   help="number of sections of the preset (1..100, default 2)")


def _cmd_model(args) -> int:
    robot = _robot_from_args(args)
    with _progress(1, "loading compiled code (compiles on the first run)", False,
                   unit="model") as bar:
        robot.mass_matrix(np.zeros(robot.n_q))
        bar.update(1)
    print(model_summary(robot))
    return 0


def _progress(total: int, desc: str, quiet: bool, unit: str = "run"):
    """A tqdm progress bar on stderr (disabled with ``quiet``); use it in a ``with``
    block, so that an error closes it and its message starts on a clean line."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=quiet, file=sys.stderr, leave=False)


def _prepare(robot, controllers, quiet: bool) -> None:
    """The compiled kernels, as their own stage: compiled on the first run, then loaded
    from the cache (a fraction of a second)."""
    from .studies import prepare

    names = list(dict.fromkeys(controllers))
    with _progress(len(names), "loading compiled code (compiles on the first run)", quiet,
                   unit="controller") as bar:
        prepare(robot, names, progress=lambda name: bar.update(1))


def _out_dir(args, default: str | None) -> Path | None:
    from .io import check_output_dir

    out = args.out if args.out else default
    return None if out is None else check_output_dir(out, create=True)


def _cmd_step(args) -> int:
    import json

    from .scenario import check_kind, load_scenario
    from .studies import (
        check_scenario,
        format_table4,
        run_scenario,
        step_summary,
        write_step_outputs,
    )

    sc = load_scenario(args.scenario)
    check_kind(sc, "step")
    out = _out_dir(args, None if args.json else "hrcr-out/step")
    ctrls = args.controller or list(sc.controllers)
    robot = sc.robot_model()
    check_scenario(sc, ctrls, robot=robot)
    _prepare(robot, ctrls, args.json)
    with _progress(len(ctrls), "step study", args.json) as bar:
        results = run_scenario(sc, ctrls, robot=robot, progress=lambda name: bar.update(1))
    summary = step_summary(results)
    if out:
        written = write_step_outputs(results, out, figures=not args.no_figures)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(format_table4(summary))
    print(f"\nwrote {len(written)} figures and the data to {out}/")
    return 0


def _cmd_track(args) -> int:
    import json

    from .scenario import check_kind, load_scenario
    from .studies import check_scenario, run_scenario, track_summary, write_track_outputs

    sc = load_scenario(args.path)
    check_kind(sc, "track")
    out = _out_dir(args, None if args.json else f"hrcr-out/{sc.name}")
    ctrls = list(sc.controllers) if args.controller in (None, "all") else [args.controller]
    robot = sc.robot_model()
    check_scenario(sc, ctrls, robot=robot)
    _prepare(robot, ctrls, args.json)
    with _progress(len(ctrls), f"{sc.name} tracking", args.json) as bar:
        results = run_scenario(sc, ctrls, robot=robot, progress=lambda name: bar.update(1))
    summary = track_summary(results)
    if out:
        write_track_outputs(sc, results, out, robot, figures=not args.no_figures)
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
    out = _out_dir(args, "hrcr-out/workspace")
    n = args.samples
    chunks = max(1, -(-n // 10_000))
    with _progress(chunks + 2, f"workspace ({n} samples)", False, unit="step") as bar:
        tips = workspace_samples(robot, n, progress=lambda k: bar.update(1))
        bar.set_postfix_str("drawing")
        fig = workspace_figure(tips, robot.params.gravity)
        bar.update(1)
        bar.set_postfix_str("writing the PNG")
        path = save(fig, out / "fig04_workspace.png")
        bar.update(1)
    r = np.linalg.norm(tips, axis=-1)
    for i in range(robot.n_sections):
        print(f"section {i + 1} tip: distance from base {r[:, i].min():.3f}–{r[:, i].max():.3f} m,"
              f" z {tips[:, i, 2].min():.3f}–{tips[:, i, 2].max():.3f} m")
    print(f"wrote {path}")
    return 0


def _cmd_reproduce(args) -> int:
    import time

    t0 = time.perf_counter()
    from .viz.pool import FigurePool, default_workers

    out = _out_dir(args, "hrcr-out/reproduce")
    # the drawing processes start first (this module is light): they import matplotlib
    # while this one imports the model and loads the compiled code
    if getattr(args, "pool", None) is None and not args.no_figures:
        args.pool = FigurePool(default_workers())  # main() aborts it if the run fails
    pool = getattr(args, "pool", None)
    helper = None
    try:
        from . import _warm
        from .report import N_STAGES, reproduce
        from .robot import ContinuumRobot

        # on a cold cache, a second process compiles the later stages' kernels meanwhile
        helper = _warm.start()
        _prepare(ContinuumRobot.paper(), ["pid", "flc", "smc", "amouri_pid"], False)
        startup = time.perf_counter() - t0
        with _progress(N_STAGES, "reproduce", False, unit="stage") as bar:
            summary = reproduce(out, t_scale=args.t_scale, figures=not args.no_figures,
                                progress=lambda label: (bar.set_postfix_str(label),
                                                        bar.update(1)), pool=pool,
                                before=None if helper is None else helper.wait)
    finally:
        if helper is not None:
            _warm.stop(helper)
    t = summary["timings_s"]
    print(f"wrote {out}/report.md, report.html, summary.json, figures and data/")
    print(f"time: startup (imports and compiled-code cache; compilation on a cold cache) "
          f"{startup:.2f} s, model build and "
          f"references {t['build_s']:.2f} s, simulation {t['simulate_s']:.2f} s, figures "
          f"{t['plot_s']:.2f} s"
          + (f", PCC accuracy {t['pcc_s']:.2f} s" if "pcc_s" in t else "")
          + (f", robustness {t['robustness_s']:.2f} s" if "robustness_s" in t else "")
          + (f", waiting for the compiling helper {t['wait_s']:.2f} s"
             if t.get("wait_s", 0.0) >= 0.01 else "")
          + f"; total {time.perf_counter() - t0:.2f} s")
    return 0


def _animation_out(args, name: str) -> Path:
    out = Path(args.out or f"hrcr-out/{name}.mp4")
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"--out {out} is invalid: allowed is a .mp4 or .gif file")
    if out.is_dir():
        raise ValueError(f"--out {out} is an existing folder: allowed is a .mp4 or .gif file")
    from .io import check_output_dir

    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--out {out}: {parent} is a file, not a folder")
            break
    check_output_dir(out.parent, create=True)
    return out


def _cmd_animate(args) -> int:
    from .robot import ContinuumRobot
    from .viz.animation import render_animation

    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        if not str(args.out or "").lower().endswith(".gif"):
            raise ValueError("MP4 export needs imageio-ffmpeg: pip install 'hrcr[video]', or "
                             "write a GIF with --out NAME.gif") from None
    if args.result:
        from .simulate import Result
        from .viz.animation import robot_for_result

        res = Result.load(args.result)
        name = Path(args.result).stem
        out = _animation_out(args, name)
        robot = ContinuumRobot(_params_from_file(args.robot)) if args.robot else \
            robot_for_result(res)
    else:
        from .scenario import load_scenario
        from .studies import check_scenario, run_scenario

        sc = load_scenario(args.scenario)
        name = f"{sc.name}_{args.controller}"
        out = _animation_out(args, name)
        robot = ContinuumRobot(_params_from_file(args.robot), sc.coordinates) if args.robot \
            else sc.robot_model()
        check_scenario(sc, [args.controller], robot=robot)
        _prepare(robot, [args.controller], args.quiet)
        with _progress(1, f"simulating {sc.name} ({args.controller})", args.quiet) as bar:
            res = run_scenario(sc, [args.controller], robot=robot,
                               progress=lambda n: bar.update(1))[args.controller]
    render_animation(robot, res, out, fps=args.fps, speed=args.speed, dpi=args.dpi,
                     progress=not args.quiet, cables=args.cables)
    print(f"wrote {out}")
    return 0


def _params_from_file(path):
    from .params import load_robot

    return load_robot(path)


def _cmd_app(args) -> int:
    _check_port(args.host, args.port)
    try:
        import dash  # noqa: F401
        import plotly  # noqa: F401

        from .app.server import run
    except ImportError as exc:
        raise ValueError(f"the app needs its extra ({exc.name} is missing): "
                         "pip install 'hrcr[app]'") from None
    url = f"http://{args.host}:{args.port}/"
    print(f"hrcr app on {url} (Ctrl+C stops it)")
    if args.open:
        import threading
        import webbrowser

        threading.Timer(1.0, webbrowser.open, (url,)).start()
    try:
        run(host=args.host, port=args.port, debug=args.debug)
    except OSError as exc:
        from .io import os_error_text

        raise ValueError(f"cannot serve on {args.host}:{args.port}: {os_error_text(exc)} "
                         "(choose another --port or --host)") from None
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


def _tensions_and_tip_load(args, C: int) -> tuple[list[float], list[float] | None]:
    """--tensions-N (one value for all C cables, or C values; default 0) and --tip-load-N."""
    f = _floats(args.tensions_N, "--tensions-N") if args.tensions_N else [0.0]
    if len(f) == 1:
        f = f * C
    if len(f) != C:
        raise ValueError(f"--tensions-N has {len(f)} values: allowed is 1 or C = {C} (one per "
                         "cable, ordered by section then hole)")
    F = _floats(args.tip_load_N, "--tip-load-N", 3) if args.tip_load_N else None
    return f, F


def _cmd_statics(args) -> int:
    import json

    from .statics import equilibrium

    robot = _robot_from_args(args)
    C = robot.n_cables
    f, F = _tensions_and_tip_load(args, C)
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
    with _progress(len(spec.runs()), f"sweep {spec.name}", args.quiet) as bar:

        def tick(done, total):
            bar.n = done
            bar.refresh()

        table = run_sweep(spec, out, chunk_size=args.chunk_size, overwrite=args.overwrite,
                          progress=tick, **backend)
    failed = sum(table.column("failed").to_pylist())
    print(f"wrote {out}: {table.num_rows} runs, {failed} failed")
    return 0


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="parameter sweep from a spec file to a Parquet table")
    p.add_argument("spec", nargs="?", help="sweep spec (TOML), or a built-in name (mass, "
                   "stiffness, payload, disturbance_constant, disturbance_sine, noise, delay, "
                   "fidelity)")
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
    with _progress(0, "robustness", args.json or args.quiet) as bar:

        def tick(name, done, total):
            bar.set_description(f"robustness {name}")
            bar.total = total
            bar.n = done
            bar.refresh()

        # the built-in sweeps' tables: resumed, or moved aside where another spec or hrcr
        # version wrote them (a StaleTableWarning names where)
        study = robustness_study(out, uncertainties=names, n_samples=args.samples,
                                 scenarios=scen, coordinates=args.coordinates.split(","),
                                 progress=tick, replace_stale=True, **backend)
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


def _check_port(host: str, port: int) -> None:
    """Refuse a host or port that cannot be served on (in use, not this machine's)."""
    import socket

    from .io import os_error_text

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise ValueError(f"--host {host} is invalid: {exc.strerror or exc}") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(addr)
        except OSError as exc:
            raise ValueError(f"cannot serve on {host}:{port}: {os_error_text(exc)} (choose "
                             "another --port, or stop the program that uses it)") from None


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors in the ``hrcr: error:`` form (one line, exit 2)."""

    def error(self, message: str):
        self.exit(2, f"hrcr: error: {message} (see {self.prog} --help)\n")


_DEBUG_HELP = "on an error, show the full traceback instead of the one-line message"


# --- hrcr validate (issue 13) ---------------------------------------------------------------


def _cmd_validate(args) -> int:
    """PCC with 1 and k arcs per section against the Cosserat rod (hrcr.cosserat)."""
    import json
    from pathlib import Path

    from .cosserat import compare_pcc
    from .params import load_robot, paper, paper_consistent

    if args.robot:
        params = load_robot(args.robot)
        label = str(args.robot)
    else:
        if not isinstance(args.sections, int) or args.sections < 1:
            raise ValueError(f"--sections = {args.sections!r} is invalid: allowed range is >= 1")
        params = (paper_consistent if args.preset == "paper_consistent" else paper)(args.sections)
        label = f"{args.preset}({args.sections})"
    k = args.arcs if args.arcs is not None else max(s.n_disks for s in params.physical_sections)
    if k < 1:
        raise ValueError(f"--arcs = {k} is invalid: allowed range is integers >= 1")
    table = tuple(int(v) for v in _floats(args.table, "--table")) if args.table else (1, 2, 5, 10)
    if any(v < 1 for v in table):
        raise ValueError(f"--table = {args.table!r} is invalid: allowed are integers >= 1")
    ks = tuple(sorted(set(table) | {1, k}))
    C = sum(s.n_cables for s in params.physical_sections)
    f, F = _tensions_and_tip_load(args, C)
    extra = {} if args.torsion_N_m2 is None else {"torsion": args.torsion_N_m2}
    cmp = compare_pcc(params, f, F, arcs=ks, routing=args.routing, **extra)
    i1, ik = ks.index(1), ks.index(k)
    out = {"robot": label, "arcs": k, "tensions_N": f, "tip_load_N": F,
           "routing": args.routing, **cmp.to_dict()}
    if not args.no_figures:
        from .viz.figures import pcc_validation_figure, save

        png = Path(args.out) / "validate.png"
        save(pcc_validation_figure(cmp, (1, k), title=f"How good is PCC: {label}"), png)
        out["figure"] = str(png)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    L = cmp.length
    print(f"How good is PCC for {label} ({args.routing} routing, tensions {f} N"
          + (f", tip load {F} N" if F else "") + f"), length {L:g} m")
    print("  Cosserat rod tip [m] = [" + ", ".join(f"{v:.6f}" for v in cmp.cosserat_tip)
          + f"]  (relative residual {cmp.cosserat.relative_residual:.2g}, twist up to "
          f"{cmp.max_twist:.3g} rad/m)")
    for name, j in (("PCC, 1 arc/section ", i1), (f"PCC, {k} arcs/section", ik)):
        print(f"  {name} tip [m] = [" + ", ".join(f"{v:.6f}" for v in cmp.pcc_tips[j])
              + f"]  off by {1e3 * cmp.errors[j]:.3f} mm ({cmp.errors_percent[j]:.3f} % of "
              "length)")
    print(f"  1 arc vs {k} arcs: {1e3 * np.linalg.norm(cmp.pcc_tips[i1] - cmp.pcc_tips[ik]):.3f}"
          " mm")
    print("convergence (PCC tip against the Cosserat tip):")
    print("\n".join("  " + line for line in cmp.table().splitlines()))
    if "figure" in out:
        print(f"wrote {out['figure']}")
    return 0


def _add_validate_parser(sub) -> None:
    p = sub.add_parser("validate", help="how far PCC is from a Cosserat rod (tip errors)")
    p.add_argument("--robot", help="robot parameter file (TOML); default: a preset")
    p.add_argument("--preset", choices=["paper", "paper_consistent"], default="paper_consistent",
                   help="robot preset (default paper_consistent: A_P consistent with I_P)")
    p.add_argument("--sections", type=int, default=2, help="number of sections of the preset")
    p.add_argument("--tensions-N", help="cable tensions in N: one value for all, or C "
                                        "comma-separated values (default 0)")
    p.add_argument("--tip-load-N", help="tip force fx,fy,fz in N (frame 0)")
    p.add_argument("--arcs", type=int, help="arcs per section of the finer PCC model "
                                            "(default: the disk count, one arc per interval)")
    p.add_argument("--table", help="arcs per section of the convergence table "
                                   "(default 1,2,5,10)")
    p.add_argument("--routing", choices=["through", "paper"], default="through",
                   help="cable routing (default through: distal cables run through the "
                        "proximal disks)")
    p.add_argument("--torsion-N-m2", type=float, help="torsional stiffness GJ of the rod in "
                                                       "N·m² (default EI/1.3; PCC arcs do not "
                                                       "twist)")
    p.add_argument("--out", default="hrcr-out/validate", help="folder of the figure")
    p.add_argument("--no-figures", action="store_true", help="no figure")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_cmd_validate)


def build_parser() -> argparse.ArgumentParser:
    """The ``hrcr`` argument parser."""
    from . import __version__
    from .controllers import controller_names

    ap = _Parser(
        prog="hrcr", description="Hyper-redundant continuum robots",
        epilog="Errors in the input (files, keys, values, options) end with one line "
               "'hrcr: error: …' naming what is wrong and what is allowed, and exit "
               "status 2; --debug shows the traceback.",
    )
    ap.add_argument("--version", action="version", version=f"hrcr {__version__}",
                    help="print the version and exit")
    ap.add_argument("--debug", action="store_true", help=_DEBUG_HELP)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help=_DEBUG_HELP)
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser,
                            metavar="COMMAND",
                            help="one of the commands below (hrcr COMMAND --help)")
    p = sub.add_parser("model", help="print the robot model summary", parents=[common])
    _add_robot_args(p)
    p.set_defaults(func=_cmd_model)

    ctrl_names = controller_names()
    p = sub.add_parser("step", help="the step study of section 7.1 (Table 4, Figs. 6-13)",
                       parents=[common])
    p.add_argument("--json", action="store_true", help="print only the metrics as JSON")
    p.add_argument("--out", help="output folder for figures and data (default hrcr-out/step)")
    p.add_argument("--scenario", default="step",
                   help="step scenario: a built-in name (step) or a TOML file (default step)")
    p.add_argument("--controller", action="append", choices=ctrl_names,
                   help="run only this controller (repeatable; default: the scenario's list)")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.set_defaults(func=_cmd_step)

    p = sub.add_parser("track", help="task-space tracking (section 7.2, Figs. 14-19)",
                       parents=[common])
    p.add_argument("path", help="tracking scenario: circle, sine, helix, or a TOML file")
    p.add_argument("--controller", default="all", choices=[*ctrl_names, "all"],
                   help="run only this controller (default all: the scenario's list)")
    p.add_argument("--json", action="store_true", help="print only the metrics as JSON")
    p.add_argument("--out", help="output folder (default hrcr-out/<scenario name>)")
    p.add_argument("--no-figures", action="store_true", help="write data only")
    p.set_defaults(func=_cmd_track)

    p = sub.add_parser("workspace", help="sample and plot the workspace (Fig. 4)",
                       parents=[common])
    _add_robot_args(p)
    p.add_argument("--samples", type=_int_in(1, 10_000_000, "integers"), default=20000,
                   help="number of random configurations (1..10000000, default 20000)")
    p.add_argument("--out", help="output folder (default hrcr-out/workspace)")
    p.set_defaults(func=_cmd_workspace)

    p = sub.add_parser("reproduce", help="run the whole study and write the report",
                       parents=[common])
    p.add_argument("--out", default="hrcr-out/reproduce",
                   help="output folder (default hrcr-out/reproduce)")
    p.add_argument("--t-scale", type=_float_in(0.0, 1.0), default=1.0,
                   help="scale all durations (0 < s <= 1) for a quick look")
    p.add_argument("--no-figures", action="store_true",
                   help="write the report, summary and data without figures (faster)")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("animate", help="3D animation of a run as MP4 or GIF", parents=[common])
    p.add_argument("scenario", nargs="?", default="step",
                   help="scenario name (step, circle, sine, helix) or TOML file")
    p.add_argument("--controller", default="smc", choices=ctrl_names,
                   help="controller (default smc)")
    p.add_argument("--result", help="animate a saved result (.npz or .csv) instead")
    p.add_argument("--robot", help="robot parameter file (TOML) of the run")
    p.add_argument("--out", help="output .mp4 or .gif (default hrcr-out/<name>.mp4)")
    p.add_argument("--fps", type=_float_in(0.0, 240.0), default=30.0,
                   help="frames per second (0 < fps <= 240, default 30)")
    p.add_argument("--speed", type=_float_in(0.0, 100.0), default=1.0,
                   help="playback speed factor (0 < s <= 100, default 1: real time)")
    p.add_argument("--dpi", type=_int_in(10, 600, "integers"), default=100,
                   help="resolution (10..600, default 100: 1200x640)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--cables", action="store_true", help="draw every cable (by tension)")
    p.set_defaults(func=_cmd_animate)

    _add_statics_parser(sub)
    _add_sweep_parser(sub)
    _add_robustness_parser(sub)
    _add_validate_parser(sub)

    p = sub.add_parser("app", help="the interactive web app (local)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=_int_in(1, 65535, "port numbers"), default=8050,
                   help="port (1..65535, default 8050)")
    p.add_argument("--open", action="store_true", help="open it in the default browser")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="Dash debug mode, and full tracebacks on an error")
    p.set_defaults(func=_cmd_app)
    return ap


#: errors that are the user's input, not a bug in hrcr: printed as one line, exit 2
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)


def error_line(exc: BaseException) -> str:
    """The one-line ``hrcr: error: …`` form of a user error."""
    if isinstance(exc, OSError) and not isinstance(exc, ValueError):
        from .io import os_error_text

        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        text = where + os_error_text(exc)
    else:
        text = str(exc) or type(exc).__name__
    # a numpy scalar's repr (np.int64(0)) that slipped into a message reads as its value
    text = re.sub(r"\bnp\.(?:float|int|uint|complex|bool|str)\w*\(([^()]*)\)", r"\1", text)
    return "hrcr: error: " + " ".join(text.split())


def _early_pool(argv: list[str]):
    """For ``hrcr reproduce`` with figures: its drawing processes, started before the
    parser is built (which imports the controllers' registry, 0.3 s), so that their
    start-up overlaps this process's; None for any other command."""
    words = [a for a in argv if not a.startswith("-")]
    # argparse also takes unambiguous prefixes (--he, --no-fig)
    stop = ("--help", "--no-figures", "--version")
    if not words or words[0] != "reproduce" or any(
            a == "-h" or (len(a) > 3 and any(o.startswith(a) for o in stop)) for a in argv):
        return None
    from .viz.pool import FigurePool, default_workers

    return FigurePool(default_workers())


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one ``hrcr: warning:`` line on stderr (tqdm's write: a progress bar
    on the terminal is cleared, the line printed, the bar drawn again below it)."""
    from tqdm import tqdm

    tqdm.write(f"hrcr: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hrcr`` command.

    Every user error (a ValueError from the library, a divergence, an OS error on a file)
    ends in one line ``hrcr: error: …`` on stderr and exit status 2; with ``--debug`` the
    traceback is shown instead. Ctrl+C exits with status 130.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    pool = _early_pool(argv)
    try:
        ap = build_parser()
        args = ap.parse_args(argv)
        from .simulate import DivergenceError
    except BaseException:
        if pool is not None:
            pool.abort()
        raise
    if pool is not None:
        args.pool = pool
    import os

    # the commands' parallel regions are whole runs: threads that finish theirs sleep
    # (OpenMP's default spins a while, which steals the CPU from the figure processes
    # and the other runs: 0.4 s of a warm reproduce's 12 s of CPU). Read when numba
    # first starts its threads; a user's setting wins.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if not getattr(args, "debug", False):
        import logging
        import warnings

        # matplotlib's notes (font cache, layout) are not the user's business
        warnings.filterwarnings("ignore", module="matplotlib")
        logging.getLogger("matplotlib").setLevel(logging.ERROR)
        # the others as one line each, like the errors (no source line), above a progress
        # bar rather than on its line
        warnings.showwarning = _show_warning
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # stdout closed early (hrcr … | head): stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (*USER_ERRORS, DivergenceError) as exc:
        if getattr(args, "debug", False):
            raise
        sys.stdout.flush()
        print(error_line(exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if getattr(args, "debug", False):
            raise
        print("hrcr: interrupted", file=sys.stderr)
        return 130
    finally:
        if getattr(args, "pool", None) is not None:
            # the figure pool of reproduce: closed by the run (nothing left to stop),
            # unless it failed before or while drawing
            args.pool.abort()


def run() -> None:
    """The ``hrcr`` console script: :func:`main`, then a quick exit.

    Once a command is done (its files written atomically and closed, its processes
    waited for), the exit handlers run and the output streams are flushed; the
    interpreter's own teardown — freeing the compiled code numba loaded, object by
    object — is skipped: it took 0.3–0.4 s of a warm ``hrcr reproduce``."""
    import atexit
    import os

    rc = main()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can reach it
            pass
    os._exit(rc)


if __name__ == "__main__":
    run()
