"""Ctrl-C during a run: noted at once, acted on at a step boundary.

Python FMUs run Python code inside their FMI calls, so Python's default SIGINT handler would raise
KeyboardInterrupt *inside an FMU* (pythonfmu turns it into fmi2Error: the run would be reported
as an FMU failure, mid-step). While a run holds :class:`DeferredInterrupt`, SIGINT only sets
``pending``; the master calls ``check()`` where stopping is clean (after loading, after
initialization, between macro steps) and that raises KeyboardInterrupt there, so the run ends
"interrupted" with the samples so far. While the compiled kernel runs, its own C handler does the
same (``kernel.c``). A second Ctrl-C before the run could stop raises at once (an FMU that hangs
in Python). Only the main thread's default handler is replaced, and it is restored on exit.
"""

from __future__ import annotations

import signal
import threading


class DeferredInterrupt:
    """``with DeferredInterrupt() as intr:`` SIGINT sets ``intr.pending``; ``intr.check()`` raises
    KeyboardInterrupt if it is set. Nested uses share the outermost one's flag."""

    _active: "DeferredInterrupt | None" = None

    def __init__(self):
        self._pending = False
        self._old = None
        self._outer: DeferredInterrupt | None = None

    @property
    def pending(self) -> bool:
        return self._outer.pending if self._outer is not None else self._pending

    @property
    def owned(self) -> bool:
        """True while a DeferredInterrupt (not some other code) handles SIGINT."""
        return self._outer.owned if self._outer is not None else self._old is not None

    def __enter__(self) -> "DeferredInterrupt":
        active = DeferredInterrupt._active
        if active is not None and signal.getsignal(signal.SIGINT) == active._note:
            self._outer = active
        elif (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._old = signal.signal(signal.SIGINT, self._note)
            DeferredInterrupt._active = self
        return self

    def _note(self, signum, frame) -> None:
        if self._pending:  # a second Ctrl-C before the run could stop: raise at once (a hung FMU)
            raise KeyboardInterrupt
        self._pending = True

    def check(self) -> None:
        if self._outer is not None:
            return self._outer.check()
        if self._pending:
            self._pending = False
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None
            DeferredInterrupt._active = None


__all__ = ["DeferredInterrupt"]
