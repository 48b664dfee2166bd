"""Atomic file writes: the one helper every writer of the project uses (the FMU build, the native
binaries' cache, the .ssp writer and swap, result files and plots, the sweep table, the stepping
kernel's compiled library).

A file is written into a temporary file beside it, flushed to disk, given the mode of an ordinary
new file (0666 less the umask: 0644 usually; `tempfile.mkstemp` makes 0600) and renamed over the
target in one step, so a reader sees the old file or the whole new one, never a part. If writing
raises, the target is untouched and the temporary file removed. The temporary file's name is
``.<name>.<pid>.<random><suffix>``: a later writer can tell a dead writer's leftovers by the pid
(`escmrac.masters.results.files`).

It lives in `escmrac.fmus`, the lowest layer that writes files, so that every layer above may import it.
"""

from __future__ import annotations

import os
import tempfile
import threading
from pathlib import Path
from typing import Callable

_umask_lock = threading.Lock()


def ordinary_mode() -> int:
    """The mode of an ordinary new file: 0666 less the umask."""
    try:  # Linux shows the umask without changing it (os.umask can only set it)
        with open("/proc/self/status", encoding="ascii") as f:
            mask = next(int(line.split()[1], 8) for line in f if line.startswith("Umask:"))
    except (OSError, StopIteration, ValueError, IndexError):
        with _umask_lock:
            mask = os.umask(0o022)
            os.umask(mask)
    return 0o666 & ~mask


def temporary(dest: str | os.PathLike, write: Callable[[Path], object], suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` on a new temporary file beside ``dest`` (its folder created) and
    return that file, on disk and with the ordinary mode; the caller renames it (`os.replace`).
    ``suffix`` ends the temporary name (matplotlib picks the format from it; the .ssp reader
    knows an archive by it)."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{dest.name}.{os.getpid()}.", suffix=suffix, dir=dest.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, ordinary_mode())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def write_atomic(dest: str | os.PathLike, write: Callable[[Path], object], suffix: str = ".tmp") -> None:
    """Call ``write(tmp_path)``, then move the result over ``dest`` in one step (see the module doc)."""
    tmp = temporary(dest, write, suffix)
    try:
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    write_atomic(path, lambda tmp: tmp.write_bytes(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically: a reader sees the old file or
    the whole new one."""
    atomic_write_bytes(path, text.encode("utf-8"))
