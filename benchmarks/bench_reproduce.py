"""A warm ``hrcr reproduce`` (issue 11: ≤ 6 s), beside a baseline run here too.

Run: ``python benchmarks/bench_reproduce.py`` (about a minute; ``--repeat`` sets the runs
per variant, default 3). Each run is the command as a user types it, in a subprocess
(``python -m hrcr.cli``, so the interpreter's start and the imports count), into a fresh
folder; the first run of all only fills numba's cache and is not timed. Prints the median
wall time of

1. ``hrcr reproduce`` (target ≤ 6 s) and its printed split (the last run's line);
2. the baseline ``hrcr reproduce --no-figures`` (the same study without drawing), and the
   ratio of the two: what the 19 figures add to the wall time.

Nothing is asserted; PASS/FAIL is printed.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def run(out: Path, *extra: str) -> tuple[float, str]:
    """Wall time (s) of one ``hrcr reproduce`` and its ``time:`` line."""
    cmd = [sys.executable, "-c",
           f"import sys; sys.path.insert(0, {str(SRC)!r}); from hrcr.cli import run; "
           "sys.argv = ['hrcr'] + sys.argv[1:]; run()",
           "reproduce", "--out", str(out), *extra]
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t
    line = next((ln for ln in done.stdout.splitlines() if ln.startswith("time:")), "")
    return wall, line


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per variant")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(tmp / "warm-up")  # fills the compiled-code cache if it is cold
        full, base, line = [], [], ""
        for k in range(args.repeat):  # interleaved: the machine's drift hits both alike
            w, line = run(tmp / f"full{k}")
            full.append(w)
            base.append(run(tmp / f"base{k}", "--no-figures")[0])
    f, b = statistics.median(full), statistics.median(base)
    print(f"1. warm hrcr reproduce: median {f:.2f} s of {args.repeat} "
          f"({', '.join(f'{x:.2f}' for x in full)}); target 6 s: "
          f"{'PASS' if f <= 6.0 else 'FAIL'}\n   {line}")
    print(f"2. baseline hrcr reproduce --no-figures: median {b:.2f} s; with figures / "
          f"without: {f / b:.2f}")


if __name__ == "__main__":
    main()
