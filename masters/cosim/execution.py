"""The execution: FMUs instantiated with fmpy, initialized together, stepped on integer ticks.

One :class:`Execution` owns the FMU instances of one run of a system (libcosim's "execution").
Life cycle::

    ex = Execution(system, step_size=1e-3, algorithm="gauss-seidel")   # extract, load, prepare
    ex.initialize()          # setupExperiment, start values, Initialization Mode exchange
    ex.step()                # one macro step t_k -> t_{k+1}
    ex.close()               # terminate, free, remove the extracted FMUs

or everything at once with :func:`run_system` / :func:`run_ssp` (the stable API).

Time is an integer tick count k; t_k = t_0 + k h is computed from k (never accumulated), so
t_20000 is exactly 20000 h. A component with step multiple m is stepped at the ticks k ≡ 0
(mod m) with step size m h, reading its inputs there (multi-rate). Its sampled-and-held outputs
(direct feedthrough) are published right after that step (Gauss-Seidel); its end-of-step values,
which belong to t_k + m h, only when the master reaches t_k + m h, so no reader ever sees a value
from its future. Jacobi publishes all of a slow component's outputs at the end of its step, as
libcosim does.

Speed (the per-step cost is what the benchmarks measure): every value that crosses a connection,
or is recorded, lives in one float64 array. Each FMU gets one batched ``fmi2GetReal`` writing
straight into its slice of that array (a ctypes view), and one ``fmi2SetReal`` from an input
buffer filled by ``numpy.take`` with a precomputed index map (the connections), followed by
``factor * v + offset`` only where a connection has a linear transformation or unit conversion.
The raw ctypes functions are called directly; statuses are checked inline.

Errors: an FMU returning fmi2Discard/Error/Fatal stops the run with a :class:`SimulationError`
naming the component, the FMI function, the simulation time and the FMU's last log message.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import time as _time
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from . import algorithm as alg
from ..structure import fmi_types
from ..errors import AlgebraicLoopError, SimulationError
from .interrupts import DeferredInterrupt
from .names import split_name  # re-exported (__all__)
from .fmu_cache import clear_fmu_cache, prepared_fmu  # public here since 0.1

# this module's short names for slave's public ones
from .slave import FMI_TRUE as _TRUE, STATUS_NAMES as _STATUS, LogSink as _LogSink, Slave, log
from . import loops, stepping
from . import model_exchange as me
from .loops import DEFAULT_LOOP_ITERATIONS, DEFAULT_LOOP_TOLERANCE
from . import kernel as _kernel
from .observers import Recorder, run_metadata
from .divergence import DivergenceGuard


# --- the view of a system this module needs --------------------------------------------------
# ``escmrac.masters.structure.reader`` (reading/validation) produces `System` objects; the execution
# reads only these attributes, so systems built in code (tests) work the same.


def _system_components(system):
    comps = system.components
    return list(comps.values()) if isinstance(comps, Mapping) else list(comps)


def _system_connections(system):
    return list(system.connections)


def _default_experiment(system) -> tuple[float | None, float | None, float | None]:
    """(start_time, stop_time, step_size) from the system, each None if absent."""
    de = getattr(system, "default_experiment", None)
    if de is None:
        return (
            getattr(system, "start_time", None),
            getattr(system, "stop_time", None),
            getattr(system, "step_size", None),
        )
    if isinstance(de, Mapping):
        return de.get("start_time"), de.get("stop_time"), de.get("step_size")
    return (getattr(de, "start_time", None), getattr(de, "stop_time", None), getattr(de, "step_size", None))


def _parameters(component) -> dict[str, Any]:
    params = getattr(component, "parameters", None) or {}
    if isinstance(params, Mapping):
        return dict(params)
    out = {}
    for p in params:  # sequence of objects with name/value or (name, value) pairs
        if isinstance(p, tuple):
            out[p[0]] = p[1]
        else:
            out[p.name] = p.value
    return out


@dataclass
class _Port:
    """A prepared batch of one type for one slave."""

    vr: Any  # ctypes array of value references
    n: int
    buf: Any  # ctypes array (typed) the FMU reads/writes
    view: np.ndarray | None  # numpy view of buf (its FMI type; None for String/Binary)
    text: bool = False  # String/Binary: buf holds bytes, moved through Execution.text, not the value array
    binary: bool = False  # Binary: buf is (sizes, pointers)
    floating: bool = False  # Float32/Float64: set without rounding to an integer
    kind: int = fmi_types.KIND_FMI2_INT  # kernel.c's kind of the values in buf


@dataclass
class _Plan:
    slave: Slave
    mult: int
    h: float
    cp: Any = None  # ctypes.c_void_p of the instance (raw functions take ready ctypes arguments)
    h_c: Any = None  # ctypes.c_double(h)
    out_nc: Any = None  # ctypes.c_size_t(out_n)
    in_nc: Any = None
    # outputs (and recorded variables): Real straight into the global array
    get_real: Any = None
    out_vr: Any = None
    out_n: int = 0
    out_buf: Any = None
    out_other: list = field(default_factory=list)  # [(get_fn, _Port, global slice)]
    # inputs
    set_real: Any = None
    in_vr: Any = None
    in_n: int = 0
    in_buf: Any = None
    in_view: np.ndarray | None = None
    src: np.ndarray | None = None  # indices into the global array for each Real input (stepping)
    src0: np.ndarray | None = None  # the same, always the current values (initialization)
    factor: np.ndarray | None = None
    offset: np.ndarray | None = None
    in_other: list = field(default_factory=list)  # [(set_fn, _Port, src, src0)]
    do_step: Any = None
    # slow components only: end-of-step values published when the master reaches their end time
    late_real: tuple | None = None  # (raw get_fn, c_size_t n, vr, buf)
    late_other: list = field(default_factory=list)


class Execution:
    """A running system: see the module docstring."""

    def __init__(
        self,
        system,
        *,
        step_size: float | None = None,
        start_time: float | None = None,
        stop_time: float | None = None,
        algorithm: str = alg.GAUSS_SEIDEL,
        start_values: Mapping[str, Any] | None = None,
        record: Sequence[str] | None = None,
        loop_tolerance: float | None = DEFAULT_LOOP_TOLERANCE,
        loop_max_iterations: int = DEFAULT_LOOP_ITERATIONS,
        loop_relaxation: float = 1.0,
        model_exchange: Sequence[str] = (),
        solver: "me.SolverSettings | None" = None,
    ):
        self.system = system
        #: components run as Model Exchange whatever the system says (`model_exchange.interface`)
        self.model_exchange = tuple(model_exchange)
        self.solver = solver
        self._set_loop_settings(loop_tolerance, loop_max_iterations, loop_relaxation)
        self._set_times(start_time, stop_time, step_size)
        self._set_algorithm(algorithm)
        self.k = 0
        self.state = "created"
        #: a reusable execution (`rearm`) keeps each FMU's values right after instantiation
        self.reusable = False
        self._unreadable: set[str] = set()  # components whose values cannot be read after instantiation
        self._log = _LogSink()
        self.slaves: dict[str, Slave] = {}
        try:
            self._load(start_values or {}, record)
        except BaseException:
            self.close()
            raise

    def _set_times(self, start_time, stop_time, step_size) -> None:
        """Start, stop and step of the run (None: the system's DefaultExperiment), validated."""
        de_start, de_stop, de_step = _default_experiment(self.system)
        self.start_time = float(start_time if start_time is not None else (de_start or 0.0))
        step = step_size if step_size is not None else de_step
        if step is None:
            raise ValueError(
                "no step size: give one (--step-size) or a DefaultExperiment stepSize in the SSD"
            )
        self.step_size = float(step)
        if not (self.step_size > 0 and math.isfinite(self.step_size)):
            raise ValueError(f"step size must be positive and finite, got {step}")
        stop = stop_time if stop_time is not None else de_stop
        self.stop_time = None if stop is None else float(stop)
        if not math.isfinite(self.start_time):
            raise ValueError(f"start time must be finite, got {self.start_time}")
        if self.stop_time is not None and not math.isfinite(self.stop_time):
            raise ValueError(f"stop time must be finite, got {self.stop_time}")
        if self.stop_time is not None and self.stop_time < self.start_time:
            raise ValueError(f"stop time {self.stop_time} is before the start time {self.start_time}")

    def _set_algorithm(self, algorithm: str) -> None:
        if algorithm not in alg.ALGORITHMS:
            raise ValueError(f"unknown algorithm {algorithm!r} (choose from {', '.join(alg.ALGORITHMS)})")
        self.algorithm = algorithm
        if getattr(self, "links", None) is not None:  # (again, on a rearmed execution)
            self._schedule()

    def _set_loop_settings(self, tolerance, max_iterations, relaxation) -> None:
        """How algebraic loops are solved (None tolerance: refused, `AlgebraicLoopError`)."""
        if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"loop tolerance must be positive and finite, got {tolerance}")
        if int(max_iterations) != max_iterations or max_iterations < 1:
            raise ValueError(f"loop iterations must be a positive integer, got {max_iterations}")
        if not (math.isfinite(relaxation) and 0 < relaxation <= 1):
            raise ValueError(f"loop relaxation must be in (0, 1], got {relaxation}")
        self.loop_tolerance, self.loop_max_iterations = tolerance, int(max_iterations)
        self.loop_relaxation = float(relaxation)

    def _schedule(self) -> None:
        names = list(self.slaves)
        self.schedule = alg.schedule(
            self.algorithm,
            names,
            self.links,
            lambda link: self.slaves[link.src].feedthrough(link.output),
            solve_loops=self.loop_tolerance is not None,
        )
        #: Gauss-Seidel with delayed links: each step starts by copying the values the delayed read
        gauss_seidel = self.schedule.algorithm == alg.GAUSS_SEIDEL
        self.keeps_previous_values = gauss_seidel and bool(self.schedule.delayed)
        for lp in self.schedule.loops:  # what solving a loop needs, checked before anything runs
            cycle = [_link_tuple(self.links[i]) for i in lp.links]
            for name in lp.order:
                s = self.slaves[name]
                if not s.can_get_set_state:
                    raise AlgebraicLoopError(
                        cycle,
                        f"component {name} cannot get and set its FMU state (its CoSimulation "
                        "canGetAndSetFMUState is not true), which solving the loop by iteration needs; "
                        "break the loop or run it with --algorithm jacobi",
                    )
                if s.step_multiple != 1:
                    raise AlgebraicLoopError(
                        cycle, f"component {name} has step multiple {s.step_multiple}: a loop's are 1"
                    )
            for i in lp.tears:
                link = self.links[i]
                if _is_text(self.slaves[link.src], link.output):
                    raise AlgebraicLoopError(
                        cycle,
                        f"{link.src}.{link.output} is a {self.slaves[link.src].variables[link.output].type}: "
                        "only numbers can be iterated",
                    )

    def _set_start_values(self, start_values: Mapping[str, Any]) -> None:
        """The system's parameter bindings, then ``start_values`` ``{"Comp.var": value}``."""
        components = _system_components(self.system)
        self.start_values: dict[str, dict[str, Any]] = {c.name: _parameters(c) for c in components}
        for key, value in start_values.items():
            comp, var = split_name(key, self.slaves)
            self.slaves[comp].variable(var)
            self.start_values[comp][var] = value

    # -- preparation -------------------------------------------------------------------
    def _load(self, start_values: Mapping[str, Any], record: Sequence[str] | None) -> None:
        components = _system_components(self.system)
        unknown = set(self.model_exchange) - {c.name for c in components}
        if unknown:
            raise ValueError(f"model exchange asked for unknown component(s) {', '.join(sorted(unknown))}")
        for comp in components:
            if comp.name in self.slaves:
                raise ValueError(f"two components named {comp.name!r}")
            implementation = getattr(comp, "implementation", me.ANY) or me.ANY
            if comp.name in self.model_exchange:
                implementation = me.MODEL_EXCHANGE
            self.slaves[comp.name] = me.make_slave(
                comp.name,
                comp.fmu_path,
                getattr(comp, "step_multiple", 1) or 1,
                implementation,
                self.solver,
            )
        names = list(self.slaves)
        self._set_start_values(start_values)

        # connections -> links (the algorithm's view) and typed transfers
        self.connections = []
        for c in _system_connections(self.system):
            sc, sv, ec, ev = c.start_component, c.start_connector, c.end_component, c.end_connector
            for comp, var in ((sc, sv), (ec, ev)):
                if comp not in self.slaves:
                    raise ValueError(f"connection {sc}.{sv} -> {ec}.{ev}: unknown component {comp!r}")
                self.slaves[comp].variable(var)
            if self.slaves[ec].variables[ev].causality != "input":
                raise ValueError(f"connection {sc}.{sv} -> {ec}.{ev}: {ev} is not an input of {ec}")
            factor, offset = getattr(c, "factor", 1.0), getattr(c, "offset", 0.0)
            factor = 1.0 if factor is None else float(factor)
            offset = 0.0 if offset is None else float(offset)
            self._check_connection(sc, sv, ec, ev, factor != 1.0 or offset != 0.0)
            self.connections.append((sc, sv, ec, ev, factor, offset))
        self.links = [alg.Link(sc, sv, ec, ev) for sc, sv, ec, ev, _, _ in self.connections]
        self._schedule()
        self.init_order = alg.initialization_order(
            names, self.links, lambda link: self.slaves[link.src].depends_initially(link.output)
        )

        # the variables fetched after every step: connected sources + recorded variables
        if record is None:
            record = [f"{n}.{o}" for n, s in self.slaves.items() for o in s.outputs]
        recorded: list[tuple[str, str]] = []
        fetch: dict[str, list[str]] = {n: [] for n in names}
        for sc, sv, *_ in self.connections:
            if sv not in fetch[sc]:
                fetch[sc].append(sv)
        for key in record:
            comp, var = split_name(key, self.slaves)
            self.slaves[comp].variable(var)
            if var not in fetch[comp]:
                fetch[comp].append(var)
            if (comp, var) not in recorded:
                recorded.append((comp, var))
        self._index_values(names, fetch)
        #: recorded columns, one per element of an array (``Comp.x[1]``, ...)
        self.recorded = [f"{c}.{e}" for c, v in recorded for e in self.slaves[c].elements(v)]
        # second half: values at the start of the macro step, for delayed (Jacobi/cut) links
        self.values = np.zeros(2 * max(self.n_values, 1))
        self.text: list[bytes] = [b""] * (2 * len(self.text_index))

    def _check_connection(self, sc: str, sv: str, ec: str, ev: str, transformed: bool) -> None:
        """Equal types and dimensions at both ends; a transformation only between scalar Reals."""
        a, b = self.slaves[sc].variables[sv], self.slaves[ec].variables[ev]
        where = f"connection {sc}.{sv} -> {ec}.{ev}"
        if a.type != b.type:
            raise ValueError(f"{where}: type mismatch: {a.type} -> {b.type}")
        da, db = self.slaves[sc].shape(sv), self.slaves[ec].shape(ev)
        if da != db:
            raise ValueError(
                f"{where}: dimensions {list(da)} -> {list(db)} differ (an array connects whole, "
                "to an array of the same dimensions)"
            )
        if transformed and (a.type != "Real" or da):
            raise ValueError(f"{where}: a linear transformation needs scalar Real ends")

    def _index_values(self, names: Sequence[str], fetch: dict[str, list[str]]) -> None:
        """Where each fetched value lives: `index` (the value array; a slave's scalar Reals
        contiguous), `text_index` (String and Binary values, bytes in `text`); `owner`: element
        key -> (component, variable)."""
        self.index: dict[str, int] = {}
        self.text_index: dict[str, int] = {}
        self.owner: dict[str, tuple[str, str]] = {}
        order: list[tuple[str, str]] = []
        # A slow component (step multiple m > 1) stepped at t_j publishes its sampled-and-held
        # (feedthrough) outputs at once, but its end-of-step values, which belong to t_j + m h,
        # only when the master reaches t_j + m h (libcosim does the same for all its outputs).
        self._late: dict[str, set[str]] = {
            n: {
                v
                for v in fetch[n]
                if not (self.slaves[n].variables[v].causality == "output" and self.slaves[n].feedthrough(v))
            }
            for n in names
            if self.slaves[n].step_multiple > 1
        }
        for n in names:
            s, late = self.slaves[n], self._late.get(n, set())
            reals = [v for v in fetch[n] if _scalar_real(s, v)]
            reals = [v for v in reals if v not in late] + [v for v in reals if v in late]
            others = [v for v in fetch[n] if not _scalar_real(s, v) and not _is_text(s, v)]
            for v in reals + others:
                for e in s.elements(v):
                    self.index[f"{n}.{e}"] = len(order)
                    self.owner[f"{n}.{e}"] = (n, v)
                    order.append((n, e))
            for v in fetch[n]:  # Strings and Binaries pass through as bytes, beside the numbers
                if _is_text(s, v):
                    for e in s.elements(v):
                        self.text_index[f"{n}.{e}"] = len(self.text_index)
                        self.owner[f"{n}.{e}"] = (n, v)
        self.n_values = len(order)
        self._fetch = fetch

    def _real_batch(self, name: str, names: Sequence[str]):
        """(n, value references, ctypes view of their contiguous slice of `values`)."""
        s = self.slaves[name]
        first = self.index[f"{name}.{names[0]}"]
        vr = (ctypes.c_uint * len(names))(*[s.variables[v].valueReference for v in names])
        return len(names), vr, (ctypes.c_double * len(names)).from_buffer(self.values, first * 8)

    def _prepare_plans(self) -> None:
        """ctypes arrays and index maps, once (after instantiation: needs the component pointers)."""
        n = self.n_values
        base = self.values
        by_dst: dict[str, list[tuple[int, int]]] = {s: [] for s in self.slaves}
        for i, (sc, sv, ec, ev, f, o) in enumerate(self.connections):
            by_dst[ec].append(i)
        self.plans: dict[str, _Plan] = {}
        for name, s in self.slaves.items():
            plan = _Plan(
                slave=s, mult=s.step_multiple, h=s.step_multiple * self.step_size, cp=ctypes.c_void_p(s.c)
            )
            plan.h_c = ctypes.c_double(plan.h)
            fetch = self._fetch[name]
            late = self._late.get(name, set())
            reals = [v for v in fetch if _scalar_real(s, v) and v not in late]
            if reals:
                plan.get_real = s.raw("fmi2GetReal")
                plan.out_n, plan.out_vr, plan.out_buf = self._real_batch(name, reals)
                plan.out_nc = ctypes.c_size_t(plan.out_n)
            late_reals = [v for v in fetch if _scalar_real(s, v) and v in late]
            if late_reals:
                n_late, vr, buf = self._real_batch(name, late_reals)
                plan.late_real = (s.raw("fmi2GetReal"), ctypes.c_size_t(n_late), vr, buf)
            # every other type (and Real arrays): one batch per type, element-wise index maps
            for typ in dict.fromkeys(s.variables[v].type for v in fetch if not _scalar_real(s, v)):
                for target, vs in (
                    (plan.out_other, [v for v in fetch if _other(s, v, typ) and v not in late]),
                    (plan.late_other, [v for v in fetch if _other(s, v, typ) and v in late]),
                ):
                    if vs:
                        port = _typed_port(s, vs, typ)
                        index = self.text_index if port.text else self.index
                        idx = [index[f"{name}.{e}"] for v in vs for e in s.elements(v)]
                        target.append((s.typed_fn(typ, get=True), port, idx))
            # inputs, by type; a Real input may be fed by only one connection (validated upstream)
            real_in, real_src, real_src0, fac, off = [], [], [], [], []
            other: dict[str, tuple[list, list, list]] = {}
            for i in by_dst[name]:
                sc, sv, ec, ev, f, o = self.connections[i]
                typ = s.variables[ev].type
                text = _is_text(s, ev)
                index = self.text_index if text else self.index
                src0 = [index[f"{sc}.{e}"] for e in self.slaves[sc].elements(sv)]
                # Gauss-Seidel links cut from the order read the start-of-step snapshot; Jacobi
                # gets the same by setting every input before any doStep.
                half = len(self.text_index) if text else n
                previous = self.keeps_previous_values and i in self.schedule.delayed
                src = [j + (half if previous else 0) for j in src0]
                if _scalar_real(s, ev):
                    real_in.append(ev)
                    real_src.append(src[0])
                    real_src0.append(src0[0])
                    fac.append(f)
                    off.append(o)
                else:
                    lists = other.setdefault(typ, ([], [], []))
                    lists[0].append(ev)
                    lists[1].extend(src)
                    lists[2].extend(src0)
            if real_in:
                # sorted by source, so that inputs fed by one contiguous run of values (and no
                # transformation) can be passed to fmi2SetReal straight from the value array
                order = sorted(range(len(real_in)), key=lambda j: real_src[j])
                real_in, real_src, real_src0, fac, off = (
                    [seq[j] for j in order] for seq in (real_in, real_src, real_src0, fac, off)
                )
                plan.set_real = s.raw("fmi2SetReal")
                plan.in_n = len(real_in)
                plan.in_nc = ctypes.c_size_t(plan.in_n)
                plan.in_vr = (ctypes.c_uint * len(real_in))(*[s.variables[v].valueReference for v in real_in])
                fac, off = np.array(fac), np.array(off)
                contiguous = real_src == list(range(real_src[0], real_src[0] + len(real_src)))
                if contiguous and real_src == real_src0 and not (np.any(fac != 1.0) or np.any(off != 0.0)):
                    plan.in_buf = (ctypes.c_double * len(real_in)).from_buffer(base, real_src[0] * 8)
                else:
                    plan.in_view = np.zeros(len(real_in))
                    plan.in_buf = (ctypes.c_double * len(real_in)).from_buffer(plan.in_view)
                    plan.src = np.array(real_src, dtype=np.intp)
                    plan.src0 = np.array(real_src0, dtype=np.intp)
                    if np.any(fac != 1.0) or np.any(off != 0.0):
                        plan.factor, plan.offset = fac, off
            for typ, (vs, srcs, srcs0) in other.items():
                plan.in_other.append(
                    (
                        s.typed_fn(typ, get=False),
                        _typed_port(s, vs, typ),
                        np.array(srcs, dtype=np.intp),
                        np.array(srcs0, dtype=np.intp),
                    )
                )
            self.plans[name] = plan
        self.ordered_plans = [self.plans[c] for c in self.schedule.order]
        for plan in self.plans.values():
            plan.do_step = plan.slave.raw("fmi2DoStep")
        # The hot loop iterates flat tuples (no attribute lookups per call).
        self._hot = [
            (
                p.mult,
                p.cp,
                p.in_n,
                p.src,
                p.in_view,
                p.factor,
                p.offset,
                p.set_real,
                p.in_vr,
                p.in_buf,
                p.in_other,
                p.do_step,
                p.h_c,
                p.out_n,
                p.get_real,
                p.out_vr,
                p.out_buf,
                p.out_other,
                p,
                p.in_nc,
                p.out_nc,
            )
            for p in self.ordered_plans
        ]
        self._all_every_tick = all(p.mult == 1 for p in self.ordered_plans)
        self._prepare_loops()

    def _prepare_loops(self) -> None:
        """The Gauss-Seidel order with each algebraic loop as one `_LoopPlan` (None: no loops)."""
        self._units = None
        if not self.schedule.loops:
            return
        first = {lp.order[0]: lp for lp in self.schedule.loops}
        inside = {c for lp in self.schedule.loops for c in lp.order}
        self._units = []
        for name in self.schedule.order:
            if name in first:
                lp = first[name]
                tear = []
                for i in sorted(lp.tears):
                    link = self.links[i]
                    tear += [
                        self.index[f"{link.src}.{e}"] for e in self.slaves[link.src].elements(link.output)
                    ]
                self._units.append(
                    _LoopPlan(
                        lp, [self.plans[c] for c in lp.order], np.array(sorted(set(tear)), dtype=np.intp)
                    )
                )
            elif name not in inside:
                self._units.append(self.plans[name])

    # -- FMI life cycle ------------------------------------------------------------------
    def fail(self, slave: Slave, function: str, status: int, t: float | None = None):
        """Raise the `SimulationError` of ``slave``'s FMI ``function`` returning ``status`` at ``t``
        (its last log message appended); the execution is then "failed"."""
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        when = f" at t = {t:.9g} s" if t is not None else ""
        detail = self._log.last(slave.name)
        msg = f"component {slave.name}: {slave.fmi_name(function)} returned {label}{when}"
        if detail:
            msg += f": {detail}"
        self.state = "failed"
        raise SimulationError(msg)

    def _call(self, slave: Slave, function: str, *args, t=None):
        from fmpy.fmi1 import FMICallException  # start-up time (fmpy)

        try:  # a Slave method (FMI version aware) or fmpy's
            return getattr(slave if hasattr(slave, function) else slave.fmu, function)(*args)
        except FMICallException as exc:
            self.fail(slave, exc.function, exc.status, t)
        except SimulationError:
            raise
        except Exception as exc:
            self.state = "failed"
            raise SimulationError(f"component {slave.name}: {function} failed: {exc}") from None

    def initialize(self) -> None:
        """Instantiate, set start values, exchange outputs in Initialization Mode, exit it."""
        if self.state != "created":
            raise RuntimeError(f"initialize() called in state {self.state}")
        t0 = self.start_time
        for s in self.slaves.values():
            if not s.instantiated:  # a rearmed execution keeps the instances it could reset
                self._instantiate(s)
                if self.reusable and s.name not in self._unreadable:
                    s.fresh = s.snapshot()
                    if s.fresh is None:
                        # A getter refused right after instantiation (FMI 2.0 allows none before
                        # Initialization Mode; e.g. the Reference FMUs then refuse every later
                        # call): start from a new instance, and never snapshot this one again.
                        # `rearm` re-creates it for every run instead of resetting it.
                        self._unreadable.add(s.name)
                        self._drop_instance(s)
                        self._log.messages.pop(s.name, None)
                        self._instantiate(s)
            self._call(s, "setup_experiment", t0, self.stop_time, t=t0)
        for name, s in self.slaves.items():
            values = self.start_values[name]
            try:
                s.set_starts(values)
            except ValueError:  # bad value or variable: the caller's input, not an FMU failure
                raise
            except Exception as exc:  # FMI error while setting
                self.state = "failed"
                raise SimulationError(
                    f"component {name}: setting its start values failed "
                    f"({', '.join(f'{var} = {value!r}' for var, value in values.items())}): {exc}"
                ) from None
        for s in self.slaves.values():
            self._call(s, "enter_initialization_mode", t0, self.stop_time, t=t0)
        # A rearmed execution keeps its plan while nothing it holds has changed: the instances (a
        # re-created one has a new pointer), the step size and the algorithm (the schedule).
        key = (self.step_size, self.algorithm, tuple(s.c for s in self.slaves.values()))
        if not (self.reusable and getattr(self, "_plans_key", None) == key):
            self._prepare_plans()
            self._plans_key = key
        for unit in self._units or ():  # a rearmed execution counts this run's sweeps only
            if isinstance(unit, _LoopPlan):
                unit.iterations.clear()
        self._exchange_initial_values(t0)
        for s in self.slaves.values():
            self._call(s, "exitInitializationMode", t=t0)
        for plan in self.plans.values():  # outputs as Step Mode reports them at t0
            self._get(plan, t0)
        self.state = "initialized"

    def _exchange_initial_values(self, t0: float) -> None:
        """Iterate set-inputs/get-outputs in dependency order until the values settle.

        With an acyclic initial-dependency graph one pass in ``init_order`` is exact; the next pass
        verifies it. Cycles (allowed by FMI only if the FMUs resolve them) get up to N + 2 passes.
        """
        n = self.n_values
        for plan in self.plans.values():
            self._get(plan, t0)
        ordered = [self.plans[c] for c in self.init_order]
        limit = len(ordered) + 2
        for _ in range(limit):
            before = self.values[:n].copy()
            text_before = list(self.text)
            for plan in ordered:
                self._set(plan, t0, initial=True)
                self._get(plan, t0)
            if np.array_equal(before, self.values[:n], equal_nan=True) and text_before == self.text:
                return
        changed = [
            k
            for k, i in self.index.items()
            if not (before[i] == self.values[i] or (np.isnan(before[i]) and np.isnan(self.values[i])))
        ]
        self.state = "failed"
        raise SimulationError(
            f"initial values did not settle after {limit} exchanges "
            f"(algebraic loop in Initialization Mode?): {', '.join(changed[:6])}"
        )

    def _get(self, plan: _Plan, t: float, now: bool = True, late: bool = True) -> None:
        if now and plan.out_n:
            st = plan.get_real(plan.cp, plan.out_vr, plan.out_nc, plan.out_buf)
            if st > 1:
                self.fail(plan.slave, "fmi2GetReal", st, t)
        if now and plan.out_other:
            self._get_other(plan, t)
        if late and plan.late_real is not None:
            fn, nc, vr, buf = plan.late_real
            st = fn(plan.cp, vr, nc, buf)
            if st > 1:
                self.fail(plan.slave, "fmi2GetReal", st, t)
        if late and plan.late_other:
            self._get_other(plan, t, plan.late_other)

    def _set(self, plan: _Plan, t: float, initial: bool = False) -> None:
        c = plan.slave.c
        vals = self.values
        if plan.in_n:
            if plan.src is not None:  # else the FMU reads its inputs straight from `values`
                np.take(vals, plan.src0 if initial else plan.src, out=plan.in_view)
                if plan.factor is not None:
                    plan.in_view *= plan.factor
                    plan.in_view += plan.offset
            st = plan.set_real(plan.cp, plan.in_vr, plan.in_nc, plan.in_buf)
            if st > 1:
                self.fail(plan.slave, "fmi2SetReal", st, t)
        for fn, port, src, src0 in plan.in_other:
            if port.text:
                self._set_text(port, src0 if initial else src)
            else:
                _to_port(port, vals[src0 if initial else src])
            st = fn(c, port.vr, port.n, port.buf)
            if st > 1:
                self.fail(plan.slave, fn.__name__, st, t)

    # -- stepping ------------------------------------------------------------------------
    def time_at(self, k: int) -> float:
        """t_k = t_0 + k h from the integer tick (no accumulation)."""
        return self.start_time + k * self.step_size

    @property
    def time(self) -> float:
        return self.time_at(self.k)

    def step(self) -> None:
        """One macro step from t_k to t_{k+1}."""
        if self.state != "initialized":
            raise RuntimeError(f"step() called in state {self.state}")
        self.advance(self.k, self.time_at(self.k))

    def advance(self, k: int, t: float) -> None:
        """The macro step from tick k (t = t_k) by the algorithm, then k + 1 is the tick reached
        (`step` without its state check: the inner loop of `stepping.PythonSteps`)."""
        if self.algorithm == alg.GAUSS_SEIDEL:
            self._step_gauss_seidel(k, t)
        else:
            self._step_jacobi(k, t)
        self.k = k + 1

    def simulate(self, n_steps: int, inner, observers: Sequence, recorder, timer=None, intr=None) -> None:
        """Step an initialized execution from tick 0 to ``n_steps``: the one stepping loop.

        ``inner`` (`stepping.InnerLoop`: the compiled `kernel.Kernel`, or `stepping.PythonSteps`)
        steps between the points where Python must act, and writes the ``recorder``'s rows and
        tests the guards (observers with ``kernel_bounds``) after every step itself. Here: the
        other ``observers`` at their ticks, pacing by a ``timer`` the inner loop cannot pace
        (one step per call), Ctrl-C (``intr``, the run's `DeferredInterrupt`), and raising what
        the inner loop stopped for.
        """
        guards = [ob for ob in observers if hasattr(ob, "kernel_bounds")]
        others = [(ob, max(1, int(ob.every))) for ob in observers if ob is not recorder and ob not in guards]
        inner.record_into(recorder)  # first: the offending sample is among those kept
        inner.guard_with(guards)
        py_timer = None
        if timer is not None:
            if inner.paces(timer):
                inner.pace_with(timer)
            else:
                py_timer = timer  # one step per call, its sleep_until from Python
        catch = stepping.owns_sigint(intr)
        t0, h = self.start_time, self.step_size

        def stopped(code: int, k: int) -> None:
            """Raise what the inner loop stopped for at tick k, if it was not Python's turn."""
            if code == stepping.FAILED:
                inner.raise_failure()
            if code == stepping.REALTIME:
                raise timer.give_up(t0 + k * h, h / timer.factor)
            if code == stepping.INTERRUPTED:
                if intr is not None:
                    intr.check()  # clears the noted Ctrl-C the Python inner loop stopped for
                raise KeyboardInterrupt

        k = 0
        while True:
            stop = n_steps
            for _, every in others:
                stop = min(stop, (k // every + 1) * every)
            if py_timer is not None:
                stop = min(stop, k + 1)
            if not catch:
                stop = min(stop, k + stepping.SAFE_CHUNK)
            k_start = k
            while True:
                code, k = inner.run(k, stop, catch)
                self.k = k
                inner.drain()
                if code != stepping.FULL:
                    break
            stopped(code, k)
            if code == stepping.GUARD:
                for ob in guards:
                    ob.observe(k, t0 + k * h)  # the guard that sees its bound crossed raises
            if intr is not None:
                intr.check()
            if k > k_start:
                t = t0 + k * h
                for ob, every in others:
                    if not k % every:
                        ob.observe(k, t)
                if py_timer is not None:
                    py_timer.sleep_until(t)
            if k >= n_steps:
                break

    def _step_gauss_seidel(self, k: int, t: float) -> None:
        if self._units is not None:
            return self._step_with_loops(k, t)
        vals = self.values
        if self.keeps_previous_values:
            n = self.n_values
            vals[n : 2 * n] = vals[:n]
            if self.text:
                n = len(self.text_index)
                self.text[n:] = self.text[:n]
        take = vals.take
        tc = ctypes.c_double(t)
        one = _TRUE
        for (
            mult,
            c,
            in_n,
            src,
            in_view,
            factor,
            offset,
            set_real,
            in_vr,
            in_buf,
            in_other,
            do_step,
            h,
            out_n,
            get_real,
            out_vr,
            out_buf,
            out_other,
            p,
            in_nc,
            out_nc,
        ) in self._hot:
            if mult != 1:
                self._step_slow(p, k, t)
                continue
            if in_n:
                if src is not None:
                    take(src, out=in_view)
                    if factor is not None:
                        in_view *= factor
                        in_view += offset
                st = set_real(c, in_vr, in_nc, in_buf)
                if st > 1:
                    self.fail(p.slave, "fmi2SetReal", st, t)
            if in_other:
                self._set_other(p, t)
            st = do_step(c, tc, h, one)
            if st > 1:
                self.fail(p.slave, "fmi2DoStep", st, t)
            if out_n:
                st = get_real(c, out_vr, out_nc, out_buf)
                if st > 1:
                    self.fail(p.slave, "fmi2GetReal", st, t + p.h)
            if out_other:
                self._get_other(p, t + p.h)

    def _step_with_loops(self, k: int, t: float) -> None:
        """A Gauss-Seidel step whose order holds algebraic loops (`loops`)."""
        if self.keeps_previous_values:
            n = self.n_values
            self.values[n : 2 * n] = self.values[:n]
            if self.text:
                n = len(self.text_index)
                self.text[n:] = self.text[:n]
        for unit in self._units:
            if isinstance(unit, _LoopPlan):
                self._solve_loop(unit, t)
            elif unit.mult != 1:
                self._step_slow(unit, k, t)
            else:
                self._step_one(unit, t)

    def _step_one(self, p: _Plan, t: float) -> None:
        self._set(p, t)
        st = p.do_step(p.cp, ctypes.c_double(t), p.h_c, _TRUE)
        if st > 1:
            self.fail(p.slave, "fmi2DoStep", st, t)
        self._get(p, t + p.h)

    def _solve_loop(self, unit: "_LoopPlan", t: float) -> None:
        """One macro step of an algebraic loop: iterate sweeps from the FMUs' states at t until
        the torn values are a fixed point (`loops.solve`)."""
        vals, tear = self.values, unit.tear
        slaves = [p.slave for p in unit.plans]
        states = []
        try:
            for s in slaves:
                states.append(self._call(s, "get_state", t=t))

            def sweep(x):
                vals[tear] = x
                for s, state in zip(slaves, states):
                    self._call(s, "set_state", state, t=t)
                for p in unit.plans:
                    self._step_one(p, t)
                return vals[tear].copy()

            try:
                n = loops.solve(
                    sweep,
                    vals[tear].copy(),
                    tolerance=self.loop_tolerance,
                    max_iterations=self.loop_max_iterations,
                    relaxation=self.loop_relaxation,
                )
            except loops.NotConverged as exc:
                self.state = "failed"
                raise SimulationError(
                    f"algebraic loop {unit.label(self.links)}: no convergence in {exc.iterations} "
                    f"iterations at t = {t:.9g} s: residual {exc.residual:.3g} (tolerance "
                    f"{self.loop_tolerance:g} relative to max(1, |x|))"
                ) from None
            unit.iterations.append(n)
        finally:
            for s, state in zip(slaves, states):
                try:
                    s.free_state(state)
                except Exception:  # pragma: no cover - the instance is freed at close anyway
                    pass

    def loop_metadata(self) -> list[dict]:
        """Per algebraic loop: its components, connections, torn connections and the number of
        iterations (sweeps) each macro step took."""
        out = []
        for unit in self._units or ():
            if isinstance(unit, _LoopPlan):
                its = unit.iterations
                out.append(
                    {
                        "components": list(unit.loop.order),
                        "connections": [_link_name(self.links[i]) for i in unit.loop.links],
                        "torn": [_link_name(self.links[i]) for i in sorted(unit.loop.tears)],
                        "tolerance": self.loop_tolerance,
                        "max_iterations": self.loop_max_iterations,
                        "relaxation": self.loop_relaxation,
                        "iterations_per_step": list(its),
                        "iterations_max": max(its, default=0),
                        "iterations_mean": float(np.mean(its)) if its else 0.0,
                    }
                )
        return out

    def _step_slow(self, p: _Plan, k: int, t: float) -> None:
        """A component with step multiple m > 1 in the Gauss-Seidel order at tick k."""
        m = p.mult
        if not k % m:
            self._set(p, t)
            st = p.do_step(p.cp, ctypes.c_double(t), p.h_c, _TRUE)
            if st > 1:
                self.fail(p.slave, "fmi2DoStep", st, t)
            self._get(p, t + p.h, late=False)
        if not (k + 1) % m:
            self._get(p, t + self.step_size, now=False)

    def _step_jacobi(self, k: int, t: float) -> None:
        # three phases: every input from the values at t_k, then every doStep, then every output
        plans = self.ordered_plans
        if self._all_every_tick:
            due = done = plans
        else:  # slow components: stepped at k ≡ 0, outputs read when their step ends (mod m)
            due = [p for p in plans if p.mult == 1 or not k % p.mult]
            done = [p for p in plans if p.mult == 1 or not (k + 1) % p.mult]
        for p in due:
            self._set(p, t)
        tc = ctypes.c_double(t)
        for p in due:
            st = p.do_step(p.cp, tc, p.h_c, _TRUE)
            if st > 1:
                self.fail(p.slave, "fmi2DoStep", st, t)
        t1 = t + self.step_size
        for p in done:
            self._get(p, t1)

    def _set_other(self, p: _Plan, t: float) -> None:
        vals = self.values
        for fn, port, src, _ in p.in_other:
            if port.text:
                self._set_text(port, src)
            else:
                _to_port(port, vals[src])
            st = fn(p.slave.c, port.vr, port.n, port.buf)
            if st > 1:
                self.fail(p.slave, fn.__name__, st, t)

    def _get_other(self, p: _Plan, t: float, entries=None) -> None:
        vals = self.values
        for fn, port, idx in p.out_other if entries is None else entries:
            st = fn(p.slave.c, port.vr, port.n, port.buf)
            if st > 1:
                self.fail(p.slave, fn.__name__, st, t)
            buf = port.buf
            if port.text:  # copied out now: the FMU's values are valid only until its next call
                text = self.text
                if port.binary:
                    sizes, pointers = buf
                    for j, i in enumerate(idx):
                        text[i] = ctypes.string_at(pointers[j], sizes[j]) if pointers[j] else b""
                    continue
                for j, i in enumerate(idx):
                    text[i] = buf[j] or b""
                continue
            for j, i in enumerate(idx):  # a few discrete values: scalar copies beat numpy here
                vals[i] = buf[j]

    def _set_text(self, port: _Port, src) -> None:
        text = self.text
        if port.binary:  # pointers into the bytes objects of `text`, which keeps them alive
            sizes, pointers = port.buf
            for j, i in enumerate(src):
                sizes[j] = len(text[i])
                pointers[j] = ctypes.cast(ctypes.c_char_p(text[i]), ctypes.c_void_p).value
            return
        for j, i in enumerate(src):
            port.buf[j] = text[i]

    # -- another run on the same instances ------------------------------------------------------
    def rearm(
        self,
        *,
        start_values: Mapping[str, Any] | None = None,
        step_size: float | None = None,
        start_time: float | None = None,
        stop_time: float | None = None,
        algorithm: str | None = None,
    ) -> dict[str, str]:
        """Make this execution ready for another run (state "created") without loading anything.

        Each FMU instance is terminated (after a completed run) and reset (fmi2Reset/fmi3Reset);
        then every value it exposes must equal what it exposed right after its fresh
        instantiation (`Slave.snapshot`). An instance whose reset fails, or differs, or that
        could not be read after instantiation, is freed, and `initialize` instantiates it again
        from the library already loaded. The run's settings are validated as in ``__init__``;
        the value array starts from zeros as in a new execution. Returns {component: why} of
        the instances re-created.
        """
        if not self.reusable:
            raise RuntimeError("rearm() needs an execution made reusable before its first initialize()")
        self._set_times(start_time, stop_time, step_size)
        if algorithm is not None and algorithm != self.algorithm:
            self._set_algorithm(algorithm)
        self._set_start_values(start_values or {})
        recreated = {}
        for s in self.slaves.values():
            if not s.instantiated:
                continue
            why = self._reset(s)
            if why:
                recreated[s.name] = why
                log.info("component %s: instance re-created (%s)", s.name, why)
                self._drop_instance(s)
        self._log.messages.clear()  # error reports name this run's messages only
        self.values[:] = 0.0
        self.text[:] = [b""] * len(self.text)
        self.k = 0
        self.state = "created"
        return recreated

    def _instantiate(self, s: Slave) -> None:
        try:
            s.instantiate(self._log)
        except Exception as exc:
            self.state = "failed"
            detail = self._log.last(s.name)
            raise SimulationError(
                f"component {s.name}: {s.fmi_name('fmi2Instantiate')} failed ({exc})"
                + (f": {detail}" if detail else "")
            ) from None

    @staticmethod
    def _drop_instance(s: Slave) -> None:
        try:
            s.free_instance()
        except Exception:  # it is dropped either way
            pass
        s.instantiated = False
        s.c = None

    def _reset(self, s: Slave) -> str:
        """Reset one instance; "" if it now exposes its freshly instantiated values, else why not."""
        if s.fresh is None:
            return "its values could not be read after instantiation, so a reset cannot be checked"
        try:
            if self.state == "initialized":
                s.terminate()
            s.reset()
            now = s.snapshot()
        except Exception as exc:
            return f"reset failed: {exc}"
        if now is None or not _same_values(now, s.fresh):
            return "after reset its values differ from a fresh instance's"
        return ""

    # -- values ----------------------------------------------------------------------------
    def value(self, name: str) -> float | str:
        """Current value of a fetched variable ``Comp.var`` (connected source or recorded)."""
        i = self.index.get(name)
        if i is None and name in self.text_index:
            return self.text_value(name, self.text[self.text_index[name]])
        if i is None:
            raise KeyError(f"{name} is neither connected nor recorded")
        return float(self.values[i])

    def text_value(self, name: str, raw: bytes) -> str:
        """A String's or Binary's bytes as the results hold them: a String's text (UTF-8), a
        Binary's hex digits."""
        comp, var = self.owner[name]
        if self.slaves[comp].variables[var].type == "Binary":
            return raw.hex()
        return raw.decode("utf-8", "replace")

    def indices(self, names: Iterable[str]) -> np.ndarray:
        return np.array([self.index[n] for n in names], dtype=np.intp)

    # -- teardown ----------------------------------------------------------------------------
    def close(self) -> None:
        """Terminate and free every instance and unload the libraries. Idempotent. (The extracted
        FMUs stay in the process's cache for the next run: :func:`prepared_fmu`.)"""
        errors = []
        for s in getattr(self, "slaves", {}).values():
            if s.instantiated:
                try:
                    if self.state in ("initialized",):
                        s.terminate()
                except Exception as exc:  # keep freeing the others
                    errors.append(f"{s.name}: terminate: {exc}")
                try:
                    s.free_instance()
                except Exception as exc:
                    errors.append(f"{s.name}: free: {exc}")
                s.instantiated = False
            try:
                s.fmu.freeLibrary()
            except Exception:
                pass
        if self.state == "initialized":
            self.state = "closed"
        if errors:
            log.warning("while closing: %s", "; ".join(errors))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _same_values(a: tuple, b: tuple) -> bool:
    """Two `Slave.snapshot` results equal, NaN equal to NaN (the same bytes first: the usual case,
    ~20 times faster than array_equal on these small arrays; -0.0 and NaN payloads then decide)."""
    return len(a) == len(b) and all(
        (x.shape == y.shape and x.tobytes() == y.tobytes()) or np.array_equal(x, y, equal_nan=True)
        for x, y in zip(a, b)
    )


@dataclass
class _LoopPlan:
    """An algebraic loop in the stepping order: its plans, the value-array indices of its torn
    sources, the iterations per macro step so far."""

    loop: alg.Loop
    plans: list
    tear: np.ndarray
    iterations: list = field(default_factory=list)

    def label(self, links) -> str:
        return ", ".join(_link_name(links[i]) for i in self.loop.links)


def _link_tuple(link) -> tuple[str, str, str, str]:
    return (link.src, link.output, link.dst, link.input)


def _link_name(link) -> str:
    return f"{link.src}.{link.output} -> {link.dst}.{link.input}"


def _to_port(port: _Port, values: np.ndarray) -> None:
    """Numbers of the value array into a typed buffer, as kernel.c's to_buf converts them: floats
    as they are (Float32 rounded to nearest), integers and Booleans rounded to the nearest integer."""
    port.view[:] = (values if port.floating else np.rint(values)).astype(port.view.dtype)


def _scalar_real(s: Slave, v: str) -> bool:
    """A scalar Real (Float64): these travel in the contiguous fmi2GetReal/SetReal batches."""
    return s.variables[v].type == "Real" and not s.shape(v)


def _is_text(s: Slave, v: str) -> bool:
    return fmi_types.fmi_type(s.variables[v].type).text


def _other(s: Slave, v: str, typ: str) -> bool:
    return s.variables[v].type == typ and not _scalar_real(s, v)


def _typed_port(s: Slave, names: Sequence[str], typ: str) -> _Port:
    """One batch of variables of type ``typ``: a value buffer with every element of each."""
    vr = (ctypes.c_uint * len(names))(*[s.variables[v].valueReference for v in names])
    n_values = sum(len(s.elements(v)) for v in names)
    kind = fmi_types.fmi_type(typ)
    if typ == "String":
        return _Port(vr=vr, n=len(names), buf=(ctypes.c_char_p * n_values)(), view=None, text=True)
    if typ == "Binary":
        buf = ((ctypes.c_size_t * n_values)(), (ctypes.c_void_p * n_values)())
        return _Port(vr=vr, n=len(names), buf=buf, view=None, text=True, binary=True)
    ctype = s.ctype(typ)  # FMI 3.0: fmi3Int32, fmi3Boolean (one byte), ...; FMI 2.0: int
    buf = (ctype * n_values)()
    return _Port(
        vr=vr,
        n=len(names),
        buf=buf,
        view=np.frombuffer(buf, dtype=np.dtype(ctype)),
        floating=kind.floating,
        kind=kind.kernel if s.fmi_version == 3 else fmi_types.KIND_FMI2_INT,
    )


# --- the stable API ----------------------------------------------------------------------------


@dataclass
class RunResult:
    """What a run produced: sample times, recorded arrays keyed ``"Comp.var"``, metadata."""

    time: np.ndarray
    values: dict[str, np.ndarray]
    metadata: dict

    def __getitem__(self, key: str) -> np.ndarray:
        return self.values[key]

    @property
    def complete(self) -> bool:
        return self.metadata.get("status") == "completed"


def run_system(
    system,
    *,
    stop_time: float | None = None,
    step_size: float | None = None,
    algorithm: str = alg.GAUSS_SEIDEL,
    start_values: Mapping[str, Any] | None = None,
    record: Sequence[str] | None = None,
    output_interval: float | None = None,
    observers: Sequence = (),
    timer=None,
    start_time: float | None = None,
    metadata: Mapping[str, Any] | None = None,
    divergence_bounds: Mapping[str, float] | None = None,
    guard: bool = True,
    loop: str | None = None,
    loop_tolerance: float | None = DEFAULT_LOOP_TOLERANCE,
    loop_max_iterations: int = DEFAULT_LOOP_ITERATIONS,
    loop_relaxation: float = 1.0,
    model_exchange: Sequence[str] = (),
    solver: "me.SolverSettings | None" = None,
) -> RunResult:
    """Run ``system`` from its start to ``stop_time`` and return the recorded samples.

    * ``stop_time``, ``step_size``: default to the system's DefaultExperiment.
    * ``algorithm``: ``"gauss-seidel"`` (default, see `escmrac.masters.cosim.algorithm`) or ``"jacobi"``.
    * ``start_values``: ``{"Comp.var": value}`` applied after the system's parameter bindings.
    * ``record``: variables ``"Comp.var"`` to record (default: every output of every component);
      ``output_interval``: seconds between samples, a multiple of the step (default: every step).
    * ``observers``: extra `escmrac.masters.cosim.observers.Observer` objects (progress, monitors).
    * ``timer``: an object with ``start(t0)`` and ``sleep_until(t)``: ``start`` is called once right
      before the first macro step, ``sleep_until(t_{k+1})`` right after each macro step, so a
      real-time pacer starts the step from t_k when the wall clock reaches t_k.
    * ``start_time``: default the DefaultExperiment's (else 0); ``metadata``: extra entries for the
      run metadata (e.g. the SSP path and parameter set, as `run_ssp` adds).
    * ``guard`` (default on): divergence is a failed run — a fetched Real output that is not finite
      or leaves its unit's bound (``divergence_bounds``, default `divergence.BOUNDS`: 1 m, 10 m/s)
      raises `SimulationError` naming it and the time (`escmrac.masters.cosim.divergence`).
    * ``loop``: ``"auto"`` (default; ``$ESCMRAC_LOOP`` if set) steps in the compiled kernel
      (`escmrac.masters.cosim.kernel`) and falls back to the Python loop, saying so once, if no C
      compiler works; ``"kernel"`` or ``"python"`` force one. Both give bit-identical results. A
      system with String or Binary connections or recorded ones always steps in Python.
    * ``loop_tolerance``, ``loop_max_iterations``, ``loop_relaxation``: an algebraic loop under
      Gauss-Seidel (a cycle of direct-feedthrough connections) is solved at every macro step by
      iteration (`escmrac.masters.cosim.loops`: relaxed fixed point, then Newton/Broyden), the
      FMUs rolled back with get/set FMU state between iterations, until every torn value changes
      by at most ``loop_tolerance`` · max(1, |x|); the sweeps per step are in the metadata
      (``algebraic_loops``). ``loop_tolerance=None`` refuses such loops (`AlgebraicLoopError`).
      A system with a loop steps in Python.
    * ``model_exchange``: names of components to run through their Model Exchange interface
      although their FMU has co-simulation too (by default a component runs as the system's
      ssd:Component/@implementation says: ``any`` is co-simulation where the FMU has it, else
      Model Exchange); ``solver``: `model_exchange.SolverSettings` of those (CVode's tolerances).
      A system with a Model Exchange component steps in Python (metadata ``loop_reason``).

    Raises `SimulationError` (with ``.result`` = the samples so far, metadata status "failed") if
    an FMU fails; ValueError for a bad system or arguments. The FMU instances are always freed;
    the extracted FMUs are cached per process and removed at exit (:func:`prepared_fmu`).
    """
    wall0 = _time.perf_counter()
    lib = _kernel.choose(loop)
    with DeferredInterrupt() as intr:  # Ctrl-C: stop at a step boundary, never inside an FMU
        ex = Execution(
            system,
            step_size=step_size,
            start_time=start_time,
            stop_time=stop_time,
            algorithm=algorithm,
            start_values=start_values,
            record=record,
            loop_tolerance=loop_tolerance,
            loop_max_iterations=loop_max_iterations,
            loop_relaxation=loop_relaxation,
            model_exchange=model_exchange,
            solver=solver,
        )
        return run_execution(
            ex,
            lib,
            intr,
            wall0=wall0,
            output_interval=output_interval,
            observers=observers,
            timer=timer,
            metadata=metadata,
            divergence_bounds=divergence_bounds,
            guard=guard,
        )


def run_execution(
    ex: Execution,
    lib,
    intr: DeferredInterrupt,
    *,
    wall0: float,
    output_interval: float | None = None,
    observers: Sequence = (),
    timer=None,
    metadata: Mapping[str, Any] | None = None,
    divergence_bounds: Mapping[str, float] | None = None,
    guard: bool = True,
    keep: bool = False,
) -> RunResult:
    """One run of an execution in state "created": initialize, step to its stop time (through the
    kernel ``lib``, or Python when it is None), observe, and return the result (`run_system`).
    ``keep``: leave the instances alive for `Execution.rearm` (a `LoadedSystem`) instead of
    closing the execution."""
    recorder = Recorder(ex.recorded, output_interval)
    observers = [recorder, *observers]
    if guard:  # after the recorder: the offending sample is among those kept
        observers.insert(1, DivergenceGuard(divergence_bounds))
    # numpy warnings of a diverging FMU (overflow, NaN) would only repeat what the guard reports
    quiet = np.errstate(all="ignore") if guard else contextlib.nullcontext()
    error: BaseException | None = None
    try:
        if ex.stop_time is None:
            raise ValueError(
                "no stop time: give one (--stop-time) or a DefaultExperiment stopTime in the SSD"
            )
        n_steps = steps_between(ex.start_time, ex.stop_time, ex.step_size)
        for s in ex.slaves.values():
            if s.step_multiple > max(n_steps, 1):
                raise ValueError(
                    f"component {s.name}: step multiple {s.step_multiple} makes its step "
                    f"({s.step_multiple * ex.step_size:.6g} s) longer than the run "
                    f"({ex.stop_time - ex.start_time:.6g} s): it would never step"
                )
        recorder.check_size(n_steps, ex.step_size)
        intr.check()
        ex.initialize()
        intr.check()
        for ob in observers:
            ob.start(ex, n_steps)
        due = [(ob, max(1, int(ob.every))) for ob in observers]
        for ob, every in due:
            ob.observe(0, ex.start_time)
        if timer is not None:
            timer.start(ex.start_time)
        with quiet:
            inner = _kernel.Kernel(lib, ex) if _in_kernel(ex, lib) else stepping.PythonSteps(ex, intr)
            ex.simulate(n_steps, inner, observers, recorder, timer, intr)
        intr.check()
    except BaseException as exc:
        error = exc
    finally:
        status = (
            "completed"
            if error is None
            else ("interrupted" if isinstance(error, KeyboardInterrupt) else "failed")
        )
        for ob in observers:
            try:
                ob.stop(ex, status)
            except Exception as exc:  # an observer must not hide the run's own error
                log.warning("observer %s: %s", type(ob).__name__, exc)
        if not keep:
            ex.close()
    meta = run_metadata(
        ex,
        status=status,
        wall_time=_time.perf_counter() - wall0,
        error=None if error is None else str(error),
        extra=metadata,
    )
    meta["loop"] = "kernel" if _in_kernel(ex, lib) else "python"
    exchanged = [n for n, s in ex.slaves.items() if me.is_model_exchange(s)]
    if exchanged and lib is not None:
        meta["loop_reason"] = f"Model Exchange components step in Python: {', '.join(exchanged)}"
    for name, s in ex.slaves.items():
        meta["components"][name].update(me.metadata(s))
    if ex.schedule.loops:
        meta["algebraic_loops"] = ex.loop_metadata()
    result = RunResult(time=recorder.time(), values=recorder.arrays(), metadata=meta)
    if error is None and intr.pending:  # Ctrl-C after the last step: the result is complete
        error = KeyboardInterrupt()
    if error is not None:
        if ex.state != "created" or isinstance(error, SimulationError):
            try:  # what was recorded before the failure, marked as such
                error.result = result
            except AttributeError:  # pragma: no cover - exceptions without a __dict__
                pass
        raise error
    return result


def _in_kernel(ex: Execution, lib) -> bool:
    """Whether the kernel steps ``ex``: it moves numbers only, solves no algebraic loops, and
    steps co-simulation FMUs only (a Model Exchange component's step is CVode in Python)."""
    return (
        lib is not None
        and not ex.text_index
        and not ex.schedule.loops
        and not any(me.is_model_exchange(s) for s in ex.slaves.values())
    )


#: Most macro steps one run may take (10^9: about 6 h at the FMUs' ~20 µs per step).
MAX_STEPS = 10**9


def steps_between(start: float, stop: float, h: float) -> int:
    """Number of macro steps N with t_N = stop; stop - start must be a whole number of steps,
    at most :data:`MAX_STEPS`."""
    if not (math.isfinite(start) and math.isfinite(stop) and math.isfinite(h) and h > 0):
        raise ValueError(f"start time {start}, stop time {stop} and step size {h} must be finite (step > 0)")
    n = (stop - start) / h
    if not n <= MAX_STEPS:
        raise ValueError(
            f"{stop - start:.6g} s in steps of {h:.6g} s is {n:.3g} steps, above the limit of "
            f"{MAX_STEPS:.0e} steps per run (a larger step size or a shorter stop time)"
        )
    k = int(round(n))
    if abs(n - k) > 1e-9 * max(1.0, abs(n)):
        raise ValueError(f"stop time {stop} - start time {start} is not a whole number of steps of {h}")
    return k


def run_ssp(path, parameter_set: str | None = None, **kw) -> RunResult:
    """Open an ``.ssp`` archive or ``.ssd`` file/folder and run it: :func:`run_system` arguments.

    The archive is extracted to a private temporary folder that is removed afterwards.
    """
    from ..structure import reader as ssp  # start-up time (lxml)

    extra = {
        "ssp": os.path.abspath(os.fspath(path)),
        "parameter_set": parameter_set,
        **(kw.pop("metadata", None) or {}),
    }
    with ssp.open_system(path, parameter_set) as system:
        problems = ssp.check_system(system)
        if problems:
            raise ValueError(f"{path}: " + "; ".join(problems))
        return run_system(system, metadata=extra, **kw)


__all__ = [
    "MAX_STEPS",
    "Execution",
    "RunResult",
    "SimulationError",
    "clear_fmu_cache",
    "prepared_fmu",
    "run_system",
    "run_ssp",
    "split_name",
    "steps_between",
]
