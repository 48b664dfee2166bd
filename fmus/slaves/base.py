"""Shared base class of the escmrac pythonfmu slaves (FMI 2.0 co-simulation).

A slave is a thin adapter: it declares its variables, builds the wrapped model from its
parameters, and maps ``doStep`` onto the model's step. This base class does the rest:
value storage, FMI getters/setters, outputs that are right in Initialization Mode, a complete
modelDescription.xml (units, start values, ModelStructure/Outputs dependencies and
InitialUnknowns, which pythonfmu does not write), and FMU state get/set/serialize.

Declaring a slave (the API other code builds on; keep it stable)
----------------------------------------------------------------
Subclass :class:`EscmracSlave` in a module with a name unique within the build (the FMU imports
it as ``<name>_<bundle hash>``: `escmrac.fmus.toolchain.bundle`), set the class attributes and implement
the hooks::

    class ContactEnvironment(EscmracSlave):
        model_identifier = "ContactEnvironment"      # modelName, modelIdentifier, .fmu name
        description = "f_e = k_e x + d_e v"
        variable_step = True                         # canHandleVariableCommunicationStepSize

        def declare(self):                           # called once by __init__
            self.parameter("k_e", 2.0, unit="N/m", description="stiffness")
            self.input("x1", 0.0, unit="m", description="position, direction 1")
            self.output("fe1", unit="N", description="force",
                        feedthrough=("x1",),          # ModelStructure/Outputs dependencies
                        initial=("x1", "k_e"))        # InitialUnknowns (default: feedthrough)

        def build(self):                             # parameters -> model objects
            self.model = LinearContact(self["k_e"], ...)

        def evaluate(self):                          # Initialization Mode: outputs from inputs
            self.set_outputs(("fe1",), self.model.force(...))

        def advance(self, t, h):                     # doStep(t, h); return False to refuse
            self.evaluate()

        def model_state(self):                       # JSON-able state beyond the variables
            return {}

        def restore_model_state(self, state):
            pass

Rules the base class implements:

* ``self[name]`` reads any variable's current value; ``self.set_outputs(names, values)``
  writes outputs (``float``/``int`` conversion included).
* ``self.defer(fn, names)`` (in ``advance``): ``fn()`` writes the outputs ``names`` only when
  one of them (or the FMU state) is read, so outputs no importer reads cost nothing. ``fn``
  must depend only on the model state ``advance`` left (not on inputs set after it).
* ``feedthrough`` lists the inputs an output depends on *at a communication point*
  (direct feedthrough in stepping). ``()`` (the default) declares ``dependencies=""``: the
  output is an end-of-step value that does not respond to inputs set after the step.
  ``initial`` lists the inputs and parameters the output depends on in Initialization Mode
  (default: the feedthrough inputs); every output is an InitialUnknown (``initial="calculated"``,
  so by FMI 2.0 it carries no start value).
* Parameters are ``variability="fixed"`` (settable until ``exitInitializationMode``);
  Boolean/Integer/String outputs are ``discrete``, Real outputs ``continuous``.
* Before the first ``doStep`` every get recomputes stale outputs: ``build()`` if a parameter
  changed, then ``evaluate()`` if anything changed. After initialization outputs change only
  in ``do_step`` (FMI 2.0 forbids reading an output after setting an input before the next
  ``doStep``).
* ``advance`` returning ``False`` makes ``fmi2DoStep`` return ``fmi2Discard`` (pythonfmu turns a
  raised exception into ``fmi2Fatal``: the importer must stop); log why with
  ``self.log(msg, Fmi2Status.error)``. A refusal that leaves the instance usable raises
  :class:`FmuRefusal`, which the FMI guard (`escmrac.fmus.toolchain.guard`, the Linux FMUs' entry library)
  reports as ``fmi2Error``; the guard also refuses calls outside the FMI 2.0 state machine
  (doStep outside Step Mode, a second terminate, a step size <= 0) and hands out its own
  FMU-state tokens, so a freed or foreign state is ``fmi2Error``, never a dangling pointer.
* FMU state = every variable's value + ``model_state()`` + mode and time; JSON only.

Two defects of pythonfmu 0.7.0's C++ library (``PySlaveInstance.cpp``) corrupt the importer's
heap; this class neutralises them (regression tests: ``tests/fmus/test_fmus_memory.py``). 0.7.0 is
the newest release; 0.6.x finds only classes declared ``class X(Fmi2Slave)`` and has the
second defect too.

* ``findClass`` runs at every ``fmi2Instantiate``: it re-executes the slave module's source with
  the module's namespace as globals and a fresh dict as locals, then releases the namespace, a
  *borrowed* reference (``PyModule_GetDict``). Each instantiation so takes one
  reference the namespace does not own; the generated Modelica slave modules hold about five, so
  their fifth instance in a process freed the module namespace under the live module (segfaults,
  ``corrupted double-linked list``, impossible ``AttributeError`` later). Defining the slave
  class in that re-execution calls :meth:`EscmracSlave.__init_subclass__`, which gives the
  namespace back the reference (:func:`_pin_reexecuted_namespace`).
* ``handle_py_exception`` (any exception raised into pythonfmu: it becomes ``fmi2Fatal``)
  releases the instance, its class and its log queue, and ``fmi2FreeInstance`` decrements
  them again: a double free. Every entry point pythonfmu calls (``do_step``, the getters and
  setters, ...) hands such an exception over through :meth:`EscmracSlave._fatal`, which adds the
  three references the second decrement takes and turns queued log messages into the exception
  text (pythonfmu would otherwise log them with the exception still set). The importer still
  gets ``fmi2Fatal`` with the reason; the instance is freed at ``fmi2FreeInstance``. State
  (de)serialization (called on the class, no instance to compensate) never raises.

A third one is in the library's unloading: at process exit the C++ static ``shared_ptr`` that
holds the library's ``PyState`` is destroyed first, then the library destructor assigns
``nullptr`` to it again (``finalizePythonInterpreter``): a use-after-free of its 128-byte
control block in every process that instantiated a pythonfmu FMU (valgrind: "Invalid read ...
finalizePythonInterpreter ... _dl_fini ... block of size 128 free'd"), which glibc sometimes
reports as ``corrupted double-linked list`` at exit. (``dlclose`` never unloads the library:
its ``STB_GNU_UNIQUE`` symbols make it non-deletable.) The first instance pythonfmu creates
registers an ``atexit`` hook that calls every loaded library's exported
``finalizePythonInterpreter``, which empties that pointer while it is alive
(:func:`_finalize_pythonfmu_libraries`).
"""

from __future__ import annotations

import atexit
import ctypes
import datetime
import functools
import importlib
import inspect
import json
import math
import os
import sys
import uuid
from dataclasses import dataclass
from typing import Any, Iterable, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu.enums import Fmi2Status
from pythonfmu.fmi2slave import Fmi2Slave

from ... import __version__
from ..models.units import BASE_UNIT_ORDER, UNITS, unit_definitions  # noqa: F401 (re-exported)


_TYPES = {float: "Real", int: "Integer", bool: "Boolean", str: "String"}


@dataclass
class Variable:
    name: str
    type: str  # Real | Integer | Boolean | String
    causality: str  # parameter | input | output
    variability: str
    description: str
    unit: str | None = None
    start: Any = None
    feedthrough: tuple[str, ...] = ()
    initial_dependencies: tuple[str, ...] | None = None
    value_reference: int = -1


def format_value(type_: str, value) -> str:
    if type_ == "Real":
        value = float(value)
        if math.isinf(value):
            return "INF" if value > 0 else "-INF"  # xs:double lexical form
        return repr(value)
    if type_ == "Boolean":
        return "true" if value else "false"
    return str(int(value)) if type_ == "Integer" else str(value)


def _coerce(type_: str, value):
    if type_ == "Real":
        return float(value)
    if type_ == "Integer":
        return int(value)
    if type_ == "Boolean":
        return bool(value)
    return str(value)


def tick(t: float, h: float) -> int:
    """Communication-point index k = round(t / h) (time kept as an integer count of steps)."""
    return int(round(t / h))


def tick_time(t: float, h: float) -> float:
    """End of the step doStep(t, h): (k + 1) h on the grid t = k h, else t + h.

    (k + 1) h is bit-identical to the monolithic loop's sample time, t + h is not always.
    """
    k = tick(t, h)
    if abs(k * h - t) <= 1e-9 * max(1.0, abs(t)):
        return (k + 1) * h
    return t + h


_PIN_MARK = "__escmrac_pythonfmu_pin__"

# A bare reference-count increment (no owner): it balances a decrement pythonfmu makes without
# owning the reference. Keeping the object in a container instead would be wrong: the container
# releases its reference again at teardown (measured with valgrind: a use-after-free at exit).
_py_incref = ctypes.pythonapi.Py_IncRef
_py_incref.argtypes = [ctypes.py_object]
_py_incref.restype = None

#: The methods pythonfmu's C++ calls on an instance (each hands exceptions over via _fatal).
ENTRY_POINTS = (
    "setup_experiment",
    "enter_initialization_mode",
    "exit_initialization_mode",
    "do_step",
    "terminate",
    "get_real",
    "get_integer",
    "get_boolean",
    "get_string",
    "set_real",
    "set_integer",
    "set_boolean",
    "set_string",
    "_get_fmu_state",
    "_set_fmu_state",
)


def _pin_reexecuted_namespace(cls) -> None:
    """Give back the module-namespace reference pythonfmu 0.7.0's findClass will drop.

    Called when ``cls`` is created. findClass executes the module source again with the module
    namespace as globals and a separate locals dict; a normal import executes it with locals ==
    globals. Only a top-level class statement in that re-execution pins (once per execution,
    marked in its locals), so the count matches findClass's ``Py_DECREF`` exactly.
    """
    if cls.__qualname__ != cls.__name__:
        return  # not a module-level class
    frame = sys._getframe(1)
    while frame is not None and not (
        frame.f_code.co_name == "<module>" and frame.f_globals.get("__name__") == cls.__module__
    ):
        frame = frame.f_back
    if frame is None:
        return
    glob, loc = frame.f_globals, frame.f_locals
    module = sys.modules.get(cls.__module__)
    if (
        loc is glob
        or not isinstance(loc, dict)
        or _PIN_MARK in loc
        or module is None
        or getattr(module, "__dict__", None) is not glob
    ):
        return
    loc[_PIN_MARK] = True
    _py_incref(glob)


class _DlPhdrInfo(ctypes.Structure):
    _fields_ = [("addr", ctypes.c_void_p), ("name", ctypes.c_char_p)]  # leading fields of dl_phdr_info


_exit_hook_registered = False


def _loaded_libraries() -> list[str]:
    """Paths of the shared objects loaded in this process (glibc ``dl_iterate_phdr``)."""
    names: list[str] = []

    @ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_DlPhdrInfo), ctypes.c_size_t, ctypes.c_void_p)
    def visit(info, size, data):
        name = info.contents.name
        if name:
            names.append(os.fsdecode(name))
        return 0

    ctypes.CDLL(None).dl_iterate_phdr(visit, None)  # no dlopen inside: it holds the loader lock
    return names


def _finalize_pythonfmu_libraries() -> None:
    """Empty every loaded pythonfmu library's PyState pointer before the exit-time destructors.

    Runs from Python's ``atexit``. Safe in a Python host, where the libraries did not initialise
    Python: their PyState thread has already ended, ``finalizePythonInterpreter`` only joins it
    and frees the state. (Had a library initialised Python, this runs inside the finalization it
    started, after it emptied its own pointer: a no-op.) Found by symbol, so this also covers
    libraries whose instantiation failed and files already deleted (``RTLD_NOLOAD`` matches
    the loaded object by name).
    """
    for name in _loaded_libraries():
        try:
            lib = ctypes.CDLL(name, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
            finalize = lib.finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        finalize.argtypes, finalize.restype = [], None
        finalize()


def _register_exit_hook() -> None:
    """Once per process, on the first instance pythonfmu creates (Linux: the defect is in its .so)."""
    global _exit_hook_registered
    if not _exit_hook_registered and sys.platform.startswith("linux"):
        atexit.register(_finalize_pythonfmu_libraries)
        _exit_hook_registered = True


def _guard_entry_point(method):
    """Wrap a subclass's override of an entry point so its exceptions go through _fatal."""
    if getattr(method, "_escmrac_guarded", False):
        return method

    @functools.wraps(method)
    def guarded(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except BaseException as exc:
            raise self._fatal(exc)

    guarded._escmrac_guarded = True
    return guarded


class FmuFatalError(RuntimeError):
    """An error raised into pythonfmu (reported to the importer as fmi2Fatal), made safe by _fatal."""


class FmuRefusal(ValueError):
    """A refused call that leaves the instance as it was (a set on an output or on a fixed
    parameter, a value reference of another type, a state of another FMU). Raised into pythonfmu
    like any exception; the FMI guard in front of pythonfmu's library (`escmrac.fmus.toolchain.guard`)
    finds this class's name in the message and reports fmi2Error instead of fmi2Fatal."""


class EscmracSlave(Fmi2Slave):
    """Base of every escmrac slave; see the module docstring for how to declare one."""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        _pin_reexecuted_namespace(cls)
        for name in ENTRY_POINTS:
            if name in cls.__dict__:
                setattr(cls, name, _guard_entry_point(cls.__dict__[name]))

    model_identifier: str = ""
    description: str = ""
    variable_step: bool = True
    default_experiment = None  # pythonfmu attribute; ours is `default_step`/`default_stop`
    default_step: float = 1e-3
    default_stop: float = 20.0
    author = "escmrac contributors"
    license = "MIT"
    version = __version__

    # -- construction -------------------------------------------------------------------
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # pythonfmu's C++ passes its logger's address; instances made in Python do not.
        self._in_pythonfmu = "logger" in kwargs
        cls = type(self)
        # pythonfmu's __init__ sets these to None on the instance; restore the class values.
        self.modelName = cls.model_identifier or cls.__name__
        self.description, self.author, self.license, self.version = (
            cls.description,
            cls.author,
            cls.license,
            cls.version,
        )
        self.variables: list[Variable] = []
        self._by_name: dict[str, Variable] = {}
        self.values: dict[str, Any] = {}
        self._names: list[str] = []  # value reference -> name
        self._types: list[str] = []
        self._vrs_of_type: dict[str, set[int]] = {t: set() for t in _TYPES.values()}
        self._real_inputs: dict[int, str] = {}  # value reference -> name
        self._real_outputs: list[str] = []  # checked finite after every step (never returned with OK)
        self._nonfinite_refused = False  # a step or initialization was refused for a non-finite output
        self._discarded = (
            False  # the last step returned fmi2Discard (the adapter's fault: no step succeeds again)
        )
        self._real_names: dict[int, str] = {}  # value reference -> name, every Real variable
        self._parameter_names: list[str] = []
        self.mode = "instantiated"  # instantiated | initialization | step | terminated
        self.start_time = 0.0
        self.time = 0.0
        self._params_changed = True
        self._built_params: dict | None = None
        self._stale = True
        self._deferred = None  # see defer()
        self._deferred_names: tuple[str, ...] = ()
        self._deferred_vrs: frozenset[int] = frozenset()
        self._deferred_vr_sets: dict[tuple[str, ...], frozenset[int]] = {}
        self.declare()
        if self._in_pythonfmu:
            _register_exit_hook()

    def declare(self) -> None:  # pragma: no cover - every slave overrides
        raise NotImplementedError

    def build(self) -> None:
        """Create the wrapped model from the current parameter values."""

    def evaluate(self) -> None:
        """Set the outputs for the current inputs, without advancing (Initialization Mode)."""

    def advance(self, t: float, h: float) -> bool | None:  # pragma: no cover
        raise NotImplementedError

    def model_state(self) -> dict:
        return {}

    def restore_model_state(self, state: dict) -> None:
        pass

    # -- declarations -------------------------------------------------------------------
    def _add(self, var: Variable) -> Variable:
        if var.name in self._by_name:
            raise ValueError(f"{self.modelName}: variable {var.name!r} declared twice")
        if var.unit is not None and var.unit not in UNITS:
            raise ValueError(f"{self.modelName}: unit {var.unit!r} of {var.name!r} not in UNITS")
        var.value_reference = len(self.variables)
        self.variables.append(var)
        self._by_name[var.name] = var
        self._names.append(var.name)
        self._types.append(var.type)
        self._vrs_of_type[var.type].add(var.value_reference)
        if var.causality == "parameter":
            self._parameter_names.append(var.name)
        if var.type == "Real":
            self._real_names[var.value_reference] = var.name
            if var.causality == "input":
                self._real_inputs[var.value_reference] = var.name
            elif var.causality == "output":
                self._real_outputs.append(var.name)
        self.values[var.name] = var.start
        return var

    @staticmethod
    def _type_of(start, type_: str | None) -> str:
        if type_:
            return type_
        return _TYPES[type(start)]

    def parameter(
        self, name: str, start, *, unit: str | None = None, description: str, type: str | None = None
    ) -> Variable:
        t = self._type_of(start, type)
        return self._add(Variable(name, t, "parameter", "fixed", description, unit, _coerce(t, start)))

    def input(
        self, name: str, start=0.0, *, unit: str | None = None, description: str, type: str | None = None
    ) -> Variable:
        t = self._type_of(start, type)
        variability = "continuous" if t == "Real" else "discrete"
        return self._add(Variable(name, t, "input", variability, description, unit, _coerce(t, start)))

    def output(
        self,
        name: str,
        *,
        unit: str | None = None,
        description: str,
        type: str = "Real",
        feedthrough: Sequence[str] = (),
        initial: Sequence[str] | None = None,
    ) -> Variable:
        variability = "continuous" if type == "Real" else "discrete"
        var = Variable(
            name,
            type,
            "output",
            variability,
            description,
            unit,
            _coerce(type, 0),
            tuple(feedthrough),
            None if initial is None else tuple(initial),
        )
        return self._add(var)

    # -- value access -------------------------------------------------------------------
    def __getitem__(self, name: str):
        if self._deferred is not None:
            self._run_deferred()
        return self.values[name]

    def defer(self, fn, names: Sequence[str]) -> None:
        """Run ``fn()``, which writes the outputs ``names``, before one of them is read next.

        Until then ``values`` holds their previous values; every reader (getters, ``self[name]``,
        FMU state) runs ``fn`` first when it reads one of them.
        """
        names = tuple(names)
        if self._deferred is not None and names != self._deferred_names:
            self._run_deferred()  # a pending fn for other outputs: their values first
        vrs = self._deferred_vr_sets.get(names)
        if vrs is None:
            vrs = self._deferred_vr_sets[names] = frozenset(self._by_name[n].value_reference for n in names)
        self._deferred, self._deferred_names, self._deferred_vrs = fn, names, vrs

    def _run_deferred(self) -> None:
        fn, self._deferred = self._deferred, None
        fn()

    def set_outputs(self, names: Iterable[str], values: Iterable) -> None:
        v = self.values
        for name, value in zip(names, values):
            v[name] = float(value)

    def _refresh(self) -> None:
        """Bring outputs up to date with inputs/parameters before the first doStep."""
        if self._deferred is not None:
            self._run_deferred()
        if self._params_changed:
            self._build()
        self.evaluate()
        self._stale = False

    def _parameter_values(self) -> dict:
        values = self.values
        return {name: values[name] for name in self._parameter_names}

    def _build(self) -> None:
        self.build()
        self._built_params = self._parameter_values()
        self._params_changed = False

    def _get(self, vrs, type_: str) -> list:
        if self._stale:
            self._refresh()
        if self._deferred is not None:
            self._run_deferred()
        if not self._vrs_of_type[type_].issuperset(vrs):
            raise FmuRefusal(f"{self.modelName}: value references {list(vrs)} are not all {type_} variables")
        names, values = self._names, self.values
        return [values[names[vr]] for vr in vrs]

    def _set(self, vrs, new_values, type_: str) -> None:
        values = self.values
        names, types = self._names, self._types
        for vr, value in zip(vrs, new_values):
            if vr >= len(names) or types[vr] != type_:
                raise FmuRefusal(f"{self.modelName}: value reference {vr} is not a {type_} variable")
            var = self.variables[vr]
            if var.causality == "output":
                raise FmuRefusal(f"{self.modelName}: output {var.name!r} cannot be set")
            if var.causality == "parameter":
                if self.mode in ("step", "terminated"):
                    raise FmuRefusal(
                        f"{self.modelName}: parameter {var.name!r} is fixed after initialization"
                    )
                if type_ == "Real" and math.isnan(float(value)):  # as the native FMUs
                    raise FmuRefusal(f"{self.modelName}: parameter {var.name} = NaN")
                self._params_changed = True
            values[names[vr]] = _coerce(type_, value)
        if self.mode != "step":
            self._stale = True

    # Entry points called by pythonfmu's C++. Each passes exceptions through _fatal (pythonfmu
    # 0.7.0 double-frees the instance after an exception; see the module docstring).
    def get_real(self, vrs):
        try:
            if not self._stale:
                # fast path of every communication step: one dict lookup per value reference
                if self._deferred is not None and not self._deferred_vrs.isdisjoint(vrs):
                    self._run_deferred()
                names, values = self._real_names, self.values
                try:
                    result = [values[names[vr]] for vr in vrs]
                except KeyError:
                    result = None  # not (all) Real variables: the checked path below says which
                if result is not None:
                    if self._nonfinite_refused:
                        self._refuse_nonfinite(vrs, result)
                    return result
            result = self._get(vrs, "Real")
            if self._nonfinite_refused:
                self._refuse_nonfinite(vrs, result)
            return result
        except BaseException as exc:
            raise self._fatal(exc)

    def _refuse_nonfinite(self, vrs, values) -> None:
        """After a refused non-finite output, a get of it is refused too (never returned with OK)."""
        for vr, value in zip(vrs, values):
            var = self.variables[vr]
            if var.causality == "output" and not math.isfinite(value):
                raise FmuRefusal(
                    f"{self.modelName}: output {var.name} = {value!r} is not finite (the step or "
                    "initialization that made it was refused)"
                )

    def get_integer(self, vrs):
        try:
            return self._get(vrs, "Integer")
        except BaseException as exc:
            raise self._fatal(exc)

    def get_boolean(self, vrs):
        try:
            return self._get(vrs, "Boolean")
        except BaseException as exc:
            raise self._fatal(exc)

    def get_string(self, vrs):
        try:
            return self._get(vrs, "String")
        except BaseException as exc:
            raise self._fatal(exc)

    def set_real(self, vrs, values):
        try:
            if self.mode == "step":
                # fast path of every communication step: Real inputs arrive as Python floats
                inputs, store = self._real_inputs, self.values
                try:
                    for vr, value in zip(vrs, values):
                        store[inputs[vr]] = value
                    return
                except KeyError:
                    pass  # not (all) inputs: the checked path below says which
            self._set(vrs, values, "Real")
        except BaseException as exc:
            raise self._fatal(exc)

    def set_integer(self, vrs, values):
        try:
            self._set(vrs, values, "Integer")
        except BaseException as exc:
            raise self._fatal(exc)

    def set_boolean(self, vrs, values):
        try:
            self._set(vrs, values, "Boolean")
        except BaseException as exc:
            raise self._fatal(exc)

    def set_string(self, vrs, values):
        try:
            self._set(vrs, values, "String")
        except BaseException as exc:
            raise self._fatal(exc)

    # -- FMI life cycle -----------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self.start_time = self.time = float(start_time)
            self._stale = True
        except BaseException as exc:
            raise self._fatal(exc)

    def enter_initialization_mode(self):
        self.mode = "initialization"
        self._stale = True

    def exit_initialization_mode(self):
        try:
            self._refresh()
            self._check_outputs("exitInitializationMode")
            self.mode = "step"
        except BaseException as exc:
            raise self._fatal(exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self.mode != "step":  # an importer that skipped exitInitializationMode
                self._refresh()
                self.mode = "step"
            if not math.isfinite(current_time) or not math.isfinite(step_size):
                raise FmuRefusal(
                    f"{self.modelName}: doStep({current_time!r}, {step_size!r}): the communication point and "
                    "the step size must be numbers (not NaN) and finite"
                )
            if not self._discarded and abs(current_time - self.time) > 1e-6 * step_size + 1e-12 * abs(
                self.time
            ):
                raise FmuRefusal(
                    f"{self.modelName}: doStep({current_time!r}, {step_size!r}): the communication point is "
                    f"not the last one reached, {self.time!r} (time cannot go back or jump ahead)"
                )
            ok = self.advance(current_time, step_size)
            if ok is False:
                self._discarded = True  # a fault: later steps are the model's to refuse, wherever they are
                return False
            self._check_outputs(f"doStep({current_time!r}, {step_size!r})")
            self._discarded = False
            self.time = current_time + step_size
            return True
        except BaseException as exc:
            raise self._fatal(exc)

    def terminate(self):
        self.mode = "terminated"

    def _check_outputs(self, where: str) -> None:
        """FmuRefusal if a Real output is not finite: an output is never returned non-finite with OK."""
        values = self.values
        for name in self._real_outputs:
            if not math.isfinite(values[name]):
                self._nonfinite_refused = True
                inputs = "; ".join(f"{n} = {values[n]!r}" for n in self._real_inputs.values()) or "none"
                raise FmuRefusal(
                    f"{self.modelName}: {where}: output {name} = {values[name]!r} is not finite: refused; "
                    f"the inputs ({inputs}) or parameters are outside what the model can compute"
                )

    def _fatal(self, exc: BaseException) -> BaseException:
        """The exception to raise from an entry point for ``exc`` (pythonfmu makes it fmi2Fatal).

        Raised into pythonfmu 0.7.0 (an instance its C++ created), an exception makes
        ``handle_py_exception`` decrement the instance, its class and its log queue, and
        ``fmi2FreeInstance`` decrements them again. One extra reference on each makes the second
        decrement the one that frees them. Queued log messages go into the message: pythonfmu
        would forward them to the importer's logger with the Python exception still set.
        Instances made in Python (tests, the build) get ``exc`` back unchanged.
        """
        if not getattr(self, "_in_pythonfmu", False) or isinstance(exc, FmuFatalError):
            return exc
        queue = self.log_queue
        earlier = [str(m.msg) for m in queue]
        del queue[:]
        for obj in (self, type(self), queue):
            _py_incref(obj)
        text = f"{getattr(self, 'instance_name', '?')} ({self.modelName}): {type(exc).__name__}: {exc}"
        if earlier:
            text += " [logged before: " + " | ".join(earlier) + "]"
        err = FmuFatalError(text)
        err.__cause__ = exc
        return err

    # -- FMU state ----------------------------------------------------------------------
    def _get_fmu_state(self) -> dict:
        try:
            return self._state()
        except BaseException as exc:
            raise self._fatal(exc)

    def _set_fmu_state(self, state: dict) -> None:
        try:
            self._restore(state)
        except BaseException as exc:
            raise self._fatal(exc)

    # pythonfmu calls these two on the class, where no instance can be compensated (see _fatal):
    # they must not raise. Bytes that do not decode become a state _set_fmu_state refuses.
    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        try:
            return json.dumps(state).encode("utf-8")
        except BaseException as exc:  # not a state of ours
            return json.dumps({"invalid": f"cannot serialize the FMU state: {exc}"}).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data) -> dict:
        try:
            state = json.loads(bytes(data).decode("utf-8"))
            if not isinstance(state, dict):
                raise ValueError("not a JSON object")
            return state
        except BaseException as exc:
            return {"invalid": f"serialized FMU state does not decode: {type(exc).__name__}: {exc}"}

    def _state(self) -> dict:
        if self._stale:
            self._refresh()
        if self._deferred is not None:
            self._run_deferred()
        return {
            "values": dict(self.values),
            "mode": self.mode,
            "time": self.time,
            "start_time": self.start_time,
            "built": not self._params_changed,
            "model": self.model_state() if not self._params_changed else None,
        }

    def _restore(self, state: dict) -> None:
        if "invalid" in state:
            raise FmuRefusal(f"{self.modelName}: {state['invalid']}")
        values = state.get("values")
        if not isinstance(values, dict) or values.keys() != self.values.keys():
            raise FmuRefusal(f"{self.modelName}: FMU state does not match this FMU's variables")
        self._deferred = None  # the saved values are complete (_state ran it)
        self.values.update(values)  # JSON keeps float/int/bool/str: no conversion needed
        self.mode = state["mode"]
        self.time = float(state["time"])
        self.start_time = float(state["start_time"])
        if state["built"]:
            # Parameters are fixed after initialization: rebuild only if they differ.
            if self._params_changed or self._parameter_values() != self._built_params:
                self._build()
            self.restore_model_state(state["model"])
            self._stale = False
        else:
            self._params_changed = True
            self._stale = True

    # -- modelDescription.xml -----------------------------------------------------------
    def to_xml(self, model_options: dict | None = None) -> Element:
        """The complete FMI 2.0 modelDescription (units, start values, ModelStructure)."""
        # Every start value comes from a fresh instance's declarations (outputs have none).
        options = {
            "modelIdentifier": self.modelName,
            "needsExecutionTool": "false",
            "canHandleVariableCommunicationStepSize": "true" if self.variable_step else "false",
            "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0",
            "canRunAsynchronuously": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "false",
        }
        options.update({k: str(v).lower() for k, v in (model_options or {}).items() if k in options})
        root = Element(
            "fmiModelDescription",
            {
                "fmiVersion": "2.0",
                "modelName": self.modelName,
                "guid": "",  # set last: the fingerprint of the rest (model_fingerprint)
                "description": self.description,
                "author": self.author,
                "version": self.version,
                "license": self.license,
                "generationTool": f"escmrac {__version__} (pythonfmu)",
                "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc)
                .replace(microsecond=0)
                .isoformat()
                .replace("+00:00", "Z"),
                "variableNamingConvention": "structured",
                "numberOfEventIndicators": "0",
            },
        )
        SubElement(root, "CoSimulation", options)
        used = sorted({v.unit for v in self.variables if v.unit is not None})
        if used:
            unit_definitions(root, used)
        log_categories_and_experiment(root, self)
        mv = SubElement(root, "ModelVariables")
        for v in self.variables:
            attrib = variable_attributes(v)
            attrib["initial"] = "calculated" if v.causality == "output" else "exact"
            if v.causality == "input":
                del attrib["initial"]  # FMI 2.0: inputs carry no `initial` (start required)
            sv = SubElement(mv, "ScalarVariable", attrib)
            type_attrib = {}
            if v.unit is not None:
                type_attrib["unit"] = v.unit
            if v.causality != "output":
                type_attrib["start"] = format_value(v.type, v.start)
            SubElement(sv, v.type, type_attrib)
        index = {v.name: v.value_reference + 1 for v in self.variables}
        structure = SubElement(root, "ModelStructure")
        outputs = [v for v in self.variables if v.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for v in outputs:
                SubElement(
                    node,
                    "Unknown",
                    {
                        "index": str(index[v.name]),
                        "dependencies": self._indices(v, v.feedthrough, index, "input"),
                    },
                )
            node = SubElement(structure, "InitialUnknowns")
            for v in outputs:
                deps = v.feedthrough if v.initial_dependencies is None else v.initial_dependencies
                SubElement(
                    node,
                    "Unknown",
                    {"index": str(index[v.name]), "dependencies": self._indices(v, deps, index, None)},
                )
        root.set("guid", model_fingerprint(root))
        return root

    def _indices(self, var: Variable, names, index, causality) -> str:
        for n in names:
            known = self._by_name.get(n)
            if known is None or known.causality == "output" or (causality and known.causality != causality):
                raise ValueError(f"{self.modelName}: {var.name} cannot depend on {n!r}")
        return " ".join(str(i) for i in sorted(index[n] for n in names))


#: The attributes a model fingerprint leaves out: the fingerprint itself and the build's date.
FINGERPRINT_EXCLUDED = ("guid", "instantiationToken", "generationDateAndTime")


def model_fingerprint(root: Element) -> str:
    """``{uuid5}`` over a modelDescription without its guid/instantiationToken (and build date).

    Two FMUs whose descriptions differ in anything (FMI version, capabilities, generation tool,
    variables) get different tokens, so a host that caches FMUs by GUID never mixes them up; the
    same description gets the same token on every build."""

    def canonical(node: Element, top: bool) -> list:
        attrib = sorted((k, v) for k, v in node.attrib.items() if not (top and k in FINGERPRINT_EXCLUDED))
        return [node.tag, attrib, (node.text or "").strip(), [canonical(c, False) for c in node]]

    text = json.dumps(canonical(root, True), separators=(",", ":"))
    return "{%s}" % uuid.uuid5(uuid.NAMESPACE_URL, "escmrac-model-description:" + text)


def variable_attributes(v: Variable) -> dict[str, str]:
    """The attributes every modelDescription (FMI 2.0 or 3.0) gives variable ``v``."""
    return {
        "name": v.name,
        "valueReference": str(v.value_reference),
        "description": v.description,
        "causality": v.causality,
        "variability": v.variability,
    }


def log_categories_and_experiment(root, slave, fmi_version: int = 2) -> None:
    """The ``LogCategories`` and ``DefaultExperiment`` elements of ``slave``'s modelDescription
    (the Python FMU's and the native twins': one definition), FMI ``fmi_version``'s names."""
    cats = SubElement(root, "LogCategories")
    for name, text in slave.log_categories.items():
        description = text.replace("fmi2", "fmi3") if fmi_version == 3 else text
        SubElement(cats, "Category", {"name": name, "description": description})
    SubElement(
        root,
        "DefaultExperiment",
        {
            "startTime": "0.0",
            "stopTime": repr(float(slave.default_stop)),
            "stepSize": repr(float(slave.default_step)),
        },
    )


def slave_class(module_name: str):
    """(module, the one EscmracSlave subclass defined in `module_name`)."""
    module = importlib.import_module(module_name)
    classes = [
        obj
        for obj in vars(module).values()
        if inspect.isclass(obj)
        and issubclass(obj, EscmracSlave)
        and obj is not EscmracSlave
        and obj.__module__ == module.__name__
    ]
    if len(classes) != 1:
        raise ValueError(f"{module_name}: expected exactly one EscmracSlave subclass, found {len(classes)}")
    return module, classes[0]


__all__ = [
    "ENTRY_POINTS",
    "EscmracSlave",
    "Fmi2Status",
    "FmuFatalError",
    "FmuRefusal",
    "UNITS",
    "Variable",
    "slave_class",
    "tick",
    "tick_time",
]
