"""Shared base class of the escmrac pythonfmu slaves (FMI 2.0 co-simulation).

A slave is a thin adapter: it declares its variables, builds the wrapped model from its
parameters, and maps ``doStep`` onto the model's step. This base class does the rest:
value storage, FMI getters/setters, outputs that are right in Initialization Mode, a complete
modelDescription.xml (units, start values, ModelStructure/Outputs dependencies and
InitialUnknowns, which pythonfmu does not write), and FMU state get/set/serialize.

Declaring a slave (the API other code builds on; keep it stable)
----------------------------------------------------------------
Subclass :class:`EscmracSlave` in a module with a unique name (two FMUs whose slave modules
share a name cannot live in one process), set the class attributes and implement the hooks::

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
  raised exception into ``fmi2Fatal`` and destroys the instance); log why with
  ``self.log(msg, Fmi2Status.error)``.
* FMU state = every variable's value + ``model_state()`` + mode and time; JSON only.
"""

from __future__ import annotations

import datetime
import math
import uuid
from dataclasses import dataclass
from typing import Any, Iterable, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu.enums import Fmi2Status
from pythonfmu.fmi2slave import Fmi2Slave

from escmrac import __version__

#: Units used by the slaves: name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m2": {"m": 2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    # ESC compensator gains g_j: units of a_j per J (m²) per second.
    "N/(m3.s)": {"kg": 1, "m": -2, "s": -3},
    "N/m3": {"kg": 1, "m": -2, "s": -2},
    "kg/(m2.s)": {"kg": 1, "m": -2, "s": -1},
}

_TYPES = {float: "Real", int: "Integer", bool: "Boolean", str: "String"}
_BASE_UNIT_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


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


def _format_value(type_: str, value) -> str:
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


class EscmracSlave(Fmi2Slave):
    """Base of every escmrac slave; see the module docstring for how to declare one."""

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
        cls = type(self)
        # pythonfmu's __init__ sets these to None on the instance; restore the class values.
        self.modelName = cls.model_identifier or cls.__name__
        self.description, self.author, self.license, self.version = (
            cls.description, cls.author, cls.license, cls.version)
        self.variables: list[Variable] = []
        self._by_name: dict[str, Variable] = {}
        self.values: dict[str, Any] = {}
        self._names: list[str] = []  # value reference -> name
        self._types: list[str] = []
        self._vrs_of_type: dict[str, set[int]] = {t: set() for t in _TYPES.values()}
        self._real_inputs: dict[int, str] = {}  # value reference -> name
        self._parameter_names: list[str] = []
        self.mode = "instantiated"  # instantiated | initialization | step | terminated
        self.start_time = 0.0
        self.time = 0.0
        self._params_changed = True
        self._built_params: dict | None = None
        self._stale = True
        self.declare()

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
        if var.causality == "input" and var.type == "Real":
            self._real_inputs[var.value_reference] = var.name
        self.values[var.name] = var.start
        return var

    @staticmethod
    def _type_of(start, type_: str | None) -> str:
        if type_:
            return type_
        return _TYPES[type(start)]

    def parameter(self, name: str, start, *, unit: str | None = None, description: str,
                  type: str | None = None) -> Variable:
        t = self._type_of(start, type)
        return self._add(Variable(name, t, "parameter", "fixed", description, unit, _coerce(t, start)))

    def input(self, name: str, start=0.0, *, unit: str | None = None, description: str,
              type: str | None = None) -> Variable:
        t = self._type_of(start, type)
        variability = "continuous" if t == "Real" else "discrete"
        return self._add(Variable(name, t, "input", variability, description, unit, _coerce(t, start)))

    def output(self, name: str, *, unit: str | None = None, description: str, type: str = "Real",
               feedthrough: Sequence[str] = (), initial: Sequence[str] | None = None) -> Variable:
        variability = "continuous" if type == "Real" else "discrete"
        var = Variable(name, type, "output", variability, description, unit, _coerce(type, 0),
                       tuple(feedthrough), None if initial is None else tuple(initial))
        return self._add(var)

    # -- value access -------------------------------------------------------------------
    def __getitem__(self, name: str):
        return self.values[name]

    def set_outputs(self, names: Iterable[str], values: Iterable) -> None:
        v = self.values
        for name, value in zip(names, values):
            v[name] = float(value)

    def _refresh(self) -> None:
        """Bring outputs up to date with inputs/parameters before the first doStep."""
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
        if not self._vrs_of_type[type_].issuperset(vrs):
            raise TypeError(f"{self.modelName}: value references {list(vrs)} are not all {type_} variables")
        names, values = self._names, self.values
        return [values[names[vr]] for vr in vrs]

    def _set(self, vrs, new_values, type_: str) -> None:
        values = self.values
        if self.mode == "step" and type_ == "Real":
            # fast path of every communication step: Real inputs arrive as Python floats
            inputs = self._real_inputs
            try:
                for vr, value in zip(vrs, new_values):
                    values[inputs[vr]] = value
                return
            except KeyError:
                pass  # not (all) inputs: the checked path below says which
        names, types = self._names, self._types
        for vr, value in zip(vrs, new_values):
            if vr >= len(names) or types[vr] != type_:
                raise TypeError(f"{self.modelName}: value reference {vr} is not a {type_} variable")
            var = self.variables[vr]
            if var.causality == "output":
                raise ValueError(f"{self.modelName}: output {var.name!r} cannot be set")
            if var.causality == "parameter":
                if self.mode in ("step", "terminated"):
                    raise ValueError(f"{self.modelName}: parameter {var.name!r} is fixed after initialization")
                self._params_changed = True
            values[names[vr]] = _coerce(type_, value)
        if self.mode != "step":
            self._stale = True

    def get_real(self, vrs):
        return self._get(vrs, "Real")

    def get_integer(self, vrs):
        return self._get(vrs, "Integer")

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean")

    def get_string(self, vrs):
        return self._get(vrs, "String")

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._set(vrs, values, "String")

    # -- FMI life cycle -----------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = self.time = float(start_time)
        self._stale = True

    def enter_initialization_mode(self):
        self.mode = "initialization"
        self._stale = True

    def exit_initialization_mode(self):
        self._refresh()
        self.mode = "step"

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.mode != "step":  # an importer that skipped exitInitializationMode
            self._refresh()
            self.mode = "step"
        ok = self.advance(current_time, step_size)
        if ok is False:
            return False
        self.time = current_time + step_size
        return True

    def terminate(self):
        self.mode = "terminated"

    # -- FMU state ----------------------------------------------------------------------
    def _get_fmu_state(self) -> dict:
        if self._stale:
            self._refresh()
        return {
            "values": dict(self.values),
            "mode": self.mode,
            "time": self.time,
            "start_time": self.start_time,
            "built": not self._params_changed,
            "model": self.model_state() if not self._params_changed else None,
        }

    def _set_fmu_state(self, state: dict) -> None:
        values = state["values"]
        if values.keys() != self.values.keys():
            raise ValueError(f"{self.modelName}: FMU state does not match this FMU's variables")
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
        root = Element("fmiModelDescription", {
            "fmiVersion": "2.0",
            "modelName": self.modelName,
            "guid": "{%s}" % uuid.uuid5(uuid.NAMESPACE_URL, f"escmrac/{__version__}/{self.modelName}/"
                                        f"{[(v.name, v.type, v.causality) for v in self.variables]}"),
            "description": self.description,
            "author": self.author,
            "version": self.version,
            "license": self.license,
            "generationTool": f"escmrac {__version__} (pythonfmu)",
            "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc)
            .replace(microsecond=0).isoformat().replace("+00:00", "Z"),
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        })
        SubElement(root, "CoSimulation", options)
        used = sorted({v.unit for v in self.variables if v.unit is not None})
        if used:
            units = SubElement(root, "UnitDefinitions")
            for name in used:
                unit = SubElement(units, "Unit", {"name": name})
                exps = UNITS[name]
                SubElement(unit, "BaseUnit", {k: str(exps[k]) for k in _BASE_UNIT_ORDER if k in exps})
        cats = SubElement(root, "LogCategories")
        for name, text in self.log_categories.items():
            SubElement(cats, "Category", {"name": name, "description": text})
        SubElement(root, "DefaultExperiment", {
            "startTime": "0.0", "stopTime": repr(float(self.default_stop)),
            "stepSize": repr(float(self.default_step))})
        mv = SubElement(root, "ModelVariables")
        for v in self.variables:
            attrib = {"name": v.name, "valueReference": str(v.value_reference),
                      "description": v.description, "causality": v.causality,
                      "variability": v.variability}
            attrib["initial"] = "calculated" if v.causality == "output" else "exact"
            if v.causality == "input":
                del attrib["initial"]  # FMI 2.0: inputs carry no `initial` (start required)
            sv = SubElement(mv, "ScalarVariable", attrib)
            type_attrib = {}
            if v.unit is not None:
                type_attrib["unit"] = v.unit
            if v.causality != "output":
                type_attrib["start"] = _format_value(v.type, v.start)
            SubElement(sv, v.type, type_attrib)
        index = {v.name: v.value_reference + 1 for v in self.variables}
        structure = SubElement(root, "ModelStructure")
        outputs = [v for v in self.variables if v.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for v in outputs:
                SubElement(node, "Unknown", {"index": str(index[v.name]),
                                             "dependencies": self._indices(v, v.feedthrough, index, "input")})
            node = SubElement(structure, "InitialUnknowns")
            for v in outputs:
                deps = v.feedthrough if v.initial_dependencies is None else v.initial_dependencies
                SubElement(node, "Unknown", {"index": str(index[v.name]),
                                             "dependencies": self._indices(v, deps, index, None)})
        return root

    def _indices(self, var: Variable, names, index, causality) -> str:
        for n in names:
            known = self._by_name.get(n)
            if known is None or known.causality == "output" or (causality and known.causality != causality):
                raise ValueError(f"{self.modelName}: {var.name} cannot depend on {n!r}")
        return " ".join(str(i) for i in sorted(index[n] for n in names))


__all__ = ["EscmracSlave", "Fmi2Status", "UNITS", "Variable", "tick", "tick_time"]
