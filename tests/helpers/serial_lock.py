"""Tests that must run alone while pytest-xdist runs the others in parallel.

A test with a wall-clock bound or a real-time link (marked ``realtime`` or ``serial``) measures
the machine: a neighbour test stepping FMUs on the other core would fail it for nothing. Under
xdist every test takes a readers-writer lock shared by the run's workers (``flock`` on files
named after the run's uid): an ordinary test holds it shared, a serial one exclusive, so a
serial test starts when the running ones have ended and nothing starts beside it. A turnstile
(taken briefly by every test, held by a waiting serial one) keeps a stream of ordinary tests
from starving it. Without xdist (one process) the lock is not taken.
"""

from __future__ import annotations

import contextlib
import fcntl
import tempfile
from pathlib import Path


def _lock_files(run_id: str | None) -> tuple[Path, Path] | None:
    if not run_id:
        return None
    base = Path(tempfile.gettempdir()) / f"escmrac-pytest-{run_id}"
    return base.with_suffix(".turnstile"), base.with_suffix(".lock")


@contextlib.contextmanager
def hold(serial: bool, run_id: str | None):
    """Hold the lock of xdist run ``run_id`` (None: not an xdist worker, no lock) for one test:
    exclusive if ``serial``, shared otherwise. The id comes from the worker's own config, not
    from the environment: an inner pytest that a test starts inherits the worker's environment,
    and would wait for its parent's lock."""
    files = _lock_files(run_id)
    if files is None:
        yield
        return
    with open(files[0], "a+") as turnstile, open(files[1], "a+") as lock:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if serial else fcntl.LOCK_SH)
        finally:
            if not serial:
                fcntl.flock(turnstile, fcntl.LOCK_UN)
        try:
            if serial:
                fcntl.flock(turnstile, fcntl.LOCK_UN)
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
