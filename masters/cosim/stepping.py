"""The inner stepping loop, behind one small interface: the compiled kernel, or Python.

`Execution.simulate` is the one stepping loop of a run: observers at their ticks, pacing,
Ctrl-C, and what to raise. Between two points where Python must act it hands the stepping to an
*inner loop*, one of

* `kernel.Kernel`: ``kernel.c`` (numbers only, no algebraic loops; bit-identical to Python);
* :class:`PythonSteps`: `Execution.advance` step after step (the fallback, and the loop for
  String/Binary transfers and algebraic loops).

Each has the methods of :class:`InnerLoop`; ``run`` returns one of the codes below (kernel.c's).
"""

from __future__ import annotations

import signal
import threading
from typing import Protocol

#: What ``InnerLoop.run`` stopped for (the values are kernel.c's ESCMRAC_* codes).
DONE, FAILED, REALTIME, INTERRUPTED, FULL, GUARD = range(6)
SAFE_CHUNK = 1000  # steps per call when the inner loop cannot own SIGINT (Python handlers run between)


class InnerLoop(Protocol):
    def record_into(self, recorder) -> None:
        """Write ``recorder``'s rows at its ticks (``recorder.every``) after each step."""

    def guard_with(self, guards) -> None:
        """Test the guards' ``kernel_bounds()`` after every step; GUARD when one is crossed."""

    def paces(self, timer) -> bool:
        """Whether `pace_with` can take ``timer`` (else `Execution.simulate` paces step by step)."""

    def pace_with(self, timer) -> None:
        """Wait for each step's real-time deadline itself."""

    def run(self, k: int, k_end: int, catch_sigint: bool) -> tuple[int, int]:
        """Step ticks k .. k_end - 1 at most: (code, tick reached)."""

    def drain(self) -> None:
        """Hand what was recorded and measured in the inner loop's own buffers to Python."""

    def raise_failure(self) -> None:
        """Raise the `SimulationError` of the FAILED code."""


class PythonSteps:
    """The inner loop in Python: `Execution.advance`, then the recorder and the guards observe
    (a guard raises the run's `SimulationError` itself); a noted Ctrl-C stops at the step's end."""

    def __init__(self, ex, intr=None):
        self.ex, self.intr = ex, intr
        self._after: list = []  # (observer, every): the recorder first, then the guards

    def record_into(self, recorder) -> None:
        self._after.insert(0, (recorder, max(1, int(recorder.every))))

    def guard_with(self, guards) -> None:
        self._after += [(ob, 1) for ob in guards]

    def paces(self, timer) -> bool:
        return False

    def pace_with(self, timer) -> None:  # pragma: no cover - paces() is False
        raise TypeError("the Python inner loop does not pace; Execution.simulate does")

    def run(self, k: int, k_end: int, catch_sigint: bool) -> tuple[int, int]:
        ex, after, intr = self.ex, self._after, self.intr
        advance, t0, h = ex.advance, ex.start_time, ex.step_size
        while k < k_end:
            advance(k, t0 + k * h)
            k += 1
            t = t0 + k * h
            for ob, every in after:
                if not k % every:
                    ob.observe(k, t)
            if intr is not None and intr.pending:
                return INTERRUPTED, k
        return DONE, k

    def drain(self) -> None:
        pass

    def raise_failure(self) -> None:  # pragma: no cover - a failing step raises in run()
        raise AssertionError("the Python inner loop raises failures where they happen")


def owns_sigint(intr=None) -> bool:
    """The kernel may catch SIGINT itself: main thread, and the run's `DeferredInterrupt` (or
    Python's default handler) handles it."""
    return threading.current_thread() is threading.main_thread() and (
        (intr is not None and intr.owned) or signal.getsignal(signal.SIGINT) is signal.default_int_handler
    )


__all__ = [
    "DONE",
    "FAILED",
    "FULL",
    "GUARD",
    "INTERRUPTED",
    "REALTIME",
    "SAFE_CHUNK",
    "InnerLoop",
    "PythonSteps",
    "owns_sigint",
]
