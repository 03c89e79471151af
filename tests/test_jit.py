"""hrcr._jit: numba's njit with its compile-speed fixes (faster TargetConfig.values, fewer
garbage collections, no defensive IR copies when inlining): compile time only."""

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
            "from numba.core import inline_closurecall as icc\n"
            "print(targetconfig.TargetConfig.values is j._values,\n"
            "      icc.InlineWorker.inline_function is j._inline_function)\n"
            "to_curvature(np.array([0.3, 0.2]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "True True"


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


def _nested_inline():
    """Three levels of ``inline="always"`` helpers with the same local names (x, acc, k)
    at every level, loops and branches, the innermost called from two sites."""
    import numpy as np

    @_jit.njit(inline="always")
    def inner(x, k):
        acc = 0.0
        for j in range(k):
            acc += x * j if j % 2 else -x
        return acc

    @_jit.njit(inline="always")
    def middle(x, k):
        acc = inner(x, k)
        if acc > 0.0:
            acc += inner(2.0 * x, k + 1)
        return acc

    def outer(a):
        acc = np.zeros(a.shape[0])
        for k in range(a.shape[0]):
            x = a[k]
            acc[k] = middle(x, k) - inner(x, 3)
        return acc

    return outer


def _block_copies(monkeypatch) -> list:
    """Counts numba IR blocks passed to copy.deepcopy (every caller's)."""
    from numba.core import ir

    seen = []
    real = _jit.copy.deepcopy

    def counting(x, memo=None):
        if isinstance(x, ir.Block):
            seen.append(x)
        return real(x, memo)

    monkeypatch.setattr(_jit.copy, "deepcopy", counting)
    return seen


def test_the_inline_fix_is_installed_for_this_numba():
    from numba.core import inline_closurecall as icc

    assert _jit.install_inline()  # idempotent
    assert icc.InlineWorker.inline_function is _jit._inline_function
    assert icc.copy is _jit._INLINE_COPY
    # outside an inlining of fresh IR the module's deepcopy copies
    data = [[1.0], {"a": [2]}]
    copied = icc.copy.deepcopy(data)
    assert copied == data and copied[0] is not data[0]
    assert icc.copy.copy is _jit.copy.copy  # the rest is the copy module


def test_inlined_helpers_compile_without_block_copies_and_agree(monkeypatch):
    """With the fix, inlining copies no IR block and the compiled function equals the
    Python one; with numba's own inline_function (restored here) the same compile copies
    blocks (so the count can fail) and gives the same numbers."""
    import numpy as np
    from numba.core import inline_closurecall as icc

    a = np.linspace(-1.5, 2.0, 9)
    outer = _nested_inline()
    expected = outer(a)  # the helpers' py_func: njit functions are callable from Python
    seen = _block_copies(monkeypatch)
    fixed = _jit.njit(outer)(a)
    assert not seen
    np.testing.assert_array_equal(fixed, expected)

    monkeypatch.setattr(icc.InlineWorker, "inline_function", _jit._INLINE_ORIGINAL)
    again = _jit.njit(_nested_inline())(a)
    assert seen  # numba's own path deep-copies the callee's blocks
    np.testing.assert_array_equal(again, fixed)


def test_inlining_flag_is_cleared_after_a_failed_inline(monkeypatch):
    """An error inside inlining leaves deepcopy copying again."""
    from numba.core import inline_closurecall as icc

    def boom(*args, **kwargs):
        raise RuntimeError("inline_ir failed")

    monkeypatch.setattr(icc.InlineWorker, "inline_ir", boom)

    @_jit.njit(inline="always")
    def helper(x):
        return x + 1.0

    def caller(x):
        return helper(x)

    with pytest.raises(Exception, match="inline_ir failed"):
        _jit.njit(caller)(1.0)
    assert not getattr(_jit._INLINE_COPY.fresh, "blocks", ())
    data = [[1.0]]
    assert icc.copy.deepcopy(data)[0] is not data[0]


def test_only_the_fresh_blocks_go_uncopied():
    """While a fresh IR is inlined, its own blocks are returned as they are; any other
    block (IR cached elsewhere, which must be copied) is still deep-copied."""
    from numba.core import inline_closurecall as icc
    from numba.core import ir

    loc = ir.Loc("f", 1)
    scope = ir.Scope(None, loc)
    mine, other = ir.Block(scope, loc), ir.Block(scope, loc)
    fresh = _jit._INLINE_COPY.fresh
    fresh.blocks = {id(mine)}
    try:
        assert icc.copy.deepcopy(mine) is mine
        assert icc.copy.deepcopy(other) is not other
    finally:
        fresh.blocks = ()


def test_a_worker_with_type_maps_takes_numbas_own_path(monkeypatch):
    calls = []

    def original(self, caller_ir, block, i, function, arg_typs=None):
        calls.append(arg_typs)
        return "numba's"

    monkeypatch.setattr(_jit, "_INLINE_ORIGINAL", original)

    class Typed:
        _permit_update_type_and_call_maps = True

    class Untyped:
        _permit_update_type_and_call_maps = False

    assert _jit._inline_function(Typed(), None, None, 0, None) == "numba's"
    assert _jit._inline_function(Untyped(), None, None, 0, None, arg_typs=(1,)) == "numba's"
    assert calls == [None, (1,)]


def test_njit_leaves_out_the_c_callable_wrapper_unless_asked():
    def f(x):
        return x + 1.0

    assert _jit.njit(f).targetoptions["no_cfunc_wrapper"] is True
    assert _jit.njit(no_cfunc_wrapper=False)(f).targetoptions["no_cfunc_wrapper"] is False
    assert _jit.njit(f)(1.0) == 2.0


def test_a_compiled_only_function_is_called_from_compiled_code_and_refuses_python():
    @_jit.compiled_only()
    def twice(x):
        return 2.0 * x

    @_jit.njit
    def caller(x):
        return twice(x) + 1.0

    assert isinstance(twice, _jit.CompiledOnly)
    assert twice.targetoptions["no_cpython_wrapper"] is True
    assert caller(3.0) == 7.0
    # numba would jump to the missing Python entry point; this raises instead
    with pytest.raises(TypeError, match="twice is compiled for calls from compiled code"):
        twice(3.0)


def _compiled_only_names(tree: ast.AST) -> set[str]:
    """Names of the module's functions decorated compiled-only."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                text = ast.unparse(d)
                if "compiled_only" in text or "from_python=False" in text:
                    out.add(node.name)
    return out


def _jitted(fn: ast.FunctionDef | None) -> bool:
    return fn is not None and any(
        k in ast.unparse(d) for d in fn.decorator_list for k in ("njit", "unowned",
                                                                  "compiled_only"))


def test_no_python_code_calls_a_compiled_only_kernel():
    """The kernels without a Python entry point are called from compiled functions only
    (a Python caller would get the TypeError above at run time)."""
    trees = {p: ast.parse(p.read_text(encoding="utf-8")) for p in sorted(SRC.rglob("*.py"))}
    names = set().union(*(_compiled_only_names(t) for t in trees.values()))
    assert {"_stage", "_sample", "_loads", "_dob_rate", "_rotation_sums"} <= names
    offenders = []

    def visit(node, enclosing, path):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef):
                visit(child, child, path)
                continue
            if isinstance(child, ast.Call):
                f = child.func
                name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", None)
                if name in names and not _jitted(enclosing):
                    offenders.append(f"{path.relative_to(SRC)}:{child.lineno} {name}")
            visit(child, enclosing, path)

    for path, tree in trees.items():
        visit(tree, None, path)
    assert not offenders, offenders
