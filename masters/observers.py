"""Observers: things that watch an execution without changing it (libcosim's "observer").

An observer has ``every`` (call it every that many macro steps, set in ``start``) and three hooks
the stepping loop of `escmrac.masters.execution.run_system` calls:

* ``start(execution, n_steps)`` after Initialization Mode, before the first step;
* ``observe(k, t)`` at tick k (t = t_k) when k is a multiple of ``every``, k = 0 included;
* ``stop(execution, status)`` once at the end, status "completed", "failed" or "interrupted".

Provided here: :class:`Recorder` (the samples a run returns), :class:`Progress` (a one-line
display for long runs), plus the result files: :func:`write_results` writes
``<stem>.csv`` (header ``time,<component>.<variable>,...``), ``<stem>.npz`` and ``<stem>.json``
(run metadata: SSP, parameter set, versions, wall time) atomically (temporary file + rename). A
failed or interrupted run is written as ``<stem>.partial.*`` with status and error in its
metadata, so nothing incomplete is presented as a complete result.

Recorded values at t_k, k ≥ 1, are the FMUs' outputs after the macro step ending at t_k (left
limits: a sampled-data output shows the value it held over [t_{k-1}, t_k)); at t_0 they are the
values after Initialization Mode.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import sys
import tempfile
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
        raise ValueError(f"output interval {interval} s is not a positive multiple of the step size {step_size} s")
    return k


class Recorder(Observer):
    """Keeps chosen variables in memory at the output interval (preallocated, one row per sample)."""

    def __init__(self, variables: Sequence[str], interval: float | None = None):
        self.variables = list(variables)
        self.interval = interval
        self._t: np.ndarray = np.zeros(0)
        self._rows: np.ndarray = np.zeros((0, len(self.variables)))
        self._n = 0

    def start(self, execution, n_steps: int) -> None:
        self.every = interval_to_steps(self.interval, execution.step_size)
        rows = n_steps // self.every + 1
        self._idx = execution.indices(self.variables)
        self._vals = execution.values
        self._t0, self._h = execution.start_time, execution.step_size
        self._k = np.zeros(rows, dtype=np.int64)
        self._rows = np.zeros((rows, len(self.variables)))
        self._n = 0
        self._take = np.take

    def observe(self, k: int, t: float) -> None:
        self._take(self._vals, self._idx, out=self._rows[self._n])
        self._k[self._n] = k
        self._n += 1

    def time(self) -> np.ndarray:
        if not self._n:
            return np.zeros(0)
        return self._t0 + self._k[: self._n] * self._h  # from integer ticks

    def arrays(self) -> dict[str, np.ndarray]:
        data = self._rows[: self._n]
        return {name: data[:, i].copy() for i, name in enumerate(self.variables)}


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
        self.stream.write(f"\r  t = {t:9.3f} / {self.t_stop:.3f} s  {100 * k / self.n:5.1f} %  "
                          f"{rate:7.2f}x real time ")
        self.stream.flush()

    def stop(self, execution, status: str) -> None:
        if hasattr(self, "wall0"):
            self.stream.write(f"\r  {status} in {_time.perf_counter() - self.wall0:.2f} s{' ' * 40}\n")
            self.stream.flush()


# --- run metadata ------------------------------------------------------------------------------

def versions() -> dict[str, str]:
    from importlib import metadata as im

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("escmrac", "fmpy", "numpy", "pythonfmu"):
        try:
            out[dist] = im.version(dist)
        except im.PackageNotFoundError:
            pass
    return out


def run_metadata(execution, *, status: str, wall_time: float, error: str | None = None,
                 extra: dict | None = None) -> dict:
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
        "start_values": {f"{c}.{v}": _jsonable(x) for c, vals in ex.start_values.items()
                         for v, x in vals.items()},
        "components": {name: {"fmu": os.path.basename(s.fmu_path), "step_multiple": s.step_multiple,
                              "guid": s.model_description.guid,
                              "generation_tool": s.model_description.generationTool}
                       for name, s in ex.slaves.items()},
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


# --- result files ------------------------------------------------------------------------------

def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write(path: str, write) -> None:
    """Write through a temporary file in the same folder and rename it into place."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def csv_text(time: np.ndarray, values: dict[str, np.ndarray]) -> str:
    """CSV with header ``time,<component>.<variable>,...`` and repr-exact floats."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(values)
    w.writerow(["time", *names])
    cols = [np.asarray(time, dtype=float)] + [np.asarray(values[n], dtype=float) for n in names]
    for row in zip(*[c.tolist() for c in cols]):
        w.writerow([repr(x) for x in row])
    return buf.getvalue()


def write_results(result, folder: str, stem: str = "results") -> dict[str, str]:
    """Write ``<stem>.csv``, ``.npz`` and ``.json`` into ``folder`` (created), atomically.

    A result that is not complete is written as ``<stem>.partial.*`` instead; any stale complete
    result of the same stem is left untouched. Returns {"csv": path, "npz": path, "json": path}.
    """
    os.makedirs(folder, exist_ok=True)
    if result.metadata.get("status") != "completed":
        stem = stem + ".partial"
    paths = {ext: os.path.join(folder, f"{stem}.{ext}") for ext in ("csv", "npz", "json")}
    text = csv_text(result.time, result.values)
    _atomic_write(paths["csv"], lambda f: f.write(text.encode("utf-8")))

    def npz(f):
        np.savez(f, time=result.time, **{k: v for k, v in result.values.items()})

    _atomic_write(paths["npz"], npz)
    meta = dict(result.metadata)
    meta["files"] = {k: os.path.basename(p) for k, p in paths.items() if k != "json"}
    meta["samples"] = int(len(result.time))
    _atomic_write(paths["json"], lambda f: f.write(json.dumps(meta, indent=2, sort_keys=True).encode() + b"\n"))
    return paths


def read_csv(path: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a results CSV written by :func:`write_results` (or any ``time,...`` CSV)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:1] != ["time"]:
        raise ValueError(f"{path}: expected a header starting with 'time'")
    data = np.array([[float(x) for x in r] for r in rows[1:]]).reshape(-1, len(rows[0]))
    return data[:, 0], {name: data[:, i + 1] for i, name in enumerate(rows[0][1:])}


__all__ = ["Observer", "Recorder", "Progress", "run_metadata", "write_results", "read_csv",
           "csv_text", "interval_to_steps", "versions"]
