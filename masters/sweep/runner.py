"""Batch runs on Dask distributed: one laptop (a LocalCluster) or a cluster (`dask scheduler`).

The runs of a `SweepSpec` go to the workers in chunks: one Dask task `execute_chunk(runs,
payload)` runs several of them one after the other, sized so that a task lasts about
`CHUNK_SECONDS` (the scheduler's per-task overhead then stays small). Each worker process has one
thread (the FMUs and the numpy loop hold the GIL: processes scale, threads do not). A task never
raises for a failing run: it returns a row with status "error" and the error text, or "diverged"
when a value left its finite range (`divergence`); a run whose worker process dies (segfault,
os._exit, out of memory) comes back as `KilledWorker` and is recorded with status "killed".

Robustness rules, and why:
- The SSP archive travels as bytes in a worker plugin (not scattered data): it reaches workers
  that join or restart, whereas lost scattered data is gone for good.
- Each worker writes the bytes once to a private temporary directory and keeps one
  `LoadedSystem` of the archive (masters/cosim/loaded.py: the SSD read and checked, the FMU
  libraries loaded and instantiated once); each run resets the instances (fmi2Reset/fmi3Reset) and
  gets the same result as a fresh run_ssp. An instance whose reset fails or does not bring back
  a fresh instance's values is re-created. No shared filesystem is assumed.
- The local cluster sets ``distributed.scheduler.allowed-failures = 0``: a task that kills its
  worker is not retried forever. A scheduler started elsewhere keeps its own setting (default 3).
- A worker that dies also takes the tasks queued on it; those bystanders get KilledWorker too.
  At most 2 tasks per worker thread are in flight, and every run of a chunk that saw KilledWorker
  is rerun alone at the end ("quarantine"): only a run that kills its worker when alone is
  "killed". A lost worker thus costs the runs of its chunks (at most `MAX_CHUNK` each), rerun.
- The table (results.csv) is rewritten atomically (temporary file + rename) as runs finish, at
  most every `flush_interval` s (adaptive to the table size) and always at the end or on Ctrl-C;
  `--resume` keeps rows whose run_id (sha256 of the run's full parameters) is done (ok or
  diverged) and runs the rest.
"""

from __future__ import annotations

import ctypes

import shutil

import contextlib
import csv
import importlib.metadata
import io
import json
import logging
import math
import os
import re
import signal
import statistics
import sys
import tempfile
import threading
import time
import traceback
import uuid
import warnings
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...fmus.atomic import atomic_write_text
from ..errors import SimulationError
from .spec import DEFAULT_MAX_RUNS, Run, SweepSpec, build_scenario, check_run_count

TABLE_NAME = "results.csv"
DONE = ("ok", "diverged")
HEAD_COLUMNS = ["run_id", "index", "status", "error", "wall_time", "worker"]

#: Outputs the cosim engine records for the metrics (FMU contract names).
STATE_OUTPUTS = ["Plant.x1", "Plant.v1", "Plant.x2", "Plant.v2"]
REF_OUTPUTS = [
    "ReferenceModel.x1_ref",
    "ReferenceModel.v1_ref",
    "ReferenceModel.x2_ref",
    "ReferenceModel.v2_ref",
]
CONTROL_OUTPUTS = ["EscMracController.u1", "EscMracController.u2", "EscMracController.J"]
RECORD = STATE_OUTPUTS + REF_OUTPUTS + CONTROL_OUTPUTS


# --------------------------------------------------------------------------------------------
# One run (executes in a worker process)
# --------------------------------------------------------------------------------------------


def simulate_run(run: Run, ssp_bytes: bytes | None = None, systems: "SystemCache | None" = None) -> dict:
    """Trace of one run, the same for both engines.

    time (N+1,), state and ref_state (N+1, 4) at t_k, k = 0..N; u (N, 2) and cost (N,): the
    controller's u_k and J_k for the steps k = 0..N-1, i.e. the force actually held over
    [t_k, t_k+1). The monolithic loop stores u_k at t_k; the master records outputs after each
    macro step, where the controller still holds u_k at t_k+1: both give u_0..u_N-1.

    cosim: the run goes through this process's `LoadedSystem` of the archive (`systems`, the
    worker plugin's cache, else `PROCESS_SYSTEMS`): loaded once, reset for each run.
    """
    if run.engine == "monolithic":
        from ..monolithic import simulate  # start-up time (monolithic only)

        tr = simulate(build_scenario(run.values, run.stop_time, run.step_size, run.contact))
        return {
            "time": tr.time,
            "state": tr.state,
            "ref_state": tr.ref_state,
            "u": tr.u[:-1],
            "cost": tr.cost[:-1],
        }
    if ssp_bytes is None:
        raise ValueError("the cosim engine needs the SSP archive bytes")
    system = (systems if systems is not None else PROCESS_SYSTEMS).get(run, ssp_bytes)
    # The master's divergence guard is on: a run whose value leaves its finite range (or the
    # bounds of divergence.BOUNDS) stops there and is a "diverged" row (execute_run).
    res = system.run(
        start_values=dict(run.values),
        stop_time=run.stop_time,
        step_size=run.step_size,
        algorithm=run.algorithm,
    )
    if not res.complete:
        raise RuntimeError(f"the co-simulation stopped early: {res.metadata.get('error')}")
    # (N+1, k) as the transpose of one (k, N+1) copy: the recorder's rows copied whole (a
    # column_stack interleaves them, several times slower)
    col = lambda names: np.array([res[n] for n in names], float).T  # noqa: E731
    return {
        "time": np.asarray(res.time, float),
        "state": col(STATE_OUTPUTS),
        "ref_state": col(REF_OUTPUTS),
        "u": col(CONTROL_OUTPUTS[:2])[1:],
        "cost": np.asarray(res[CONTROL_OUTPUTS[2]], float)[1:],
    }


class SystemCache:
    """The `LoadedSystem` of each archive a process runs (by SHA-256 and parameter set, and per
    thread: a worker run with --nthreads > 1 never shares instances between two runs at once):
    loaded at its first run, reused for the next ones, the least recently used closed beyond
    ``limit``."""

    def __init__(self, limit: int = 4, record: list[str] | None = None, checked: frozenset = frozenset()):
        self.limit = limit
        self.record = list(RECORD if record is None else record)  # what every run records
        self.checked = checked  # SHA-256 of archives checked by the client: not checked again here
        self._systems: dict[tuple, object] = {}  # insertion order = least recently used first
        self._dir: str | None = None

    def get(self, run: Run, ssp_bytes: bytes):
        return self.load(run.ssp_sha256, run.parameter_set, ssp_bytes)

    def load(self, sha256: str | None, parameter_set: str | None, ssp_bytes: bytes):
        """The loaded system of the archive ``ssp_bytes`` (SHA-256 ``sha256``) and ``parameter_set``."""
        from ..cosim.loaded import LoadedSystem  # start-up time (fmpy), on the worker

        key = (sha256, parameter_set, threading.get_ident())  # a thread's own instances
        system = self._systems.pop(key, None)
        if system is None:
            if self._dir is None:
                self._dir = tempfile.mkdtemp(prefix="escmrac-sweep-")
            path = Path(self._dir) / f"{sha256 or uuid.uuid4().hex}.ssp"
            if not path.exists():  # written whole, then renamed: another thread may read it
                part = path.with_name(f".{path.name}.{threading.get_ident()}")
                part.write_bytes(ssp_bytes)
                os.replace(part, path)
            system = LoadedSystem(path, parameter_set, record=self.record, check=sha256 not in self.checked)
        self._systems[key] = system
        while len(self._systems) > self.limit:
            self._systems.pop(next(iter(self._systems))).close()
        return system

    def has(self, sha256: str | None, parameter_set: str | None) -> bool:
        """Whether this thread has the archive's loaded system (`load` then needs no bytes)."""
        return (sha256, parameter_set, threading.get_ident()) in self._systems

    def drop(self, run: Run) -> None:
        """Close the loaded system of ``run``'s archive (after a failure the master did not expect)."""
        self.discard(run.ssp_sha256, run.parameter_set)

    def discard(self, sha256: str | None, parameter_set: str | None) -> None:
        """Close the loaded system of an archive and set, if this thread has one."""
        system = self._systems.pop((sha256, parameter_set, threading.get_ident()), None)
        if system is not None:
            system.close()

    def close(self) -> None:
        while self._systems:
            self._systems.popitem()[1].close()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None


#: The loaded systems of runs executed outside a Dask worker (tests, benchmarks, a plain loop).
PROCESS_SYSTEMS = SystemCache()


def _inject_fault(run: Run) -> None:
    """Test-only hook (spec key `fault_injection`): make this run fail or kill its process."""
    if run.fault_injection == "raise":
        raise RuntimeError('fault_injection = "raise": deliberate failure of this run')
    if run.fault_injection == "exit":
        sys.stderr.flush()
        os._exit(70)  # the worker process dies here, as after a segfault


def _worker_name() -> str:
    try:
        from distributed import get_worker  # start-up time (dask)

        return get_worker().address
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


#: A run failure that is divergence: the master's guard (divergence.py), or an FMU refusing a
#: non-finite value it was given (native FMUs: "setReal: input fe1 = -inf is not finite") or a step
#: that would make its state non-finite (the Python plant, the Modelica FMUs). Other FMU errors
#: (bad parameters, a missing data file) stay errors.
DIVERGED = re.compile(
    r"divergence: |input \S+ = \S+ is not finite|refused: .*(?:is not finite|non-finite state)"
)


def divergence(exc: BaseException) -> str:
    """The message of a run failure that is divergence (it names the quantity and the time), else ""."""
    text = str(exc).strip().replace("\n", " ")
    return text if isinstance(exc, SimulationError) and DIVERGED.search(text) else ""


def execute_run(run: Run, ssp_bytes: bytes | None = None, systems: SystemCache | None = None) -> dict:
    """The result row of one run. Never raises for a failing run (status "error" instead)."""
    t0 = time.perf_counter()
    row = {"run_id": run.run_id, "index": run.index, "worker": _worker_name(), **run.display}
    try:
        _inject_fault(run)
        # a diverging run overflows in the loop and in its metrics: that goes into its row (status
        # "diverged"), never as numpy warnings through the progress bar
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            trace = simulate_run(run, ssp_bytes, systems)
            values = run.metrics.evaluate(
                trace["time"], trace["state"], trace["ref_state"], trace["u"], trace["cost"]
            )
        why = values.pop("_why", "")
        row.update(values)
        row["status"] = "diverged" if values["diverged"] else "ok"
        row["error"] = f"diverged: {why}" if why else ""
    except Exception as exc:  # every failure becomes a row; the sweep goes on
        why = divergence(exc)
        if why:  # stopped where a value left its range: no metrics, the quantity and time instead
            row.update(status="diverged", error=f"diverged: {why}", diverged=True)
        else:
            row["status"] = "error"
            row["error"] = _error_text(exc)
            if run.engine == "cosim" and not isinstance(exc, (SimulationError, ValueError)):
                (systems if systems is not None else PROCESS_SYSTEMS).drop(run)  # start afresh
    row["wall_time"] = time.perf_counter() - t0
    return row


def _error_text(exc: BaseException) -> str:
    """`Type: message (at file:line)` of the innermost frame in our code: one line for the table."""
    where = ""
    tb = traceback.extract_tb(exc.__traceback__)
    for frame in reversed(tb):
        if "escmrac" in frame.filename or "/masters/" in frame.filename or "/controllers/" in frame.filename:
            where = f" (at {Path(frame.filename).name}:{frame.lineno})"
            break
    text = str(exc).strip().replace("\n", " ")
    return f"{type(exc).__name__}: {text}{where}"


try:
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:  # pragma: no cover - distributed is a dependency
    WorkerPlugin = object


class SspPayload(WorkerPlugin):
    """The SSP archive's bytes, installed on every worker (also on workers that join or restart),
    and the worker's loaded systems of it (`SystemCache`): set up at the worker's first run of the
    archive, reused by its next runs, closed when the plugin is removed or the worker stops.

    A worker plugin rather than a Dask data dependency: the scheduler would place every run on
    the worker that holds the data (locality), and scattered data dies with its worker.
    """

    def __init__(self, name: str, data: bytes, checked_sha256: str | None = None):
        self.name = name
        self.data = data
        self.checked = frozenset([checked_sha256] if checked_sha256 else [])  # `SweepSpec.ssp_checked`
        self.systems = None

    @classmethod
    def of(cls, spec, name: str) -> "SspPayload":
        """The payload of a cosim sweep's archive (checked when the spec was read, if it was)."""
        return cls(name, spec.ssp_bytes, spec.ssp_sha256 if spec.ssp_checked else None)

    def setup(self, worker):  # WorkerPlugin hook; the bytes arrive with the plugin
        self.systems = SystemCache(checked=self.checked)
        keep_large_allocations()
        # The FMUs' warnings (a controller's alarms, two per diverging run) stay out of the
        # terminal: each run's row says how it ended, and an error keeps the FMU's last messages.
        logging.getLogger("escmrac.fmu").setLevel(logging.ERROR)

    def teardown(self, worker):
        if self.systems is not None:
            self.systems.close()

    def __getstate__(self):  # the loaded systems stay in their worker process
        return {"name": self.name, "data": self.data, "checked": self.checked, "systems": None}


#: glibc mallopt parameters (malloc.h) and the values a sweep worker sets
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 32 * 2**20  # glibc's largest (DEFAULT_MMAP_THRESHOLD_MAX on 64-bit)
TRIM_THRESHOLD = 128 * 2**20


def keep_large_allocations() -> bool:
    """Let this process reuse its large blocks (glibc): a Dask nanny starts its workers with
    MALLOC_TRIM_THRESHOLD_=65536, which also fixes the mmap threshold at 128 KiB, so each
    recorded array of a run (20 001 samples: 160 KiB a column, 1.8 MB the recorder) was mapped
    afresh and page-faulted in: the metrics of a 20 s run took 10–15 ms instead of 3. Reusing
    blocks up to 32 MiB and trimming the heap only above 128 MiB restores that. True if set
    (False off glibc)."""

    try:
        libc = ctypes.CDLL(None)
        return bool(
            libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
            and libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
        )
    except (OSError, AttributeError):
        return False


def payload_bytes(name: str) -> bytes:
    """The archive bytes of the SSP payload ``name`` installed on this Dask worker."""
    return _payload(name).data


def _payload(name: str | None) -> SspPayload | None:
    if name is None:
        return None
    from distributed import get_worker  # start-up time (dask)

    try:
        return get_worker().plugins[name]
    except KeyError:
        raise RuntimeError(f"this worker has no SSP payload {name!r} (worker plugin missing)") from None


def execute_chunk(runs: list[Run], payload: str | None = None, topic: str | None = None) -> list[dict]:
    """The Dask task: the rows of several runs, one after the other on this worker's loaded system.

    With ``topic``, the rows of a chunk of several runs are also sent to the client as Dask events
    (`Worker.log_event`) while it runs, those finished since the last event at most every
    `REPORT_SECONDS`: if the worker dies in the middle of the chunk, the runs it finished before
    its last event are kept and only the others are rerun. (An event per row cost the scheduler
    and the client, which share the workers' cores on one machine, a fifth of a 2-worker sweep.)"""
    try:
        plugin = _payload(payload)
    except Exception as exc:  # any failure becomes the runs' rows
        return [
            {
                "run_id": run.run_id,
                "index": run.index,
                "worker": _worker_name(),
                **run.display,
                "status": "error",
                "error": _error_text(exc),
                "wall_time": 0.0,
            }
            for run in runs
        ]
    data, systems = (None, None) if plugin is None else (plugin.data, plugin.systems)
    if plugin is not None and systems is None:  # (a plugin whose setup did not run here)
        systems = plugin.systems = SystemCache(checked=plugin.checked)
        keep_large_allocations()
    rows = []
    sent, last = 0, time.monotonic()
    for i, run in enumerate(runs):
        rows.append(execute_run(run, data, systems))
        more = i + 1 < len(runs)  # (the last rows come with the result)
        if topic is not None and more and time.monotonic() - last >= REPORT_SECONDS:
            _report(topic, rows[sent:])  # the client keeps them should this worker die
            sent, last = len(rows), time.monotonic()
    return rows


#: A chunk's finished rows go to the client at most this often [s] while it runs (`execute_chunk`).
REPORT_SECONDS = 0.1


def _report(topic: str, rows: list[dict]) -> None:
    from distributed import get_worker  # start-up time (dask)

    try:
        get_worker().log_event(topic, rows)
    except ValueError:  # not in a worker (a chunk run in the client): the result carries the rows
        pass


# --------------------------------------------------------------------------------------------
# The results table
# --------------------------------------------------------------------------------------------


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return json.dumps([float(v) if not isinstance(v, bool) else v for v in np.ravel(value)])
    return str(value)


class ResultsTable:
    """results.csv: one row per run, rewritten atomically (write temp, fsync, rename)."""

    def __init__(self, path: Path, columns: list[str], flush_interval: float = 0.0):
        self.path = Path(path)
        self.columns = list(columns)
        self.rows: dict[str, dict] = {}  # run_id -> row (insertion order = table order)
        self.flush_interval = flush_interval
        self._last_flush = -math.inf
        self._flush_cost = 0.0

    def load(self) -> None:
        """Rows of an earlier sweep into this table (for --resume); extra columns are kept."""
        with self.path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if (
                not reader.fieldnames
                or "run_id" not in reader.fieldnames
                or "status" not in reader.fieldnames
            ):
                raise ValueError(f"{self.path}: not a sweep results table (no run_id/status columns)")
            for name in reader.fieldnames:
                if name not in self.columns:
                    self.columns.append(name)
            for row in reader:
                if row.get("run_id"):
                    self.rows[row["run_id"]] = row

    def done(self) -> set[str]:
        return {rid for rid, row in self.rows.items() if row.get("status") in DONE}

    def add(self, row: dict) -> None:
        self.rows.pop(row["run_id"], None)
        self.rows[row["run_id"]] = row
        for key in row:
            if key not in self.columns:
                self.columns.append(key)

    def flush(self, force: bool = False) -> None:
        now = time.monotonic()
        # Adaptive: rewriting costs O(rows); keep it under ~5 % of the wall time.
        if not force and now - self._last_flush < max(self.flush_interval, 20 * self._flush_cost):
            return
        t0 = time.perf_counter()
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        for row in sorted(self.rows.values(), key=_index_key):
            writer.writerow(
                [row[c] if isinstance(row.get(c), str) else _cell(row.get(c)) for c in self.columns]
            )
        atomic_write_text(self.path, buf.getvalue())
        self._flush_cost = time.perf_counter() - t0
        self._last_flush = time.monotonic()


def _index_key(row: dict) -> int:
    try:
        return int(row.get("index"))
    except (TypeError, ValueError):
        return 1 << 62


def read_table(path) -> list[dict]:
    """Rows of a results.csv with numbers, booleans and lists parsed back."""
    out = []
    with Path(path).open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            out.append({k: parse_cell(v) for k, v in row.items()})
    return out


def parse_cell(text: str):
    if text in ("true", "false"):
        return text == "true"
    if text.startswith("["):
        try:
            return json.loads(text)
        except ValueError:
            return text
    try:
        return int(text) if text.lstrip("-").isdigit() else float(text)
    except ValueError:
        return text


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


class Progress:
    """A one-line progress bar on a terminal; on a pipe, a line at every 10 % and at the end."""

    def __init__(self, total: int, stream=None, width: int = 30):
        self.total, self.width = total, width
        self.stream = stream if stream is not None else sys.stderr
        self.counts = {"ok": 0, "diverged": 0, "error": 0, "killed": 0}
        self.done = 0
        self.t0 = time.monotonic()
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last_decile = -1

    def update(self, status: str) -> None:
        self.done += 1
        self.counts[status] = self.counts.get(status, 0) + 1
        decile = int(10 * self.done / max(self.total, 1))
        if self._tty or decile != self._last_decile or self.done == self.total:
            self._last_decile = decile
            self._draw(final=self.done == self.total)

    def _draw(self, final: bool) -> None:
        frac = self.done / max(self.total, 1)
        fill = int(round(self.width * frac))
        elapsed = time.monotonic() - self.t0
        rate = self.done / elapsed * 60 if elapsed > 0 else 0.0
        eta = (self.total - self.done) / (self.done / elapsed) if self.done and elapsed > 0 else math.nan
        counts = " ".join(f"{k} {v}" for k, v in self.counts.items() if v)
        line = (
            f"sweep [{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total}  {counts}  "
            f"{rate:.1f} runs/min  " + (f"{elapsed:.1f} s" if final else f"ETA {eta:.0f} s")
        )
        if self._tty:
            self.stream.write("\r" + line + ("\n" if final else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


# --------------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------------


@dataclass
class SweepResult:
    table: Path
    executed: list = field(default_factory=list)  # run_ids run by this invocation
    skipped: list = field(default_factory=list)  # run_ids already done (--resume)
    counts: dict = field(default_factory=dict)
    dashboard: str | None = None
    wall_time: float = 0.0

    @property
    def failed(self) -> int:
        return self.counts.get("error", 0) + self.counts.get("killed", 0)


def table_columns(spec: SweepSpec) -> list[str]:
    return HEAD_COLUMNS + spec.parameter_columns() + spec.metrics.columns()


def _killed_row(run: Run, exc: BaseException) -> dict:
    return {
        "run_id": run.run_id,
        "index": run.index,
        **run.display,
        "status": "killed",
        "error": "KilledWorker: the worker process died while running this run, also when rerun alone "
        f"(last on {getattr(getattr(exc, 'last_worker', None), 'address', '?')}; see its log)",
        "wall_time": math.nan,
        "worker": getattr(getattr(exc, "last_worker", None), "address", ""),
    }


def _failed_row(run: Run, exc: BaseException) -> dict:
    return {
        "run_id": run.run_id,
        "index": run.index,
        **run.display,
        "status": "error",
        "error": f"Dask: {_error_text(exc)}",
        "wall_time": math.nan,
        "worker": "",
    }


#: Dask settings of the local cluster. allowed-failures 0: a run that kills its worker is not
#: retried (see the module docstring). The rest slows Dask's own periodic work (profiler 10 ms,
#: event-loop tick 20 ms, memory monitor 100 ms, system monitor 500 ms by default), which took
#: ~3 % of a core per worker process and ~3.5 % in the client process (scheduler, nannies);
#: with these ~1 % each (measured here with psutil CPU times, idle and under a busy task).
LOCAL_CLUSTER_CONFIG = {
    "distributed.scheduler.allowed-failures": 0,
    "distributed.worker.profile.interval": "100ms",
    "distributed.admin.tick.interval": "200ms",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
}


#: How long a client waits for a running scheduler [s] (`escmrac sweep --connect-timeout`).
DEFAULT_CONNECT_TIMEOUT = 20.0


def start_client(
    scheduler: str | None, workers: int | None, connect_timeout: float = DEFAULT_CONNECT_TIMEOUT
):
    """A Dask client: connected to `scheduler` (waiting at most `connect_timeout` s for it), or on a
    new LocalCluster of `workers` processes."""
    import dask  # start-up time (dask)
    from distributed import Client, LocalCluster  # start-up time (dask)

    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{connect_timeout}s")
        except (OSError, TimeoutError) as exc:
            raise OSError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from None
        return client, None
    n = workers or os.cpu_count() or 1
    with dask.config.set(LOCAL_CLUSTER_CONFIG), _children_ignore_ctrl_c():
        # loopback only, the dashboard too: a Dask scheduler runs whatever a client sends it
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.CRITICAL,
        )
    client = Client(cluster)
    client.register_plugin(IgnoreCtrlC(), name="escmrac-ignore-ctrl-c")  # workers that restart later
    return client, cluster


@contextlib.contextmanager
def _children_ignore_ctrl_c():
    """The local cluster's worker processes start with SIGINT ignored (an ignored signal stays
    ignored across exec). A terminal's Ctrl-C reaches the whole process group: the workers would
    die mid-task with tracebacks of their own, while the sweep (this process) is the one that
    stops them, keeping the table. A Ctrl-C during the cluster's start-up is not seen."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class IgnoreCtrlC(WorkerPlugin):
    """SIGINT ignored in a local worker process, also one the nanny restarts after a crash."""

    def setup(self, worker):  # WorkerPlugin hook, in the worker process' main thread
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _dashboard(client) -> str:
    """The dashboard URL, or why there is none (distributed serves it only with bokeh)."""
    try:
        services = client.scheduler_info().get("services", {})
        link = client.dashboard_link if "dashboard" in services else None
    except Exception:  # informational only
        link = None
    return link or "unavailable (the scheduler runs without its dashboard; it needs bokeh)"


def check_workers(client) -> None:
    """Every worker must run this escmrac version (the task function is sent by reference)."""
    mine = importlib.metadata.version("escmrac")
    try:
        versions = client.run(importlib.metadata.version, "escmrac")
    except importlib.metadata.PackageNotFoundError:
        raise OSError(
            "a Dask worker has no escmrac installed: install this project on every worker"
        ) from None
    wrong = {w: v for w, v in versions.items() if v != mine}
    if wrong:
        raise OSError(f"Dask workers run other escmrac versions than {mine}: {wrong}")


def run_sweep(
    spec: SweepSpec,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    output=None,
    resume: bool = False,
    stream=None,
    client=None,
    max_runs: int = DEFAULT_MAX_RUNS,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
    chunk_size: int | None = None,
) -> SweepResult:
    """Run every run of `spec` not already done; write output/results.csv; return a summary.

    Refuses (ValueError) more than ``max_runs`` runs, and writes nothing until the Dask client is
    connected (an unreachable scheduler leaves no table behind). ``chunk_size``: runs per Dask task
    (default: adaptive, `_run_batch`)."""
    stream = stream if stream is not None else sys.stderr
    t_start = time.monotonic()
    check_run_count(spec, max_runs)
    output = Path(output) if output is not None else Path.cwd() / f"sweep-{spec.name}"
    table_path = output / TABLE_NAME
    if table_path.exists() and not resume:
        raise ValueError(
            f"{table_path} exists: pass --resume to continue that sweep, or choose another --output"
        )
    runs = spec.runs()
    table = ResultsTable(table_path, table_columns(spec))
    if table.path.exists():
        table.load()
    done = table.done()
    todo = [r for r in runs if r.run_id not in done]
    result = SweepResult(table=table.path, skipped=[r.run_id for r in runs if r.run_id in done])
    print(
        f"sweep {spec.name}: {len(runs)} runs ({spec.engine}), {len(result.skipped)} already done, "
        f"{len(todo)} to run -> {table.path}",
        file=stream,
    )
    if not todo:
        result.wall_time = time.monotonic() - t_start
        return result
    own_client = client is None
    cluster = None
    ssp_ref = None
    if own_client:  # before anything is written: an unreachable scheduler leaves no table behind
        client, cluster = start_client(scheduler, workers, connect_timeout)
    try:
        output.mkdir(parents=True, exist_ok=True)
        table.flush(force=True)
        if scheduler or not own_client:
            check_workers(client)
        result.dashboard = _dashboard(client)
        nworkers = len(client.nthreads())
        print(
            f"dask: scheduler {client.scheduler.address}, {nworkers} workers, dashboard {result.dashboard}"
            + ("  (no workers yet: the runs wait for them)" if nworkers == 0 else ""),
            file=stream,
        )
        progress = Progress(len(todo), stream)
        if spec.engine == "cosim":
            ssp_ref = f"escmrac-ssp-{spec.ssp_sha256[:16]}-{uuid.uuid4().hex[:8]}"
            client.register_plugin(SspPayload.of(spec, ssp_ref), name=ssp_ref)

        def record(row):
            table.add(row)
            table.flush()
            result.executed.append(row["run_id"])
            result.counts[row["status"]] = result.counts.get(row["status"], 0) + 1
            progress.update(row["status"])

        suspects = _run_batch(client, todo, ssp_ref, record, limit_per_thread=2, fixed_chunk=chunk_size)
        for run in suspects:  # quarantine: alone on the cluster, a bystander now completes
            _run_batch(client, [run], ssp_ref, record, limit_per_thread=1, alone=True)
    except KeyboardInterrupt as exc:
        exc.result = result  # the runs recorded so far (the CLI says how to resume)
        raise
    finally:
        if output.is_dir():
            table.flush(force=True)
        if ssp_ref is not None and cluster is None:  # our own cluster closes with the bytes
            try:
                client.unregister_worker_plugin(ssp_ref)  # free the bytes on a shared cluster
            except Exception:  # best effort; the workers may be gone
                pass
        if own_client:
            client.close()
            if cluster is not None:
                cluster.close()
    result.wall_time = time.monotonic() - t_start
    return result


#: Runs are sent to the workers in chunks (one Dask task runs several, on its worker's loaded
#: system) sized so that a task lasts about this long [s]: the scheduler's ~1 ms per task then
#: costs under 1 % of the sweep, also on a cluster of many cores.
CHUNK_SECONDS = 0.15
#: The most runs in one task (so that a lost worker costs at most this many reruns).
MAX_CHUNK = 64
#: How many of the last runs' wall times set the chunk size (their median).
PACE_RUNS = 64


def _run_batch(
    client, runs: list[Run], ssp_ref, record, limit_per_thread: int, alone: bool = False, fixed_chunk=None
) -> list[Run]:
    """Submit `runs` in chunks keeping ≤ limit_per_thread tasks per worker thread in flight; record
    the rows of each chunk as it reports.

    The first tasks hold one run each; then a chunk holds as many runs as last about
    `CHUNK_SECONDS` by the median wall time of the last runs (at most `MAX_CHUNK`, and at most its
    share of the runs left, so that every worker has work until the end); ``fixed_chunk`` fixes it.
    Rows also come as Dask events while a chunk runs (`execute_chunk`): when a chunk sees
    KilledWorker, only its runs whose rows did not arrive are returned as suspects (when `alone`,
    those are recorded as killed instead). A row still in flight when the worker died (sent in its
    last milliseconds) is lost with it, and its run is rerun.
    """
    from distributed import as_completed  # start-up time (dask)
    from distributed.scheduler import KilledWorker  # start-up time (dask)

    pending = deque(runs)
    inflight = {}
    suspects = []
    ac = as_completed()

    threads = {"n": 1, "at": -math.inf}
    # wall times of the last runs reported: their median, so that a worker's first run (which
    # loads the system, ~10 runs' time) does not keep the first chunks small
    pace: deque = deque(maxlen=PACE_RUNS)
    reported: set[str] = set()  # run_ids recorded by this batch (a row may come twice: event, result)
    early: deque = deque()  # rows of unfinished chunks, sent as Dask events (added by Dask's thread)
    topic = f"escmrac-rows-{uuid.uuid4().hex[:12]}"
    client.subscribe_topic(topic, lambda event: early.extend(event[1]))  # (a list of rows)

    def take(row: dict) -> None:
        if row["run_id"] in reported:
            return
        reported.add(row["run_id"])
        record(row)
        wall = row.get("wall_time")
        if isinstance(wall, float) and math.isfinite(wall):
            pace.append(wall)

    def chunk_size() -> int:
        if alone:
            return 1
        if fixed_chunk:  # fixed by the caller
            return fixed_chunk
        if not pace:
            return 1
        per_run = max(statistics.median(pace), 1e-6)
        share = math.ceil(len(pending) / (limit_per_thread * threads["n"]))
        return max(1, min(math.ceil(CHUNK_SECONDS / per_run), share, MAX_CHUNK))

    def refill():
        if time.monotonic() - threads["at"] > 2.0:  # the cluster may grow or shrink; ask now and then
            threads["n"], threads["at"] = sum(client.nthreads().values()) or 1, time.monotonic()
        while pending and len(inflight) < limit_per_thread * threads["n"]:
            chunk = [pending.popleft() for _ in range(min(chunk_size(), len(pending)))]
            kind = "rerun" if alone else "runs"  # (task keys: the quarantine's reruns are told apart)
            fut = client.submit(
                execute_chunk,
                chunk,
                ssp_ref,
                topic,
                key=f"escmrac-{kind}-{chunk[0].run_id}-{len(chunk)}-{uuid.uuid4().hex[:8]}",
                pure=False,
                retries=0,
            )
            inflight[fut.key] = (chunk, fut)
            ac.add(fut)

    try:
        refill()
        for fut in ac:
            chunk, _ = inflight.pop(fut.key)
            try:
                rows = fut.result()
            except KilledWorker as exc:
                while early:  # the rows the worker finished before it died
                    take(early.popleft())
                lost = [run for run in chunk if run.run_id not in reported]
                if alone:
                    for run in lost:
                        record(_killed_row(run, exc))
                else:
                    suspects.extend(lost)
                rows = []
            except Exception as exc:  # e.g. the run could not be (un)pickled
                if client.status not in ("running", "connecting"):
                    raise OSError(
                        f"lost the Dask scheduler ({exc}); rerun with --resume to continue"
                    ) from None
                rows = [_failed_row(run, exc) for run in chunk]
            for row in rows:
                take(row)
            while early:
                take(early.popleft())
            fut.release()
            refill()
    finally:
        try:
            client.unsubscribe_topic(topic)
        except Exception:  # best effort: the scheduler may be gone
            pass
    return suspects
