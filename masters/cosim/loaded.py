"""A system loaded once and run many times (batch runs: sweeps, benchmarks).

`run_ssp` pays for everything on every run: the archive extracted, the SSD read and checked,
each modelDescription parsed, the FMU libraries loaded and the instances created. A
:class:`LoadedSystem` does that once::

    with LoadedSystem("engraving_native.ssp", "paper-simulation", record=[...]) as system:
        for values in runs:
            result = system.run(start_values=values, stop_time=20.0)   # a RunResult, as run_ssp's

Per run it resets every instance (fmi2Reset/fmi3Reset, `Execution.rearm`), applies the
system's parameter bindings and the run's start values, initializes, and steps through the same
code as `run_system` (`execution.run_execution`: the compiled kernel or the Python loop). The
result is bit-identical to a fresh ``run_ssp`` of the same run (tests/masters/cosim/
test_loaded_system.py, on every shipped system that runs without a device).

An instance is reused only when its reset is shown to work: after fmi2Reset every number it
exposes must equal what it exposed right after it was first instantiated. An instance whose
reset fails, or differs, or whose values cannot be read, is freed and instantiated again from its
already loaded library (``recreated`` lists each case with the reason). The master keeps no state
of a run in the execution beyond what `rearm` clears (values from zeros, tick 0, the log).
"""

from __future__ import annotations

import contextlib
import os
import time as _time
from typing import Any, Mapping, Sequence

from . import algorithm as alg
from .execution import Execution, RunResult, run_execution
from .interrupts import DeferredInterrupt
from .slave import claim_logger_proxy
from . import kernel as _kernel


class LoadedSystem:
    """An SSP system opened, checked and instantiated once; `run` runs it again and again."""

    def __init__(
        self,
        path,
        parameter_set: str | None = None,
        *,
        record: Sequence[str] | None = None,
        algorithm: str = alg.GAUSS_SEIDEL,
        step_size: float | None = None,
        loop: str | None = None,
        check: bool = True,
    ):
        """``check=False`` skips the master's check of the system (`check_system`): only for an
        archive whose very bytes passed it already (a sweep's workers: `SweepSpec.ssp_checked`)."""
        from ..structure import reader as ssp  # start-up time (lxml)

        self.path = os.path.abspath(os.fspath(path))
        self.parameter_set = parameter_set
        self.lib = _kernel.choose(loop)
        self.runs = 0
        #: (run number, component, why) of every instance re-created instead of reset
        self.recreated: list[tuple[int, str, str]] = []
        self._stack = contextlib.ExitStack()
        try:
            # held open: a parameter may name a data file inside the extracted archive
            system = self._stack.enter_context(ssp.open_system(path, parameter_set))
            problems = ssp.check_system(system) if check else []
            if problems:
                raise ValueError(f"{path}: " + "; ".join(problems))
            self.system = system
            self.execution = Execution(system, algorithm=algorithm, step_size=step_size, record=record)
            self._stack.callback(self.execution.close)
            self.execution.reusable = True
        except BaseException:
            self._stack.close()
            raise

    @property
    def recorded(self) -> list[str]:
        return list(self.execution.recorded)

    #: the `run` arguments that are the run's settings (`Execution.rearm`); the others go to
    #: `execution.run_execution` (output_interval, observers, timer, divergence_bounds, guard)
    SETTINGS = ("stop_time", "step_size", "start_time", "algorithm")

    def run(self, *, start_values: Mapping[str, Any] | None = None, metadata=None, **kw) -> RunResult:
        """One run, with `run_system`'s arguments (but ``system``, ``record`` and ``loop``, which
        are the loaded system's); raises what `run_system` raises."""
        wall0 = _time.perf_counter()
        ex = self.execution
        if ex.state == "closed":
            raise RuntimeError("this loaded system is closed")
        settings = {k: kw.pop(k) for k in self.SETTINGS if k in kw}
        # the first run too (its instances do not exist yet): times, algorithm, start values
        recreated = ex.rearm(start_values=start_values, **settings)
        claim_logger_proxy()  # FMI 2.0 messages to their sinks, whatever ran in this process since
        self.runs += 1
        self.recreated += [(self.runs, name, why) for name, why in recreated.items()]
        extra = {
            "ssp": self.path,
            "parameter_set": self.parameter_set,
            **(metadata or {}),
            "loaded_run": self.runs,
            "recreated": recreated,
        }
        with DeferredInterrupt() as intr:
            return run_execution(ex, self.lib, intr, wall0=wall0, metadata=extra, keep=True, **kw)

    def close(self) -> None:
        """Terminate and free the instances, remove the extracted archive. Idempotent."""
        self._stack.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


__all__ = ["LoadedSystem"]
