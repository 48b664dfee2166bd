"""`escmrac swap`: refuses FMUs that do not fit the component, accepts the Modelica ones.

The bad FMUs are real FMUs, compiled here from edited copies of fmus/modelica/*.mo: one that
lacks a connected port, one with a port of the wrong causality, one with a unit of another
dimension, one missing a parameter the parameter sets bind.
"""

from __future__ import annotations

import re
import shutil
import zipfile

import numpy as np
import pytest
from lxml import etree

pytest.importorskip("pymoca")

from escmrac import cli
from escmrac.fmus.toolchain import modelica_build as mb
from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.structure.swap import SwapError, swap
from fmu_build_cache import cached_build


@pytest.fixture(scope="module")
def fmus(built_fmus, modelica_fmus, tmp_path_factory):
    """Copies of the session's Python and Modelica FMUs in one folder ("dir"), and the Modelica ones
    by name."""
    from fmu_files import copy_fmus

    out = tmp_path_factory.mktemp("swap_fmus")
    copies = copy_fmus([*built_fmus.values(), *modelica_fmus.values()], out)
    return {**{name: copies[name] for name in modelica_fmus}, "dir": out}


@pytest.fixture(scope="module")
def engraving(fmus, tmp_path_factory):
    from escmrac.masters.structure.packer import build_ssp

    return build_ssp(fmus["dir"], tmp_path_factory.mktemp("swap_ssp") / "engraving.ssp")


def _variant(tmp_path, mo_name, model, edit, identifier):
    text = edit((mb.MODELICA_DIR / mo_name).read_text())

    def build(out):
        (out / "src").mkdir(parents=True)
        (out / "src" / mo_name).write_text(text)
        return {identifier: mb.build_modelica_fmu(out / "src" / mo_name, model, out, identifier)}

    recipe = f"test_swap: {model} from an edited {mo_name} as {identifier}:\n{text}"
    return cached_build(recipe, build, tmp_path / "variant")[identifier]


SSP_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
}


def _members(path):
    with zipfile.ZipFile(path) as zf:
        return sorted(zf.namelist())


@pytest.fixture(scope="module")
def swapped(fmus, engraving, tmp_path_factory):
    """(report of the Plant swap, archive): engraving.ssp with both Modelica components swapped in."""
    folder = tmp_path_factory.mktemp("swapped")
    report = swap(engraving, "Plant", fmus["PlantModelica"], folder / "step1.ssp")
    swap(
        folder / "step1.ssp", "ContactEnvironment", fmus["ContactEnvironmentModelica"], folder / "swapped.ssp"
    )
    return report, folder / "swapped.ssp"


def test_accepts_the_modelica_components(swapped):
    report, out = swapped
    assert (
        report.problems == [] and len(report.ports) == 8 and len(report.parameters) == 14
    )  # paper-fig3 binds x_start[1], x_start[3] too
    names = _members(out)
    assert "resources/PlantModelica.fmu" in names and "resources/ContactEnvironmentModelica.fmu" in names
    assert "resources/Plant.fmu" not in names and "resources/ContactEnvironment.fmu" not in names
    with zipfile.ZipFile(out) as zf:
        ssd = zf.read("SystemStructure.ssd").decode()
    assert 'source="resources/PlantModelica.fmu"' in ssd and "<ssd:Component" in ssd  # prefixes kept


@pytest.mark.slow
def test_the_swapped_system_runs_as_the_original(engraving, swapped):
    rec = ["Plant.x1", "Plant.x2"]
    a = run_ssp(engraving, "paper-simulation", record=rec, stop_time=2.0)
    b = run_ssp(swapped[1], "paper-simulation", record=rec, stop_time=2.0)
    assert max(float(np.max(np.abs(a[k] - b[k]))) for k in rec) <= 1e-12


def test_cli_accepts_and_writes_in_place_atomically(fmus, engraving, tmp_path, capsys):
    target = tmp_path / "inplace.ssp"
    target.write_bytes(engraving.read_bytes())
    assert (
        cli.main(
            [
                "swap",
                str(target),
                "--component",
                "ContactEnvironment",
                "--fmu",
                str(fmus["ContactEnvironmentModelica"]),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert (
        "ContactEnvironment: resources/ContactEnvironment.fmu -> resources/ContactEnvironmentModelica.fmu"
        in out
    )
    assert "resources/ContactEnvironmentModelica.fmu" in _members(target)
    assert [p.name for p in tmp_path.iterdir()] == ["inplace.ssp"]  # no temporary file left


@pytest.mark.parametrize(
    "case", ["missing port", "wrong causality", "unconvertible unit", "missing parameter"]
)
def test_refuses_an_fmu_that_does_not_fit(fmus, engraving, tmp_path, capsys, case):
    if case == "missing port":  # v2 renamed: the Plant's connected output v2 is gone
        fmu = _variant(tmp_path, "Plant.mo", "Plant", lambda t: re.sub(r"\bv2\b", "vel2", t), "NoV2")
        component, expected = "Plant", "missing port 'v2' (connected; expected output Real [m/s])"
    elif case == "wrong causality":  # the environment's input v2 made a parameter
        fmu = _variant(
            tmp_path,
            "ContactEnvironment.mo",
            "ContactEnvironment",
            lambda t: t.replace(
                'input Real v2(unit = "m/s", start = 0)', 'parameter Real v2(unit = "m/s") = 0'
            ),
            "ParamV2",
        )
        component, expected = "ContactEnvironment", "port 'v2' has causality 'parameter', expected 'input'"
    elif case == "unconvertible unit":  # x1 declared in m/s
        fmu = _variant(
            tmp_path,
            "Plant.mo",
            "Plant",
            lambda t: t.replace('output Real x1(unit = "m")', 'output Real x1(unit = "m/s")'),
            "X1Speed",
        )
        component, expected = (
            "Plant",
            "port 'x1' has unit 'm/s' (m.s-1), which cannot be converted to 'm' (m)",
        )
    else:  # K_D renamed D: the parameter sets bind K_D[i,j]
        fmu = _variant(tmp_path, "Plant.mo", "Plant", lambda t: re.sub(r"\bK_D\b", "D", t), "NoKD")
        component = "Plant"
        expected = (
            "missing parameter 'K_D[1,1]' (bound by parameter set(s) "
            "paper-experiment, paper-fig3, paper-simulation, siso)"
        )
    out = tmp_path / "new.ssp"
    with pytest.raises(SwapError) as err:
        swap(engraving, component, fmu, out)
    assert any(expected in p for p in err.value.problems), err.value.problems
    assert all(str(engraving) in p and fmu.name in p for p in err.value.problems)  # names file and FMU
    assert not out.exists()
    capsys.readouterr()
    before = engraving.read_bytes()
    assert cli.main(["swap", str(engraving), "--component", component, "--fmu", str(fmu)]) == 1
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert any(expected in line for line in err_lines)
    assert err_lines[-1].endswith("nothing written") and "Traceback" not in "".join(err_lines)
    assert engraving.read_bytes() == before  # input untouched


def test_refuses_unknown_component_and_non_fmu(fmus, engraving, tmp_path, capsys):
    assert (
        cli.main(["swap", str(engraving), "--component", "Robot", "--fmu", str(fmus["PlantModelica"])]) == 1
    )
    err = capsys.readouterr().err
    assert "no component 'Robot'" in err and "Plant" in err
    bogus = tmp_path / "bogus.fmu"
    bogus.write_text("not a zip")
    assert cli.main(["swap", str(engraving), "--component", "Plant", "--fmu", str(bogus)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bogus.fmu" in err[0] and "not an FMU" in err[0]


def _edited(fmus, tmp_path, name, edit):
    """A copy of the built ContactEnvironment.fmu whose modelDescription.xml went through ``edit``."""
    src, dst = fmus["dir"] / "ContactEnvironment.fmu", tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


def test_refuses_a_port_of_another_type(fmus, engraving, tmp_path):
    def integer_fe1(md):
        head, tail = md.split('name="fe1"', 1)
        tail = tail.replace('variability="continuous"', 'variability="discrete"', 1)
        return head + 'name="fe1"' + tail.replace('<Real unit="N" />', "<Integer />", 1)

    fmu = _edited(fmus, tmp_path, "IntegerForce", integer_fe1)
    with pytest.raises(SwapError) as err:
        swap(engraving, "ContactEnvironment", fmu, tmp_path / "new.ssp")
    assert any("port 'fe1' has type Integer, expected Real" in p for p in err.value.problems), (
        err.value.problems
    )


@pytest.mark.parametrize(
    "unit, base, ssp2",
    [
        ("mm", {"m": "1", "factor": "0.001"}, False),
        ("twom", {"m": "1", "factor": "2.0"}, False),  # 1 twom = 2 m
        ("moff", {"m": "1", "offset": "0.5"}, False),  # an affine unit: value in m = value + 0.5
        ("metre", {"m": "1"}, False),  # factor 1 and offset 0 are the defaults: not written
        ("mm", {"m": "1", "factor": "0.001"}, True),  # in the SSP 2.0 system: on its ssc:Float64
    ],
)
def test_a_convertible_unit_is_recorded_on_the_connector(
    request, fmus, engraving, tmp_path, unit, base, ssp2
):
    # x1 declared in another unit of length: accepted, and the connector's unit becomes that unit
    # with its definition in ssd:Units, so that a unit-converting master converts at the connection
    attrs = " ".join(f'{k}="{v}"' for k, v in base.items())

    def x1_in(md):
        head, tail = md.split('name="x1"', 1)
        md = (
            head
            + 'name="x1"'
            + tail.replace('<Real unit="m" start="0.0" />', f'<Real unit="{unit}" start="0.0" />', 1)
        )
        return md.replace(
            "<UnitDefinitions>",
            f'<UnitDefinitions>\n    <Unit name="{unit}">\n      <BaseUnit {attrs} />\n    </Unit>',
            1,
        )

    fmu = _edited(fmus, tmp_path, f"Contact_{unit}", x1_in)
    out = tmp_path / "converted.ssp"
    system = request.getfixturevalue("built_native_ssp")[3] if ssp2 else engraving
    report = swap(system, "ContactEnvironment", fmu, out)
    assert report.problems == []
    assert list(report.unit_changes) == ["x1"] and report.unit_changes["x1"][0] == unit
    assert report.unit_changes["x1"][1].factor == float(base.get("factor", 1.0))
    assert report.unit_changes["x1"][1].offset == float(base.get("offset", 0.0))
    assert any(f"port 'x1': unit '{unit}' converted to 'm'" in n for n in report.notes)
    with zipfile.ZipFile(out) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    x1 = root.find(
        ".//ssd:Component[@name='ContactEnvironment']/ssd:Connectors/ssd:Connector[@name='x1']", SSP_NS
    )
    (typed,) = x1  # one type element, the one the file had: its unit changed
    assert typed.tag == f"{{{SSP_NS['ssc']}}}{'Float64' if ssp2 else 'Real'}" and typed.get("unit") == unit
    recorded = root.findall(f"ssd:Units/ssc:Unit[@name='{unit}']/ssc:BaseUnit", SSP_NS)
    assert [dict(b.attrib) for b in recorded] == [base]


def _variable(md, name, edit):
    """``md`` with the ScalarVariable ``name`` (its whole element) passed through ``edit``."""
    start = md.index(f'<ScalarVariable name="{name}"')
    end = md.index("</ScalarVariable>", start) + len("</ScalarVariable>")
    return md[:start] + edit(md[start:end]) + md[end:]


# The module docstring's checks, one modelDescription edit each: (edit, problem expected)
REFUSED = {
    "model exchange only": (
        lambda md: re.sub(
            r"<CoSimulation [^>]*/>", '<ModelExchange modelIdentifier="ContactEnvironment" />', md
        ),
        "not a co-simulation FMU (no CoSimulation element)",
    ),
    "unit without a definition": (  # mm for the connector's m, and <Unit name="mm"> without a BaseUnit
        lambda md: _variable(md, "x1", lambda v: v.replace('unit="m"', 'unit="mm"')).replace(
            "<UnitDefinitions>", '<UnitDefinitions>\n    <Unit name="mm" />', 1
        ),
        "port 'x1' has unit 'mm', expected 'm', "
        "and without a BaseUnit definition of both they cannot be converted",
    ),
    "constant for a parameter": (  # k_e, bound by every parameter set, made a constant
        lambda md: _variable(
            md,
            "k_e",
            lambda v: v.replace(
                'causality="parameter" variability="fixed"', 'causality="local" variability="constant"'
            ),
        ),
        "bound parameter 'k_e': not a parameter (causality 'local', variability 'constant')",
    ),
    "fixed local for a parameter": (  # k_e made a local variable: not a constant, still not settable
        lambda md: _variable(
            md,
            "k_e",
            lambda v: v.replace(
                'causality="parameter" variability="fixed" initial="exact"',
                'causality="local" variability="fixed" initial="approx"',
            ),
        ),
        "bound parameter 'k_e': not a parameter (causality 'local', variability 'fixed')",
    ),
    "Integer for a Real parameter": (  # the parameter sets bind k_e = 2.0, a Real
        lambda md: _variable(
            md, "k_e", lambda v: v.replace('<Real unit="N/m" start="2.0" />', '<Integer start="2" />')
        ),
        "bound parameter 'k_e': a Real value for a Integer variable",
    ),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_refuses_what_the_module_doc_excludes(fmus, engraving, tmp_path, case):
    edit, expected = REFUSED[case]
    fmu = _edited(fmus, tmp_path, case.replace(" ", "_"), edit)
    with pytest.raises(SwapError) as err:
        swap(engraving, "ContactEnvironment", fmu, tmp_path / "new.ssp")
    assert any(expected in p for p in err.value.problems), err.value.problems
    assert not (tmp_path / "new.ssp").exists()


@pytest.mark.slow
def test_fmi3_twins_swap_in_beside_fmi2_components_and_run_as_before(engraving, native_fmus, tmp_path):
    """FMI 3.0 types are compared under their FMI 2.0 names (Float64 is Real): the native FMI 3.0
    Plant and ContactEnvironment replace the Python FMUs of the FMI 2.0 system, and the mixed
    system (Python FMI 2.0 controller and references beside them) runs to the states of the
    all-Python one (native vs Python twins: round-off)."""
    mixed = tmp_path / "mixed.ssp"
    shutil.copy(engraving, mixed)
    for name in ("Plant", "ContactEnvironment"):
        report = swap(mixed, name, native_fmus[(name, 3)])
        assert report.problems == [] and report.unit_changes == {}, report
    with zipfile.ZipFile(mixed) as z:
        versions = {
            name: re.search(r'fmiVersion="([^"]+)"', _member_text(z, f"resources/{name}.fmu")).group(1)
            for name in ("Plant", "ContactEnvironment", "EscMracController")
        }
    assert versions == {"Plant": "3.0", "ContactEnvironment": "3.0", "EscMracController": "2.0"}
    python, swapped = (run_ssp(path, "paper-simulation", stop_time=2.0) for path in (engraving, mixed))
    for v in ("x1", "v1", "x2", "v2"):
        assert np.max(np.abs(swapped[f"Plant.{v}"] - python[f"Plant.{v}"])) <= 1e-12, v
    assert np.max(np.abs(python["Plant.x1"])) > 1e-4  # the loop moved: the comparison is not of zeros


def _member_text(archive: zipfile.ZipFile, fmu_member: str) -> str:
    """modelDescription.xml of an FMU stored in an SSP archive."""
    import io

    with zipfile.ZipFile(io.BytesIO(archive.read(fmu_member))) as fmu:
        return fmu.read("modelDescription.xml").decode()


def test_a_port_without_a_unit_is_accepted_with_a_note(fmus, engraving, tmp_path):
    # one side declares no unit: not checked, said in a note, the connector's unit left alone
    fmu = _edited(
        fmus, tmp_path, "UnitlessX1", lambda md: _variable(md, "x1", lambda v: v.replace(' unit="m"', ""))
    )
    report = swap(engraving, "ContactEnvironment", fmu, tmp_path / "new.ssp")
    assert report.problems == [] and report.unit_changes == {}
    assert "port 'x1': unit none vs m (one side declares no unit: not checked)" in report.notes


def test_every_missing_port_is_reported(fmus, engraving, tmp_path):
    # "Every mismatch is reported": fe1 and x2 renamed, both connected, both named
    def rename(md):
        return md.replace('name="fe1"', 'name="f1"').replace('name="x2"', 'name="y2"')

    fmu = _edited(fmus, tmp_path, "TwoMissing", rename)
    with pytest.raises(SwapError) as err:
        swap(engraving, "ContactEnvironment", fmu, tmp_path / "new.ssp")
    missing = sorted(
        p.split("missing port ")[1].split(" ")[0] for p in err.value.problems if "missing port" in p
    )
    assert missing == ["'fe1'", "'x2'"], err.value.problems


def test_a_port_without_a_unit_does_not_end_the_checks(fmus, engraving, tmp_path):
    # fe1 (first of the sorted ports) declares no unit: a note; x2 (a later port) is still checked
    def edit(md):
        return _variable(md, "fe1", lambda v: v.replace(' unit="N"', "")).replace('name="x2"', 'name="y2"')

    fmu = _edited(fmus, tmp_path, "UnitlessFe1NoX2", edit)
    with pytest.raises(SwapError) as err:
        swap(engraving, "ContactEnvironment", fmu, tmp_path / "new.ssp")
    assert any("missing port 'x2'" in p for p in err.value.problems), err.value.problems


def test_every_missing_parameter_is_reported(fmus, engraving, tmp_path):
    fmu = _edited(
        fmus,
        tmp_path,
        "NoKeDe",
        lambda md: md.replace('name="k_e"', 'name="k"').replace('name="d_e"', 'name="d"'),
    )
    with pytest.raises(SwapError) as err:
        swap(engraving, "ContactEnvironment", fmu, tmp_path / "new.ssp")
    missing = sorted(
        p.split("missing parameter ")[1].split(" ")[0] for p in err.value.problems if "missing parameter" in p
    )
    assert missing == ["'d_e'", "'k_e'"], err.value.problems


@pytest.fixture
def bare(fmus, tmp_path):
    """engraving.ssp without ssd:Units (so without any unit) and with ContactEnvironment.x1
    declared without a type: what swap expects there comes from the old FMU alone."""
    from escmrac.masters.structure.shipped import SYSTEM_DIR
    from escmrac.masters.structure.packer import build_ssp

    text = (SYSTEM_DIR / "engraving.ssd").read_text(encoding="utf-8")
    text = re.sub(r"\s*<ssd:Units>.*?</ssd:Units>", "", text, count=1, flags=re.S)
    text = re.sub(r' unit="[^"]*"', "", text)  # no unit without ssd:Units
    env = text.index('<ssd:Component name="ContactEnvironment"')
    x1 = text.index('<ssd:Connector name="x1" kind="input">', env)
    text = text[:x1] + text[x1:].replace(
        '<ssd:Connector name="x1" kind="input">\n            <ssc:Real/>\n          </ssd:Connector>',
        '<ssd:Connector name="x1" kind="input"/>',
        1,
    )
    (tmp_path / "sys").mkdir()
    shutil.copytree(SYSTEM_DIR / "resources", tmp_path / "sys" / "resources")
    (tmp_path / "sys" / "bare.ssd").write_text(text, encoding="utf-8")
    return build_ssp(fmus["dir"], tmp_path / "bare.ssp", tmp_path / "sys" / "bare.ssd")


def test_a_unit_change_in_a_system_without_units_adds_them(fmus, bare, tmp_path):
    # the expected unit is the old FMU's (m, defined there), the mm definition comes from the new
    # FMU, and swap writes ssc:Real unit="mm" under the connector and ssd:Units right after ssd:System
    def x1_in_mm(md):
        md = _variable(md, "x1", lambda v: v.replace('unit="m"', 'unit="mm"'))
        return md.replace(
            "<UnitDefinitions>",
            '<UnitDefinitions>\n    <Unit name="mm">\n      <BaseUnit m="1" factor="0.001" />\n    </Unit>',
            1,
        )

    report = swap(
        bare,
        "ContactEnvironment",
        _edited(fmus, tmp_path, "MillimetreContact", x1_in_mm),
        tmp_path / "out.ssp",
    )
    assert report.problems == [] and list(report.unit_changes) == ["x1"]
    with zipfile.ZipFile(tmp_path / "out.ssp") as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    conn = root.find(
        ".//ssd:Component[@name='ContactEnvironment']/ssd:Connectors/ssd:Connector[@name='x1']", SSP_NS
    )
    assert conn.find("ssc:Real", SSP_NS).get("unit") == "mm"
    assert [etree.QName(el).localname for el in root][:2] == ["System", "Units"]
    assert [dict(b.attrib) for b in root.findall("ssd:Units/ssc:Unit[@name='mm']/ssc:BaseUnit", SSP_NS)] == [
        {"m": "1", "factor": "0.001"}
    ]


def test_a_port_of_another_type_is_refused_where_the_connector_declares_none(fmus, bare, tmp_path):
    def integer_x1(md):
        return _variable(
            md,
            "x1",
            lambda v: v.replace('variability="continuous"', 'variability="discrete"').replace(
                '<Real unit="m" start="0.0" />', '<Integer start="0" />'
            ),
        )

    with pytest.raises(SwapError) as err:
        swap(
            bare, "ContactEnvironment", _edited(fmus, tmp_path, "IntegerX1", integer_x1), tmp_path / "out.ssp"
        )
    assert any("port 'x1' has type Integer, expected Real" in p for p in err.value.problems), (
        err.value.problems
    )
