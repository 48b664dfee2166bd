"""Writing the engraving system: the ``.ssd``/``.ssv`` files in ``ssp/`` and the packed ``.ssp`` archive.

The system files in ``ssp/`` are *generated* from the port contract (docs/fmus.md, "Ports and
parameters"; below as :data:`COMPONENTS`/:data:`CONNECTIONS`) and the paper presets, then committed;
``tests/masters/structure/test_ssp_files.py`` checks the committed files equal what this module
writes, so the files cannot drift from the contract. Regenerate with
``python -m escmrac.masters.structure.writer``.

Choices that make third-party engines run the files unmodified (measured: libcosim 0.0.6 via
libcosimpy, ecos 0.7.2 via ecospy):

* the ``ssd:``/``ssc:``/``ssv:``/``osp:`` prefixes exactly (libcosim matches prefixed names);
* ``version="1.0"`` (ecos refuses anything else) wherever SSP 1.0 can say it; SSP 2.0
  (:func:`system_version`) only for a system that needs it (a connector of an FMI 3.0 type
  beyond Float64/Int32/Boolean/String, or an array connector) and for the FMI 3.0 system
  ``engraving_native_fmi3`` (:data:`SSP2_SYSTEMS`): its connectors are ``ssc:Float64``/``ssc:Int32``,
  the FMI 3.0 names; the ``.ssv`` files stay 1.0 (Real, Integer, Boolean values: 2.0 reads them too);
* a typed ``ssc:Real`` (``ssc:Float64`` in 2.0) on every connector (ecos compares connector types);
* the OSP ``FixedStepAlgorithm`` step-size annotation in ``ssd:DefaultExperiment`` (libcosim);
* one ``.ssv`` per (component, parameter set), with unprefixed names, bound by ``source`` with
  the set's name in ``ssv:ParameterSet/@name`` (libcosim and ecos choose sets by that name and
  ignore ``prefix``);
* any ``ssc:LinearTransformation`` is written with an explicit ``factor`` (ecos reads an omitted
  factor as 0; the SSP default, which our reader follows, is 1).

Parameter sets (every set binds the controller, the plant and, for the linear environment, the
environment, so each set alone defines the run):

* ``paper-simulation``: Sec. IV-A — the plant/environment split of A (presets.K_P, K_D, M_D,
  K_E, D_E), ω_j and c_j of Sec. IV-A, the documented choices β, q, g, d, â(0), and
  ``auto_phi = true`` (φ_j designed by the FMU for these β, q, ω: design.demodulation_phases).
* ``paper-experiment``: as paper-simulation with Sec. IV-B's q, c and ω (φ redesigned for them
  by ``auto_phi``). These are the device's values (Sec. IV-B): on the simulated Sec. IV-A plant
  the dither alone (g = 0) gives a peak error of 0.77 m and the adaptation diverges (measured
  with masters.monolithic; docs/choices.md says why): the divergence guard stops the run. The
  device systems below carry the experiment's working sets.
* ``siso``: paper-simulation with ``mimo = false`` (the baseline of [10]).
* ``paper-fig3``: paper-simulation started with a 1 mm error in both directions (Fig. 3).

Device systems (:data:`DEVICE_SYSTEMS`): ``engraving_device`` (the ThrustTubeDevice FMU) and
``engraving_hil`` (the ThrustTubeAdapter), with the sets ``paper-experiment`` and
``paper-experiment-siso`` of :func:`experiment_values` (files ``<Component>.device-<set>.ssv``;
the HIL system also binds the hand-written ``*.hil.ssv``).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
from lxml import etree

from ...controllers import experiment, law, presets
from .reader import (
    NS,
    NS_OSP,
    NS_SSC,
    NS_SSD,
    NS_SSV,
    OSP_ANNOTATION,
    SSD_FILE,
    SspError,
    check_system,
    open_system,
)
from .fmi_types import SSP1_TYPES, ssp_type_element
from .safety import read_xml
from .shipped import SYSTEM_DIR  # re-exported: where the committed system files live
from ...fmus.atomic import write_atomic
from ...fmus import components as registry
from ...fmus.models.units import base_unit_attributes

START_TIME, STOP_TIME, STEP_SIZE = 0.0, 20.0, 1e-3

#: The units the system files declare for their connectors (exponents: `fmus.models.units.UNITS`).
SSD_UNITS = ("m", "m/s", "m/s2", "N", "m2", "N/m", "N.s/m", "kg", "s")

_POS, _VEL, _ACC = "m", "m/s", "m/s2"
_STATE = [("x1", _POS), ("v1", _VEL), ("x2", _POS), ("v2", _VEL)]
_REF = [
    ("x1_ref", _POS),
    ("v1_ref", _VEL),
    ("a1_ref", _ACC),
    ("x2_ref", _POS),
    ("v2_ref", _VEL),
    ("a2_ref", _ACC),
]


#: The port contract (docs/fmus.md, "Ports and parameters"): component -> (inputs, outputs), each
#: [(name, unit, type, dims)] (unit None: dimensionless or none; type, the master's name
#: (fmi_types), default Real; dims, an array port's dimensions, default () a scalar).
COMPONENTS: dict[str, tuple[list, list]] = {
    "ReferenceSignal": ([], [("r1", _POS), ("r2", _POS)]),
    "ReferenceModel": ([("r1", _POS), ("r2", _POS)], _REF),
    "EscMracController": (
        _STATE + _REF,
        [("u1", "N"), ("u2", "N"), ("J", "m2")]
        + [(f"a_hat[{j}]", law.A_UNITS[j]) for j in range(10)]
        + [("alarm", None, "Integer")],
    ),
    "Plant": ([("u1", "N"), ("u2", "N"), ("fe1", "N"), ("fe2", "N")], _STATE + [("a1", _ACC), ("a2", _ACC)]),
    "ContactEnvironment": (_STATE, [("fe1", "N"), ("fe2", "N")]),
}

#: The wiring of the engraving loop: (start component, start connector, end component, end connector).
CONNECTIONS: list[tuple[str, str, str, str]] = (
    [("ReferenceSignal", r, "ReferenceModel", r) for r in ("r1", "r2")]
    + [("ReferenceModel", n, "EscMracController", n) for n, _ in _REF]
    + [("Plant", n, "EscMracController", n) for n, _ in _STATE]
    + [("EscMracController", u, "Plant", u) for u in ("u1", "u2")]
    + [("Plant", n, "ContactEnvironment", n) for n, _ in _STATE]
    + [("ContactEnvironment", f, "Plant", f) for f in ("fe1", "fe2")]
)

PARAMETER_SETS = ("paper-simulation", "paper-experiment", "siso", "paper-fig3")

SET_DESCRIPTIONS = {
    "paper-simulation": "Sec. IV-A simulation",
    "paper-experiment": "Sec. IV-B experiment q, c, omega, meant for the device; on the simulated "
    "Sec. IV-A plant the dither alone gives a peak error of 0.77 m and adaptation diverges (docs/ssp.md)",
    "siso": "Sec. IV-A simulation with the SISO ESC-MRAC baseline",
    "paper-fig3": "Sec. IV-A simulation started with a 1 mm position error in both directions, "
    "as Fig. 3 shows",
    "paper-experiment-device": "Sec. IV-B experiment on the ThrustTube device model: the paper's q, c, "
    "omega verbatim, MIMO ESC-MRAC + the fixed-gain PD, g from the documented search "
    "(masters/studies/experiment.py)",
    "paper-experiment-siso": "Sec. IV-B experiment, SISO ESC-MRAC baseline with the same PD, g tuned by the "
    "same documented search (masters/studies/experiment.py)",
}


def _set_description(name: str) -> str:
    if name in SET_DESCRIPTIONS:
        return SET_DESCRIPTIONS[name]
    kind = experiment.STUDY_SETS[name][0]
    return (
        f"Sec. IV-B experiment, {kind} tuned by escmrac study examples/study_device.toml "
        "(controllers/experiment.py STUDY_SETS; README: what the study finds)"
    )


#: Initial 1 mm error of the paper-fig3 set (Fig. 3: "the position tracking error ... approaches 1 mm").
FIG3_INITIAL_ERROR = 1e-3  # m

#: FMUs the alternative systems need beyond the five of escmrac.fmus.build.FMUS: name -> slave module.
VARIANT_FMUS = registry.slave_modules("variant")

#: The systems in ssp/: file stem -> (FMU file stem per component, components with parameter files).
SYSTEMS = {
    "engraving": (
        {name: name for name in COMPONENTS},
        ("EscMracController", "Plant", "ContactEnvironment"),
        "The engraving task of Sec. IV: reference signal, reference model (5), MIMO ESC-MRAC "
        "controller (8)-(13), impedance-controlled end effector (1) and the linear plasticine contact.",
    ),
    "engraving_unilateral": (
        {**{name: name for name in COMPONENTS}, "ContactEnvironment": "UnilateralContactEnvironment"},
        ("EscMracController", "Plant"),
        "The engraving task with the environment swapped for a stiffer, nonlinear unilateral "
        "contact (escmrac.fmus.models.environment.UnilateralContact): an SSP edit only.",
    ),
}


# ---------------------------------------------------------------------------------------------
# The device experiment (Sec. IV-B): engraving_device (simulated ThrustTube) and engraving_hil

#: Parameter sets of the device systems (the same names in both, so a run swaps only the .ssp).
EXPERIMENT_SETS = ("paper-experiment", "paper-experiment-siso", *experiment.STUDY_SETS)

_DEVICE_PORTS = ([("u1", "N"), ("u2", "N")], _STATE + [("f1", "N"), ("f2", "N")])
_LOOP = {name: COMPONENTS[name] for name in ("ReferenceSignal", "ReferenceModel", "EscMracController")}


def _device_loop(device: str) -> list[tuple[str, str, str, str]]:
    return (
        [("ReferenceSignal", r, "ReferenceModel", r) for r in ("r1", "r2")]
        + [("ReferenceModel", n, "EscMracController", n) for n, _ in _REF]
        + [(device, n, "EscMracController", n) for n, _ in _STATE]
        + [("EscMracController", u, device, u) for u in ("u1", "u2")]
    )


#: file stem -> components {name: (inputs, outputs)}, connections, bound sets, description.
DEVICE_SYSTEMS = {
    "engraving_device": {
        "components": {
            **_LOOP,
            "ThrustTubeDevice": (
                _DEVICE_PORTS[0],
                _DEVICE_PORTS[1] + [("groove", "m"), ("status", None, "Integer")],
            ),
        },
        "connections": _device_loop("ThrustTubeDevice"),
        "bindings": {c: EXPERIMENT_SETS for c in ("ReferenceModel", "EscMracController", "ThrustTubeDevice")},
        "description": "The experiment of Sec. IV-B in simulation: reference signal, reference model (5), "
        "ESC-MRAC + fixed-gain PD, and the ThrustTube device model engraving plasticine (ThrustTubeDevice: "
        "the physics of the HIL emulator). Same ports as engraving_hil.",
    },
    "engraving_hil": {
        "components": {
            **_LOOP,
            "ThrustTubeAdapter": (
                _DEVICE_PORTS[0],
                _DEVICE_PORTS[1]
                + [
                    (n, None, "Integer")
                    for n in (
                        "status",
                        "rejected",
                        "rejected_malformed",
                        "rejected_version",
                        "rejected_sequence",
                        "retries",
                        "device_rejected",
                    )
                ]
                + [("rtt", "s")],
            ),
        },
        "connections": _device_loop("ThrustTubeAdapter"),
        "bindings": {c: EXPERIMENT_SETS for c in ("ReferenceModel", "EscMracController")},
        "extra_bindings": {
            "EscMracController": ("resources/EscMracController.hil.ssv",),
            "ThrustTubeAdapter": ("resources/ThrustTubeAdapter.hil.ssv",),
        },
        "description": "Hardware in the loop: the engraving task of Sec. IV-B with Plant + "
        "ContactEnvironment replaced by the ThrustTubeAdapter (UDP to the device or "
        "`escmrac thrusttube-emulator`); run with "
        "`escmrac run ... --parameter-set paper-experiment --realtime` (docs/hil.md).",
    },
}


def device_ssv_file(component: str, parameter_set: str) -> str:
    """Archive path of a device-system parameter file (the set name inside is ``parameter_set``)."""
    return f"resources/{component}.device-{parameter_set}.ssv"


def experiment_values(component: str, parameter_set: str) -> dict[str, float | bool | int]:
    """FMI parameter values of the device experiment sets (docs/choices.md, "Device experiment")."""
    if parameter_set not in EXPERIMENT_SETS:
        raise ValueError(f"unknown device parameter set {parameter_set!r}")
    if component == "ReferenceModel":
        out: dict[str, float | bool | int] = {"prefilter": True}
        for i in range(4):
            for j in range(4):
                out[f"A_star[{i + 1},{j + 1}]"] = float(presets.A_STAR_EXPERIMENT[i, j])
        return out
    if component == "ThrustTubeDevice":
        return {"seed": 0}
    if component != "EscMracController":
        return {}
    if parameter_set in experiment.STUDY_SETS:
        s = experiment.study_settings(parameter_set)
    else:
        s = experiment.settings(parameter_set == "paper-experiment")
    return controller_values(s)


def controller_values(s) -> dict[str, float | bool]:
    """The EscMracController FMU's parameter values of the settings ``s`` (EscMracSettings; φ
    designed by the FMU, ``auto_phi``): the device sets' values, and `escmrac study`'s per run."""
    out: dict[str, float | bool] = {"mimo": bool(s.mimo), "auto_phi": True, "adapt": bool(s.adapt)}
    for name, values, first in (
        ("omega", s.omega, 0),
        ("c", s.c, 0),
        ("g", s.g, 0),
        ("d", s.d, 0),
        ("a_hat_start", s.a_hat_start, 0),
        ("beta", s.beta, 0),
        ("q", s.q, 1),
        ("pd_kp", s.pd_kp, 1),
        ("pd_kd", s.pd_kd, 1),
    ):
        for k, v in enumerate(np.asarray(values, float)):
            out[f"{name}[{k + first}]"] = float(v)
    return out


def _ssd(tag: str) -> str:
    return f"{{{NS_SSD}}}{tag}"


def _ssc(tag: str) -> str:
    return f"{{{NS_SSC}}}{tag}"


def _ssv(tag: str) -> str:
    return f"{{{NS_SSV}}}{tag}"


def _real(x: float) -> str:
    """Shortest text that reads back as exactly the same double."""
    return repr(float(x))


def ssv_file(component: str, parameter_set: str) -> str:
    """The archive path of one component's parameter file for one set."""
    return f"resources/{component}.{parameter_set}.ssv"


# ---------------------------------------------------------------------------------------------
# Parameter values


def parameter_values(component: str, parameter_set: str) -> dict[str, float | bool]:
    """The FMI parameter values of ``component`` in ``parameter_set`` (names of the port contract)."""
    if parameter_set not in PARAMETER_SETS:
        raise ValueError(f"unknown parameter set {parameter_set!r}")
    if component == "Plant":
        out: dict[str, float | bool] = {}
        for label, mat in (("M_d", presets.M_D), ("K_D", presets.K_D), ("K_P", presets.K_P)):
            for i in range(2):
                for j in range(2):
                    out[f"{label}[{i + 1},{j + 1}]"] = float(mat[i, j])
        if parameter_set == "paper-fig3":  # x* starts at rest at 0: e(0) = 1 mm per direction
            out["x_start[1]"] = out["x_start[3]"] = FIG3_INITIAL_ERROR
        return out
    if component == "ContactEnvironment":
        return {"k_e": float(presets.K_E), "d_e": float(presets.D_E)}
    if component != "EscMracController":
        return {}
    if parameter_set == "paper-experiment":
        q, c, omega = presets.Q_EXPERIMENT, presets.C_EXPERIMENT, presets.OMEGA_EXPERIMENT
    else:
        q, c, omega = presets.Q_DEFAULT, presets.C_SIMULATION, presets.OMEGA_SIMULATION
    # φ_j: the FMU designs them from β, q, ω at initialization (auto_phi), so a set that changes
    # ω or q gets matching phases; design.demodulation_phases is the same computation.
    out = {"mimo": parameter_set != "siso", "auto_phi": True}
    vectors = (
        ("omega", omega, 0),
        ("c", c, 0),
        ("g", presets.G_DEFAULT, 0),
        ("d", presets.D_DEFAULT, 0),
        ("a_hat_start", presets.A_HAT_START_DEFAULT, 0),
        ("beta", presets.BETA_DEFAULT, 0),
        ("q", q, 1),
    )
    for name, values, first in vectors:
        for k, v in enumerate(np.asarray(values, float)):
            out[f"{name}[{k + first}]"] = float(v)
    return out


# ---------------------------------------------------------------------------------------------
# XML documents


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
                f"{comp} parameters of the {pset!r} set of the device systems: {_set_description(key)} "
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


# ---------------------------------------------------------------------------------------------
# Packing


def build_ssp(fmu_dir, output_path, ssd=None) -> Path:
    """Pack ``ssd`` (default ``ssp/engraving.ssd``) with its FMUs from ``fmu_dir`` into an ``.ssp``.

    The archive holds ``SystemStructure.ssd``, ``resources/*.fmu`` (the FMUs the .ssd references,
    taken from ``fmu_dir`` by file name) and ``resources/*.ssv`` (the parameter files it
    references, from beside the .ssd). It is written to a temporary file in the output folder,
    checked with :func:`open_system` + :func:`check_system`, and only then renamed onto
    ``output_path`` (atomic: a reader never sees a half-written archive, and a failed build leaves
    any previous archive untouched). Raises :class:`SspError` if an FMU is missing or the packed
    system has problems.
    """
    fmu_dir = Path(fmu_dir)
    output_path = Path(output_path)
    ssd = Path(ssd) if ssd is not None else SYSTEM_DIR / "engraving.ssd"
    members: dict[str, Path] = {}
    tree = read_xml(ssd, str(ssd))
    for el in tree.getroot().iterfind(".//ssd:Component", NS):
        fmu = fmu_dir / Path(el.get("source")).name
        if not fmu.is_file():
            raise SspError(
                f"{ssd}: ssd:Component {el.get('name')!r}: FMU {fmu} not found (build the FMUs first)"
            )
        members[el.get("source")] = fmu
    for el in tree.getroot().iterfind(".//ssd:ParameterBinding[@source]", NS):
        members[el.get("source")] = ssd.parent / el.get("source")

    def pack(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(SSD_FILE, ssd.read_bytes())
            for rel in sorted(members):
                # FMUs are zip files already: store them, deflating again gains nothing.
                method = zipfile.ZIP_STORED if rel.endswith(".fmu") else zipfile.ZIP_DEFLATED
                zf.write(members[rel], rel, compress_type=method)
        with open_system(tmp) as packed:
            problems = check_system(packed)
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise SspError(f"{output_path}: the packed system has problems: {problems[0]}{more}")

    write_atomic(output_path, pack, suffix=".ssp")  # the reader knows an archive by its suffix
    return output_path


def build_variant_fmus(output_dir) -> dict[str, Path]:
    """Build the :data:`VARIANT_FMUS` into ``output_dir`` (with escmrac.fmus.build.build_fmu)."""
    from ...fmus.build import build_fmu

    return {name: build_fmu(module, output_dir) for name, module in VARIANT_FMUS.items()}


def build_all_ssp(fmu_dir, output_dir) -> dict[str, Path]:
    """:func:`build_ssp` for every system of ``ssp/`` (``<stem>.ssp`` in ``output_dir``).

    The variant FMUs (:data:`VARIANT_FMUS`) are built into ``fmu_dir`` first.
    """
    build_variant_fmus(fmu_dir)
    return pack_all_ssp(fmu_dir, output_dir)


def pack_all_ssp(fmu_dir, output_dir) -> dict[str, Path]:
    """:func:`build_ssp` for every system of ``ssp/`` from the FMUs already in ``fmu_dir``."""
    return {
        name: build_ssp(fmu_dir, Path(output_dir) / f"{name}.ssp", SYSTEM_DIR / f"{name}.ssd")
        for name in (*SYSTEMS, "engraving_device")  # engraving_hil: build_hil_ssp (needs the adapter FMU)
    }


# ------------------------------------------------------------------------------------------
# The HIL system: ssp/engraving_hil.ssd
# ------------------------------------------------------------------------------------------
ADAPTER_MODULE = registry.COMPONENTS["ThrustTubeAdapter"].slave_module
HIL_SSD = "engraving_hil.ssd"


def build_hil_ssp(fmu_dir, output_path):
    """Build the ThrustTubeAdapter FMU (and the five components if missing) into `fmu_dir` and
    pack ``ssp/engraving_hil.ssd`` with its parameter sets into `output_path` (.ssp)."""
    from ...fmus.build import FMUS, build_fmu, build_fmus

    fmu_dir = Path(fmu_dir)
    missing = [
        n
        for n in ("ReferenceSignal", "ReferenceModel", "EscMracController")
        if not (fmu_dir / f"{n}.fmu").is_file()
    ]
    if missing:
        build_fmus(fmu_dir, [n for n in missing if n in FMUS])
    build_fmu(ADAPTER_MODULE, fmu_dir)
    return pack_hil_ssp(fmu_dir, output_path)


def pack_hil_ssp(fmu_dir, output_path) -> Path:
    """Pack ``ssp/engraving_hil.ssd`` from the FMUs already in ``fmu_dir``."""
    return build_ssp(fmu_dir, output_path, SYSTEM_DIR / HIL_SSD)


# ------------------------------------------------------------------------------------------
# The system with the Modelica components: ssp/engraving_modelica.ssd
# ------------------------------------------------------------------------------------------
MODELICA_SYSTEM = "engraving_modelica"


def modelica_ssd() -> bytes:
    """``engraving.ssd`` with Plant and ContactEnvironment taken from the Modelica FMUs.

    An SSP edit only: the component names, connectors, connections, parameter bindings and the
    default experiment are those of ``engraving.ssd``; two ``source`` attributes change.
    """
    from ...fmus import modelica_build as _modelica

    root = etree.fromstring(ssd_document("engraving"))
    root.set("name", MODELICA_SYSTEM)
    root.set("generationTool", "escmrac.fmus.modelica_build")
    system = root.find("ssd:System", NS)
    system.set("name", MODELICA_SYSTEM)
    system.set(
        "description",
        "The engraving task with the Plant and the ContactEnvironment compiled from "
        "Modelica (fmus/modelica/*.mo, escmrac.fmus.modelica_build): an SSP edit only.",
    )
    for model, _ in _modelica.PROJECT_MODELS:
        comp = system.find(f"ssd:Elements/ssd:Component[@name='{model}']", NS)
        comp.set("source", f"resources/{model}{_modelica.FMU_SUFFIX}.fmu")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + etree.tostring(
        root, encoding="UTF-8", pretty_print=True
    )


def modelica_ssd_path() -> Path:
    return SYSTEM_DIR / f"{MODELICA_SYSTEM}.ssd"


def build_modelica_ssp(fmu_dir: str | os.PathLike, output_path: str | os.PathLike) -> Path:
    """Pack ``ssp/engraving_modelica.ssd`` with the FMUs of ``fmu_dir`` (Python and Modelica ones)."""
    return build_ssp(fmu_dir, output_path, modelica_ssd_path())


# ------------------------------------------------------------------------------------------
# The systems with the native (C) FMUs: ssp/engraving_native.ssd (FMI 2.0), engraving_native_fmi3.ssd
# ------------------------------------------------------------------------------------------
#: FMI version -> system name.
NATIVE_SYSTEMS = {2: "engraving_native", 3: "engraving_native_fmi3"}
#: FMI version -> SSP version of its native system: the FMI 3.0 one is written as SSP 2.0 (the
#: standard's version for FMI 3.0), though SSP 1.0 could say it (ecos reads only 1.0:
#: :func:`native_ssd` ``ssp_version="1.0"`` gives that twin).
NATIVE_SSP_VERSIONS = {2: "1.0", 3: "2.0"}
#: the shipped systems written as SSP 2.0
SSP2_SYSTEMS = tuple(NATIVE_SYSTEMS[v] for v, ssp in NATIVE_SSP_VERSIONS.items() if ssp == "2.0")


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
        "(fmus/native/, escmrac.fmus.native_build): an SSP edit of engraving.ssd only"
        + (f", written as SSP {version}." if version != "1.0" else "."),
        version,
    )


#: The device experiment with the native FMUs (FMI 2.0): ssp/engraving_device_native.ssd.
NATIVE_DEVICE_SYSTEM = "engraving_device_native"


def native_device_ssd() -> bytes:
    """``engraving_device.ssd`` with every component (ThrustTubeDevice too) from its native FMI 2.0
    twin: an SSP edit only, as :func:`native_ssd`."""
    return _renamed_ssd(
        "engraving_device",
        NATIVE_DEVICE_SYSTEM,
        "The experiment of Sec. IV-B in simulation with the native (C) FMI 2.0 FMUs (fmus/native/, "
        "escmrac.fmus.native_build; the ThrustTubeDevice twin included): an SSP edit of "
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
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + etree.tostring(
        root, encoding="UTF-8", pretty_print=True
    )


def native_ssd_path(fmi_version: int) -> Path:
    return SYSTEM_DIR / f"{NATIVE_SYSTEMS[fmi_version]}.ssd"


def build_native_ssp(fmu_dir: str | os.PathLike, output_dir: str | os.PathLike) -> dict[str, Path]:
    """Pack both native systems with the FMUs of ``fmu_dir/native/fmi<v>/`` (escmrac.fmus.native_build)
    and :data:`NATIVE_DEVICE_SYSTEM` (FMI 2.0) into ``output_dir/<system>.ssp``; returns
    {system name: path}."""
    built = {
        name: build_ssp(
            Path(fmu_dir) / "native" / f"fmi{v}", Path(output_dir) / f"{name}.ssp", native_ssd_path(v)
        )
        for v, name in NATIVE_SYSTEMS.items()
    }
    name = NATIVE_DEVICE_SYSTEM
    built[name] = build_ssp(
        Path(fmu_dir) / "native" / "fmi2", Path(output_dir) / f"{name}.ssp", SYSTEM_DIR / f"{name}.ssd"
    )
    return built


if __name__ == "__main__":
    for written in write_system_files():
        print(written)
    for v in NATIVE_SYSTEMS:
        native_ssd_path(v).write_bytes(native_ssd(v))
        print(native_ssd_path(v))
    (SYSTEM_DIR / f"{NATIVE_DEVICE_SYSTEM}.ssd").write_bytes(native_device_ssd())
    print(SYSTEM_DIR / f"{NATIVE_DEVICE_SYSTEM}.ssd")
