"""hrcr._jit: numba's njit with the faster TargetConfig.values (compile time only)."""

from __future__ import annotations

import ast
import gc
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core import event, targetconfig
from numba.core.compiler import Flags
from numba.core.errors import TypingError

from hrcr import _jit

SRC = Path(_jit.__file__).resolve().parent


def _flag_samples() -> list[Flags]:
    """Default flags, flags with options set (one of them to its default), a copy."""
    a = Flags()
    b = Flags()
    b.nrt = True
    b.boundscheck = False  # set, to its default
    b.inline = "always"
    b.error_model = "numpy"
    c = Flags(b)
    c.fastmath = True
    return [a, b, c]


def test_installed_for_this_numba():
    # numba 0.68's TargetConfig has the shape the fix relies on: it is in place
    assert _jit.installed()
    assert targetconfig.TargetConfig.values is _jit._values


@pytest.mark.parametrize("k", range(3))
def test_values_as_numba_computes_them(k):
    flags = _flag_samples()[k]
    fast = flags.values()
    slow = _jit._ORIGINAL(flags)
    assert fast == slow
    assert list(fast) == list(slow)  # the same order
    assert list(fast) == list(Flags.options)
    # equality and hashing, which numba's implementation cache uses, are unchanged
    other = Flags(flags)
    assert other == flags and hash(other) == hash(flags)
    assert (Flags() == flags) == (_jit._ORIGINAL(Flags()) == slow)


def test_a_cross_class_copy_keeps_only_its_own_options():
    """A Flags made from an instance of a subclass with an option of its own holds that
    key; values() (numba's and this one) lists the class's options only."""
    from numba.core.targetconfig import Option

    class Wider(Flags):
        hrcr_extra = Option(type=bool, default=False, doc="an option Flags lacks")

    w = Wider()
    w.hrcr_extra = True
    w.nrt = True
    f = Flags(w)
    assert "hrcr_extra" in f._values
    assert f.values() == _jit._ORIGINAL(f) and list(f.values()) == list(_jit._ORIGINAL(f))
    assert w.values() == _jit._ORIGINAL(w) and w.values()["hrcr_extra"] is True


def test_a_change_of_a_flag_is_seen():
    f = Flags()
    before = f.values()
    f.nrt = not f.nrt
    assert f.values()["nrt"] != before["nrt"]
    assert f.values() == _jit._ORIGINAL(f)


def test_install_is_idempotent():
    assert _jit.install()
    assert _jit.installed()


def test_every_compiled_function_gets_njit_from_jit():
    """No module of the package takes numba's njit (or jit) directly: whichever compiles
    first, the fix is in place (an import of numba's njit elsewhere would bypass it)."""
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        if path.name == "_jit.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "numba":
                bad = {a.name for a in node.names} & {"njit", "jit", "generated_jit"}
                if bad:
                    offenders.append(f"{path.relative_to(SRC)}:{node.lineno} {sorted(bad)}")
            if (isinstance(node, ast.Attribute) and node.attr in {"njit", "jit"}
                    and isinstance(node.value, ast.Name) and node.value.id == "numba"):
                offenders.append(f"{path.relative_to(SRC)}:{node.lineno} numba.{node.attr}")
    assert not offenders, offenders


def test_a_fresh_process_has_the_fix_once_a_kernel_module_is_imported():
    """Importing one module of kernels (kinematics) installs it, before any call."""
    code = ("import numpy as np\n"
            "from hrcr.kinematics import to_curvature\n"
            "from numba.core import targetconfig\n"
            "import hrcr._jit as j\n"
            "print(targetconfig.TargetConfig.values is j._values)\n"
            "to_curvature(np.array([0.3, 0.2]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "True"


class _Seen(event.Listener):
    """Records the garbage collector's thresholds at each compile's start and end (it is
    registered after hrcr's listener, so it sees them as that one left them)."""

    def __init__(self):
        self.starts, self.ends = [], []

    def on_start(self, ev):
        self.starts.append(gc.get_threshold())

    def on_end(self, ev):
        self.ends.append(gc.get_threshold())


def _compile_seen(fn, *args):
    seen = _Seen()
    event.register("numba:compile", seen)
    try:
        return seen, fn(*args)
    finally:
        event.unregister("numba:compile", seen)


def test_fewer_collections_while_compiling_and_the_thresholds_restored():
    before = gc.get_threshold()
    assert before != _jit.COMPILE_GC_THRESHOLDS

    def inner(x):
        return x * 2.0

    inner_j = _jit.njit(inner)

    def outer(x):
        return inner_j(x) + 1.0  # compiles inner inside outer's compilation

    seen, value = _compile_seen(_jit.njit(outer), 1.5)
    assert value == 4.0
    assert len(seen.starts) == 2  # outer, and inner nested in it
    assert all(t == _jit.COMPILE_GC_THRESHOLDS for t in seen.starts)
    # inner's end is inside outer's compilation; outer's end restores them
    assert seen.ends[0] == _jit.COMPILE_GC_THRESHOLDS
    assert seen.ends[-1] == before
    assert gc.get_threshold() == before and _jit.COMPILE_GC.depth == 0


def test_thresholds_restored_after_a_failed_compilation():
    before = gc.get_threshold()

    def bad(x):
        return x + "a"  # not typable

    with pytest.raises(TypingError):
        _compile_seen(_jit.njit(bad), 1.0)
    assert gc.get_threshold() == before and _jit.COMPILE_GC.depth == 0
