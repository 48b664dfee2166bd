"""The master's errors, in one place: each is a `ValueError` (bad input) or a `RuntimeError`
(a run that stopped), so the command line reports every one as a single line.

Imports nothing of the project: every layer of `escmrac.masters` may import it.
"""

from __future__ import annotations

from typing import Sequence


class SspError(ValueError):
    """A malformed, unsafe or inconsistent SSP input; the message is one line naming file, element,
    problem."""


class AlgebraicLoopError(ValueError):
    """A cycle of direct-feedthrough connections: no Gauss-Seidel step order exists (refused), or
    the loop cannot be solved by iteration (``why``)."""

    def __init__(self, cycle: Sequence[tuple[str, str, str, str]], why: str = ""):
        self.cycle = tuple(cycle)
        path = ", ".join(f"{a}.{y} -> {b}.{u}" for a, y, b, u in self.cycle)
        text = f"algebraic loop (every output on it has direct feedthrough): {path}"
        super().__init__(f"{text}: {why}" if why else text)


class SwapError(ValueError):
    """The swap is refused; ``problems`` lists every mismatch (one line each)."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


class SimulationError(RuntimeError):
    """The run stopped. ``result`` holds what was recorded up to the failure (marked failed)."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class RealTimeError(SimulationError):
    """The run fell behind wall-clock time for too many consecutive steps.

    A `SimulationError`, so `run_system` attaches the samples recorded so far and `escmrac run`
    reports it as one line like any failed run.
    """
