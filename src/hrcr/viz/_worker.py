"""A figure-drawing process for :class:`hrcr.viz.pool.FigurePool` (``python -m``).

Reads jobs ``(builder, args, path)`` from stdin and answers ``("ok", path)`` or
``("error", exception)`` on its stdout; each message is a pickle with an 8-byte length
before it. Its own output (warnings, prints) goes to stderr. It exits when stdin closes.
Started as a fresh interpreter, it re-runs no caller's ``__main__`` and shares no threads
with the caller's compiled kernels.
"""

from __future__ import annotations

import os
import pickle
import struct
import sys


def read_message(fh):
    head = fh.read(8)
    if len(head) < 8:
        return None
    (n,) = struct.unpack("<Q", head)
    return pickle.loads(fh.read(n))


def write_message(fh, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(struct.pack("<Q", len(data)) + data)
    fh.flush()


def main() -> None:
    proto = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr, not into the protocol
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    warnings.filterwarnings("ignore", module="matplotlib")
    from hrcr.viz.figures import draw_figure

    write_message(proto, ("ready", None))
    while True:
        job = read_message(sys.stdin.buffer)
        if job is None:
            # done: every figure is written and answered; skip the interpreter's teardown
            # (0.1 s, which the caller would wait for)
            proto.close()
            sys.stdout.flush()  # a builder's prints (stdout is stderr here)
            sys.stderr.flush()
            os._exit(0)
        try:
            answer = ("ok", draw_figure(*job))
        except Exception as exc:  # sent back to the caller, which re-raises it
            try:
                pickle.dumps(exc)
                answer = ("error", exc)
            except Exception:
                answer = ("error", RuntimeError(f"{type(exc).__name__}: {exc}"))
        write_message(proto, answer)


if __name__ == "__main__":
    main()
