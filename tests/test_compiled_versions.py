"""Each kernel that the paper's study reaches is compiled once, not once per call form.

numba compiles a separate version of a function for every distinct argument type, and a
literal ``True``/``False`` or a read-only array is a type of its own: the statics solvers
passing ``want_H`` as literals compiled ``statics_residual_ws`` three times and the model's
pointwise and batch evaluators compiled ``eval_model_ws`` (and its callees) twice, a read-only
broadcast the cable kernels twice — seconds each on the first run. This runs the public
calls that reach them in a fresh process (so that no other test's calls count) and
checks a cable kernel's compiled versions. That process has an empty numba cache: a
caller loaded from the cache carries its callees' code, so they would list no version at
all. Compiling the statics solvers and the model evaluators there would take minutes, so
their call sites are checked in the source: no literal flag.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

_SCRIPT = r"""
import json
import numpy as np
import hrcr
from hrcr import actuation

robot = hrcr.ContinuumRobot.paper()
q = np.deg2rad([40.0, 30.0, 60.0, 120.0])
actuation.torque_batch(q[None], np.broadcast_to(np.ones(6), (1, 6)), robot.cable_arrays())
actuation.torque_batch(q[None], np.ones((1, 6)), robot.cable_arrays())
kernels = {"cable_torque_ws": actuation.cable_torque_ws}
print(json.dumps({k: [str(s) for s in f.signatures] for k, f in kernels.items()}))
"""


@pytest.fixture(scope="module")
def versions(tmp_path_factory):
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "NUMBA_CACHE_DIR": str(tmp_path_factory.mktemp("numba_cache"))}
    out = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, check=True,
                         capture_output=True, text=True, timeout=900)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_read_only_and_writable_tensions_share_one_version(versions):
    sigs = versions["cable_torque_ws"]
    assert len(sigs) == 1, f"cable_torque_ws compiled {len(sigs)} times: {sigs}"


# kernels whose last flag argument selects work (want_H, want_C): called from compiled code
# with a literal True/False, numba compiles one version per literal
_FLAGGED = ("statics_residual_ws", "eval_model_ws", "_cables_rotation_elastic")


@pytest.mark.parametrize("kernel", _FLAGGED)
def test_flag_arguments_are_not_literals(kernel):
    src = Path(__file__).resolve().parents[1] / "src" / "hrcr"
    call = re.compile(rf"\b{kernel}\((?P<args>[^()]*(?:\([^()]*\)[^()]*)*)\)")
    found = 0
    for path in src.rglob("*.py"):
        for m in call.finditer(path.read_text()):
            args = [a.strip() for a in m.group("args").split(",")]
            if args and args[0].startswith(("q", "Q")) and not m.group(0).startswith("def"):
                found += 1
                assert not {"True", "False"} & set(args), (
                    f"{path.name}: {m.group(0)!r} passes a literal flag: use np.bool_(…)")
    assert found, f"no call of {kernel} found"
