"""The CLI's error convention (issue 11): every user mistake ends in one line
``hrcr: error: …`` naming the file / key / value, exit status 2, no traceback; ``--debug``
shows the traceback; ``--version``; every option has help text."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from hrcr.cli import build_parser, main

SRC = Path(__file__).resolve().parents[1] / "src"
STEP = (resources.files("hrcr") / "scenarios" / "step.toml").read_text()
CIRCLE = (resources.files("hrcr") / "scenarios" / "circle.toml").read_text()


def one_error_line(err: str) -> str:
    """The error text, checked to be exactly one line starting ``hrcr: error:`` (a
    progress bar that was cleared before it may precede it on the terminal line)."""
    lines = [ln.split("\r")[-1] for ln in err.split("\n")]
    lines = [ln for ln in lines if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hrcr: error: "), err
    assert "Traceback" not in err and "np.float64" not in err and "np.int64" not in err
    return lines[0]


def _write(tmp_path, name: str, text: str) -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _robot_file(tmp_path, **edits) -> str:
    import tomllib

    import tomli_w

    from hrcr.params import paper, save_robot

    p = tmp_path / "robot.toml"
    save_robot(paper(), p)
    d = tomllib.loads(p.read_text())
    for path, value in edits.items():
        keys = path.split(".")
        t = d
        for k in keys[:-1]:
            t = t[int(k)] if k.isdigit() else t[k]
        t[keys[-1]] = value
    p.write_text(tomli_w.dumps(d))
    return str(p)


def _result_file(tmp_path, suffix: str) -> str:
    from hrcr.result import Result

    T = 5
    res = Result(t=np.arange(T) * 0.1, q=np.zeros((T, 2)), qd=np.zeros((T, 2)),
                 q_ref=np.zeros((T, 2)), qd_ref=np.zeros((T, 2)), qdd_ref=np.zeros((T, 2)),
                 tau=np.zeros((T, 2)), states=np.zeros((T, 0)), tips=np.zeros((T, 1, 3)),
                 coordinates=["theta1", "phi1"])
    return str(res.save(tmp_path / f"r{suffix}"))


def _truncated_csv(tmp_path) -> str:
    p = Path(_result_file(tmp_path, ".csv"))
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:-2]))  # cut at a line boundary
    return str(p)


# (argv builder, needles that the message must contain)
CASES = {
    "step-given-a-path": (lambda t: ["step", "--scenario", "circle"],
                          ["circle", "not a step scenario", "use hrcr track circle"]),
    "track-given-a-step": (lambda t: ["track", "step"],
                           ["step is not a tracking scenario", "use hrcr step"]),
    "robot-missing": (lambda t: ["model", "--robot", str(t / "nope.toml")],
                      ["robot file", "nope.toml", "does not exist"]),
    "robot-folder": (lambda t: ["model", "--robot", str(t)], ["robot file", "is a folder"]),
    "robot-not-toml": (lambda t: ["model", "--robot", _write(t, "r.toml", "a = \n")],
                       ["robot file", "r.toml", "not valid TOML"]),
    "robot-empty": (lambda t: ["model", "--robot", _write(t, "r.toml", "")],
                    ["r.toml", "[[sections]] is missing"]),
    "robot-density": (lambda t: ["model", "--robot",
                                 _robot_file(t, **{"sections.0.backbone.density_kg_m3": -1})],
                      ["robot.toml", "[[sections]] 1, backbone", "density_kg_m3 = -1",
                       "allowed range is [1, 100000] kg/m³"]),
    "robot-huge-length": (lambda t: ["model", "--robot",
                                     _robot_file(t, **{"sections.1.length_m": 1e300})],
                          ["[[sections]] 2", "length_m = 1e+300", "[0.0001, 100] m"]),
    "robot-huge-damping": (lambda t: ["model", "--robot",
                                      _robot_file(t, damping_n_m_s_per_rad=1e308)],
                           ["damping_n_m_s_per_rad = 1e+308", "allowed range"]),
    "scenario-robot-file-missing": (
        lambda t: ["step", "--scenario", _write(t, "s.toml", STEP.replace(
            'preset = "paper"', 'file = "gone.toml"'))],
        ["s.toml", "[robot] file = 'gone.toml'", "does not exist"]),
    "scenario-list-for-scalar": (
        lambda t: ["step", "--scenario", _write(t, "s.toml", STEP.replace(
            "t_final_s = 10.0", "t_final_s = [1.0]"))],
        ["s.toml", "'t_final_s' = [1.0]", "allowed is a number"]),
    "scenario-too-long": (
        lambda t: ["step", "--scenario", _write(t, "s.toml", STEP.replace(
            "t_final_s = 10.0", "t_final_s = 1e7"))],
        ["s.toml", "t_final_s = 1e+07", "GiB of memory", "shorten t_final_s"]),
    "scenario-dt-tiny": (
        lambda t: ["step", "--scenario", _write(t, "s.toml", STEP.replace(
            "dt_s = 0.005", "dt_s = 1e-6"))],
        ["dt_s = 1e-06", "GiB of memory", "larger dt_s"]),
    "waypoints-missing": (
        lambda t: ["track", _write(t, "w.toml", 'name = "w"\nkind = "csv"\nt_final_s = 1.0\n'
                                   'controllers = ["smc"]\n[path]\nfile = "pts.csv"\n')],
        ["w.toml", "file = 'pts.csv'", "does not exist"]),
    "waypoints-header-only": (
        lambda t: (_write(t, "pts.csv", "x_m,y_m,z_m\n"),
                   ["track", _write(t, "w.toml", 'name = "w"\nkind = "csv"\n'
                                    't_final_s = 1.0\ncontrollers = ["smc"]\n[path]\n'
                                    'file = "pts.csv"\nduration_s = 1.0\n')])[1],
        ["pts.csv", "0 waypoint row"]),
    "step-out-is-a-file": (lambda t: ["step", "--out", _write(t, "f", "x")],
                           ["--out", "is an existing file"]),
    "track-out-is-a-file": (lambda t: ["track", "circle", "--out", _write(t, "f", "x")],
                            ["--out", "is an existing file"]),
    "reproduce-out-is-a-file": (lambda t: ["reproduce", "--out", _write(t, "f", "x")],
                                ["--out", "is an existing file"]),
    "workspace-out-is-a-file": (lambda t: ["workspace", "--out", _write(t, "f", "x")],
                                ["--out", "is an existing file"]),
    "animate-out-is-a-folder": (lambda t: ["animate", "--out", str(t)],
                                ["--out", "allowed is a .mp4 or .gif file"]),
    "animate-out-parent-is-a-file": (lambda t: ["animate", "--out", _write(t, "f", "x") +
                                                "/a.gif"], ["is a file, not a folder"]),
    "result-missing": (lambda t: ["animate", "--result", str(t / "r.npz")],
                       ["result file", "r.npz", "does not exist"]),
    "result-corrupt-npz": (lambda t: ["animate", "--result", _write(t, "r.npz", "garbage")],
                           ["r.npz is not an hrcr result"]),
    "result-truncated-csv": (lambda t: ["animate", "--result", _truncated_csv(t)],
                             ["r.csv has 3 data rows", "records 5", "truncated"]),
    "app-port": (lambda t: ["app", "--port", "99999"], ["--port", "99999", "1..65535"]),
    "bad-choice": (lambda t: ["step", "--controller", "lqr"], ["--controller", "'lqr'"]),
    "samples-zero": (lambda t: ["workspace", "--samples", "0"], ["--samples", "0"]),
}


def run_main(argv) -> int:
    """``main(argv)``, with argparse's exit (an option error) as its status."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("case", sorted(CASES))
def test_user_error_is_one_line_exit_2(case, tmp_path, capsys):
    build, needles = CASES[case]
    assert run_main(build(tmp_path)) == 2
    line = one_error_line(capsys.readouterr().err)
    for n in needles:
        assert n in line, line


@pytest.mark.parametrize("case", ["step-given-a-path", "robot-density", "result-corrupt-npz",
                                  "app-port"])
def test_user_error_in_a_subprocess(case, tmp_path):
    """The real command: exit status 2, one line on stderr, nothing else."""
    argv = CASES[case][0](tmp_path)
    env = dict(os.environ, PYTHONPATH=str(SRC))
    proc = subprocess.run([sys.executable, "-m", "hrcr.cli", *argv], capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    line = one_error_line(proc.stderr)
    assert all(n in line for n in CASES[case][1]), line


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        main(["--debug", "model", "--robot", str(tmp_path / "nope.toml")])
    with pytest.raises(ValueError, match="does not exist"):
        main(["model", "--robot", str(tmp_path / "nope.toml"), "--debug"])


def test_version(capsys):
    from hrcr import __version__

    with pytest.raises(SystemExit) as ei:
        main(["--version"])
    assert ei.value.code == 0 and capsys.readouterr().out.strip() == f"hrcr {__version__}"


def test_every_option_has_help():
    ap = build_parser()
    sub = next(a for a in ap._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = []
    for name, p in sub.choices.items():
        for a in p._actions:
            if not a.help and a.dest != "help":
                missing.append(f"{name} {'/'.join(a.option_strings) or a.dest}")
    assert not missing, missing
    assert all(a.help for a in ap._actions)


def test_full_disk_and_read_only_folder(tmp_path, capsys, monkeypatch):
    """An OS error while writing (here a full disk, simulated) is one error line naming the
    file; a folder that is not writable is refused before the run."""
    import hrcr.io as hio

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(hio.os, "replace", full)
    rc = main(["workspace", "--samples", "10", "--out", str(tmp_path / "w")])
    line = one_error_line(capsys.readouterr().err)
    assert rc == 2 and "fig04_workspace.png" in line and "no space left on device" in line
    monkeypatch.undo()
    monkeypatch.setattr(hio.os, "access", lambda p, m: False)
    rc = main(["workspace", "--samples", "10", "--out", str(tmp_path / "w2")])
    line = one_error_line(capsys.readouterr().err)
    assert rc == 2 and "is not writable" in line


def test_os_error_backstop_is_one_line(capsys, monkeypatch):
    """An OSError that no layer turned into a message still ends as one line, exit 2."""
    import hrcr.cli as cli

    def boom(args):
        raise PermissionError(errno.EACCES, "Permission denied", "/x/y")

    monkeypatch.setattr(cli, "_cmd_model", boom)
    assert main(["model"]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert line.startswith("hrcr: error: /x/y: Permission denied")


def test_app_port_in_use(capsys):
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        assert run_main(["app", "--port", str(port)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"cannot serve on 127.0.0.1:{port}" in line and "--port" in line


def test_numpy_reprs_do_not_reach_the_error_line():
    from hrcr.cli import error_line

    exc = ValueError("q contains a non-finite value at index (np.int64(0), np.int64(3)); "
                     "t = np.float64(0.5) s")
    assert error_line(exc) == ("hrcr: error: q contains a non-finite value at index (0, 3); "
                               "t = 0.5 s")


def test_reproduce_starts_its_drawing_processes_before_the_parser_only_when_it_draws():
    """``hrcr reproduce`` starts its figure processes first (their start-up overlaps the
    parser's imports); not for another command, help, --version or --no-figures,
    abbreviations included. An early pool that is aborted leaves no process running."""
    from hrcr.cli import _early_pool

    for argv in (["step"], ["reproduce", "--help"], ["reproduce", "--he"], ["-h"],
                 ["reproduce", "--no-fig"], ["--version"], ["track", "reproduce"], []):
        assert _early_pool(list(argv)) is None, argv
    pool = _early_pool(["--debug", "reproduce", "--out", "x"])
    assert pool is not None
    procs = list(pool.procs)  # none on a busy machine (the figures drawn in this one)
    pool.abort()
    assert all(p.poll() is not None for p in procs)
    pool.abort()  # twice: nothing left to stop


def test_a_stale_table_is_one_warning_line_and_kept(tmp_path, capsys):
    """hrcr robustness over a folder holding a table no sweep wrote: the table is moved
    aside (not deleted) and said so in one "hrcr: warning:" line, without the warning's
    class or source line."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"x": [1, 2]}), tmp_path / "mass.parquet")
    assert main(["robustness", "--uncertainty", "mass", "--samples", "1", "--scenarios",
                 "step", "--coordinates", "angles", "--out", str(tmp_path), "--quiet"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("hrcr: warning: ") and "moved aside" in err[0]
    assert "StaleTableWarning" not in err[0]
    (aside,) = tmp_path.glob("mass.parquet.stale-none")
    assert pq.read_table(aside).column("x").to_pylist() == [1, 2]
