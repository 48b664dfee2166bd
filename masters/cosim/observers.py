"""Observers: things that watch an execution without changing it (libcosim's "observer").

An observer has ``every`` (call it every that many macro steps, set in ``start``) and three hooks
the stepping loop of `escmrac.masters.cosim.execution.run_system` calls:

* ``start(execution, n_steps)`` after Initialization Mode, before the first step;
* ``observe(k, t)`` at tick k (t = t_k) when k is a multiple of ``every``, k = 0 included;
* ``stop(execution, status)`` once at the end, status "completed", "failed" or "interrupted".

Provided here: :class:`Recorder` (the samples a run returns), :class:`Progress` (a one-line
display for long runs) and :func:`run_metadata` (what a result is). The result files are
`escmrac.masters.results.files`.

Recorded values at t_k, k ≥ 1, are the FMUs' outputs after the macro step ending at t_k (left
limits: a sampled-data output shows the value it held over [t_{k-1}, t_k)); at t_0 they are the
values after Initialization Mode.
"""

from __future__ import annotations

from importlib import metadata as im
import functools
import math
import os
import platform
import sys
import time as _time
from typing import Sequence

import numpy as np


class Observer:
    """Base class: override what you need."""

    every: int = 1

    def start(self, execution, n_steps: int) -> None:
        pass

    def observe(self, k: int, t: float) -> None:
        pass

    def stop(self, execution, status: str) -> None:
        pass


def interval_to_steps(interval: float | None, step_size: float) -> int:
    """Output interval [s] -> whole number of macro steps (≥ 1)."""
    if interval is None:
        return 1
    n = interval / step_size
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise ValueError(
            f"output interval {interval} s is not a positive multiple of the step size {step_size} s"
        )
    return k


def _memory_bytes() -> int:
    """Physical memory of this machine [bytes], 0 if unknown."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 0


class Recorder(Observer):
    """Keeps chosen variables in memory at the output interval (preallocated, a contiguous row of
    samples per number, so that `arrays` copies nothing; String and Binary columns, which only the
    Python loop has, as lists of text: `Execution.text_value`)."""

    def __init__(self, variables: Sequence[str], interval: float | None = None):
        self.variables = list(variables)
        self.interval = interval
        self._t: np.ndarray = np.zeros(0)
        self._columns: np.ndarray = np.zeros((len(self.variables), 0))
        self._n = 0

    def check_size(self, n_steps: int, step_size: float) -> None:
        """Refuse a recording that cannot fit in memory, before anything runs (ValueError)."""
        if self.interval is not None and not (math.isfinite(self.interval) and self.interval > 0):
            raise ValueError(f"output interval must be positive and finite, got {self.interval}")
        rows = n_steps // interval_to_steps(self.interval, step_size) + 1
        need = rows * (len(self.variables) + 1) * 8
        have = _memory_bytes()
        if have and need > have // 2:
            raise ValueError(
                f"recording {rows} samples of {len(self.variables)} variables needs {need / 2**30:.3g} GiB, "
                f"more than half of this machine's memory ({have / 2**30:.3g} GiB): record fewer "
                f"variables (--record) or less often (--output-interval), or run a shorter time"
            )

    def start(self, execution, n_steps: int) -> None:
        self.every = interval_to_steps(self.interval, execution.step_size)
        rows = n_steps // self.every + 1
        text_index = getattr(execution, "text_index", {})
        self._numbers = [v for v in self.variables if v not in text_index]
        self._texts = {v: [] for v in self.variables if v in text_index}
        self._text_at = [(v, text_index[v]) for v in self._texts]
        self._ex = execution
        self._idx = execution.indices(self._numbers)
        self._vals = execution.values
        self._t0, self._h = execution.start_time, execution.step_size
        self._k = np.zeros(rows, dtype=np.int64)
        self._columns = np.zeros((len(self._numbers), rows))
        self._n = 0

    def observe(self, k: int, t: float) -> None:
        self._columns[:, self._n] = self._vals[self._idx]
        if self._text_at:
            text, ex = self._ex.text, self._ex
            for name, i in self._text_at:
                self._texts[name].append(ex.text_value(name, text[i]))
        self._k[self._n] = k
        self._n += 1

    def kernel_buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(index map into the value array, samples [variable, sample], ticks): the compiled kernel
        writes samples ``n_rows, n_rows + 1, ...`` there itself and then sets `n_rows`
        (masters/cosim/kernel.py)."""
        return self._idx, self._columns, self._k

    @property
    def n_rows(self) -> int:
        """Samples recorded so far."""
        return self._n

    @n_rows.setter
    def n_rows(self, n: int) -> None:
        self._n = n

    def time(self) -> np.ndarray:
        if not self._n:
            return np.zeros(0)
        return self._t0 + self._k[: self._n] * self._h  # from integer ticks

    def arrays(self) -> dict[str, np.ndarray]:
        # views of the buffer, no copy (it counts in batch runs of a loaded system); `start` makes
        # a new buffer for the next run, so a result keeps its arrays
        data = self._columns[:, : self._n]
        numbers = {name: data[i] for i, name in enumerate(getattr(self, "_numbers", self.variables))}
        texts = {name: np.array(v[: self._n], dtype=str) for name, v in getattr(self, "_texts", {}).items()}
        return {name: numbers[name] if name in numbers else texts[name] for name in self.variables}


class Progress(Observer):
    """One line on stderr, rewritten at most every ``period`` s of wall time."""

    def __init__(self, stream=None, period: float = 0.5):
        self.stream = stream or sys.stderr
        self.period = period

    def start(self, execution, n_steps: int) -> None:
        self.n = max(n_steps, 1)
        self.every = max(1, n_steps // 400)
        self.t_stop = execution.time_at(n_steps)
        self.t0 = execution.start_time
        self.wall0 = self._last = _time.perf_counter()

    def observe(self, k: int, t: float) -> None:
        now = _time.perf_counter()
        if now - self._last < self.period and k < self.n:
            return
        self._last = now
        wall = now - self.wall0
        rate = (t - self.t0) / wall if wall > 0 else math.inf
        self.stream.write(
            f"\r  t = {t:9.3f} / {self.t_stop:.3f} s  {100 * k / self.n:5.1f} %  {rate:7.2f}x real time "
        )
        self.stream.flush()

    def stop(self, execution, status: str) -> None:
        if hasattr(self, "wall0"):
            self.stream.write(f"\r  {status} in {_time.perf_counter() - self.wall0:.2f} s{' ' * 40}\n")
            self.stream.flush()


# --- run metadata ------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _versions() -> tuple:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("escmrac", "fmpy", "numpy", "pythonfmu"):
        try:
            out[dist] = im.version(dist)
        except im.PackageNotFoundError:
            pass
    return tuple(out.items())


def versions() -> dict[str, str]:
    """Python, platform and package versions (looked up once per process: ≈ 10 ms a lookup)."""
    return dict(_versions())


def run_metadata(
    execution, *, status: str, wall_time: float, error: str | None = None, extra: dict | None = None
) -> dict:
    """Everything needed to know what a result is: inputs, settings, versions, timing, outcome."""
    ex = execution
    meta = {
        "status": status,
        "error": error,
        "system": getattr(ex.system, "name", None),
        "algorithm": ex.algorithm,
        "step_order": list(ex.schedule.order),
        "start_time": ex.start_time,
        "stop_time": ex.stop_time,
        "step_size": ex.step_size,
        "steps_completed": ex.k,
        "time_reached": ex.time_at(ex.k),
        "start_values": {
            f"{c}.{v}": _jsonable(x) for c, vals in ex.start_values.items() for v, x in vals.items()
        },
        "components": {
            name: {
                "fmu": os.path.basename(s.fmu_path),
                "step_multiple": s.step_multiple,
                "guid": s.model_description.guid,
                "generation_tool": s.model_description.generationTool,
            }
            for name, s in ex.slaves.items()
        },
        "wall_time_s": wall_time,
        "versions": versions(),
        "created": _time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    if extra:
        meta.update({k: _jsonable(v) for k, v in extra.items()})
    return meta


def _jsonable(v):
    if isinstance(v, (np.generic,)):
        return v.item()
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_jsonable(x) for x in v]
    return str(v)


__all__ = ["Observer", "Recorder", "Progress", "run_metadata", "interval_to_steps", "versions"]
