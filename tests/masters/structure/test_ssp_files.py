"""The committed system files (ssp/*.ssd, ssp/resources/*.ssv) and the packed archives.

References: the SSP 1.0 XML schemas shipped with fmpy and the official SSP 2.0 ones of
../shared/standards/ssp-2.0 (validated here with lxml directly, tests/helpers/ssp_schemas.py), the
port contract of docs/fmus.md (written out below), the paper presets, each FMU's modelDescription
(read with fmpy), and two independent FMI engines (libcosim, ecos) loading the archive unmodified.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import fmpy.ssp
import numpy as np
import pytest
from fmpy import read_model_description
from lxml import etree
from ssp_schemas import assert_valid

from escmrac.controllers import presets
from escmrac.masters.structure.reader import SspError, open_system
from escmrac.masters.structure.systems import SSP2_SYSTEMS
from escmrac.masters.structure.shipped import SYSTEM_DIR
from escmrac.masters.structure.packer import build_ssp
from escmrac.masters.structure.writer import system_files

SCHEMAS = Path(fmpy.ssp.__file__).parent / "schema"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}

#: The data-flow diagram of docs/architecture.md, connection by connection.
EXPECTED_CONNECTIONS = {
    ("ReferenceSignal", "r1", "ReferenceModel", "r1"),
    ("ReferenceSignal", "r2", "ReferenceModel", "r2"),
    *{
        ("ReferenceModel", n, "EscMracController", n)
        for n in ("x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref")
    },
    *{("Plant", n, "EscMracController", n) for n in ("x1", "v1", "x2", "v2")},
    ("EscMracController", "u1", "Plant", "u1"),
    ("EscMracController", "u2", "Plant", "u2"),
    *{("Plant", n, "ContactEnvironment", n) for n in ("x1", "v1", "x2", "v2")},
    ("ContactEnvironment", "fe1", "Plant", "fe1"),
    ("ContactEnvironment", "fe2", "Plant", "fe2"),
}


def committed() -> list[Path]:
    return sorted(SYSTEM_DIR.glob("*.ssd")) + sorted(SYSTEM_DIR.glob("resources/*.ssv"))


def test_committed_files_are_what_the_writer_writes():
    generated = system_files()
    on_disk = {p.relative_to(SYSTEM_DIR).as_posix(): p.read_bytes() for p in committed()}
    # (other systems in ssp/, e.g. the HIL and Modelica variants, are written by hand elsewhere)
    for rel, data in generated.items():
        assert on_disk.get(rel) == data, f"ssp/{rel} is stale: run python -m escmrac.masters.structure.writer"


@pytest.mark.parametrize("version", [2, 3])
def test_committed_native_ssd_is_engraving_with_another_name(version):
    from escmrac.masters.structure import writer

    assert writer.native_ssd_path(version).read_bytes() == writer.native_ssd(version), (
        "stale: run python -m escmrac.masters.structure.writer"
    )
    native = etree.parse(str(writer.native_ssd_path(version))).getroot()
    python = etree.parse(str(SYSTEM_DIR / "engraving.ssd")).getroot()
    if version == 3:  # SSP 2.0: the same connectors under the FMI 3.0 type names
        assert native.get("version") == "2.0"
        native.set("version", "1.0")
        for typed in native.iterfind(".//ssd:Connector/*", NS):
            name = {"Float64": "Real", "Int32": "Integer"}[etree.QName(typed).localname]
            typed.tag = f"{{{NS['ssc']}}}{name}"
    for root in (native, python):  # all but the names and the description: the same system
        for el in (root, root.find("ssd:System", NS)):
            for attr in ("name", "description", "generationTool"):
                el.attrib.pop(attr, None)
    assert etree.tostring(native) == etree.tostring(python)


@pytest.mark.parametrize("path", committed(), ids=lambda p: p.name)
def test_files_are_valid_against_the_ssp_1_0_schemas(path):
    if path.stem in SSP2_SYSTEMS:
        pytest.skip("an SSP 2.0 system: test_files_are_valid_against_the_ssp_2_0_schemas")
    name = "SystemStructureDescription.xsd" if path.suffix == ".ssd" else "SystemStructureParameterValues.xsd"
    schema = etree.XMLSchema(etree.parse(str(SCHEMAS / name)))
    doc = etree.parse(str(path))
    assert schema.validate(doc), schema.error_log
    root = doc.getroot()
    assert root.get("version") == "1.0"  # ecos accepts exactly 1.0
    assert root.prefix == ("ssd" if path.suffix == ".ssd" else "ssv")  # libcosim matches prefixed names


@pytest.mark.parametrize("path", committed(), ids=lambda p: p.name)
def test_files_are_valid_against_the_ssp_2_0_schemas(path):
    # SSP 2.0's schemas take 1.0 documents too: every file, whichever version it declares
    root = etree.parse(str(path)).getroot()
    assert root.get("version") == ("2.0" if path.stem in SSP2_SYSTEMS else "1.0")
    assert_valid(path.read_bytes(), path.suffix, "2.0", str(path))
    assert root.prefix == ("ssd" if path.suffix == ".ssd" else "ssv")


def test_engraving_ssd_wiring_experiment_and_sources():
    root = etree.parse(str(SYSTEM_DIR / "engraving.ssd")).getroot()
    connections = {
        tuple(c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
        for c in root.iterfind(".//ssd:Connection", NS)
    }
    assert connections == EXPECTED_CONNECTIONS
    sources = {c.get("name"): c.get("source") for c in root.iterfind(".//ssd:Component", NS)}
    assert sources == {
        n: f"resources/{n}.fmu"
        for n in ("ReferenceSignal", "ReferenceModel", "EscMracController", "Plant", "ContactEnvironment")
    }
    exp = root.find("ssd:DefaultExperiment", NS)
    assert (float(exp.get("startTime")), float(exp.get("stopTime"))) == (0.0, 20.0)
    alg = exp.find(
        "ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']/osp:Algorithm/osp:FixedStepAlgorithm",
        NS,
    )
    assert float(alg.get("baseStepSize")) == 1e-3
    for lt in root.iterfind(".//ssc:LinearTransformation", NS):  # ecos reads a missing factor as 0
        assert lt.get("factor") is not None
    for connector in root.iterfind(".//ssd:Connector", NS):  # ecos compares connector types
        assert len(connector) == 1 and etree.QName(connector[0]).namespace == NS["ssc"]


def test_unilateral_system_differs_only_in_the_environment():
    def canonical(path, drop_env_details):
        root = etree.parse(str(path), etree.XMLParser(remove_blank_text=True)).getroot()
        root.set("name", "x")
        system = root.find("ssd:System", NS)
        system.set("name", "x")
        system.attrib.pop("description")
        if drop_env_details:
            env = system.find("ssd:Elements/ssd:Component[@name='ContactEnvironment']", NS)
            env.set("source", "resources/ContactEnvironment.fmu")
            for b in env.findall("ssd:ParameterBindings", NS):
                env.remove(b)
        return etree.tostring(root)

    linear = SYSTEM_DIR / "engraving.ssd"
    unilateral = SYSTEM_DIR / "engraving_unilateral.ssd"
    assert canonical(linear, True) == canonical(unilateral, True)
    assert canonical(linear, False) != canonical(unilateral, False)
    env = etree.parse(str(unilateral)).getroot().find(".//ssd:Component[@name='ContactEnvironment']", NS)
    assert env.get("source") == "resources/UnilateralContactEnvironment.fmu"


def ssv_values(path: Path) -> dict:
    root = etree.parse(str(path), etree.XMLParser(remove_blank_text=True)).getroot()
    out = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS):
        (typed,) = list(p)
        raw = typed.get("value")
        out[p.get("name")] = raw == "true" if etree.QName(typed).localname == "Boolean" else float(raw)
    return out


def vector(values: dict, name: str, n: int, first: int = 0) -> np.ndarray:
    return np.array([values[f"{name}[{k}]"] for k in range(first, first + n)])


@pytest.mark.parametrize("pset", ["paper-simulation", "paper-experiment", "siso"])
def test_parameter_sets_hold_the_paper_values(pset):
    ctrl = ssv_values(SYSTEM_DIR / f"resources/EscMracController.{pset}.ssv")
    assert ctrl["mimo"] is (pset != "siso") and ctrl["auto_phi"] is True
    if pset == "paper-experiment":  # Sec. IV-B
        q, c, omega = (
            [-1.52, 12.79, 23.44, 7.82],
            [3, 2, 2, 30, 30, 21, 5, 2, 30, 30],
            [100, 8, 14, 10, 5, 230, 150, 120, 40, 50],
        )
    else:  # Sec. IV-A (q: the documented choice)
        q, c, omega = presets.Q_DEFAULT, [0.3] + [0.2] * 9, [100, 8, 14, 110, 85, 15, 8, 14, 60, 50]
    np.testing.assert_array_equal(vector(ctrl, "q", 4, 1), q)
    np.testing.assert_array_equal(vector(ctrl, "c", 10), c)
    np.testing.assert_array_equal(vector(ctrl, "omega", 10), omega)
    np.testing.assert_array_equal(vector(ctrl, "beta", 8), presets.BETA_DEFAULT)
    np.testing.assert_array_equal(vector(ctrl, "a_hat_start", 10), presets.A_HAT_START_DEFAULT)
    plant = ssv_values(SYSTEM_DIR / f"resources/Plant.{pset}.ssv")
    env = ssv_values(SYSTEM_DIR / f"resources/ContactEnvironment.{pset}.ssv")
    # Plant + environment assemble back to the paper's A of Sec. IV-A (eq. 4), with M_d = I.
    k_p = np.array([[plant[f"K_P[{i},{j}]"] for j in (1, 2)] for i in (1, 2)]) + env["k_e"] * np.eye(2)
    k_d = np.array([[plant[f"K_D[{i},{j}]"] for j in (1, 2)] for i in (1, 2)]) + env["d_e"] * np.eye(2)
    np.testing.assert_array_equal(
        np.array([[plant[f"M_d[{i},{j}]"] for j in (1, 2)] for i in (1, 2)]), np.eye(2)
    )
    np.testing.assert_allclose(-k_p, presets.A_PAPER[np.ix_([1, 3], [0, 2])], rtol=0, atol=1e-15)
    np.testing.assert_allclose(-k_d, presets.A_PAPER[np.ix_([1, 3], [1, 3])], rtol=0, atol=1e-15)


def test_connectors_match_the_fmus(built_fmus):
    """Independently of check_system: every connector against fmpy's reading of the FMU."""
    root = etree.parse(str(SYSTEM_DIR / "engraving.ssd")).getroot()
    for comp in root.iterfind(".//ssd:Component", NS):
        md = read_model_description(str(built_fmus[comp.get("name")]))
        variables = {v.name: v for v in md.modelVariables}
        declared = set()
        for c in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            v = variables[c.get("name")]
            declared.add(v.name)
            assert v.causality == c.get("kind")
            assert v.type == etree.QName(c[0]).localname
            assert v.unit == c[0].get("unit")
        fmu_ports = {v.name for v in md.modelVariables if v.causality in ("input", "output")}
        assert declared == fmu_ports, comp.get("name")  # every port declared, none invented


def test_archive_layout(built_ssp):
    with zipfile.ZipFile(built_ssp) as zf:
        names = sorted(zf.namelist())
        assert zf.read("SystemStructure.ssd") == (SYSTEM_DIR / "engraving.ssd").read_bytes()
    fmus = [
        f"resources/{n}.fmu"
        for n in ("ContactEnvironment", "EscMracController", "Plant", "ReferenceModel", "ReferenceSignal")
    ]
    ssvs = [
        f"resources/{c}.{s}.ssv"
        for c in ("ContactEnvironment", "EscMracController", "Plant")
        for s in ("paper-experiment", "paper-simulation", "siso", "paper-fig3")
    ]
    assert names == sorted(["SystemStructure.ssd", *fmus, *ssvs])


def test_build_is_atomic_and_leaves_no_temporary_files(fmu_dir, tmp_path):
    out = tmp_path / "out" / "engraving.ssp"
    build_ssp(fmu_dir, out)
    before = out.read_bytes()
    with pytest.raises(
        SspError, match=r"ssd:Component 'ReferenceSignal': FMU .*ReferenceSignal\.fmu not found"
    ):
        build_ssp(tmp_path / "no-fmus-here", out)
    broken = tmp_path / "broken.ssd"  # packs, but check_system refuses it: nothing replaces the old archive
    broken.write_text(
        (SYSTEM_DIR / "engraving.ssd").read_text().replace('endConnector="fe2"', 'endConnector="fe9"')
    )
    (tmp_path / "resources").symlink_to(SYSTEM_DIR / "resources")
    with pytest.raises(SspError, match="the packed system has problems: .*declares no connector 'fe9'"):
        build_ssp(fmu_dir, out, broken)
    assert out.read_bytes() == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["engraving.ssp"]


@pytest.mark.slow
def test_escmrac_build_packs_the_systems(tmp_path, capsys):
    from escmrac.cli import main

    assert main(["build", "--output", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    for name in ("engraving", "engraving_unilateral"):
        with open_system(tmp_path / "out" / "ssp" / f"{name}.ssp") as system:
            assert len(system.components) == 5
    for name, version in (("engraving_native", "2.0"), ("engraving_native_fmi3", "3.0")):
        path = tmp_path / "out" / "ssp" / f"{name}.ssp"
        assert f"{name}.ssp: {path}" in printed
        with open_system(path, "siso") as system:  # the same parameter sets as engraving.ssp
            assert len(system.components) == 5
            assert {
                read_model_description(str(c.fmu_path)).fmiVersion for c in system.components.values()
            } == {version}
    native_plant = tmp_path / "out" / "native" / "fmi3" / "Plant.fmu"
    assert f"native/fmi3/Plant: {native_plant}" in printed


def test_libcosim_loads_the_archive_unmodified(built_ssp):
    libcosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimObserver import CosimObserver

    ex = libcosim.CosimExecution.from_ssp_file(str(built_ssp))  # step size from the OSP annotation
    names = {i.name.decode(): i.index for i in ex.slave_infos()}
    assert set(names) == {
        "ReferenceSignal",
        "ReferenceModel",
        "EscMracController",
        "Plant",
        "ContactEnvironment",
    }
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.simulate_until(int(0.05e9))
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(names["ReferenceSignal"])}
    (r1,) = obs.last_real_values(names["ReferenceSignal"], [refs["r1"]])
    assert np.isfinite(r1)


@pytest.mark.slow
def test_ecos_applies_the_parameter_sets_by_name(built_ssp):
    ecos = pytest.importorskip("ecospy.EcosSimulation")
    for pset, mimo in (("paper-simulation", True), ("siso", False)):
        sim = ecos.EcosSimulation(step_size=1e-3, ssp_path=str(built_ssp))
        try:
            sim.init(parameter_set=pset)
            sim.step(10)
            assert sim.get_bool("EscMracController::mimo") is mimo
            assert sim.get_real("ContactEnvironment::k_e") == presets.K_E
        finally:
            sim.terminate()
            sim.free()
