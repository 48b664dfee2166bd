"""Tests that must not run beside some others while pytest-xdist runs the rest in parallel.

Three kinds (tests/conftest.py reads them off the markers):
- ``realtime`` (a wall-clock bound) runs alone: a neighbour test stepping FMUs on the other core
  would fail it for nothing.
- ``serial`` (real UDP links with timeouts, the default HIL port, wine's prefix, Ctrl-C at moments
  of wall time) runs one at a time among themselves, beside the ordinary tests: none of them
  measures the machine, and all pass with two CPU-bound processes beside them (measured on this
  2-core machine, docs/testing.md), but two of them share ports and a wine prefix.
- an ordinary test runs beside anything but a ``realtime`` one.

Under xdist every test takes a readers-writer lock shared by the run's workers (``flock`` on files
named after the run's uid): ``realtime`` exclusive, the others shared. A ``serial`` test also
holds a second, exclusive lock of its own. A turnstile (taken briefly by every test, held by a
waiting ``realtime`` one) keeps a stream of other tests from starving it. Without xdist (one
process) no lock is taken.
"""

from __future__ import annotations

import contextlib
import fcntl
import tempfile
from pathlib import Path

KINDS = ("ordinary", "serial", "realtime")


def _lock_files(run_id: str | None) -> tuple[Path, Path, Path] | None:
    if not run_id:
        return None
    base = Path(tempfile.gettempdir()) / f"escmrac-pytest-{run_id}"
    return base.with_suffix(".turnstile"), base.with_suffix(".lock"), base.with_suffix(".serial")


@contextlib.contextmanager
def hold(kind: str, run_id: str | None):
    """Hold the locks of xdist run ``run_id`` (None: not an xdist worker, no lock) for one test of
    ``kind`` (one of KINDS). The id comes from the worker's own config, not from the environment:
    an inner pytest that a test starts inherits the worker's environment, and would wait for its
    parent's lock."""
    if kind not in KINDS:
        raise ValueError(f"kind {kind!r} not in {KINDS}")
    files = _lock_files(run_id)
    if files is None:
        yield
        return
    alone = kind == "realtime"
    with open(files[0], "a+") as turnstile, open(files[1], "a+") as lock, open(files[2], "a+") as serial:
        if kind == "serial":  # first: waiting for another serial test holds nothing a realtime one needs
            fcntl.flock(serial, fcntl.LOCK_EX)
        try:
            fcntl.flock(turnstile, fcntl.LOCK_EX)
            try:
                fcntl.flock(lock, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
            finally:
                fcntl.flock(turnstile, fcntl.LOCK_UN)
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
        finally:
            fcntl.flock(serial, fcntl.LOCK_UN)
