"""File helpers shared by every reader and writer in hrcr.

Writes are atomic (write, then rename); reads and writes turn the operating system's
errors (missing file, a folder, no permission, a full disk) into ValueError messages
that name the file, so the CLI can print them as one ``hrcr: error:`` line.
"""

from __future__ import annotations

import errno
import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any

__all__ = ["check_output_dir", "os_error_text", "read_toml", "write_atomic"]


def os_error_text(exc: OSError) -> str:
    """``'reason'`` of an OSError in words (``No space left on device``), no errno number."""
    if exc.errno == errno.ENOSPC:
        return "no space left on device (free some space or write elsewhere with --out)"
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"{exc.strerror or 'permission denied'} (choose a writable folder with --out)"
    return exc.strerror or str(exc)


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder.

    Raises ValueError naming the path when it cannot be written (a parent is a file,
    the folder is read-only, the disk is full).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ValueError(f"cannot write {path}: {path.parent} exists and is not a folder") \
            from None
    except OSError as exc:
        raise ValueError(f"cannot create the folder {path.parent}: {os_error_text(exc)}") \
            from None
    if path.is_dir():
        raise ValueError(f"cannot write {path}: it is a folder")
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise ValueError(f"cannot write {path}: {os_error_text(exc)}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise ValueError(f"cannot write {path}: {os_error_text(exc)}") from None
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def check_output_dir(path: str | os.PathLike[str], option: str = "--out", *,
                     create: bool = False) -> Path:
    """Check that ``path`` can be an output folder (it is one, or does not exist yet);
    with ``create``, make it and write a temporary file there, so that a run does not
    start for results it could not save.

    Raises ValueError naming the option and the path when it is an existing file, or when
    it (or its first existing parent) is not writable.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{option} {p} is an existing file: allowed is a folder (new or "
                         "existing)")
    parent = p
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"{option} {p}: {parent} is a file, not a folder")
    if parent.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {p}: the folder {parent} is not writable (choose a "
                         f"writable folder with {option})")
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=p):
                pass  # a file can be written there (root ignores permission bits)
        except OSError as exc:
            raise ValueError(f"{option} {p}: cannot write there: {os_error_text(exc)}") \
                from None
    return p


def read_toml(path: str | os.PathLike[str], what: str = "file") -> dict[str, Any]:
    """Parse a TOML file; ValueError naming ``what`` and the path on any failure."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{what} {p} does not exist")
    if p.is_dir():
        raise ValueError(f"{what} {p} is a folder: allowed is a TOML file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ValueError(f"{what} {p} cannot be read: {os_error_text(exc)}") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ValueError(f"{what} {p} is not valid TOML: it is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{what} {p} is not valid TOML: {exc}") from None
