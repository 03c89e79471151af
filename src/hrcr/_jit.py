"""numba's ``njit``, with three fixes to numba's compile speed applied first, and without
the wrappers hrcr does not use.

Every compiled function of hrcr is made by the ``njit`` (or :func:`compiled_only`)
imported from here (a test holds the package to that), so the fixes are in place before
anything compiles.

**No wrappers nobody calls.** For every function it compiles numba also emits two entry
points in LLVM IR: a C-callable wrapper (``cfunc``, used only when the function is passed
as a first-class function value, which hrcr never does: its control laws are numba ``cfunc`` objects
of their own) and a CPython wrapper that unboxes Python arguments (used only when the
function is called from Python). For functions that take tuples of arrays these wrappers
are large, a fifth of all the IR of a first ``simulate``, and LLVM optimises and emits
them like the rest. :func:`njit` leaves the C-callable one out (``no_cfunc_wrapper``,
unless asked for), and :func:`compiled_only` also the CPython one, for the closed loop's
internal stages that only compiled code calls; calling such a function from Python
raises ``TypeError`` (:class:`CompiledOnly`) instead of crashing. (Only that call is
guarded: the compiled entry point itself, ``overloads[sig].entry_point``, still has none,
and another dispatcher of the same Python function with ``cache=True`` would share its
cache file, whose entries lack the wrapper, so none is made.) A first PID
``simulate`` (one run each, in the process): 51,000 → 18,900 lines of wrappers in the IR
LLVM optimises (167,000 → 134,500 in all), LLVM's time 34.1 → 25.8 s, the whole first
``simulate`` 65.9 → 54.2 s.

**Faster flag comparisons.** While numba types a call of an overloaded function (every
``getitem``, ``setitem``, ``len`` and arithmetic on arrays), it looks the implementation
up in a cache whose key holds the compiler's flags, a ``TargetConfig``. Comparing and
hashing flags builds ``TargetConfig.values()``, a dict of every option read through its
property (about fifty per call). Typing hrcr's closed loop does this 300,000–390,000
times. Timed inside the process on the 2-CPU development machine (numba 0.68): 16.4 s of
the 89 s a first PID ``simulate`` took, 4.6 s of a cold ``hrcr reproduce``'s main
process; 0.34 s there with the fix, the same machine code. :func:`_values` builds the
same dict directly: the options' defaults, overlaid with the options that are set. It is
installed only where numba's ``TargetConfig`` has the expected shape and only if it
returns what the original does for a sample of flags (:func:`install`); otherwise numba
is left as it is. It changes nothing but compile time, for every user of numba in the
process (the result is the same dict, in the same order).

**Fewer garbage collections while compiling.** numba's compiler allocates millions of
small objects (its IR, types, LLVM wrappers), and CPython's cyclic garbage collector, at
its default thresholds (700, 10, 10), walks the growing heap thousands of times
meanwhile: 7–9 s of a first PID ``simulate``'s 74–83 s, 6–7.5 s of it in full
collections (three runs). :class:`_CompileGC` raises the thresholds to
:data:`COMPILE_GC_THRESHOLDS` from the start of the outermost compilation to its end
(numba's ``numba:compile`` events) and then restores them: 83–370 collections and 2–2.9
s instead. Garbage is still collected, in larger batches: the first PID compile's peak
memory is 0.68 GB against 0.57 GB.

**No defensive copies of a callee inlined from fresh IR.** To inline a function marked
``inline="always"``, numba's ``InlineWorker.inline_function`` builds the callee's IR anew
(its untyped pipeline, run for this call site only) and hands it to ``inline_ir``, which
deep-copies every block twice before it mutates them: once to mutate, once to return an
unmutated original (which ``InlineInlinables``, its only caller, discards). Each block is
copied with its own memo, so the scope holding all of the callee's variables is copied
once per block: quadratic in the size of the callee. For hrcr's closed loop (the stage
inlined into the RK4 step, inlined into the loop) these copies were about half of the
loop's own compile time under a profiler; without a profiler, a lone first PID
``simulate`` took 74.5 and 70.6 s before, 62.6 and 59.9 s after (alternating runs).
:func:`_inline_function` runs numba's own
``inline_ir`` on the fresh IR with the two copies skipped (``copy.deepcopy`` inside
``numba.core.inline_closurecall`` returns that IR's own blocks uncopied while it runs,
:class:`_InlineCopy`; a worker that also updates type maps takes numba's own path);
the IR inlined is the same, so is the machine code. numba removed a third, redundant
copy here in 0.59 (numba PR #8990); numba-cuda PR #689 proposes skipping these two for
fresh IR, as done here. The "original" ``inline_function`` returns is then the mutated IR;
numba 0.68 has no caller that reads it.
"""

from __future__ import annotations

import copy
import gc
import threading

from numba import njit as _numba_njit
from numba.core import event, targetconfig
from numba.core import inline_closurecall as _icc
from numba.core.registry import CPUDispatcher

__all__ = ["COMPILE_GC_THRESHOLDS", "CompiledOnly", "compiled_only", "install", "install_inline",
           "installed", "njit"]


def njit(*args, **kwargs):
    """``numba.njit`` without the C-callable wrapper (``no_cfunc_wrapper=True`` unless
    given): hrcr passes no jitted function as a first-class function value."""
    kwargs.setdefault("no_cfunc_wrapper", True)
    return _numba_njit(*args, **kwargs)


class CompiledOnly(CPUDispatcher):
    """A dispatcher compiled without a Python entry point (``no_cpython_wrapper``):
    compiled code calls it as any other; a call from Python raises TypeError (numba
    itself would jump to the missing wrapper and crash)."""

    def __call__(self, *args, **kwargs):
        raise TypeError(f"{self.py_func.__module__}.{self.py_func.__qualname__} is compiled "
                        "for calls from compiled code only (no Python entry point)")


def compiled_only(**options):
    """Decorator: ``njit(**options)`` without the CPython wrapper (and without the
    C-callable one), for functions only compiled code calls; see :class:`CompiledOnly`."""

    def decorate(fn):
        disp = njit(no_cpython_wrapper=True, **options)(fn)
        if isinstance(disp, CPUDispatcher):  # not with NUMBA_DISABLE_JIT (a plain function)
            disp.__class__ = CompiledOnly
        return disp

    return decorate


#: the garbage collector's thresholds while numba compiles (CPython's: 700, 10, 10)
COMPILE_GC_THRESHOLDS = (50_000, 20, 1_000)

#: each TargetConfig class's option defaults (its options are fixed when it is created)
_DEFAULTS: dict[type, dict] = {}
_ORIGINAL = targetconfig.TargetConfig.values


def _values(self) -> dict:
    """``TargetConfig.values()``: every option's value (its default where not set), in
    the options' order."""
    cls = type(self)
    defaults = _DEFAULTS.get(cls)
    if defaults is None:
        defaults = _DEFAULTS[cls] = {k: opt.default for k, opt in cls.options.items()}
    out = dict(defaults)
    out.update(self._values)
    if len(out) != len(defaults):  # keys of another class's options (a cross-class copy)
        out = {k: v for k, v in out.items() if k in defaults}
    return out


def _agrees() -> bool:
    """Whether :func:`_values` returns what numba's own ``values`` does (values and
    order), for default flags and for flags with options set, of the classes the CPU
    target compiles with."""
    from numba.core.compiler import Flags

    samples = [Flags()]
    f = Flags()
    f.nrt = True
    f.boundscheck = True
    f.inline = "always"
    samples += [f, Flags(f)]
    for s in samples:
        a, b = _ORIGINAL(s), _values(s)
        if a != b or list(a) != list(b):
            return False
    return True


def install() -> bool:
    """Install :func:`_values` as ``TargetConfig.values`` if numba's internals have the
    shape it relies on and it agrees with the original; returns whether it is installed."""
    tc = targetconfig.TargetConfig
    try:
        if tc.values is not _ORIGINAL:
            return tc.values is _values
        if not all(hasattr(c, "options") for c in (tc, *tc.__subclasses__())):
            return False
        if not _agrees():
            return False
    except Exception:  # numba's internals differ: leave them alone
        return False
    tc.values = _values
    return True


def installed() -> bool:
    """Whether the fix is in place."""
    return targetconfig.TargetConfig.values is _values


class _CompileGC(event.Listener):
    """Holds the garbage collector's thresholds at :data:`COMPILE_GC_THRESHOLDS` from the
    start of the outermost ``numba:compile`` event to its end (also on an error), then
    restores the thresholds found at that start."""

    def __init__(self) -> None:
        self.depth = 0
        self.saved: tuple[int, ...] | None = None

    # numba sends these events under its global compiler lock: one thread at a time
    def on_start(self, ev) -> None:
        if self.depth <= 0:
            self.depth = 0
            self.saved = gc.get_threshold()
            gc.set_threshold(*COMPILE_GC_THRESHOLDS)
        self.depth += 1

    def on_end(self, ev) -> None:
        self.depth -= 1
        if self.depth <= 0:
            self.depth = 0
            if self.saved is not None:
                gc.set_threshold(*self.saved)
                self.saved = None


COMPILE_GC = _CompileGC()
event.register("numba:compile", COMPILE_GC)
install()


class _InlineCopy:
    """``numba.core.inline_closurecall``'s ``copy`` module: the real one, except that
    ``deepcopy`` returns the blocks of the fresh IR that :func:`_inline_function` is
    inlining (their ids, per thread) uncopied; anything else is copied as before."""

    def __init__(self) -> None:
        self.fresh = threading.local()

    def __getattr__(self, name: str):
        return getattr(copy, name)

    def deepcopy(self, x, memo=None):
        if id(x) in getattr(self.fresh, "blocks", ()):
            return x
        return copy.deepcopy(x, memo)


_INLINE_COPY = _InlineCopy()
_INLINE_ORIGINAL = _icc.InlineWorker.inline_function


def _inline_function(self, caller_ir, block, i, function, arg_typs=None):
    """``InlineWorker.inline_function`` without the defensive copies of the callee's IR,
    which is built here for this call site alone (see the module docstring). A worker that
    also updates type maps (``arg_typs``; numba 0.68 has none calling this) takes numba's
    own path: its type inference may inline IR that must be copied."""
    if arg_typs is not None or getattr(self, "_permit_update_type_and_call_maps", True):
        return _INLINE_ORIGINAL(self, caller_ir, block, i, function, arg_typs=arg_typs)
    callee_ir = self.run_untyped_passes(function)
    fresh = _INLINE_COPY.fresh
    before = getattr(fresh, "blocks", ())
    fresh.blocks = {id(b) for b in callee_ir.blocks.values()}
    try:
        return self.inline_ir(caller_ir, block, i, callee_ir, function.__code__.co_freevars)
    finally:
        fresh.blocks = before


def install_inline() -> bool:
    """Install :func:`_inline_function` if numba's inliner has the shape it relies on (the
    module's ``copy`` is the copy module, ``inline_function`` numba's own, with the
    expected parameters); returns whether it is installed."""
    import inspect

    worker = _icc.InlineWorker
    if worker.inline_function is _inline_function:
        return _icc.copy is _INLINE_COPY
    try:
        ok = (_icc.copy is copy and worker.inline_function is _INLINE_ORIGINAL
              and list(inspect.signature(_INLINE_ORIGINAL).parameters)
              == ["self", "caller_ir", "block", "i", "function", "arg_typs"]
              and list(inspect.signature(worker.inline_ir).parameters)
              == ["self", "caller_ir", "block", "i", "callee_ir", "callee_freevars",
                  "arg_typs"]
              and hasattr(worker, "run_untyped_passes"))
    except Exception:  # numba's internals differ: leave them alone
        return False
    if not ok:
        return False
    _icc.copy = _INLINE_COPY
    worker.inline_function = _inline_function
    return True


install_inline()
