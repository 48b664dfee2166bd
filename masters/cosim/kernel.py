"""The compiled stepping kernel (``kernel.c``): build and load it; `Kernel` is the inner loop of
`Execution.simulate` in C (`stepping.InnerLoop`).

The contract with Python. After ``Execution.initialize()`` has prepared the stepping plan (one
float64 value array, per slave the raw FMI function pointers, value-reference arrays, input
buffers and the connection index map, `execution._Plan`), :class:`Kernel` hands the same
pointers and arrays to C. ``kernel.c`` then steps exactly as ``Execution._step_gauss_seidel`` /
``_step_jacobi`` do (same calls, same order, same arithmetic: results are bit-identical, tested),
records rows straight into the `Recorder`'s preallocated buffer, paces real time itself when the
timer is a `RealTimeTimer` (absolute deadlines on CLOCK_MONOTONIC, ``clock_nanosleep`` then a short
spin, the timer's own latency/jitter/miss rule, statistics kept in C buffers), and returns only
when Python must act: an observer is due, a buffer is full, the end, a failure, too many missed
deadlines, or Ctrl-C. Python then raises what the Python loop raises (`SimulationError` naming
component, FMI function and time; `RealTimeError`; `KeyboardInterrupt`), with the samples so far.

Ctrl-C: while the kernel runs (in the main thread, with Python's default SIGINT handler) a C
handler only sets a flag; the kernel stops at the next step boundary, so a Python FMU's code is
never interrupted mid-call (it would report an FMU error) and the run ends "interrupted".

Build: at first use ``kernel.c`` is compiled with ``$ESCMRAC_CC`` if set, else the system ``cc``, else
``python -m ziglang cc`` (a pip dependency), into ``~/.cache/escmrac/`` (``$XDG_CACHE_HOME``), keyed
by the hash of source, flags and compiler. If none works the master prints one line and steps in
Python (`Execution`'s own loop). ``ESCMRAC_LOOP=python`` (or ``run_system(loop="python")``) forces
the Python loop; ``loop="kernel"`` refuses to fall back.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import subprocess
import sys
import time
from ctypes import POINTER, Structure, c_double, c_int, c_int64, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np

from ...fmus.atomic import write_atomic
from ...fmus.toolchain.compilers import c_compilers
from ..errors import SimulationError
from ..structure import fmi_types
from . import algorithm as alg
from .realtime import FIRST_MISSES, RealTimeTimer

SOURCE = Path(__file__).with_name("kernel.c")
FLAGS = ("-O2", "-shared", "-fPIC", "-std=c11", "-ffp-contract=off", "-fno-fast-math")
LOOPS = ("auto", "kernel", "python")

# kernel.c's function codes, by FMI version (the typed getters and setters after the first seven)
FUNCTIONS = {
    2: (
        "fmi2SetReal",
        "fmi2DoStep",
        "fmi2GetReal",
        "fmi2SetInteger",
        "fmi2SetBoolean",
        "fmi2GetInteger",
        "fmi2GetBoolean",
    ),
    3: (
        "fmi3SetFloat64",
        "fmi3DoStep",
        "fmi3GetFloat64",
        "fmi3SetInt32",
        "fmi3SetBoolean",
        "fmi3GetInt32",
        "fmi3GetBoolean",
    ),
}
FUNCTIONS[3] += tuple(
    name
    for t in fmi_types.TYPES.values()
    if not t.text
    for name in (fmi_types.setter(t.name, 3), fmi_types.getter(t.name, 3))
    if name not in FUNCTIONS[3]
)
_CODE = {name: i for names in FUNCTIONS.values() for i, name in enumerate(names)}
RT_BUFFER = 4096  # latency/jitter samples kept in C between two drains

_PD, _PU, _PI = POINTER(c_double), POINTER(c_uint), POINTER(ctypes.c_ssize_t)


class _Typed(Structure):
    _fields_ = [
        ("fn", c_void_p),
        ("kind", c_int64),
        ("fcode", c_int64),
        ("vr", _PU),
        ("n", c_size_t),
        ("nv", c_size_t),
        ("buf", c_void_p),
        ("idx", _PI),
    ]


class _Slave(Structure):
    _fields_ = [
        ("c", c_void_p),
        ("mult", c_int64),
        ("h", c_double),
        ("do_step", c_void_p),
        ("fmi", c_int64),
        ("set_real", c_void_p),
        ("in_n", c_size_t),
        ("in_vr", _PU),
        ("in_buf", _PD),
        ("src", _PI),
        ("factor", _PD),
        ("offset", _PD),
        ("get_real", c_void_p),
        ("out_n", c_size_t),
        ("out_vr", _PU),
        ("out_buf", _PD),
        ("late_n", c_size_t),
        ("late_vr", _PU),
        ("late_buf", _PD),
        ("n_in_other", c_int64),
        ("n_out_other", c_int64),
        ("n_late_other", c_int64),
        ("in_other", POINTER(_Typed)),
        ("out_other", POINTER(_Typed)),
        ("late_other", POINTER(_Typed)),
    ]


class _Kernel(Structure):
    _fields_ = [
        ("n_slaves", c_int64),
        ("slaves", POINTER(_Slave)),
        ("jacobi", c_int64),
        ("snapshot", c_int64),
        ("values", _PD),
        ("n_values", c_int64),
        ("t0", c_double),
        ("h", c_double),
        ("rec_every", c_int64),
        ("rec_vars", c_int64),
        ("rec_idx", _PI),
        ("rec_data", _PD),
        ("rec_k", POINTER(c_int64)),
        ("rec_cap", c_int64),
        ("rec_n", c_int64),
        ("rt", c_int64),
        ("catch_up", c_int64),
        ("max_consecutive_misses", c_int64),
        ("factor", c_double),
        ("tolerance", c_double),
        ("spin", c_double),
        ("rt_t0", c_double),
        ("wall0", c_double),
        ("wake", c_double),
        ("t_last", c_double),
        ("slip", c_double),
        ("misses", c_int64),
        ("consecutive", c_int64),
        ("max_consecutive", c_int64),
        ("latency", _PD),
        ("jitter", _PD),
        ("rt_cap", c_int64),
        ("rt_n", c_int64),
        ("miss_times", _PD),
        ("miss_cap", c_int64),
        ("miss_n", c_int64),
        ("fail_slave", c_int64),
        ("fail_fn", c_int64),
        ("fail_status", c_int64),
        ("fail_time", c_double),
        ("n_bounds", c_int64),
        ("bound_idx", _PI),
        ("bound_max", _PD),
    ]


# --- build and load ---------------------------------------------------------------------------------


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "escmrac"


def compilers() -> list[list[str]]:
    """Compiler commands to try, in order (``$ESCMRAC_CC`` alone when it is set)."""
    if os.environ.get("ESCMRAC_CC"):
        return [shlex.split(os.environ["ESCMRAC_CC"])]
    return c_compilers()


def compile_kernel(source: Path = SOURCE, folder: Path | None = None) -> tuple[Path | None, str]:
    """(shared library, "") compiled or found in the cache, else (None, why not)."""
    text = source.read_bytes()
    folder = folder or cache_dir()
    problems = []
    for cc in compilers():
        key = hashlib.sha256(text + repr((FLAGS, cc[-2:] if len(cc) > 1 else cc)).encode()).hexdigest()[:20]
        lib = folder / f"kernel-{key}.so"
        if lib.exists():
            return lib, ""
        try:

            def compile_into(tmp, cc=cc):
                subprocess.run(
                    [*cc, *FLAGS, "-o", str(tmp), str(source), "-lm"],
                    capture_output=True,
                    text=True,
                    timeout=300,
                    check=True,
                )

            write_atomic(lib, compile_into, suffix=".so")  # parallel processes (sweeps) may compile at once
            return lib, ""
        except subprocess.CalledProcessError as p:
            problems.append(
                f"{' '.join(cc)}: {(p.stderr or p.stdout).strip().splitlines()[-1:] or ['failed']}"
            )
        except (OSError, subprocess.SubprocessError) as exc:
            problems.append(f"{' '.join(cc)}: {exc}")
    return None, "; ".join(problems) or "no C compiler found (cc, python -m ziglang cc)"


_lib: ctypes.CDLL | None = None
_why_not: str | None = None


def library() -> ctypes.CDLL | None:
    """The loaded kernel (compiled at first use), or None; `unavailable()` then says why."""
    global _lib, _why_not
    if _lib is None and _why_not is None:
        path, why = compile_kernel()
        if path is None:
            _why_not = why
        else:
            try:
                lib = ctypes.CDLL(str(path))  # CDLL releases the GIL: Python FMUs take it themselves
            except OSError as exc:
                _why_not = f"{path}: {exc}"
            else:
                lib.escmrac_run.restype = c_int
                lib.escmrac_run.argtypes = [POINTER(_Kernel), c_int64, c_int64, POINTER(c_int64), c_int]
                lib.escmrac_floor.restype = c_int
                lib.escmrac_floor.argtypes = [POINTER(_Kernel), c_int64, c_int64]
                _lib = lib
    return _lib


def unavailable() -> str | None:
    return _why_not


_told = False


def choose(loop: str | None) -> ctypes.CDLL | None:
    """The kernel library for ``loop`` ("auto", "kernel", "python"; None: $ESCMRAC_LOOP or auto)."""
    global _told
    loop = loop or os.environ.get("ESCMRAC_LOOP") or "auto"
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
    if loop == "python":
        return None
    lib = library()
    if lib is None:
        if loop == "kernel":
            raise RuntimeError(f"the compiled stepping kernel is not available: {_why_not}")
        if not _told:
            _told = True
            print(
                f"escmrac: no C compiler worked, so the master steps in Python (slower): {_why_not}",
                file=sys.stderr,
            )
    return lib


# --- the plan in C structures ----------------------------------------------------------------------


def _addr(obj) -> int:
    return ctypes.addressof(obj)


def _ptr(array: np.ndarray | None, typ):
    return None if array is None else array.ctypes.data_as(typ)


class Kernel:
    """An initialized `Execution`'s plan as ``kernel.c`` structures (kept alive here)."""

    def __init__(self, lib: ctypes.CDLL, ex):
        self.lib, self.ex = lib, ex
        self._keep: list = []
        plans = ex.ordered_plans
        self.slaves = (_Slave * len(plans))()
        for cs, p in zip(self.slaves, plans):
            self._fill(cs, p)
        k = self.k = _Kernel()
        k.n_slaves = len(plans)
        k.slaves = self.slaves
        k.jacobi = ex.algorithm != alg.GAUSS_SEIDEL
        k.snapshot = bool(ex.keeps_previous_values)
        k.values = ex.values.ctypes.data_as(_PD)
        k.n_values = ex.n_values
        k.t0, k.h = ex.start_time, ex.step_size
        self.recorder = self.timer = None
        self._k_out = c_int64(0)

    def _fill(self, cs: _Slave, p) -> None:
        s = p.slave
        fmi = 3 if getattr(s, "fmi_version", 2) == 3 else 2
        cs.c = p.cp.value
        cs.mult, cs.h, cs.fmi = p.mult, p.h, fmi
        cs.do_step = _fn_addr(p.do_step)
        get_real = p.get_real if p.get_real is not None else (p.late_real[0] if p.late_real else None)
        cs.get_real = _fn_addr(get_real) if get_real is not None else None
        if p.in_n:
            cs.set_real = _fn_addr(p.set_real)
            cs.in_n = p.in_n
            cs.in_vr = ctypes.cast(p.in_vr, _PU)
            cs.in_buf = ctypes.cast(p.in_buf, _PD)
            cs.src = _ptr(p.src, _PI)
            cs.factor, cs.offset = _ptr(p.factor, _PD), _ptr(p.offset, _PD)
        if p.out_n:
            cs.out_n, cs.out_vr, cs.out_buf = p.out_n, ctypes.cast(p.out_vr, _PU), ctypes.cast(p.out_buf, _PD)
        if p.late_real is not None:
            _, nc, vr, buf = p.late_real
            cs.late_n, cs.late_vr, cs.late_buf = nc.value, ctypes.cast(vr, _PU), ctypes.cast(buf, _PD)
        ins = [(fn, port, src) for fn, port, src, _ in p.in_other]
        for field, entries in (("in_other", ins), ("out_other", p.out_other), ("late_other", p.late_other)):
            if not entries:
                continue
            arr = (_Typed * len(entries))()
            for ct, (fn, port, idx) in zip(arr, entries):
                idx = np.ascontiguousarray(idx, dtype=np.intp)
                self._keep.append(idx)
                ct.fn, ct.fcode, ct.kind = _fn_addr(fn), _CODE[fn.__name__], port.kind
                ct.vr, ct.n, ct.nv, ct.buf = ctypes.cast(port.vr, _PU), port.n, len(port.buf), _addr(port.buf)
                ct.idx = idx.ctypes.data_as(_PI)
            self._keep.append(arr)
            setattr(cs, field, arr)
            setattr(cs, "n_" + field, len(entries))

    # -- recording and real time ----------------------------------------------------------------
    def record_into(self, recorder) -> None:
        """Samples go straight into ``recorder``'s preallocated buffers (`Recorder.kernel_buffers`)."""
        idx, columns, ticks = recorder.kernel_buffers()
        if not columns.flags.c_contiguous:
            raise ValueError("the recorder's buffer must be C-contiguous (variables x samples)")
        self.recorder = recorder
        self._keep += [idx, columns, ticks]
        k = self.k
        k.rec_every, k.rec_vars = recorder.every, columns.shape[0]
        k.rec_idx, k.rec_data = idx.ctypes.data_as(_PI), columns.ctypes.data_as(_PD)
        k.rec_k = ticks.ctypes.data_as(POINTER(c_int64))
        k.rec_cap, k.rec_n = columns.shape[1], recorder.n_rows

    def guard_with(self, guards) -> None:
        """Guards: observers that act only when a value leaves a bound. Each has
        ``kernel_bounds() -> (indices into the value array, bounds)``, meaning "call my observe(k, t)
        after a step that leaves ``not |values[i]| <= bound`` (NaN included) for some i"
        (`divergence.DivergenceGuard`); the kernel tests that after every step in C."""
        pairs = [ob.kernel_bounds() for ob in guards]
        idx = np.ascontiguousarray(
            np.concatenate([np.asarray(i, np.intp) for i, _ in pairs] or [np.zeros(0, np.intp)])
        )
        top = np.ascontiguousarray(np.concatenate([np.asarray(b, float) for _, b in pairs] or [np.zeros(0)]))
        self._keep += [idx, top]
        self.k.n_bounds = len(idx)
        self.k.bound_idx, self.k.bound_max = idx.ctypes.data_as(_PI), top.ctypes.data_as(_PD)

    def paces(self, timer) -> bool:
        """True for a `RealTimeTimer` on its default clock (the kernel's CLOCK_MONOTONIC)."""
        return type(timer) is RealTimeTimer and timer.clock is time.perf_counter

    def pace_with(self, timer) -> None:
        """Pace in C with a started `RealTimeTimer`'s settings and state (synced back by `drain`).
        A run(k, k_end) waits for tick k_end's deadline before it returns: the last step's too."""
        self.timer = timer
        k = self.k
        k.rt, k.catch_up, k.max_consecutive_misses = 1, timer.catch_up, timer.max_consecutive_misses
        k.factor, k.tolerance, k.spin, k.rt_t0 = timer.factor, timer.tolerance, timer.spin, timer.t0
        self._lat, self._jit, self._miss = np.zeros(RT_BUFFER), np.zeros(RT_BUFFER), np.zeros(FIRST_MISSES)
        k.latency, k.jitter = self._lat.ctypes.data_as(_PD), self._jit.ctypes.data_as(_PD)
        k.miss_times, k.rt_cap = self._miss.ctypes.data_as(_PD), RT_BUFFER
        for name in ("wall0", "misses", "consecutive", "max_consecutive", "slip"):
            setattr(k, name, getattr(timer, name))
        k.wake, k.t_last = timer.wake, timer.t_last
        k.miss_cap = max(0, len(self._miss) - len(timer.miss_times))  # the C writes at most this many

    def drain(self) -> None:
        """Hand what the kernel recorded and measured to the recorder and the timer."""
        k = self.k
        if self.recorder is not None:
            self.recorder.n_rows = k.rec_n
        timer = self.timer
        if timer is not None:
            n = k.rt_n
            timer.latency += self._lat[:n].tolist()
            timer.jitter += self._jit[:n].tolist()
            timer.miss_times += self._miss[: k.miss_n].tolist()
            for name in ("wall0", "misses", "consecutive", "max_consecutive", "slip"):
                setattr(timer, name, getattr(k, name))
            timer.wake, timer.t_last = k.wake, k.t_last
            k.rt_n = k.miss_n = 0
            k.miss_cap = max(0, len(self._miss) - len(timer.miss_times))  # the C writes at most this many

    def run(self, k: int, k_end: int, catch_sigint: bool) -> tuple[int, int]:
        """Steps k .. k_end - 1 (see kernel.c escmrac_run): (code, ticks completed)."""
        code = self.lib.escmrac_run(
            ctypes.byref(self.k), k, k_end, ctypes.byref(self._k_out), int(catch_sigint)
        )
        return code, self._k_out.value

    def floor(self, k: int, k_end: int) -> None:
        """The benchmark floor: the same FMI calls with no connection logic (escmrac_floor)."""
        if self.lib.escmrac_floor(ctypes.byref(self.k), k, k_end):
            raise SimulationError("the floor loop: an FMI call failed")

    def raise_failure(self) -> None:
        k = self.k
        plan = self.ex.ordered_plans[k.fail_slave]
        fmi = 3 if getattr(plan.slave, "fmi_version", 2) == 3 else 2
        self.ex.fail(plan.slave, FUNCTIONS[fmi][k.fail_fn], k.fail_status, k.fail_time)


def _fn_addr(fn) -> int:
    return ctypes.cast(getattr(fn, "raw", fn), c_void_p).value  # FMI 3.0: slave.Fmi3Call.raw


__all__ = ["Kernel", "LOOPS", "choose", "compile_kernel", "library", "unavailable"]
