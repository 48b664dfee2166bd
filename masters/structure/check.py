"""Checking a :class:`~escmrac.masters.structure.reader.System` against its FMUs, before anything is
instantiated.

Each FMU's ``modelDescription.xml`` is read with ``fmpy.read_model_description`` (after our own
hardened parse of it: size limit, no DOCTYPE/entities, see :mod:`.safety`) and compared with
the system:

* the FMU file exists, is FMI 2.0 or 3.0, has no Clock variables and supports co-simulation
  (FMI 3.0 types read under the master's names, `fmi_types`: the SSP 1.0 connector types are
  FMI 2.0's, SSP 2.0's ssc:Float64/ssc:Int32 read as Real/Integer);
* every declared connector is a variable of the FMU with the matching causality
  (input/output/parameter/calculatedParameter), type, and unit (same name, or same definition;
  a variable without a unit takes the connector's); in an SSP 2.0 file also the dimensions
  (``ssc:Dimension``; none: a scalar), a size left open matching any;
* every connection runs from an output to an input, between variables of the same type, with at
  most one connection per input; a LinearTransformation only on Real;
* every FMU input has a start value (FMI 2.0 and 3.0 require one: fmpy's reading refuses an FMU
  whose input has none), so an unconnected input is never undefined;
* every bound parameter (in every parameter set, not only the chosen one) is a variable of the
  FMU with causality parameter or input, not constant, and a value of its type.

Problems are one line each, ``<file>: <element>: <problem>``, in a stable order.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from pathlib import Path

from .fmi_types import NUMERIC, clock_refusal, fmi2_typed, shape
from . import units as ssp_units
from .safety import DEFAULT_LIMITS, SspError, parse_xml
from .shipped import SYSTEM_DIR

_KIND_TO_CAUSALITY = {
    "input": "input",
    "output": "output",
    "parameter": "parameter",
    "calculatedParameter": "calculatedParameter",
}


def check_fmu_xml(fmu: Path, label: str) -> None:
    """Hardened parse of an FMU's modelDescription.xml (size limit, no DOCTYPE/entities) before fmpy
    reads it."""
    limit = DEFAULT_LIMITS.xml_bytes
    try:
        with zipfile.ZipFile(fmu) as zf:
            info = zf.getinfo("modelDescription.xml")
            if info.file_size > limit:
                raise SspError(f"{label}: modelDescription.xml is larger than {limit} bytes")
            with zf.open(info) as fh:
                data = fh.read(limit + 1)
    except KeyError:
        raise SspError(f"{label}: not an FMU (no modelDescription.xml)") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as exc:
        raise SspError(f"{label}: not an FMU (not a valid zip archive: {exc})") from None
    if len(data) > limit:
        raise SspError(f"{label}: modelDescription.xml is larger than {limit} bytes")
    parse_xml(data, f"{label}/modelDescription.xml")


def read_model_description(fmu: Path, label: str):
    """fmpy's ModelDescription of ``fmu`` (schema-validated), after :func:`check_fmu_xml`."""
    from fmpy import read_model_description as fmpy_read  # start-up time (fmpy: ~0.3 s)

    check_fmu_xml(fmu, label)
    try:
        return fmpy_read(str(fmu), validate=True)
    except Exception as exc:  # fmpy raises ValidationError (with .problems) or plain Exception
        problems = [
            str(p).strip() for p in getattr(exc, "problems", None) or str(exc).strip().splitlines()[-1:]
        ]
        first = problems[0] if problems and problems[0] else type(exc).__name__
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise SspError(f"{label}: invalid modelDescription.xml: {first}{more}") from None


def variable_unit(variable) -> str | None:
    unit = getattr(variable, "unit", None)
    if unit is None and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit


def settable(v) -> bool:
    """Whether a bound value can be set on FMU variable ``v``: a parameter or an input, not constant."""
    return v.causality in ("parameter", "input") and v.variability != "constant"


def value_fits(kind: str, value) -> bool:
    """Whether a parameter value (bool, int, float, str) can be set on an FMI variable of type ``kind``."""
    if kind in ("Real", "Float32"):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind in NUMERIC and kind != "Boolean":  # Integer, Enumeration, Int8 ... UInt64
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "Boolean":
        return isinstance(value, bool)
    if kind in ("String", "Binary"):  # a Binary as its hex digits
        return isinstance(value, str)
    return False


def non_finite_refused(variable, value) -> bool:
    """Whether a Real ``value`` for the FMI ``variable`` is refused as not finite: NaN always,
    ±inf (also 1e999, which reads as inf) unless the FMU's own start value is infinite (such a
    variable gives infinity a meaning, e.g. the controller's ``u_max = INF``: no saturation)."""
    try:
        f = float(value)
    except (TypeError, ValueError):
        return False
    if math.isnan(f):
        return True
    if not math.isinf(f):
        return False
    try:
        return not math.isinf(float(getattr(variable, "start", None) or 0.0))
    except (TypeError, ValueError):
        return True


def binding_problem(v, value) -> str | None:
    """Why ``value`` cannot be bound to FMU variable ``v`` (None: it can), for the check and ``swap``."""
    if not settable(v):
        return f"not a parameter (causality {v.causality!r}, variability {v.variability!r})"
    if not value_fits(v.type, value):
        return f"a {_kind_of(value)} value for a {v.type} variable"
    return None


def _kind_of(value) -> str:
    return {bool: "Boolean", int: "Integer", float: "Real", str: "String"}.get(
        type(value), type(value).__name__
    )


def _a_shipped_source(source) -> bool:
    """Whether ``source`` is one of this project's ``ssp/*.ssd`` files (sources, without FMUs beside them)."""
    source = Path(source)
    return source.suffix.lower() == ".ssd" and source.resolve().parent == SYSTEM_DIR.resolve()


class _Checker:
    def __init__(self, system):
        self.system = system
        self.label = system.label or str(system.source)
        self.problems: list[str] = list(system.problems)
        self._said_where_fmus_are = False

    def problem(self, element: str, message: str) -> None:
        self.problems.append(f"{self.label}: {element}: {message}")

    def unit_mismatch(self, ssd_unit: str, fmu_unit: str | None, fmu_units: dict) -> bool:
        """True if the SSD's unit name and the FMU's differ in meaning."""
        if fmu_unit is None or ssd_unit == fmu_unit:
            return False
        ours = self.system.units.get(ssd_unit)
        theirs = fmu_units.get(fmu_unit)
        return ours is None or theirs is None or not ours.same_as(theirs)

    def run(self) -> list[str]:
        models = {}
        for comp in self.system.components.values():
            models[comp.name] = self.check_component(comp)
        self.check_connections(models)
        return self.problems

    def check_component(self, comp):
        where = f"ssd:Component {comp.name!r}"
        if not comp.fmu_path.is_file():
            hint = ""
            if not self._said_where_fmus_are and _a_shipped_source(self.system.source):
                # the .ssd files of the project's ssp/ folder are sources: their FMUs come with the build
                hint = (
                    " (the .ssd files in ssp/ are sources, their FMUs come with the build: "
                    "`escmrac build` packs each with its FMUs into build/ssp/<name>.ssp, which runs)"
                )
                self._said_where_fmus_are = True
            self.problem(where, f"FMU {comp.source!r} not found{hint}")
            return None
        try:
            md = read_model_description(comp.fmu_path, f"{self.label}: {where}: {comp.source}")
        except SspError as exc:
            self.problems.append(str(exc))
            return None
        if md.fmiVersion not in ("2.0", "3.0"):
            self.problem(
                where, f"FMU {comp.source!r} is FMI {md.fmiVersion}; only FMI 2.0 and 3.0 are supported"
            )
            return None
        refusal = clock_refusal(md, f"FMU {comp.source!r}")
        if refusal:
            self.problem(where, refusal)
            return None
        implementation = getattr(comp, "implementation", "any")
        if md.coSimulation is None and md.modelExchange is None:
            self.problem(
                where, f"FMU {comp.source!r} has neither a CoSimulation nor a ModelExchange interface"
            )
            return None
        for interface, present in (("CoSimulation", md.coSimulation), ("ModelExchange", md.modelExchange)):
            if implementation == interface and present is None:
                self.problem(
                    where,
                    f"implementation={interface!r}, but FMU {comp.source!r} has no {interface} interface",
                )
                return None
        variables = {v.name: v for v in md.modelVariables}
        if md.fmiVersion == "3.0":  # the master's type names (Real for Float64; fmi_types)
            variables = {n: fmi2_typed(v) for n, v in variables.items()}
        fmu_units = {}
        for u in md.unitDefinitions or []:
            converted = ssp_units.unit_from_fmpy(u)
            if converted is not None:
                fmu_units[u.name] = converted
        for c in comp.connectors.values():
            cw = f"ssd:Connector {comp.name}.{c.name}"
            v = variables.get(c.name)
            if v is None:
                self.problem(cw, f"the FMU {comp.source!r} has no variable {c.name!r}")
                continue
            expected = _KIND_TO_CAUSALITY.get(c.kind)
            if expected is not None and v.causality != expected:
                self.problem(
                    cw, f"declared kind {c.kind!r} but the FMU variable has causality {v.causality!r}"
                )
            if c.type is not None and v.type != c.type:
                self.problem(cw, f"declared type {c.type} but the FMU variable is {v.type}")
            if self.system.version == "2.0" and not dims_match(c.dims, shape(v)):
                self.problem(
                    cw, f"declared dimensions {_dims(c.dims)} but the FMU variable's are {_dims(shape(v))}"
                )
            if c.unit is not None and self.unit_mismatch(c.unit, variable_unit(v), fmu_units):
                self.problem(cw, f"unit {c.unit!r} differs from the FMU variable's unit {variable_unit(v)!r}")
        self.check_parameters(comp, variables, fmu_units)
        return variables

    def check_parameters(self, comp, variables, fmu_units) -> None:
        where = f"ssd:Component {comp.name!r}"
        groups = [(f"parameter set {name!r}", values) for name, values in sorted(comp.parameter_sets.items())]
        groups.append(("parameter binding", comp.parameters))
        seen: set[str] = set()
        for group, values in groups:
            for name, value in values.items():
                v = variables.get(name)
                key = f"{name}\0{value!r}"
                if key in seen:
                    continue  # the applied values repeat those of the chosen set
                seen.add(key)
                pw = f"{where}: {group}: {name!r}"
                if v is None:
                    self.problems.append(f"{self.label}: {pw}: the FMU has no such variable")
                    continue
                problem = binding_problem(v, value)
                if problem is not None:
                    self.problems.append(f"{self.label}: {pw}: {problem}")
                    if not settable(v):
                        continue
                elif v.type == "Real" and non_finite_refused(v, value):
                    self.problems.append(f"{self.label}: {pw}: value {value!r} is not a finite number")
                unit = comp.parameter_units.get(name)
                if unit is not None and self.unit_mismatch(unit, variable_unit(v), fmu_units):
                    self.problems.append(
                        f"{self.label}: {pw}: unit {unit!r} "
                        f"differs from the FMU variable's unit {variable_unit(v)!r}"
                    )

    def check_connections(self, models) -> None:
        comps = self.system.components
        fed: dict[tuple[str, str], int] = {}
        for conn in self.system.connections:
            where = f"ssd:Connection {conn}"
            a, b = comps.get(conn.start_component), comps.get(conn.end_component)
            if (
                a is None
                or b is None
                or conn.start_connector not in a.connectors
                or conn.end_connector not in b.connectors
            ):
                continue  # the reader reported it
            key = (conn.end_component, conn.end_connector)
            fed[key] = fed.get(key, 0) + 1
            if fed[key] == 2:
                self.problem(
                    where, f"input {conn.end_component}.{conn.end_connector} is connected more than once"
                )
            start, end = a.connectors[conn.start_connector], b.connectors[conn.end_connector]
            if start.kind != "output":
                self.problem(
                    where,
                    f"starts at {start.kind} {conn.start_component}.{conn.start_connector}, not an output",
                )
            if end.kind != "input":
                self.problem(
                    where, f"ends at {end.kind} {conn.end_component}.{conn.end_connector}, not an input"
                )
            va = (models.get(a.name) or {}).get(conn.start_connector)
            vb = (models.get(b.name) or {}).get(conn.end_connector)
            if va is None or vb is None:
                continue  # FMU or variable missing: reported by check_component
            if va.type != vb.type:
                self.problem(where, f"type mismatch: {va.type} -> {vb.type}")
            elif va.type != "Real" and (conn.factor != 1.0 or conn.offset != 0.0):
                self.problem(where, f"a linear transformation on a connection of type {va.type}")


def dims_match(declared: tuple, actual: tuple) -> bool:
    """Whether an SSP 2.0 connector's dimensions (None: any size) fit an FMU variable's shape
    (no ssc:Dimension: a scalar connector, SSP 2.0 §5)."""
    return len(declared) == len(actual) and all(d is None or d == n for d, n in zip(declared, actual))


def _dims(dims: tuple) -> str:
    return "[" + ", ".join("?" if d is None else str(d) for d in dims) + "]" if dims else "none (a scalar)"


def check(system) -> list[str]:
    """See the module docstring; an empty list means the system may be instantiated."""
    return _Checker(system).run()
