"""Borrowed views of arrays for hot compiled loops: no reference counting inside.

numba counts references to every array it handles: each time an array — or a tuple of
arrays, such as a work space or a robot's :class:`~hrcr.dynamics.model.ModelArrays` — is
bound to a variable or passed to a compiled function that is not inlined, it increments
and later decrements the array's counter, with atomic instructions. A closed-loop stage
touches a few hundred arrays that way; measured with ``perf`` on the 10-s PID step, those
atomic operations took about half of the run.

:func:`borrowed` returns the same arrays (the same data, shape and strides) with no owner
attached (numba's ``meminfo`` set to null, like the views of ``numba.carray``), so the
counting becomes a null check. The caller must keep the owning arrays alive for as long
as the borrowed ones are used: in hrcr a compiled entry point borrows what it received or
allocated, calls the loop, and uses its owners again after the loop returns (numba frees
a variable after its last use). Borrowed arrays never leave compiled code.

:func:`unowned` goes one step further for the hottest kernels (the model evaluation, the
closed loop's stages): it compiles a function with numba's reference counting switched off
altogether (numba's ``_nrt=False``). Even with borrowed arrays a counted function checks the
owner of every array in every tuple it binds or passes — a closed-loop stage passes several
hundred, which cost a third of a model evaluation. Such a function must allocate nothing
and must not return an array; it may take any arrays, owned or borrowed, for the duration
of the call. The functions it calls inherit the setting (numba's flag inheritance) when
they are first compiled there: one that allocates must say ``_nrt=True`` (numba refuses to
compile it otherwise — but only when it is compiled there; a counted version compiled
earlier is reused), and none may return an array it was given (numba allows that without
counting, and a counted caller would later release a reference it never got).
"""

from __future__ import annotations

import functools

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from ._jit import compiled_only, njit

__all__ = ["borrowed", "keep_alive", "matrix_view", "unowned"]


def _strip(context, builder, ty, val):
    if isinstance(ty, types.Array):
        ary = cgutils.create_struct_proxy(ty)(context, builder, value=val)
        ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
        ary.parent = cgutils.get_null_value(ary.parent.type)
        return ary._getvalue()
    if isinstance(ty, types.BaseTuple):
        out = val
        for i, t in enumerate(ty.types):
            item = builder.extract_value(val, i)
            out = builder.insert_value(out, _strip(context, builder, t, item), i)
        return out
    return val


@intrinsic
def borrowed(typingctx, x):
    """``x`` — an array, or a (named, nested) tuple holding arrays and scalars — with
    every array's owner detached (see the module docstring). Same type as ``x``."""

    def codegen(context, builder, signature, args):
        return _strip(context, builder, signature.args[0], args[0])

    return x(x), codegen


def unowned(fn=None, *, from_python: bool = True):
    """``@numba.njit(cache=True, nogil=True)`` without reference counting (see the module
    docstring): for kernels that allocate nothing and return no array. With
    ``from_python=False`` (``@unowned(from_python=False)``) it is compiled without a Python
    entry point, for the closed loop's stages that only compiled code calls
    (:func:`hrcr._jit.compiled_only`)."""
    if fn is None:
        return functools.partial(unowned, from_python=from_python)
    if from_python:
        return njit(cache=True, nogil=True, _nrt=False)(fn)
    return compiled_only(cache=True, nogil=True, _nrt=False)(fn)


@njit(cache=True)
def keep_alive(*owners):
    """A use of ``owners``: called after the last use of arrays borrowed from them, it keeps
    numba from freeing them earlier (it frees a variable after its last use)."""
    return len(owners)


@intrinsic
def matrix_view(typingctx, buf, start, rows, cols):
    """The (rows, cols) C-ordered view of ``buf[start:start + rows·cols]`` (``buf`` a
    contiguous 1-D float64 array; same owner, no copy, no bounds check). What
    ``buf[a:b].reshape((rows, cols))`` gives, without the call numba's reshape makes to
    check strides — which costs more than the evaluation that uses the view."""
    if not (isinstance(buf, types.Array) and buf.ndim == 1 and buf.layout == "C"
            and buf.dtype == types.float64):
        return None
    out_t = types.Array(types.float64, 2, "C")

    def codegen(context, builder, signature, args):
        from numba.np.arrayobj import make_array, populate_array

        b_ary, start_v, rows_v, cols_v = args
        src = make_array(signature.args[0])(context, builder, value=b_ary)
        intp = context.get_value_type(types.intp)
        start_v = context.cast(builder, start_v, signature.args[1], types.intp)
        rows_v = context.cast(builder, rows_v, signature.args[2], types.intp)
        cols_v = context.cast(builder, cols_v, signature.args[3], types.intp)
        data = builder.gep(src.data, [start_v])
        dst = make_array(out_t)(context, builder)
        item = intp(8)
        populate_array(dst, data=data, shape=[rows_v, cols_v],
                       strides=[builder.mul(cols_v, item), item], itemsize=item,
                       meminfo=src.meminfo, parent=None)
        out = dst._getvalue()
        if context.enable_nrt:
            context.nrt.incref(builder, out_t, out)
        return out

    return out_t(buf, start, rows, cols), codegen
