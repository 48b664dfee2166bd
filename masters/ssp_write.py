"""Writing the engraving system: the ``.ssd``/``.ssv`` files in ``ssp/`` and the packed ``.ssp`` archive.

The system files in ``ssp/`` are *generated* from the port contract (docs/DESIGN, below as
:data:`COMPONENTS`/:data:`CONNECTIONS`) and the paper presets, then committed;
``tests/test_ssp_files.py`` checks the committed files equal what this module writes, so the files
cannot drift from the contract. Regenerate with ``python -m escmrac.masters.ssp_write``.

Choices that make third-party engines run the files unmodified (measured: libcosim 0.0.6 via
libcosimpy, ecos 0.7.2 via ecospy):

* the ``ssd:``/``ssc:``/``ssv:``/``osp:`` prefixes exactly (libcosim matches prefixed names);
* ``version="1.0"`` (ecos refuses anything else);
* a typed ``ssc:Real`` on every connector (ecos compares connector types);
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
  with masters.monolithic; docs/choices.md says why), so use it with the HIL system.
* ``siso``: paper-simulation with ``mimo = false`` (the baseline of [10]).
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from lxml import etree

from escmrac.masters.ssp import (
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
from escmrac.masters.ssp_safety import read_xml

#: Where the committed system files live (``ssp/`` of the source tree, ``escmrac/ssp`` installed).
SYSTEM_DIR = Path(__file__).resolve().parent.parent / "ssp"

START_TIME, STOP_TIME, STEP_SIZE = 0.0, 20.0, 1e-3

#: SSP units used on the connectors: name -> BaseUnit exponents.
UNITS = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "m2": {"m": 2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "kg": {"kg": 1},
}

_POS, _VEL, _ACC = "m", "m/s", "m/s2"
_STATE = [("x1", _POS), ("v1", _VEL), ("x2", _POS), ("v2", _VEL)]
_REF = [("x1_ref", _POS), ("v1_ref", _VEL), ("a1_ref", _ACC), ("x2_ref", _POS), ("v2_ref", _VEL), ("a2_ref", _ACC)]

#: Units of a_j (eq. 6: regressor x -> N/m, ẋ -> N s/m, z -> kg), as the controller FMU declares them.
_A_UNITS = ("N/m", "N.s/m", "kg", "N/m", "N.s/m") * 2

#: The port contract (DESIGN.md): component -> (inputs, outputs), each [(name, unit, type)]
#: (unit None: dimensionless or none; type default Real).
COMPONENTS: dict[str, tuple[list, list]] = {
    "ReferenceSignal": ([], [("r1", _POS), ("r2", _POS)]),
    "ReferenceModel": ([("r1", _POS), ("r2", _POS)], _REF),
    "EscMracController": (
        _STATE + _REF,
        [("u1", "N"), ("u2", "N"), ("J", "m2")]
        + [(f"a_hat[{j}]", _A_UNITS[j]) for j in range(10)]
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

PARAMETER_SETS = ("paper-simulation", "paper-experiment", "siso")

SET_DESCRIPTIONS = {
    "paper-simulation": "Sec. IV-A simulation",
    "paper-experiment": "Sec. IV-B experiment q, c, omega, meant for the device; on the simulated "
    "Sec. IV-A plant the dither alone gives a peak error of 0.77 m and adaptation diverges (docs/ssp.md)",
    "siso": "Sec. IV-A simulation with the SISO ESC-MRAC baseline",
}

#: FMUs the alternative systems need beyond the five of escmrac.fmus.build.FMUS: name -> slave module.
VARIANT_FMUS = {"UnilateralContactEnvironment": "escmrac.fmus.slaves.escmrac_unilateral_contact"}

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
    from escmrac.controllers import presets

    if parameter_set not in PARAMETER_SETS:
        raise ValueError(f"unknown parameter set {parameter_set!r}")
    if component == "Plant":
        out: dict[str, float | bool] = {}
        for label, mat in (("M_d", presets.M_D), ("K_D", presets.K_D), ("K_P", presets.K_P)):
            for i in range(2):
                for j in range(2):
                    out[f"{label}[{i + 1},{j + 1}]"] = float(mat[i, j])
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
        ("omega", omega, 0), ("c", c, 0), ("g", presets.G_DEFAULT, 0), ("d", presets.D_DEFAULT, 0),
        ("a_hat_start", presets.A_HAT_START_DEFAULT, 0), ("beta", presets.BETA_DEFAULT, 0), ("q", q, 1),
    )
    for name, values, first in vectors:
        for k, v in enumerate(np.asarray(values, float)):
            out[f"{name}[{k + first}]"] = float(v)
    return out


# ---------------------------------------------------------------------------------------------
# XML documents


def ssv_document(parameter_set: str, values: dict[str, float | int | bool | str], description: str = "") -> bytes:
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
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + etree.tostring(root, encoding="UTF-8", pretty_print=True)


def linear_transformation(parent, factor: float = 1.0, offset: float = 0.0):
    """Append an ``ssc:LinearTransformation`` with *both* attributes written (ecos reads a missing factor as 0)."""
    return etree.SubElement(parent, _ssc("LinearTransformation"), factor=_real(factor), offset=_real(offset))


def ssd_document(system: str) -> bytes:
    """The SSP 1.0 ``.ssd`` of one of :data:`SYSTEMS`."""
    fmu_names, with_parameters, description = SYSTEMS[system]
    nsmap = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP}
    root = etree.Element(_ssd("SystemStructureDescription"), nsmap=nsmap, version="1.0", name=system)
    root.set("generationTool", "escmrac.masters.ssp_write")
    sys_el = etree.SubElement(root, _ssd("System"), name=system, description=description)
    elements = etree.SubElement(sys_el, _ssd("Elements"))
    for comp, (inputs, outputs) in COMPONENTS.items():
        c = etree.SubElement(
            elements, _ssd("Component"), name=comp, source=f"resources/{fmu_names[comp]}.fmu",
            implementation="CoSimulation",
        )
        conns = etree.SubElement(c, _ssd("Connectors"))
        for kind, ports in (("input", inputs), ("output", outputs)):
            for name, unit, *vtype in ports:
                k = etree.SubElement(conns, _ssd("Connector"), name=name, kind=kind)
                typed = etree.SubElement(k, _ssc(vtype[0] if vtype else "Real"))
                if unit:
                    typed.set("unit", unit)
        if comp in with_parameters:
            bindings = etree.SubElement(c, _ssd("ParameterBindings"))
            for pset in PARAMETER_SETS:
                etree.SubElement(bindings, _ssd("ParameterBinding"), source=ssv_file(comp, pset))
    connections = etree.SubElement(sys_el, _ssd("Connections"))
    for a, y, b, u in CONNECTIONS:
        etree.SubElement(
            connections, _ssd("Connection"), startElement=a, startConnector=y, endElement=b, endConnector=u
        )
    units = etree.SubElement(root, _ssd("Units"))
    for name, exps in UNITS.items():
        unit = etree.SubElement(units, _ssc("Unit"), name=name)
        etree.SubElement(unit, _ssc("BaseUnit"), {k: str(v) for k, v in exps.items()})
    exp = etree.SubElement(root, _ssd("DefaultExperiment"), startTime=_real(START_TIME), stopTime=_real(STOP_TIME))
    ann = etree.SubElement(etree.SubElement(exp, _ssd("Annotations")), _ssc("Annotation"), type=OSP_ANNOTATION)
    alg = etree.SubElement(ann, f"{{{NS_OSP}}}Algorithm")
    etree.SubElement(alg, f"{{{NS_OSP}}}FixedStepAlgorithm", baseStepSize=_real(STEP_SIZE))
    return _serialize(root)


def system_files() -> dict[str, bytes]:
    """Every committed file of ``ssp/`` (relative path -> bytes)."""
    files = {f"{name}.ssd": ssd_document(name) for name in SYSTEMS}
    components = sorted({c for _, with_params, _ in SYSTEMS.values() for c in with_params})
    for comp in components:
        for pset in PARAMETER_SETS:
            desc = f"{comp} parameters of the {pset!r} set: {SET_DESCRIPTIONS[pset]} (generated by escmrac.masters.ssp_write)"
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
            raise SspError(f"{ssd}: ssd:Component {el.get('name')!r}: FMU {fmu} not found (build the FMUs first)")
        members[el.get("source")] = fmu
    for el in tree.getroot().iterfind(".//ssd:ParameterBinding[@source]", NS):
        members[el.get("source")] = ssd.parent / el.get("source")
    output_path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{output_path.stem}-", suffix=".ssp", dir=output_path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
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
        os.replace(tmp, output_path)
    finally:
        tmp.unlink(missing_ok=True)
    return output_path


def build_variant_fmus(output_dir) -> dict[str, Path]:
    """Build the :data:`VARIANT_FMUS` into ``output_dir`` (with escmrac.fmus.build.build_fmu)."""
    from escmrac.fmus.build import build_fmu

    return {name: build_fmu(module, output_dir) for name, module in VARIANT_FMUS.items()}


def build_all_ssp(fmu_dir, output_dir) -> dict[str, Path]:
    """:func:`build_ssp` for every system of ``ssp/`` (``<stem>.ssp`` in ``output_dir``).

    The variant FMUs (:data:`VARIANT_FMUS`) are built into ``fmu_dir`` first.
    """
    build_variant_fmus(fmu_dir)
    return {
        name: build_ssp(fmu_dir, Path(output_dir) / f"{name}.ssp", SYSTEM_DIR / f"{name}.ssd") for name in SYSTEMS
    }


if __name__ == "__main__":
    for written in write_system_files():
        print(written)
