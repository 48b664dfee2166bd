"""SSP 1.0 and 2.0 systems: read an ``.ssp`` archive or ``.ssd`` file into plain data, check it against FMUs.

This is the one place the master learns what a system is; the executor never touches XML.

Interface
---------
``open_system(path, parameter_set=None)`` (a context manager) yields a :class:`System`:

* ``.ssp``: the archive is extracted (size limits and zip-slip checks, see
  :mod:`escmrac.masters.structure.safety`) into a private temporary folder that is **always removed** when
  the ``with`` block ends, error or not; ``SystemStructure.ssd`` is read from it.
* ``.ssd``: read in place; FMU and ``.ssv`` sources are relative to the ``.ssd`` file's folder.
* a folder (an extracted archive): its ``SystemStructure.ssd``, read in place.

``check_system(system) -> list[str]`` validates the system against each FMU's modelDescription
(``fmpy.read_model_description``) *before anything is instantiated*; an empty list means the
executor may run it. Problems the reader found without the FMUs (a connection to an undeclared
connector, units that cannot be converted, ...) are in ``System.problems`` and repeated by
``check_system``. Fatal input problems (malformed or schema-invalid XML, DOCTYPE/entities, unsafe
or oversized archives, an unknown parameter set) raise :class:`SspError` at once.

Every message is one line ``<file>: <element>: <problem>``.

Versions
--------
The root's ``version`` attribute decides: ``1.x`` files are read and schema-checked as SSP 1.0
(fmpy's schemas, as always), ``2.0`` files against the official SSP 2.0 schemas (shipped in
``schema/ssp-2.0/``, BSD 2-Clause); any other version is refused naming it. The namespaces are the
same in both (``http://ssp-standard.org/SSP1/...``). What 2.0 adds that is read: the connector
types ``ssc:Float64``/``Float32``/``Int8`` ... ``UInt64`` (mapped to the master's names by
:mod:`.fmi_types`: Float64 reads as Real, Int32 as Integer), array connectors
(``ssc:Dimension size=`` / ``sizeConnector=``: :attr:`Connector.dims`, checked against the FMU
variable's dimensions), and in ``.ssv`` files scalar values of the new types. A ``ssc:Clock``
connector, a connector associated with a clock (``ssd:Clock``), ``ScheduledExecution`` and
array parameter values are problems naming the element (clocked and scheduled execution are not
supported).

What is read, and how
---------------------
* ``ssd:Component`` (FMUs only, ``source`` a relative path), its ``ssd:Connector`` s with type
  (``ssc:Real|Integer|Boolean|String``) and, for Real, ``unit``; kinds ``input``, ``output``,
  ``parameter``, ``calculatedParameter``.
* ``ssd:Units``: ``ssc:Unit`` with ``ssc:BaseUnit`` exponents, factor, offset
  (:mod:`escmrac.masters.structure.units`).
* ``ssd:Connection`` between two components: ``Connection.factor``/``offset`` fold the unit
  conversion (start connector unit -> end connector unit, unless ``suppressUnitConversion``) and
  then the ``ssc:LinearTransformation``: ``end = factor * start + offset``. **An omitted factor
  means 1** (the SSP default; ecos reads it as 0, so the files we write always spell it out).
* Parameters: every ``ssd:ParameterBinding`` of a component in document order, later overriding
  earlier. Inline bindings (``ssd:ParameterValues``) always apply; a binding with ``source`` (an
  ``.ssv`` file) belongs to the parameter set named by its ``ssv:ParameterSet/@name`` and applies
  only when that set is chosen (``parameter_set``). This matches how libcosim and ecos choose sets
  by name. ``prefix`` is honoured (only names starting with it, prefix stripped).
  ``parameter_set=None`` applies the inline bindings only (the FMUs' start values otherwise).
* ``ssd:DefaultExperiment``: ``startTime`` (default 0), ``stopTime``, and the step size from the
  Open Simulation Platform annotation, which libcosim needs::

      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.001"/></osp:Algorithm>
      </ssc:Annotation>

* Multi-rate (ours): a component's communication step is ``step_multiple`` times the system step,
  from the component annotation (namespace :data:`NS_ESCMRAC`)::

      <ssc:Annotation type="org.escmrac.cosim"><escmrac:StepMultiple value="2"/></ssc:Annotation>

  An OSP ``osp:StepSizeHint value="seconds"`` (libcosim's per-component step) is also accepted when
  it is an integer multiple of the system step.

Not supported (reported, never ignored): nested systems, signal dictionaries, connections to the
system's own connectors, parameter mappings, non-linear transformations, FMU sources that are
URIs; from SSP 2.0, clocks, scheduled execution and array parameter values. A component's
``implementation`` (any, CoSimulation, ModelExchange) is kept for the master (`Component`).
"""

from __future__ import annotations

import copy
import math
import os
import re
import tempfile
import urllib.parse
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from lxml import etree

from . import units as ssp_units
from .check import check
from .safety import (
    DEFAULT_LIMITS,
    Limits,
    SspError,
    extract_archive,
    parse_xml,
    read_xml,
    remove_tree,
    validate_schema,
)
from .fmi_types import ssp_connector_types

__all__ = [
    "Connector",
    "Component",
    "Connection",
    "System",
    "SspError",
    "open_system",
    "check_system",
    "read_ssd",
    "SSD_FILE",
]

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NS_ESCMRAC = "urn:escmrac:ssp-annotations:1"
NS = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP, "escmrac": NS_ESCMRAC}
OSP_ANNOTATION = "com.opensimulationplatform"
ESCMRAC_ANNOTATION = "org.escmrac.cosim"

SSD_FILE = "SystemStructure.ssd"
SSD_SCHEMA = "SystemStructureDescription.xsd"
SSV_SCHEMA = "SystemStructureParameterValues.xsd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
#: The connector types of SSP 1.0 (those of SSP 2.0: fmi_types.SSP2_CONNECTOR_TYPES).
TYPES = tuple(ssp_connector_types("1.0"))
#: ssv value elements of SSP 2.0 read as numbers (beyond 1.0's Real/Integer/Boolean/String)
SSV_FLOATS = ("Real", "Float64", "Float32")
SSV_INTEGERS = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
#: Longest component or connector name accepted: a recorded variable "<component>.<connector>"
#: becomes a CSV column and an .npz member, whose name zip limits to 65535 bytes.
MAX_NAME = 1000
#: Largest escmrac:StepMultiple (an FMI Integer).
MAX_STEP_MULTIPLE = 2**31 - 1
KINDS = ("input", "output", "parameter", "calculatedParameter")
#: the ssd:Component/@implementation values the master runs (ScheduledExecution is refused)
IMPLEMENTATIONS = ("any", "CoSimulation", "ModelExchange")


@dataclass
class Connector:
    name: str
    kind: str  # "input" | "output" | "parameter" | "calculatedParameter" | "inout"
    type: str | None  # the master's type name (fmi_types: "Real", "Float32", ...); None: the FMU's
    unit: str | None = None
    #: SSP 2.0 array connector: one entry per ssc:Dimension, its size (None: sizeConnector or
    #: unspecified, taken from the FMU); () for a scalar
    dims: tuple[int | None, ...] = ()


@dataclass
class Component:
    name: str
    source: str  # the ssd:Component/@source as written
    fmu_path: Path  # resolved (may not exist: check_system reports it)
    connectors: dict[str, Connector]
    parameters: dict[
        str, float | int | bool | str
    ]  # inline bindings + the chosen set, later overrides earlier
    step_multiple: int = 1  # communication step = step_multiple * system step
    #: every parameter set bound to this component, by name (so check_system can check them all)
    parameter_sets: dict[str, dict[str, float | int | bool | str]] = field(default_factory=dict)
    #: unit given with a Real parameter value (name -> unit), if any
    parameter_units: dict[str, str] = field(default_factory=dict)
    #: ssd:Component/@implementation: "any" (co-simulation if the FMU has it, else Model
    #: Exchange), "CoSimulation" or "ModelExchange"
    implementation: str = "any"


@dataclass
class Connection:
    start_component: str
    start_connector: str
    end_component: str
    end_connector: str
    factor: float = 1.0  # end = factor * start + offset (unit conversion and LinearTransformation folded)
    offset: float = 0.0

    def __str__(self) -> str:
        return f"{self.start_component}.{self.start_connector} -> {self.end_component}.{self.end_connector}"


@dataclass
class System:
    name: str
    source: Path  # the .ssp or .ssd given
    components: dict[str, Component]
    connections: list[Connection]
    start_time: float
    stop_time: float | None
    step_size: float | None
    parameter_set: str | None
    #: names of the parameter sets any component binds (choose one with parameter_set=)
    parameter_sets: list[str] = field(default_factory=list)
    #: units defined in ssd:Units
    units: dict[str, ssp_units.Unit] = field(default_factory=dict)
    #: problems the reader found without the FMUs (also returned by check_system)
    problems: list[str] = field(default_factory=list)
    #: how messages name the .ssd (e.g. "build/ssp/engraving.ssp/SystemStructure.ssd")
    label: str = ""
    #: the SSP version the .ssd declares ("1.0" or "2.0"; a 1.x file reads as "1.0")
    version: str = "1.0"


# ---------------------------------------------------------------------------------------------
# Opening


@contextmanager
def open_system(path, parameter_set: str | None = None, limits: Limits = DEFAULT_LIMITS) -> Iterator[System]:
    """Read an ``.ssp`` archive or ``.ssd`` file; see the module docstring. Raises :class:`SspError`."""
    path = Path(path)
    if not path.exists():
        raise SspError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if path.is_dir():
        ssd = path / SSD_FILE
        yield read_ssd(ssd, parameter_set, label=str(ssd), source=path, limits=limits)
    elif suffix == ".ssd":
        yield read_ssd(path, parameter_set, label=str(path), source=path, limits=limits)
    elif suffix == ".ssp":
        tmp = Path(tempfile.mkdtemp(prefix="escmrac-ssp-"))
        try:
            extract_archive(path, tmp, limits)
            ssd = tmp / SSD_FILE
            if not ssd.is_file():
                raise SspError(f"{path}: archive has no {SSD_FILE} at its root")
            yield read_ssd(
                ssd, parameter_set, label=f"{path}/{SSD_FILE}", source=path, confine=tmp, limits=limits
            )
        finally:
            remove_tree(tmp)
    else:
        raise SspError(f"{path}: not an SSP system (expected a .ssp archive or a .ssd file)")


def check_system(system: System) -> list[str]:
    """Every problem of ``system`` against its FMUs' modelDescriptions (see :mod:`.check`)."""
    return check(system)


# ---------------------------------------------------------------------------------------------
# Reading the .ssd


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _short(name) -> str:
    """A name as messages show it: a very long one cut, with its length."""
    if name is not None and len(name) > 60:
        return f"{name[:40]!r}... ({len(name)} characters)"
    return repr(name)


def _cut(name) -> str:
    return name if name is None or len(name) <= 60 else f"{name[:40]}...({len(name)} characters)"


def _where(el) -> str:
    return f" (line {el.sourceline})" if el is not None and el.sourceline else ""


def ssp_version(root, label: str) -> str:
    """The SSP version of a document's root: "1.0" for 1.x (and none: the 1.0 schema names that),
    "2.0"; SspError naming any other."""
    version = root.get("version")
    if version is None or re.fullmatch(r"1\.[0-9]+(-.*)?", version):
        return "1.0"  # fmpy's 1.0 schemas accept 1.x, and refuse a missing version, as always
    if version == "2.0":
        return "2.0"
    raise SspError(
        f"{label}: <{etree.QName(root).localname}>{_where(root)}: version {_short(version)} is not "
        "supported (this reader reads SSP 1.0 and 2.0)"
    )


class _Reader:
    def __init__(self, ssd: Path, label: str, confine: Path | None, limits: Limits):
        self.ssd = ssd
        self.base = ssd.parent
        self.label = label
        self.confine = confine.resolve() if confine else None
        self.limits = limits
        self.problems: list[str] = []
        self.version = "1.0"

    def problem(self, element: str, message: str) -> None:
        self.problems.append(f"{self.label}: {element}: {message}")

    def error(self, element: str, message: str) -> SspError:
        return SspError(f"{self.label}: {element}: {message}")

    # -- file references -------------------------------------------------------------------
    def resolve(self, source: str, element: str) -> tuple[Path | None, str]:
        """Path of a relative ``source`` URI, or None (with a problem) if it is not acceptable."""
        if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", source) or source.startswith(("/", "\\")):
            self.problem(element, f"source {source!r}: only paths relative to the .ssd are supported")
            return None, source
        if "#" in source or "?" in source:
            self.problem(element, f"source {source!r}: fragments and queries are not supported")
            return None, source
        rel = urllib.parse.unquote(source)
        if "\x00" in rel:
            self.problem(element, f"source {source!r} contains a NUL byte")
            return None, source
        path = self.base / rel
        if self.confine is not None and not path.resolve().is_relative_to(self.confine):
            self.problem(element, f"source {source!r} points outside the archive")
            return None, source
        return path, rel

    # -- the document ------------------------------------------------------------------------
    def read(self, parameter_set: str | None, source: Path) -> System:
        tree = read_xml(self.ssd, self.label, self.limits)
        root = tree.getroot()
        if root.tag != _q("ssd", "SystemStructureDescription"):
            raise self.error(
                f"<{etree.QName(root).localname}>" + _where(root),
                f"root element must be ssd:SystemStructureDescription in namespace {NS_SSD}",
            )
        self.version = ssp_version(root, self.label)
        validate_schema(tree, SSD_SCHEMA, self.label, self.version)
        units = self.read_units(root)
        start, stop, step = self.read_experiment(root)
        system_el = root.find("ssd:System", NS)
        name = system_el.get("name")
        self.reject_unsupported(system_el)
        components, bindings = self.read_components(system_el, units, step)
        if not components:
            self.problem(
                f"ssd:System {_short(name)}" + _where(system_el), "has no components: nothing to simulate"
            )
        sets = {name for comp in components.values() for name in comp.parameter_sets}
        if parameter_set is not None and parameter_set not in sets:
            available = ", ".join(sorted(sets)) or "none"
            raise self.error(f"parameter set {parameter_set!r}", f"not found (available: {available})")
        for comp in components.values():
            comp.parameters = self.apply_bindings(comp, bindings[comp.name], parameter_set)
            if self.confine is not None:
                self.confine_data_files(comp)
        connections = self.read_connections(system_el, components, units)
        return System(
            name=name,
            source=Path(source),
            components=components,
            connections=connections,
            start_time=start,
            stop_time=stop,
            step_size=step,
            parameter_set=parameter_set,
            parameter_sets=sorted(sets),
            units=units,
            problems=self.problems,
            label=self.label,
            version=self.version,
        )

    def read_units(self, root) -> dict[str, ssp_units.Unit]:
        units: dict[str, ssp_units.Unit] = {}
        for el in root.findall("ssd:Units/ssc:Unit", NS):
            name = el.get("name")
            if name in units:
                self.problem(f"ssc:Unit {name!r}" + _where(el), "defined twice")
            units[name] = ssp_units.unit_from_attributes(name, el.find("ssc:BaseUnit", NS).attrib)
            if units[name].factor == 0.0:
                self.problem(f"ssc:Unit {name!r}" + _where(el), "factor must not be 0")
        return units

    def read_experiment(self, root) -> tuple[float, float | None, float | None]:
        exp = root.find("ssd:DefaultExperiment", NS)
        if exp is None:
            return 0.0, None, None
        start = float(exp.get("startTime", 0.0))
        stop = float(exp.get("stopTime")) if exp.get("stopTime") is not None else None
        where = "ssd:DefaultExperiment" + _where(exp)
        if not math.isfinite(start) or (stop is not None and not (math.isfinite(stop) and stop > start)):
            self.problem(where, f"needs finite startTime < stopTime, got {start}..{stop}")
        step = None
        for alg in exp.findall(
            f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:Algorithm/*", NS
        ):
            if alg.tag != _q("osp", "FixedStepAlgorithm"):
                self.problem(where, f"unsupported OSP algorithm <{etree.QName(alg).localname}>")
                continue
            try:
                step = float(alg.get("baseStepSize"))
            except (TypeError, ValueError):
                self.problem("osp:FixedStepAlgorithm" + _where(alg), "baseStepSize must be a number")
                continue
            if not (math.isfinite(step) and step > 0):
                self.problem("osp:FixedStepAlgorithm" + _where(alg), f"baseStepSize must be > 0, got {step}")
                step = None
        return start, stop, step

    def reject_unsupported(self, system_el) -> None:
        for tag, what in (
            ("ssd:Elements/ssd:System", "nested systems are not supported"),
            ("ssd:Elements/ssd:SignalDictionaryReference", "signal dictionaries are not supported"),
            ("ssd:SignalDictionaries", "signal dictionaries are not supported"),
        ):
            for el in system_el.findall(tag, NS):
                name = f" {el.get('name')!r}" if el.get("name") else ""
                self.problem(tag.split("/")[-1] + name + _where(el), what)
        for el in system_el.findall("ssd:ParameterBindings", NS):
            self.problem(
                "ssd:System/ssd:ParameterBindings" + _where(el), "bindings on the system are not supported"
            )

    # -- components ----------------------------------------------------------------------------
    def read_components(self, system_el, units, step) -> tuple[dict[str, Component], dict[str, list]]:
        """The components, and each one's parameter bindings (see :meth:`read_bindings`)."""
        components: dict[str, Component] = {}
        bindings: dict[str, list] = {}
        for el in system_el.findall("ssd:Elements/ssd:Component", NS):
            name = el.get("name")
            where = f"ssd:Component {_short(name)}" + _where(el)
            if len(name) > MAX_NAME:
                self.problem(where, f"name is longer than {MAX_NAME} characters")
                continue
            if name in components:
                self.problem(where, "a component of this name already exists")
                continue
            if el.get("type", FMU_TYPE) != FMU_TYPE:
                self.problem(where, f"type {el.get('type')!r}: only FMUs ({FMU_TYPE}) are supported")
            implementation = el.get("implementation", "any")
            if implementation == "ScheduledExecution":
                self.problem(
                    where, "implementation='ScheduledExecution' is not supported (no scheduled execution)"
                )
            src = el.get("source")
            path, _ = self.resolve(src, where)
            comp = Component(
                name=name,
                source=src,
                fmu_path=path if path is not None else self.base / "__invalid_source__",
                connectors=self.read_connectors(el, name, units),
                parameters={},
                step_multiple=self.read_step_multiple(el, where, step),
                implementation=implementation if implementation in IMPLEMENTATIONS else "any",
            )
            bindings[name] = self.read_bindings(el, comp)
            components[name] = comp
        return components, bindings

    def read_connectors(self, comp_el, comp_name, units) -> dict[str, Connector]:
        connectors: dict[str, Connector] = {}
        for el in comp_el.findall("ssd:Connectors/ssd:Connector", NS):
            name, kind = el.get("name"), el.get("kind")
            where = f"ssd:Connector {comp_name}.{name}" + _where(el)
            if len(name) > MAX_NAME:
                self.problem(
                    f"ssd:Connector {comp_name}.{_short(name)}" + _where(el),
                    f"name is longer than {MAX_NAME} characters",
                )
                continue
            if name in connectors:
                self.problem(where, "declared twice")
            if kind not in KINDS:
                self.problem(where, f"kind {kind!r} is not supported (use one of {', '.join(KINDS)})")
            ctype, unit, dims = None, None, []
            known = ssp_connector_types(self.version)
            for child in el:
                if not isinstance(child.tag, str):
                    continue
                local = etree.QName(child).localname
                if child.tag == _q("ssd", "Clock"):
                    self.problem(
                        where,
                        f"is associated with the clock {_short(child.get('name'))}: clocked and "
                        "scheduled execution are not supported by this master",
                    )
                if etree.QName(child).namespace != NS_SSC:
                    continue
                if local == "Clock":
                    self.problem(
                        where,
                        "is an SSP 2.0 ssc:Clock connector: clocked and scheduled execution are not "
                        "supported by this master",
                    )
                elif local == "Dimension":
                    dims.append(self.read_dimension(child, where))
                elif local in known:
                    ctype = known[local]
                    unit = child.get("unit") if ctype in ("Real", "Float32") else None
            if unit is not None and unit not in units:
                self.problem(where, f"unit {unit!r} is not defined in ssd:Units")
            connectors[name] = Connector(name, kind, ctype, unit, tuple(dims))
        return connectors

    def read_dimension(self, el, where) -> int | None:
        """One ssc:Dimension: its ``size``, or None (``sizeConnector`` or none: the FMU's size)."""
        size, by = el.get("size"), el.get("sizeConnector")
        if size is not None and by is not None:
            self.problem(where, "an ssc:Dimension has both size and sizeConnector (SSP 2.0: an error)")
        return int(size) if size is not None else None  # the schema types size as unsignedLong

    def read_step_multiple(self, comp_el, where, step) -> int:
        multiple = 1
        ours = comp_el.find(
            f"ssd:Annotations/ssc:Annotation[@type='{ESCMRAC_ANNOTATION}']/escmrac:StepMultiple", NS
        )
        if ours is not None:
            try:
                multiple = int(ours.get("value", ""))
                if not 1 <= multiple <= MAX_STEP_MULTIPLE:
                    raise ValueError
            except ValueError:
                self.problem(
                    where,
                    f"escmrac:StepMultiple value {ours.get('value')!r} must be an integer "
                    f"from 1 to {MAX_STEP_MULTIPLE}",
                )
                multiple = 1
        hint = comp_el.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:StepSizeHint", NS)
        if hint is not None and step:
            try:
                ratio = float(hint.get("value")) / step
            except (TypeError, ValueError):
                ratio = float("nan")
            if not (ratio >= 1 and abs(ratio - round(ratio)) <= 1e-9 * ratio):
                self.problem(
                    where, f"osp:StepSizeHint {hint.get('value')!r} is not an integer multiple of {step}"
                )
            elif ours is not None and round(ratio) != multiple:
                self.problem(where, "osp:StepSizeHint and escmrac:StepMultiple disagree")
            else:
                multiple = int(round(ratio))
        return multiple

    # -- parameter bindings ------------------------------------------------------------------
    def read_bindings(self, comp_el, comp: Component) -> list[tuple[str, bool, dict, dict]]:
        """[(set name, inline?, {name: value}, {name: unit})] in document order, prefix applied."""
        out = []
        for el in comp_el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            where = f"ssd:ParameterBinding of {comp.name!r}" + _where(el)
            if el.get("type", SSV_TYPE) != SSV_TYPE:
                self.problem(where, f"type {el.get('type')!r} is not supported (only {SSV_TYPE})")
                continue
            if el.find("ssd:ParameterMapping", NS) is not None:
                self.problem(where, "ssd:ParameterMapping is not supported")
            if el.get("sourceBase", "SSD") != "SSD":
                self.problem(where, "sourceBase='component' is not supported")
                continue
            src = el.get("source")
            if src is not None:
                path, rel = self.resolve(src, where)
                if path is None:
                    continue
                label = f"{self.base_label()}/{rel}"
                if not path.is_file():
                    self.problem(where, f"parameter file {src!r} not found")
                    continue
                tree = read_xml(path, label, self.limits)
                set_el = tree.getroot()
                if set_el.tag != _q("ssv", "ParameterSet"):
                    raise SspError(f"{label}: root element must be ssv:ParameterSet in namespace {NS_SSV}")
                validate_schema(tree, SSV_SCHEMA, label, ssp_version(set_el, label))
                inline = False
            else:
                set_el = el.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                if set_el is None:
                    self.problem(where, "neither a source nor inline ssd:ParameterValues/ssv:ParameterSet")
                    continue
                label = self.label
                inline_label = f"{label} (line {set_el.sourceline})"
                validate_schema(
                    etree.ElementTree(_detached(set_el)),
                    SSV_SCHEMA,
                    inline_label,
                    ssp_version(set_el, inline_label),
                )
                inline = True
            values, units = self.read_parameter_set(set_el, label)
            prefix = el.get("prefix", "")
            if prefix:
                values = {k[len(prefix) :]: v for k, v in values.items() if k.startswith(prefix)}
                units = {k[len(prefix) :]: v for k, v in units.items() if k.startswith(prefix)}
            out.append((set_el.get("name"), inline, values, units))
            if not inline:
                comp.parameter_sets.setdefault(set_el.get("name"), {}).update(values)
        return out

    def base_label(self) -> str:
        return self.label.rsplit("/", 1)[0] if self.confine is not None else str(self.base)

    def read_parameter_set(self, set_el, label) -> tuple[dict, dict]:
        values: dict[str, float | int | bool | str] = {}
        units: dict[str, str] = {}
        for p in set_el.findall("ssv:Parameters/ssv:Parameter", NS):
            name = p.get("name")
            where = f"ssv:Parameter {name!r}" + _where(p)
            typed = [c for c in p if isinstance(c.tag, str) and etree.QName(c).namespace == NS_SSV]
            if not typed:
                continue  # the schema guarantees one; be safe
            kind, raw = etree.QName(typed[0]).localname, typed[0].get("value")
            if typed[0].find("ssv:Value", NS) is not None or p.find("ssc:Dimension", NS) is not None:
                self.problems.append(f"{label}: {where}: array parameter values are not supported")
                continue
            try:
                values[name] = _parse_value(kind, raw)
            except ValueError:
                self.problems.append(f"{label}: {where}: {kind} value {raw!r} is not valid")
                continue
            if kind in SSV_FLOATS and typed[0].get("unit"):
                units[name] = typed[0].get("unit")
        return values, units

    def confine_data_files(self, comp: Component) -> None:
        """An archive is untrusted: a String parameter it binds may name a data file only inside
        the archive (the value then becomes the extracted file's path). One that names a host
        file (absolute, outside the archive, or existing relative to the working folder) is a
        problem; the user can still give such a path on the command line (start values)."""
        for name, value in comp.parameters.items():
            if not isinstance(value, str) or not value:
                continue
            where = f"ssd:Component {_short(comp.name)}: parameter {name}"
            if "\x00" in value:
                self.problem(where, "the value contains a NUL byte")
                continue
            inside = (self.base / value).resolve()
            if inside.is_relative_to(self.confine) and inside.is_file():
                comp.parameters[name] = str(inside)
            elif os.path.isabs(value) or os.path.lexists(value) or not inside.is_relative_to(self.confine):
                self.problem(
                    where,
                    f"{_short(value)} names a file outside the archive (an archive's data "
                    f"files must be inside it; give a file of this machine on the command line: "
                    f"-s {comp.name}.{name}=PATH)",
                )

    @staticmethod
    def apply_bindings(comp: Component, bindings: list, chosen: str | None) -> dict:
        """Inline bindings always, .ssv bindings of the chosen set; in document order."""
        params: dict = {}
        for set_name, inline, values, units in bindings:
            if inline or set_name == chosen:
                params.update(values)
                comp.parameter_units.update(units)
        return params

    # -- connections ---------------------------------------------------------------------------
    def read_connections(self, system_el, components, units) -> list[Connection]:
        connections = []
        for el in system_el.findall("ssd:Connections/ssd:Connection", NS):
            a, y, b, u = (el.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
            ends_text = [_cut(x) for x in (a or "<system>", y, b or "<system>", u)]
            where = "ssd:Connection {}.{} -> {}.{}".format(*ends_text) + _where(el)
            if a is None or b is None:
                self.problem(where, "connections to the system's own connectors are not supported")
                continue
            ends = []
            for comp_name, conn_name in ((a, y), (b, u)):
                comp = components.get(comp_name)
                if comp is None:
                    self.problem(where, f"no component named {_short(comp_name)}")
                elif conn_name not in comp.connectors:
                    self.problem(
                        where, f"component {_short(comp_name)} declares no connector {_short(conn_name)}"
                    )
                else:
                    ends.append(comp.connectors[conn_name])
            factor, offset = 1.0, 0.0
            transforms = [c for c in el if isinstance(c.tag, str) and etree.QName(c).namespace == NS_SSC]
            for t in transforms:
                if t.tag == _q("ssc", "LinearTransformation"):
                    factor = float(t.get("factor", 1.0))  # SSP default: omitted factor = 1
                    offset = float(t.get("offset", 0.0))
                    if not (math.isfinite(factor) and math.isfinite(offset)):
                        self.problem(
                            where,
                            f"ssc:LinearTransformation factor {t.get('factor')!r} and offset "
                            f"{t.get('offset')!r} must be finite numbers",
                        )
                else:
                    self.problem(where, f"ssc:{etree.QName(t).localname} is not supported")
            if len(ends) == 2:
                start, end = ends
                if transforms and (start.type not in (None, "Real") or end.type not in (None, "Real")):
                    self.problem(where, "a LinearTransformation needs Real connectors")
                suppress = el.get("suppressUnitConversion", "false") in ("true", "1")
                if not suppress and start.unit and end.unit and start.unit != end.unit:
                    if start.unit in units and end.unit in units:
                        try:
                            uf, uo = ssp_units.conversion(units[start.unit], units[end.unit])
                        except ValueError as why:
                            self.problem(where, str(why))
                        else:
                            factor, offset = ssp_units.compose(uf, uo, factor, offset)
            connections.append(Connection(a, y, b, u, factor, offset))
        return connections


def _detached(el):
    """A copy of ``el`` as the root of its own tree (for validating inline parameter sets)."""
    return copy.deepcopy(el)


def _parse_value(kind: str, raw: str | None):
    if raw is None:
        raise ValueError
    if kind in SSV_FLOATS:
        return float(raw)
    if kind in SSV_INTEGERS:
        return int(raw)
    if kind == "Boolean":
        if raw in ("true", "1"):
            return True
        if raw in ("false", "0"):
            return False
        raise ValueError
    if kind == "String":
        return raw
    raise ValueError  # Enumeration, Binary


def read_ssd(
    ssd: Path,
    parameter_set: str | None = None,
    *,
    label: str | None = None,
    source: Path | None = None,
    confine: Path | None = None,
    limits: Limits = DEFAULT_LIMITS,
) -> System:
    """Read one ``.ssd`` file (FMU and .ssv sources relative to it). ``confine``: refuse sources
    outside it."""
    ssd = Path(ssd)
    reader = _Reader(ssd, label or str(ssd), confine, limits)
    if not ssd.is_file():
        raise SspError(f"{reader.label}: no such file")
    return reader.read(parameter_set, source or ssd)


def parse_ssd_bytes(data: bytes, label: str) -> etree._ElementTree:
    """Parse and schema-validate SSD bytes (used by the writer's self-check)."""
    tree = parse_xml(data, label)
    validate_schema(tree, SSD_SCHEMA, label, ssp_version(tree.getroot(), label))
    return tree
