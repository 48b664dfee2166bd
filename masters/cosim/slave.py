"""One FMU instance as the master drives it (libcosim's "slave"): fmpy's FMU2Slave or FMU3Slave,
the prepared value-reference arrays, typed start values, and the logger callback that keeps each
instance's last messages for error reports.

FMI 3.0 co-simulation FMUs are driven like FMI 2.0 ones: their variables carry the master's type
names (`structure.fmi_types`: Float64 -> Real, Int32 -> Integer; the other FMI 3.0 types keep
theirs), and their hot functions are called with FMI 2.0's arguments through :class:`Fmi3Call`
(which adds the value counts and fmi3DoStep's out-arguments); the compiled kernel calls the C
functions (``.raw``) with FMI 3.0's own signatures. Error reports name the FMI 3.0 function."""

from __future__ import annotations

import ctypes
import itertools
import logging
import os
import weakref
from collections import deque
from typing import Any, Mapping

import numpy as np

from . import algorithm as alg
from ..structure.check import non_finite_refused
from .fmu_cache import prepared_fmu
from ..structure import fmi_types as types

log = logging.getLogger("escmrac.fmu")

#: the live LogSinks by their id (each sink's instances pass it back as componentEnvironment)
_SINKS: "weakref.WeakValueDictionary[int, LogSink]" = weakref.WeakValueDictionary()
_sink_ids = itertools.count(1)


def _dispatch(env, instance, status, category, message) -> None:
    """The one logger behind fmpy's native proxy (FMI 2.0): the message goes to the sink whose
    id the FMU passed back as componentEnvironment. The proxy has one process-wide slot; were it
    a sink's own logger, the FMUs of every other sink (e.g. a loaded system's, after a newer run
    elsewhere in the process) would log into that one, and their errors would lose their text."""
    sink = _SINKS.get(env or 0)
    if sink is not None:
        sink.take(instance, status, message)
    else:  # an FMU on someone else's callbacks (e.g. fmpy's defaults): logged, not kept
        _log_message(*_decoded(instance, message), status)


def _decoded(instance: bytes | None, message: bytes | None) -> tuple[str, str]:
    name = instance.decode("utf-8", "replace") if instance else "?"
    return name, message.decode("utf-8", "replace") if message else ""


def _log_message(name: str, text: str, status: int) -> None:
    # Errors end up in the SimulationError message (LogSink.last); warnings are worth showing as
    # they come (e.g. a controller alarm); the rest is debug output.
    level = logging.WARNING if status in (1, 2) else logging.DEBUG
    # many FMUs (these among them) begin their messages with their instance name: not twice
    log.log(level, "%s", text if text.startswith(f"{name}: ") else f"{name}: {text}")


_DISPATCH = None  # fmi2CallbackLoggerTYPE(_dispatch), made at first use (fmpy imports lazily)


def _dispatcher():
    global _DISPATCH
    if _DISPATCH is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE  # start-up time (fmpy)

        _DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)  # alive for the process: the proxy keeps it
    return _DISPATCH


def claim_logger_proxy(callbacks=None) -> None:
    """Point fmpy's proxy slot at the dispatcher (again: other code, e.g. fmpy's default
    callbacks, may have pointed it elsewhere) and, given ``callbacks``, route them through it."""
    from fmpy.fmi2 import fmi2CallbackFunctions  # start-up time (fmpy)
    from fmpy.logging import addLoggerProxy  # start-up time (fmpy)

    target = callbacks if callbacks is not None else fmi2CallbackFunctions()
    target.logger = _dispatcher()
    addLoggerProxy(ctypes.byref(target))


#: fmi2Status names by value (fmi3Status has the same values)
STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")


# --- FMU logging ---------------------------------------------------------------------------------


class LogSink:
    """fmi2CallbackLogger: keeps the last messages per instance, forwards to `logging`."""

    def __init__(self):
        from fmpy import calloc, free  # start-up time (fmpy)
        from fmpy.fmi2 import (  # start-up time (fmpy)
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.messages: dict[str, deque] = {}
        self.id = next(_sink_ids)
        _SINKS[self.id] = self
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.componentEnvironment = self.id
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # formats the variadic arguments natively (fmpy's proxy)
            claim_logger_proxy(self.callbacks)
        except Exception:  # pragma: no cover - proxy missing on exotic platforms
            self._logger = fmi2CallbackLoggerTYPE(self._log)  # keep a reference (GC)
            self.callbacks.logger = self._logger

    def _log(self, env, instance, status, category, message):
        self.take(instance, status, message)

    def take(self, instance: bytes | None, status: int, message: bytes | None) -> None:
        """Keep one message of an instance (the last ones end up in a SimulationError) and log it."""
        name, text = _decoded(instance, message)
        self.messages.setdefault(name, deque(maxlen=20)).append((status, text))
        _log_message(name, text, status)

    def fmi3_logger(self, instance: str):
        """fmi3LogMessageCallback for one instance (FMI 3.0 passes no instance name, and the
        message comes formatted)."""
        name = instance.encode("utf-8")
        return lambda env, status, category, message: self._log(env, name, status, category, message)

    def last(self, instance: str) -> str:
        msgs = self.messages.get(instance)
        if not msgs:
            return ""
        worst = max(s for s, _ in msgs)
        for s, text in reversed(msgs):
            if s == worst:
                return text.strip().splitlines()[-1] if text.strip() else ""
        return ""


# --- one FMU instance ------------------------------------------------------------------------

FMI_TRUE = ctypes.c_int(1)  # fmi2True (noSetFMUStatePriorToCurrentPoint)


#: FMI 2.0 function -> its FMI 3.0 twin.
FMI3_FUNCTIONS = {
    **{
        accessor(t.name, 2): accessor(t.name, 3)  # fmi2GetReal -> fmi3GetFloat64, ... (the type table)
        for t in types.TYPES.values()
        if t.fmi2 is not None and t.name != "Enumeration"  # FMI 2.0's Enumerations are Integers
        for accessor in (types.getter, types.setter)
    },
    "fmi2DoStep": "fmi3DoStep",
    "fmi2Instantiate": "fmi3InstantiateCoSimulation",
    "fmi2Terminate": "fmi3Terminate",
    "fmi2FreeInstance": "fmi3FreeInstance",
}


class Fmi3Call:
    """An FMI 3.0 function called with its FMI 2.0 twin's arguments (the Python loop's shape):
    getters/setters get the value count (= nvr, scalars; ``counted``: the length of the value
    buffer, which holds every element of array variables), fmi3DoStep its four out-arguments.
    ``raw`` is the C function itself (for the kernel), ``__name__`` its FMI 3.0 name."""

    def __init__(self, fn, name: str, counted: bool = False):
        self.raw, self.__name__ = fn, name
        if counted:
            self._call = lambda c, vr, n, buf: fn(c, vr, n, buf, len(buf))
        elif name == "fmi3DoStep":
            flags = [ctypes.c_bool() for _ in range(3)]
            last = ctypes.c_double()
            tail = (*(ctypes.byref(f) for f in flags), ctypes.byref(last))
            yes = ctypes.c_bool(True)
            self._call = lambda c, t, h, _no_set: fn(c, t, h, yes, *tail)
        else:
            self._call = lambda c, vr, n, buf: fn(c, vr, n, buf, n)

    def __call__(self, *args):
        return self._call(*args)


class Slave:
    """One FMU instance (fmpy ``FMU2Slave`` or ``FMU3Slave``) plus the prepared value-reference arrays."""

    def __init__(self, name: str, fmu_path: str, step_multiple: int = 1):
        self.name = name
        self.fmu_path = os.fspath(fmu_path)
        self.step_multiple = int(step_multiple)
        if self.step_multiple < 1:
            raise ValueError(
                f"component {name}: step multiple must be a positive integer, got {step_multiple}"
            )
        self.unzipdir, md = prepared_fmu(self.fmu_path, name)
        self.model_description = md
        self.fmi_version = 3 if md.fmiVersion.startswith("3") else 2
        refusal = types.clock_refusal(md, f"component {name}: {os.path.basename(self.fmu_path)}")
        if refusal:
            raise ValueError(refusal)
        self.variables = {v.name: v for v in md.modelVariables}
        if self.fmi_version == 3:  # the master's type names (copies: fmpy's description stays as read)
            self.variables = {n: types.fmi2_typed(v) for n, v in self.variables.items()}
        self.inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self.step_dependencies = alg.output_dependencies(md)
        self.initial_dependencies = alg.output_dependencies(md, initial=True)
        self.fmu = self.create_fmu()
        self.instantiated = False
        self.c = None
        #: `snapshot` right after the instance was created (kept by reusable executions only)
        self.fresh: tuple | None = None
        self._snapshot_vrs: dict[str, list[int]] | None = None

    def create_fmu(self):
        """fmpy's object for this FMU's co-simulation interface (`model_exchange` makes the
        Model Exchange one)."""
        from fmpy.fmi2 import FMU2Slave  # fmpy is imported at first use (as before: the CLI's start)
        from fmpy.fmi3 import FMU3Slave  # (same reason)

        md = self.model_description
        if md.coSimulation is None:
            raise ValueError(
                f"component {self.name}: {os.path.basename(self.fmu_path)} has no CoSimulation "
                "interface (run it as a Model Exchange component: docs/master.md)"
            )
        return self.fmpy_instance(FMU2Slave, FMU3Slave, md.coSimulation)

    def fmpy_instance(self, fmi2_class, fmi3_class, interface):
        """fmpy's ``fmi2_class`` or ``fmi3_class`` (by the FMU's FMI version) for its
        ``interface`` (the model description's coSimulation or modelExchange)."""
        cls = fmi3_class if self.fmi_version == 3 else fmi2_class
        return cls(
            guid=self.model_description.guid,
            unzipDirectory=self.unzipdir,
            modelIdentifier=interface.modelIdentifier,
            instanceName=self.name,
        )

    def fmi_name(self, function: str) -> str:
        """The name of FMI 2.0 function ``function`` in this FMU's FMI version."""
        return FMI3_FUNCTIONS.get(function, function) if self.fmi_version == 3 else function

    # FMI functions with their ctypes signatures as fmpy declared them
    def fn(self, name):
        fn = self.fmu._functions[self.fmi_name(name)]
        return Fmi3Call(fn, self.fmi_name(name)) if self.fmi_version == 3 else fn

    def raw(self, name):
        """A fresh pointer to an FMI function (named as in FMI 2.0) without argtypes, for the hot
        loop: callers pass ready ctypes objects, which saves ~0.5 µs of argument conversion per
        call. FMI 3.0: the function wrapped in :class:`Fmi3Call`."""
        fn = self.fmu.dll[self.fmi_name(name)]
        fn.restype = ctypes.c_int
        fn.argtypes = None
        return Fmi3Call(fn, self.fmi_name(name)) if self.fmi_version == 3 else fn

    def ctype(self, typ: str):
        """The C type of one value of type ``typ`` (the master's name) in this FMU's FMI version
        (FMI 2.0: fmi2Integer = fmi2Boolean = int)."""
        if self.fmi_version == 3:
            return types.fmi_type(typ).ctype3
        return {"Real": ctypes.c_double, "String": ctypes.c_char_p}.get(typ, ctypes.c_int)

    def typed_fn(self, typ: str, get: bool):
        """The raw getter (``get``) or setter of type ``typ``, called ``fn(c, vr, nvr, buf)``
        (FMI 3.0: nValues = len(buf), every element of array variables; :class:`Fmi3Call`)."""
        name = (types.getter if get else types.setter)(typ, self.fmi_version)
        fn = self.fmu.dll[name]  # a fresh function object: its argtypes are ours
        fn.restype = ctypes.c_int
        head = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t, ctypes.c_void_p]
        tail = [ctypes.c_void_p] * (typ == "Binary") + [ctypes.c_size_t] * (self.fmi_version == 3)
        fn.argtypes = head + tail
        if typ == "Binary":  # fmi3GetBinary/SetBinary take the value sizes too
            return _BinaryCall(fn, name)
        return Fmi3Call(fn, name, counted=True) if self.fmi_version == 3 else _Named(fn, name)

    def shape(self, name: str) -> tuple[int, ...]:
        """Dimensions of variable ``name`` (() for a scalar)."""
        return types.shape(self.variables[name])

    def elements(self, name: str) -> list[str]:
        """``name`` itself, or ``name[1]``, ``name[2]``, ... for an array variable."""
        return types.element_names(name, self.shape(name))

    def instantiate(self, sink: LogSink) -> None:
        # loggingOn: pythonfmu forwards the slaves' messages only when it is set
        if self.fmi_version == 3:
            self.fmu.instantiate(loggingOn=True, logMessage=sink.fmi3_logger(self.name))
        else:
            self.fmu.instantiate(callbacks=sink.callbacks, loggingOn=True)
        self.instantiated = True
        self.c = self.fmu.component

    def setup_experiment(self, start_time: float, stop_time: float | None) -> None:
        """FMI 2.0 only (fmi2SetupExperiment); FMI 3.0 takes the times on entering Initialization Mode."""
        if self.fmi_version == 2:
            self.fmu.setupExperiment(None, start_time, stop_time)

    def enter_initialization_mode(self, start_time: float, stop_time: float | None) -> None:
        """FMI 3.0: fmi3EnterInitializationMode(toleranceDefined = false, 0, startTime,
        stopTimeDefined, stopTime); FMI 2.0: fmi2EnterInitializationMode."""
        if self.fmi_version == 3:
            self.fmu.enterInitializationMode(tolerance=None, startTime=start_time, stopTime=stop_time)
        else:
            self.fmu.enterInitializationMode()

    def terminate(self) -> None:
        getattr(self.fmu, self.fmi_name("fmi2Terminate"))(self.c)

    def free_instance(self) -> None:
        getattr(self.fmu, self.fmi_name("fmi2FreeInstance"))(self.c)

    @property
    def can_get_set_state(self) -> bool:
        """canGetAndSetFMUstate (FMI 2.0) / canGetAndSetFMUState (FMI 3.0) of its CoSimulation."""
        return bool(getattr(self.model_description.coSimulation, "canGetAndSetFMUstate", False))

    def get_state(self):
        """fmi2GetFMUstate / fmi3GetFMUState: a new FMU state (free it with `free_state`)."""
        return self.fmu.getFMUState() if self.fmi_version == 3 else self.fmu.getFMUstate()

    def set_state(self, state) -> None:
        if self.fmi_version == 3:
            self.fmu.setFMUState(state)
        else:
            self.fmu.setFMUstate(state)

    def free_state(self, state) -> None:
        if self.fmi_version == 3:
            self.fmu.freeFMUState(state)
        else:
            self.fmu.freeFMUstate(state)

    def reset(self) -> None:
        """fmi2Reset / fmi3Reset (fmpy raises on a status above warning)."""
        self.fmu.reset()

    def snapshot(self) -> tuple | None:
        """Every scalar number the FMU exposes (variables of every numeric type but time), read
        through the FMI getters; None if a getter refuses. A reset instance must show the same
        values as a fresh one (`Execution.rearm`)."""
        if self._snapshot_vrs is None:
            by_type: dict[str, list[int]] = {}
            for v in self.variables.values():
                if v.type in types.NUMERIC and v.causality != "independent" and not types.shape(v):
                    by_type.setdefault(v.type, []).append(v.valueReference)
            self._snapshot_vrs = by_type
        out = []
        try:
            for typ, vrs in self._snapshot_vrs.items():
                t = types.fmi_type(typ)
                values = getattr(self.fmu, "get" + (t.fmi3 if self.fmi_version == 3 else t.fmi2))(vrs)
                out.append(np.asarray(values, dtype=float))
        except Exception:
            return None
        return tuple(out)

    def variable(self, name: str):
        v = self.variables.get(name)
        if v is None:
            raise ValueError(
                f"component {self.name}: no variable {name!r} in {os.path.basename(self.fmu_path)}"
            )
        if v.type not in types.TYPES:
            raise ValueError(
                f"component {self.name}: {name} is an FMI {self.fmi_version}.0 {v.type} variable; the "
                f"master transfers {', '.join(types.TYPES)}"
            )
        return v

    def feedthrough(self, output: str) -> bool:
        return alg.has_feedthrough(self.step_dependencies, output, len(self.inputs))

    def depends_initially(self, output: str) -> bool:
        return alg.has_feedthrough(self.initial_dependencies, output, len(self.inputs))

    def set_starts(self, values: Mapping[str, Any]) -> None:
        """Set start values / parameters before or during initialization, each typed by its
        variable (an array variable takes a sequence or a string of space-separated values): all
        checked and converted first (ValueError naming the first bad one, nothing set), then one
        FMI call per type (a run sets ~80 parameters)."""
        calls: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            setter, vr, converted = self._start_value(name, value)
            vrs, all_values = calls.setdefault(setter, ([], []))
            vrs.append(vr)
            all_values.extend(converted)
        for setter, (vrs, all_values) in calls.items():
            getattr(self.fmu, setter)(vrs, all_values)

    def _start_value(self, name: str, value) -> tuple[str, int, list]:
        """(the FMI setter's name, the value reference, the values converted) for `set_starts`."""
        v = self.variable(name)
        if v.causality in ("output", "calculatedParameter", "independent") or v.variability == "constant":
            raise ValueError(f"component {self.name}: {name} ({v.causality}, {v.variability}) cannot be set")
        if v.causality == "structuralParameter":
            raise ValueError(
                f"component {self.name}: {name} is a structural parameter; the master does not "
                "change an FMU's structure (FMI 3.0 Configuration Mode)"
            )
        n = int(np.prod(self.shape(name), dtype=np.int64))
        try:
            values = _as_sequence(value, n, v.type)
            if v.type == "Real" and any(non_finite_refused(v, x) for x in values):
                raise ValueError(
                    "not a finite number"
                    + (
                        " (only a variable whose default is infinite takes INF)"
                        if str(value).strip().lower() != "nan"
                        else ""
                    )
                )
            t = types.fmi_type(v.type)
            convert = (
                float
                if t.floating
                else {"Boolean": _as_bool, "String": str, "Binary": _as_bytes}.get(v.type, _as_int)
            )
            return (
                "set" + (t.fmi3 if self.fmi_version == 3 else t.fmi2),
                v.valueReference,
                [convert(x) for x in values],
            )
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"component {self.name}: bad value {value!r} for {name} ({v.type}): {exc}"
            ) from None


class _Named:
    """An FMI 2.0 function under its name (``__name__``), as :class:`Fmi3Call` carries FMI 3.0's."""

    def __init__(self, fn, name: str):
        self.raw, self.__name__ = fn, name

    def __call__(self, *args):
        return self.raw(*args)


class _BinaryCall(_Named):
    """fmi3GetBinary/fmi3SetBinary called ``fn(c, vr, nvr, (sizes, values))``."""

    def __call__(self, c, vr, n, buf):
        sizes, values = buf
        return self.raw(c, vr, n, sizes, values, len(values))


def _as_sequence(value, n: int, typ: str) -> list:
    """The values of a scalar (n = 1 and not a sequence) or an array start value."""
    if isinstance(value, (list, tuple, np.ndarray)):
        values = list(np.asarray(value).ravel().tolist())
    elif n != 1 and isinstance(value, str) and typ not in ("String", "Binary"):
        values = value.split()
    else:
        values = [value]
    if len(values) != n:
        raise ValueError(f"{len(values)} value(s) for {n} element(s)")
    return values


def _as_bytes(value) -> bytes:
    """A Binary value: bytes as they are, a string as hex digits (as FMI 3.0 start values)."""
    if isinstance(value, (bytes, bytearray)):
        return bytes(value)
    return bytes.fromhex(str(value).strip())


def _as_int(value) -> int:
    if isinstance(value, str):
        return int(value.strip())
    f = float(value)
    if f != int(f):
        raise ValueError("not an integer")
    return int(f)


def _as_bool(value) -> bool:
    if isinstance(value, str):
        s = value.strip().lower()
        if s in ("true", "1"):
            return True
        if s in ("false", "0"):
            return False
        raise ValueError("not a Boolean (true/false/1/0)")
    return bool(value)
