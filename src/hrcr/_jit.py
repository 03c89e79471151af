"""numba's ``njit``, with two fixes to numba's compile speed applied first.

Every compiled function of hrcr is made by the ``njit`` imported from here (a test holds
the package to that), so the fixes are in place before anything compiles.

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
"""

from __future__ import annotations

import gc

from numba import njit
from numba.core import event, targetconfig

__all__ = ["COMPILE_GC_THRESHOLDS", "install", "installed", "njit"]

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
