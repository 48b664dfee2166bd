"""Writing the shipped systems' files: the ``.ssd``/``.ssv`` documents of ``ssp/``.

The system files in ``ssp/`` are *generated* from the port contract (docs/fmus.md, "Ports and
parameters"; `systems.COMPONENTS`/`systems.CONNECTIONS`) and the paper presets, then committed;
``tests/masters/structure/test_ssp_files.py`` checks the committed files equal what this module
writes, so the files cannot drift from the contract. Regenerate with
``python -m escmrac.masters.structure.writer``. What the systems are: `systems`; packing them
with their FMUs into ``.ssp`` archives: `packer`.

Choices that make third-party engines run the files unmodified (measured: libcosim 0.0.6 via
libcosimpy, ecos 0.7.2 via ecospy):

* the ``ssd:``/``ssc:``/``ssv:``/``osp:`` prefixes exactly (libcosim matches prefixed names);
* ``version="1.0"`` (ecos refuses anything else) wherever SSP 1.0 can say it; SSP 2.0
  (:func:`system_version`) only for a system that needs it (a connector of an FMI 3.0 type
  beyond Float64/Int32/Boolean/String, or an array connector) and for the FMI 3.0 system
  ``engraving_native_fmi3`` (`systems.SSP2_SYSTEMS`): its connectors are ``ssc:Float64``/``ssc:Int32``,
  the FMI 3.0 names; the ``.ssv`` files stay 1.0 (Real, Integer, Boolean values: 2.0 reads them too);
* a typed ``ssc:Real`` (``ssc:Float64`` in 2.0) on every connector (ecos compares connector types);
* the OSP ``FixedStepAlgorithm`` step-size annotation in ``ssd:DefaultExperiment`` (libcosim);
* one ``.ssv`` per (component, parameter set), with unprefixed names, bound by ``source`` with
  the set's name in ``ssv:ParameterSet/@name`` (libcosim and ecos choose sets by that name and
  ignore ``prefix``);
* any ``ssc:LinearTransformation`` is written with an explicit ``factor`` (ecos reads an omitted
  factor as 0; the SSP default, which our reader follows, is 1).
"""

from __future__ import annotations

from pathlib import Path

from lxml import etree

from .fmi_types import SSP1_TYPES, ssp_type_element
from .reader import NS, NS_OSP, NS_SSC, NS_SSD, NS_SSV, OSP_ANNOTATION
from .shipped import SYSTEM_DIR
from .systems import (
    COMPONENTS,
    CONNECTIONS,
    DEVICE_SYSTEMS,
    EXPERIMENT_SETS,
    MODELICA_SYSTEM,
    NATIVE_DEVICE_SYSTEM,
    NATIVE_SSP_VERSIONS,
    NATIVE_SYSTEMS,
    PARAMETER_SETS,
    SET_DESCRIPTIONS,
    START_TIME,
    STEP_SIZE,
    STOP_TIME,
    SYSTEMS,
    device_ssv_file,
    experiment_values,
    parameter_values,
    set_description,
    ssv_file,
)
from ...fmus.models.units import base_unit_attributes

#: The units the system files declare for their connectors (exponents: `fmus.models.units.UNITS`).
SSD_UNITS = ("m", "m/s", "m/s2", "N", "m2", "N/m", "N.s/m", "kg", "s")


def _ssd(tag: str) -> str:
    return f"{{{NS_SSD}}}{tag}"


def _ssc(tag: str) -> str:
    return f"{{{NS_SSC}}}{tag}"


def _ssv(tag: str) -> str:
    return f"{{{NS_SSV}}}{tag}"


def _real(x: float) -> str:
    """Shortest text that reads back as exactly the same double."""
    return repr(float(x))


def ssv_document(
    parameter_set: str, values: dict[str, float | int | bool | str], description: str = ""
) -> bytes:
    """An SSP 1.0 ``.ssv`` parameter set."""
    root = etree.Element(_ssv("ParameterSet"), nsmap={"ssv": NS_SSV}, version="1.0", name=parameter_set)
    if description:
        root.set("description", description)
    params = etree.SubElement(root, _ssv("Parameters"))
    for name, value in values.items():
        p = etree.SubElement(params, _ssv("Parameter"), name=name)
        if isinstance(value, bool):
            etree.SubElement(p, _ssv("Boolean"), value="true" if value else "false")
        elif isinstance(value, int):
            etree.SubElement(p, _ssv("Integer"), value=str(value))
        elif isinstance(value, str):
            etree.SubElement(p, _ssv("String"), value=value)
        else:
            etree.SubElement(p, _ssv("Real"), value=_real(value))
    return _serialize(root)


def _serialize(root) -> bytes:
    # A double-quoted declaration: the most conservative form for other tools' XML readers.
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + etree.tostring(
        root, encoding="UTF-8", pretty_print=True
    )


def linear_transformation(parent, factor: float = 1.0, offset: float = 0.0):
    """Append an ``ssc:LinearTransformation`` with *both* attributes written (ecos reads a missing
    factor as 0)."""
    return etree.SubElement(parent, _ssc("LinearTransformation"), factor=_real(factor), offset=_real(offset))


def ssd_document(system: str, version: str | None = None) -> bytes:
    """The ``.ssd`` of one of :data:`SYSTEMS` or :data:`DEVICE_SYSTEMS`, SSP ``version``
    (default: :func:`system_version`, 1.0 for all of them)."""
    if system in DEVICE_SYSTEMS:
        spec = DEVICE_SYSTEMS[system]
        components = {c: (c, *ports) for c, ports in spec["components"].items()}
        extra = spec.get("extra_bindings", {})
        bindings = {
            c: [device_ssv_file(c, pset) for pset in spec["bindings"].get(c, ())] + list(extra.get(c, ()))
            for c in components
        }
        return system_document(
            system, spec["description"], components, bindings, spec["connections"], version
        )
    fmu_names, with_parameters, description = SYSTEMS[system]
    components = {c: (fmu_names[c], *ports) for c, ports in COMPONENTS.items()}
    bindings = {c: [ssv_file(c, pset) for pset in PARAMETER_SETS] for c in with_parameters}
    return system_document(system, description, components, bindings, CONNECTIONS, version)


def _port(port) -> tuple[str, str | None, str, tuple[int, ...]]:
    """A port of the contract, (name, unit[, type[, dims]]), with its defaults filled in."""
    name, unit, *rest = port
    return name, unit, rest[0] if rest else "Real", tuple(rest[1]) if len(rest) > 1 else ()


def system_version(components) -> str:
    """The SSP version a system needs: "2.0" if a port has an FMI 3.0 type SSP 1.0 lacks (beyond
    Real = Float64, Integer = Int32, Boolean, String, Enumeration, Binary) or is an array, else "1.0"
    (what ecos and libcosim read). ``components``: {name: (FMU stem, inputs, outputs)}."""
    for _, inputs, outputs in components.values():
        for port in (*inputs, *outputs):
            _, _, vtype, dims = _port(port)
            if vtype not in SSP1_TYPES or dims:
                return "2.0"
    return "1.0"


def system_document(system, description, components, bindings, connection_list, version=None) -> bytes:
    """An ``.ssd``: components {name: (FMU stem, inputs, outputs)}, bindings {name: [.ssv paths]},
    connections [(start component, connector, end component, connector)]; SSP ``version``
    (default :func:`system_version`; "1.0" for a system that needs 2.0 is a ValueError)."""
    version = version or system_version(components)
    if version == "1.0" and system_version(components) != "1.0":
        raise ValueError(f"system {system!r} has FMI 3.0 type or array connectors: it needs SSP 2.0")
    nsmap = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP}
    root = etree.Element(_ssd("SystemStructureDescription"), nsmap=nsmap, version=version, name=system)
    root.set("generationTool", "escmrac.masters.structure.writer")
    sys_el = etree.SubElement(root, _ssd("System"), name=system, description=description)
    elements = etree.SubElement(sys_el, _ssd("Elements"))
    for comp, (stem, inputs, outputs) in components.items():
        c = etree.SubElement(
            elements,
            _ssd("Component"),
            name=comp,
            source=f"resources/{stem}.fmu",
            implementation="CoSimulation",
        )
        conns = etree.SubElement(c, _ssd("Connectors"))
        for kind, ports in (("input", inputs), ("output", outputs)):
            for port in ports:
                name, unit, vtype, dims = _port(port)
                if vtype == "Enumeration":  # ssc:Enumeration needs a definition in ssd:Enumerations
                    raise ValueError(f"{comp}.{name}: Enumeration connectors are not written")
                k = etree.SubElement(conns, _ssd("Connector"), name=name, kind=kind)
                typed = etree.SubElement(k, _ssc(ssp_type_element(vtype, version)))
                if unit:
                    typed.set("unit", unit)
                for size in dims:  # SSP 2.0 only (system_version)
                    etree.SubElement(k, _ssc("Dimension"), size=str(size))
        if bindings.get(comp):
            el = etree.SubElement(c, _ssd("ParameterBindings"))
            for source in bindings[comp]:
                etree.SubElement(el, _ssd("ParameterBinding"), source=source)
    # (ssd:Connections needs one ssd:Connection at least: none is written for a system without)
    connections = etree.SubElement(sys_el, _ssd("Connections")) if connection_list else None
    for a, y, b, u in connection_list:
        etree.SubElement(
            connections, _ssd("Connection"), startElement=a, startConnector=y, endElement=b, endConnector=u
        )
    units = etree.SubElement(root, _ssd("Units"))
    for name in SSD_UNITS:
        unit = etree.SubElement(units, _ssc("Unit"), name=name)
        etree.SubElement(unit, _ssc("BaseUnit"), base_unit_attributes(name))
    exp = etree.SubElement(
        root, _ssd("DefaultExperiment"), startTime=_real(START_TIME), stopTime=_real(STOP_TIME)
    )
    ann = etree.SubElement(
        etree.SubElement(exp, _ssd("Annotations")), _ssc("Annotation"), type=OSP_ANNOTATION
    )
    alg = etree.SubElement(ann, f"{{{NS_OSP}}}Algorithm")
    etree.SubElement(alg, f"{{{NS_OSP}}}FixedStepAlgorithm", baseStepSize=_real(STEP_SIZE))
    return _serialize(root)


def system_files() -> dict[str, bytes]:
    """Every committed file of ``ssp/`` (relative path -> bytes)."""
    files = {f"{name}.ssd": ssd_document(name) for name in (*SYSTEMS, *DEVICE_SYSTEMS)}
    for comp in sorted({c for spec in DEVICE_SYSTEMS.values() for c in spec["bindings"]}):
        for pset in EXPERIMENT_SETS:
            key = "paper-experiment-device" if pset == "paper-experiment" else pset
            desc = (
                f"{comp} parameters of the {pset!r} set of the device systems: {set_description(key)} "
                "(generated by escmrac.masters.structure.writer)"
            )
            files[device_ssv_file(comp, pset)] = ssv_document(pset, experiment_values(comp, pset), desc)
    components = sorted({c for _, with_params, _ in SYSTEMS.values() for c in with_params})
    for comp in components:
        for pset in PARAMETER_SETS:
            desc = (
                f"{comp} parameters of the {pset!r} set: {SET_DESCRIPTIONS[pset]} "
                "(generated by escmrac.masters.structure.writer)"
            )
            files[ssv_file(comp, pset)] = ssv_document(pset, parameter_values(comp, pset), desc)
    return files


def write_system_files(dest: Path = SYSTEM_DIR) -> list[Path]:
    """(Re)write :func:`system_files` under ``dest``; returns the paths written."""
    written = []
    for rel, data in system_files().items():
        path = Path(dest) / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        written.append(path)
    return written


def modelica_ssd() -> bytes:
    """``engraving.ssd`` with Plant and ContactEnvironment taken from the Modelica FMUs.

    An SSP edit only: the component names, connectors, connections, parameter bindings and the
    default experiment are those of ``engraving.ssd``; two ``source`` attributes change.
    """
    from ...fmus.toolchain import modelica_build as _modelica  # start-up time (numpy, the Modelica toolchain)

    root = etree.fromstring(ssd_document("engraving"))
    root.set("name", MODELICA_SYSTEM)
    root.set("generationTool", "escmrac.fmus.toolchain.modelica_build")
    system = root.find("ssd:System", NS)
    system.set("name", MODELICA_SYSTEM)
    system.set(
        "description",
        "The engraving task with the Plant and the ContactEnvironment compiled from "
        "Modelica (fmus/modelica/*.mo, escmrac.fmus.toolchain.modelica_build): an SSP edit only.",
    )
    for model, _ in _modelica.PROJECT_MODELS:
        comp = system.find(f"ssd:Elements/ssd:Component[@name='{model}']", NS)
        comp.set("source", f"resources/{model}{_modelica.FMU_SUFFIX}.fmu")
    return _serialize(root)


def modelica_ssd_path() -> Path:
    return SYSTEM_DIR / f"{MODELICA_SYSTEM}.ssd"


def native_ssd(fmi_version: int, ssp_version: str | None = None) -> bytes:
    """``engraving.ssd`` with every component taken from its native twin (FMI 2.0 or 3.0).

    An SSP edit only: the native FMUs keep the Python ones' model names, ports and file names
    (``native/fmi<v>/<Name>.fmu``), so components, connectors, connections, the parameter sets
    and the default experiment are those of ``engraving.ssd``; the system's name changes, and
    the FMI 3.0 system is SSP 2.0 (:data:`NATIVE_SSP_VERSIONS`; ``ssp_version`` overrides it).
    """
    version = ssp_version or NATIVE_SSP_VERSIONS[fmi_version]
    return _renamed_ssd(
        "engraving",
        NATIVE_SYSTEMS[fmi_version],
        f"The engraving task with the native (C) FMI {fmi_version}.0 FMUs "
        "(fmus/native/, escmrac.fmus.toolchain.native_build): an SSP edit of engraving.ssd only"
        + (f", written as SSP {version}." if version != "1.0" else "."),
        version,
    )


def native_device_ssd() -> bytes:
    """``engraving_device.ssd`` with every component (ThrustTubeDevice too) from its native FMI 2.0
    twin: an SSP edit only, as :func:`native_ssd`."""
    return _renamed_ssd(
        "engraving_device",
        NATIVE_DEVICE_SYSTEM,
        "The experiment of Sec. IV-B in simulation with the native (C) FMI 2.0 FMUs (fmus/native/, "
        "escmrac.fmus.toolchain.native_build; the ThrustTubeDevice twin included): an SSP edit of "
        "engraving_device.ssd only.",
    )


def _renamed_ssd(base: str, name: str, description: str, version: str | None = None) -> bytes:
    """The ``.ssd`` of system ``base`` (SSP ``version``) under another name and description."""
    root = etree.fromstring(ssd_document(base, version))
    root.set("name", name)
    root.set("generationTool", "escmrac.masters.structure.writer")
    system = root.find("ssd:System", NS)
    system.set("name", name)
    system.set("description", description)
    return _serialize(root)


def native_ssd_path(fmi_version: int) -> Path:
    return SYSTEM_DIR / f"{NATIVE_SYSTEMS[fmi_version]}.ssd"


if __name__ == "__main__":
    for written in write_system_files():
        print(written)
    for v in NATIVE_SYSTEMS:
        native_ssd_path(v).write_bytes(native_ssd(v))
        print(native_ssd_path(v))
    (SYSTEM_DIR / f"{NATIVE_DEVICE_SYSTEM}.ssd").write_bytes(native_device_ssd())
    print(SYSTEM_DIR / f"{NATIVE_DEVICE_SYSTEM}.ssd")
    modelica_ssd_path().write_bytes(modelica_ssd())
    print(modelica_ssd_path())
