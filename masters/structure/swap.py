"""``escmrac swap SSP --component NAME --fmu FILE [--output NEW.ssp]``: replace one FMU, checked.

Swapping a component (a Python FMU for one compiled from Modelica here, or exported by
OpenModelica or Dymola) is an SSP edit: the component's ``source`` points at the new FMU. This
module makes the edit safe. Before anything is written it checks the new FMU against the
system:

* it is an FMI 2.0 or 3.0 co-simulation FMU with a readable modelDescription (FMI 3.0 types
  compared under their FMI 2.0 names, `fmi_types`: Float64 is Real, Int32 Integer; the master
  steps FMI 2.0 and 3.0 components side by side);
* every *connected* port of the component exists in the new FMU with the same causality
  (input/output) and type as in the old FMU, and a unit convertible to the connector's unit
  (same SI base-unit exponents; a unit without a ``BaseUnit`` definition must have the same
  name). A convertible unit of another name (``mm`` for ``m``) is accepted: the connector's
  ``unit`` is set to the new FMU's unit (and ``ssd:Units`` gets its definition) so that a master
  that converts units — escmrac's does; libcosim and ecos do not — converts at the connection;
  the report says so;
* every parameter any parameter binding of the component sets (inline ``ssd:ParameterValues``
  and every ``.ssv`` parameter set) exists in the new FMU as a parameter (or input), of a type
  that takes the bound value.

Every mismatch is reported (one line each, naming the port or parameter and what differs) and
nothing is written. Otherwise the new archive (the old one with the new FMU under
``resources/``, the old FMU dropped if no other component uses it, and the edited
``SystemStructure.ssd``) is written to a temporary file beside the output, checked again with
the SSP reader and checker, and renamed onto the output in one step. Without ``--output`` the
input archive is replaced (atomically).
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from lxml import etree

from .reader import NS, NS_SSC, NS_SSD, SSD_FILE, check_system, open_system
from .check import binding_problem, read_model_description, variable_unit
from .safety import DEFAULT_LIMITS, extract_archive, parse_xml, read_limited, remove_tree
from .fmi_types import fmi2_typed
from .units import EXPONENTS, Unit, unit_from_fmpy
from ..errors import SwapError
from ...fmus.atomic import write_atomic

__all__ = ["SwapError", "SwapReport", "check_swap", "swap"]


@dataclass
class SwapReport:
    """What :func:`check_swap` found: ``problems`` refuse the swap, ``notes`` do not."""

    component: str
    old_fmu: str
    new_fmu: str
    ports: list[str] = field(default_factory=list)  # connected ports checked
    parameters: list[str] = field(default_factory=list)  # bound parameters checked
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: connector name -> (new unit name, Unit) where the connector's unit must change
    unit_changes: dict[str, tuple[str, Unit | None]] = field(default_factory=dict)


def _units_of(md) -> dict[str, Unit | None]:
    return {u.name: unit_from_fmpy(u) for u in (md.unitDefinitions or [])}


def _describe(var, unit: str | None) -> str:
    return f"{var.causality} {var.type}" + (f" [{unit}]" if unit else "")


def check_swap(system, component: str, new_fmu: Path) -> SwapReport:
    """Check that ``new_fmu`` can replace ``component`` of the open ``system`` (see module doc)."""
    label = system.label or str(system.source)
    if component not in system.components:
        known = ", ".join(sorted(system.components)) or "none"
        raise SwapError([f"{label}: no component {component!r} (components: {known})"])
    comp = system.components[component]
    new_fmu = Path(new_fmu)
    if not new_fmu.is_file():
        raise SwapError([f"{new_fmu}: no such FMU file"])
    new_md = read_model_description(new_fmu, str(new_fmu))
    report = SwapReport(component, comp.source, str(new_fmu))
    where = f"{label}: component {component!r}: {new_fmu.name}"
    if str(new_md.fmiVersion) not in ("2.0", "3.0"):
        report.problems.append(f"{where}: FMI version {new_md.fmiVersion}, the master takes FMI 2.0 and 3.0")
    if new_md.coSimulation is None:
        report.problems.append(f"{where}: not a co-simulation FMU (no CoSimulation element)")
    old_md = (
        read_model_description(comp.fmu_path, f"{label}: {comp.source}") if comp.fmu_path.is_file() else None
    )
    new_vars = {v.name: fmi2_typed(v) for v in new_md.modelVariables}
    old_vars = {v.name: fmi2_typed(v) for v in old_md.modelVariables} if old_md else {}
    new_units, old_units = _units_of(new_md), (_units_of(old_md) if old_md else {})
    system_units = dict(system.units)

    ports = sorted(
        {c.start_connector for c in system.connections if c.start_component == component}
        | {c.end_connector for c in system.connections if c.end_component == component}
    )
    report.ports = ports
    for port in ports:
        connector = comp.connectors.get(port)
        old = old_vars.get(port)
        causality = old.causality if old is not None else (connector.kind if connector else None)
        var_type = old.type if old is not None else (connector.type if connector else None)
        want_unit = (connector.unit if connector and connector.unit else None) or (
            variable_unit(old) if old else None
        )
        new = new_vars.get(port)
        expected = f"{causality} {var_type}" + (f" [{want_unit}]" if want_unit else "")
        if new is None:
            report.problems.append(f"{where}: missing port {port!r} (connected; expected {expected})")
            continue
        if causality and new.causality != causality:
            report.problems.append(
                f"{where}: port {port!r} has causality {new.causality!r}, "
                f"expected {causality!r} (it is connected as an {causality})"
            )
        if var_type and new.type != var_type:
            report.problems.append(f"{where}: port {port!r} has type {new.type}, expected {var_type}")
        new_unit = variable_unit(new)
        if want_unit is None or new_unit is None:
            if want_unit != new_unit:
                report.notes.append(
                    f"port {port!r}: unit {new_unit or 'none'} vs {want_unit or 'none'} "
                    "(one side declares no unit: not checked)"
                )
            continue
        if new_unit == want_unit:
            continue
        a = new_units.get(new_unit)
        b = system_units.get(want_unit) or old_units.get(want_unit)
        if a is None or b is None:
            report.problems.append(
                f"{where}: port {port!r} has unit {new_unit!r}, expected {want_unit!r}, "
                "and without a BaseUnit definition of both they cannot be converted"
            )
        elif a.exponents != b.exponents:
            report.problems.append(
                f"{where}: port {port!r} has unit {new_unit!r} ({a.dimension()}), which "
                f"cannot be converted to {want_unit!r} ({b.dimension()})"
            )
        else:
            report.unit_changes[port] = (new_unit, a)
            report.notes.append(
                f"port {port!r}: unit {new_unit!r} converted to {want_unit!r} at the connection "
                "(escmrac's master converts; libcosim and ecos do not)"
            )

    bound: dict[str, object] = dict(comp.parameters)
    for values in comp.parameter_sets.values():
        bound.update(values)
    report.parameters = sorted(bound)
    for name in report.parameters:
        var = new_vars.get(name)
        if var is None:
            sets = sorted(s for s, values in comp.parameter_sets.items() if name in values)
            origin = f"parameter set(s) {', '.join(sets)}" if sets else "an inline parameter binding"
            report.problems.append(f"{where}: missing parameter {name!r} (bound by {origin})")
            continue
        problem = binding_problem(var, bound[name])
        if problem is not None:
            report.problems.append(f"{where}: bound parameter {name!r}: {problem}")
    return report


# ------------------------------------------------------------------------------------------
# Writing the new archive
# ------------------------------------------------------------------------------------------
def _member_for(new_fmu: Path, keep: set[str]) -> str:
    """Archive name for the new FMU under resources/, not clashing with an FMU still in use."""
    stem, n = new_fmu.stem, 0  # (a member of the same name not in use is overwritten)
    while True:
        name = f"resources/{stem}{'' if n == 0 else f'_{n}'}.fmu"
        if name not in keep:
            return name
        n += 1


#: the connector type elements that take a unit (SSP 1.0's Real; 2.0's Float64 and Float32 too)
_FLOATS = ("Real", "Float64", "Float32")


def _set_unit(root, connector_el, unit_name: str, unit: Unit | None) -> None:
    # the float type element: ssc:Real (SSP 1.0, 2.0), ssc:Float64 or ssc:Float32 (SSP 2.0)
    found = [connector_el.find(f"ssc:{t}", NS) for t in _FLOATS]
    real = next((el for el in found if el is not None), None)
    if real is None:
        real = etree.SubElement(connector_el, f"{{{NS_SSC}}}Real")
    real.set("unit", unit_name)
    if unit is None:
        return
    units = root.find("ssd:Units", NS)
    if units is None:
        units = etree.Element(f"{{{NS_SSD}}}Units")
        system = root.find("ssd:System", NS)
        system.addnext(units)  # schema order: System, Enumerations, Units, DefaultExperiment
    if units.find(f"ssc:Unit[@name='{unit_name}']", NS) is None:
        u = etree.SubElement(units, f"{{{NS_SSC}}}Unit", name=unit_name)
        attrib = {k: str(e) for k, e in zip(EXPONENTS, unit.exponents) if e}
        if unit.factor != 1.0:
            attrib["factor"] = repr(unit.factor)
        if unit.offset != 0.0:
            attrib["offset"] = repr(unit.offset)
        etree.SubElement(u, f"{{{NS_SSC}}}BaseUnit", attrib)


def swap(ssp_path, component: str, new_fmu, output=None) -> SwapReport:
    """Check and, if nothing is wrong, write the archive with ``component`` using ``new_fmu``.

    Raises :class:`SwapError` listing every mismatch (nothing written) or :class:`SspError` for an
    unreadable archive. Returns the report (its ``notes`` say what was adapted).
    """
    ssp_path, new_fmu = Path(ssp_path), Path(new_fmu)
    output = Path(output) if output is not None else ssp_path
    if ssp_path.suffix.lower() != ".ssp" or not ssp_path.is_file():
        raise SwapError([f"{ssp_path}: not an .ssp archive"])
    if output.suffix.lower() != ".ssp":
        raise SwapError([f"{output}: the output must be an .ssp file"])
    with open_system(ssp_path) as system:
        problems = check_system(system)
        if problems:
            raise SwapError([f"{ssp_path}: the system has problems before the swap: {p}" for p in problems])
        report = check_swap(system, component, new_fmu)
        sources = {c.name: c.source for c in system.components.values()}
    if report.problems:
        raise SwapError(report.problems)

    tmp_dir = Path(tempfile.mkdtemp(prefix="escmrac-swap-"))
    try:
        extract_archive(ssp_path, tmp_dir, DEFAULT_LIMITS)
        ssd_path = tmp_dir / SSD_FILE
        tree = parse_xml(
            read_limited(ssd_path, f"{ssp_path}/{SSD_FILE}", DEFAULT_LIMITS.xml_bytes),
            f"{ssp_path}/{SSD_FILE}",
        )
        root = tree.getroot()
        comp_el = root.find(f"ssd:System/ssd:Elements/ssd:Component[@name='{component}']", NS)
        old_source = sources[component]
        in_use = {str(PurePosixPath(s)) for n, s in sources.items() if n != component}
        new_member = _member_for(new_fmu, in_use)
        comp_el.set("source", new_member)
        for port, (unit_name, unit) in report.unit_changes.items():
            conn = comp_el.find(f"ssd:Connectors/ssd:Connector[@name='{port}']", NS)
            if conn is not None:
                _set_unit(root, conn, unit_name, unit)
        old_member = str(PurePosixPath(old_source))
        if old_member not in in_use and old_member != new_member:
            (tmp_dir / old_member).unlink(missing_ok=True)
            report.notes.append(f"{old_member} removed (no other component uses it)")
        shutil.copyfile(new_fmu, tmp_dir / new_member)
        ssd_path.write_bytes(
            b'<?xml version="1.0" encoding="UTF-8"?>\n' + etree.tostring(root, encoding="UTF-8")
        )

        def pack(tmp: Path) -> None:
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.write(ssd_path, SSD_FILE)
                for path in sorted(p for p in tmp_dir.rglob("*") if p.is_file() and p != ssd_path):
                    rel = path.relative_to(tmp_dir).as_posix()
                    method = zipfile.ZIP_STORED if rel.endswith(".fmu") else zipfile.ZIP_DEFLATED
                    zf.write(path, rel, compress_type=method)
            with open_system(tmp) as swapped:
                after = check_system(swapped)
            if after:
                raise SwapError([f"{output}: the swapped system has problems: {p}" for p in after])

        write_atomic(output, pack, suffix=".ssp")  # the reader knows an archive by its suffix
    finally:
        remove_tree(tmp_dir)
    report.notes.insert(0, f"{component}: {old_source} -> {new_member}")
    return report
