"""SSP 2.0 next to 1.0: the version attribute decides how a file is read, the writer picks 2.0 only
where a system needs it, and every file it writes is valid against the official schemas of its
version (SSP 1.0's as fmpy ships them, SSP 2.0's from ../shared/standards/ssp-2.0, skipped where
that is absent). Clocks are refused naming the connector.

The 2.0 documents here are written by the writer (system_document) or edited by hand from one;
the expected types come from the SSP 2.0 specification's table (§4 "Connector types"), not from
the reader's table.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from lxml import etree
from reference_fmus import reference_fmu
from ssp_schemas import assert_valid, ssp2_standard
from ssp_twins import fmi3_ssp1_twin

from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.structure import shipped, systems, writer
from escmrac.masters.structure.check import dims_match
from escmrac.masters.structure.reader import SspError, check_system, open_system
from escmrac.masters.structure.safety import SSP2_SCHEMA_DIR

#: SSP 2.0 connector type element -> the type the master reads it as (Float64 is FMI 2.0's Real,
#: Int32 its Integer; SSP 2.0 keeps 1.0's Real and Integer for the same two).
SPEC_TYPES = {
    "Real": "Real",
    "Float64": "Real",
    "Float32": "Float32",
    "Integer": "Integer",
    "Int32": "Integer",
    "Int8": "Int8",
    "UInt8": "UInt8",
    "Int16": "Int16",
    "UInt16": "UInt16",
    "UInt32": "UInt32",
    "Int64": "Int64",
    "UInt64": "UInt64",
    "Boolean": "Boolean",
    "String": "String",
    "Binary": "Binary",
}

#: A system of two FMU components (FMUs absent: reading needs none) with FMI 3.0 types and an array.
PORTS = [
    ("f", None, "Float32"),
    ("i8", None, "Int8"),
    ("u64", None, "UInt64"),
    ("x", "m", "Real", (3,)),
    ("m", None, "Integer", (2, 2)),
    ("s", None, "String"),
    ("b", None, "Binary"),
]
CONNECTIONS = [("A", p[0], "B", p[0]) for p in PORTS]


def fmi3_system(ports=PORTS, version=None, bindings=None) -> bytes:
    components = {"A": ("A", [], ports), "B": ("B", ports, [])}
    conns = [c for c in CONNECTIONS if any(p[0] == c[1] for p in ports)]
    return writer.system_document("fmi3", "test system", components, bindings or {}, conns, version)


def write(tmp_path: Path, data: bytes | str, name: str = "s.ssd") -> Path:
    path = tmp_path / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


# -- the schemas ------------------------------------------------------------------------------------


def test_the_shipped_2_0_schemas_are_the_official_ones():
    official = ssp2_standard()
    shipped = sorted(p.name for p in SSP2_SCHEMA_DIR.iterdir())
    assert shipped == sorted(
        ["LICENSE.txt", *(f"SystemStructure{n}.xsd" for n in ("Common", "Description", "ParameterValues"))]
    )
    for name in shipped:
        theirs = official / ("LICENSE.txt" if name == "LICENSE.txt" else f"schema/{name}")
        assert hashlib.sha256((SSP2_SCHEMA_DIR / name).read_bytes()).digest() == (
            hashlib.sha256(theirs.read_bytes()).digest()
        ), name


def written_files() -> dict[str, bytes]:
    """Every file the writer writes: ssp/ (system_files), the renamed systems, the 1.0 twin of the
    FMI 3.0 one, the 2.0 test system and a system without connections."""
    files = dict(writer.system_files())
    for v in systems.NATIVE_SYSTEMS:
        files[f"{systems.NATIVE_SYSTEMS[v]}.ssd"] = writer.native_ssd(v)
    files["engraving_native_fmi3-1.0.ssd"] = writer.native_ssd(3, "1.0")
    files[f"{systems.NATIVE_DEVICE_SYSTEM}.ssd"] = writer.native_device_ssd()
    files[f"{systems.MODELICA_SYSTEM}.ssd"] = writer.modelica_ssd()
    files["fmi3.ssd"] = fmi3_system()
    files["unconnected.ssd"] = writer.system_document("u", "", {"A": ("A", [], [("y", "m")])}, {}, [])
    return files


@pytest.mark.parametrize("rel", sorted(written_files()))
def test_every_written_file_is_valid_against_the_official_schemas_of_its_version(rel):
    data = written_files()[rel]
    version = etree.fromstring(data).get("version")
    assert version in ("1.0", "2.0")
    suffix = Path(rel).suffix
    if version == "1.0":
        assert_valid(data, suffix, "1.0", rel)
    assert_valid(data, suffix, "2.0", rel)  # 2.0's schemas take 1.0 documents too


def test_the_writer_writes_2_0_only_where_needed():
    assert etree.fromstring(fmi3_system()).get("version") == "2.0"
    for ports in ([("f", None, "Float32")], [("x", "m", "Real", (3,))], [("n", None, "UInt8")]):
        assert etree.fromstring(fmi3_system(ports)).get("version") == "2.0", ports
    plain = [("x", "m"), ("n", None, "Integer"), ("on", None, "Boolean"), ("s", None, "String")]
    root = etree.fromstring(fmi3_system(plain))
    assert root.get("version") == "1.0"
    assert [etree.QName(c[0]).localname for c in root.iterfind(".//{*}Connector")][:4] == [
        "Real",
        "Integer",
        "Boolean",
        "String",
    ]
    with pytest.raises(ValueError, match="needs SSP 2.0"):
        fmi3_system(version="1.0")
    # the shipped FMI 3.0 system is 2.0, under FMI 3.0's type names; every other shipped one is 1.0
    assert systems.SSP2_SYSTEMS == ("engraving_native_fmi3",)
    native3 = etree.fromstring(writer.native_ssd(3))
    assert native3.get("version") == "2.0"
    assert {etree.QName(c[0]).localname for c in native3.iterfind(".//{*}Connector")} == {"Float64", "Int32"}
    for name in ("engraving", "engraving_device"):
        assert etree.fromstring(writer.ssd_document(name)).get("version") == "1.0"


def test_array_connectors_are_written_with_their_dimensions():
    root = etree.fromstring(fmi3_system())
    m = root.find(".//{*}Component[@name='A']/{*}Connectors/{*}Connector[@name='m']")
    assert [etree.QName(c).localname for c in m] == ["Int32", "Dimension", "Dimension"]
    assert [d.get("size") for d in m[1:]] == ["2", "2"]


# -- reading ----------------------------------------------------------------------------------------


def test_a_2_0_file_is_read_with_its_types_and_dimensions(tmp_path):
    with open_system(write(tmp_path, fmi3_system())) as system:
        assert system.version == "2.0" and system.problems == []
        a = system.components["A"].connectors
        assert {n: (c.type, c.dims) for n, c in a.items()} == {
            "f": ("Float32", ()),
            "i8": ("Int8", ()),
            "u64": ("UInt64", ()),
            "x": ("Real", (3,)),
            "m": ("Integer", (2, 2)),
            "s": ("String", ()),
            "b": ("Binary", ()),
        }
        assert a["x"].unit == "m"
        assert [str(c) for c in system.connections] == [f"A.{p[0]} -> B.{p[0]}" for p in PORTS]


@pytest.mark.parametrize("element", sorted(SPEC_TYPES))
def test_every_2_0_connector_type_element_is_read(tmp_path, element):
    text = fmi3_system([("f", None, "Float32")]).decode()
    text = text.replace("<ssc:Float32/>", f"<ssc:{element}/>")
    assert_valid(text.encode(), ".ssd", "2.0", element)
    with open_system(write(tmp_path, text)) as system:
        assert system.problems == []
        assert system.components["A"].connectors["f"].type == SPEC_TYPES[element]


def test_a_dimension_by_size_connector_is_left_to_the_fmu(tmp_path):
    text = fmi3_system().decode().replace('<ssc:Dimension size="3"/>', '<ssc:Dimension sizeConnector="n"/>')
    with open_system(write(tmp_path, text)) as system:
        assert system.components["A"].connectors["x"].dims == (None,)
    assert dims_match((None,), (7,)) and dims_match((3,), (3,)) and dims_match((), ())
    assert not dims_match((), (3,)) and not dims_match((3,), (4,)) and not dims_match((2,), (2, 2))


def test_2_0_elements_in_a_1_0_file_are_refused_by_the_1_0_schema(tmp_path):
    text = fmi3_system([("f", None, "Float32")]).decode().replace('version="2.0"', 'version="1.0"')
    with pytest.raises(SspError, match=r"not valid against SystemStructureDescription\.xsd \(SSP 1\.0\)"):
        with open_system(write(tmp_path, text)):
            pass


def test_1_0_files_still_read_as_1_0(tmp_path):
    with open_system(shipped.SYSTEM_DIR / "engraving.ssd", "siso") as system:
        assert system.version == "1.0" and system.problems == []
        assert system.components["Plant"].connectors["x1"].type == "Real"
        assert system.components["EscMracController"].connectors["alarm"].type == "Integer"


@pytest.mark.parametrize("version", ["3.0", "2.1", "0.9", ""])
def test_an_unknown_version_is_refused_naming_it(tmp_path, version):
    text = fmi3_system().decode().replace('version="2.0"', f'version="{version}"')
    with pytest.raises(
        SspError,
        match=rf"s\.ssd: <SystemStructureDescription> \(line 2\): version '{version}' is not supported "
        r"\(this reader reads SSP 1\.0 and 2\.0\)",
    ):
        with open_system(write(tmp_path, text)):
            pass


def test_an_unknown_parameter_file_version_is_refused_naming_it(tmp_path):
    ssv = writer.ssv_document("p", {"k": 1.0}).decode().replace('version="1.0" name=', 'version="4.0" name=')
    write(tmp_path, ssv, "p.ssv")
    text = fmi3_system(bindings={"A": ["p.ssv"]})
    with pytest.raises(SspError, match=r"p\.ssv: <ParameterSet> \(line 2\): version '4\.0' is not supported"):
        with open_system(write(tmp_path, text)):
            pass


def test_2_0_parameter_values_of_the_new_types_are_read(tmp_path):
    ssv = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        'version="2.0" name="p"><ssv:Parameters>'
        '<ssv:Parameter name="f"><ssv:Float32 value="0.5"/></ssv:Parameter>'
        '<ssv:Parameter name="d"><ssv:Float64 value="2.25" unit="m"/></ssv:Parameter>'
        '<ssv:Parameter name="n"><ssv:UInt64 value="18446744073709551615"/></ssv:Parameter>'
        '<ssv:Parameter name="k"><ssv:Int8 value="-7"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet>\n"
    )
    assert_valid(ssv.encode(), ".ssv", "2.0", "p.ssv")
    write(tmp_path, ssv, "p.ssv")
    text = fmi3_system(bindings={"A": ["p.ssv"]})
    with open_system(write(tmp_path, text), "p") as system:
        assert system.problems == []
        a = system.components["A"]
        assert a.parameters == {"f": 0.5, "d": 2.25, "n": 2**64 - 1, "k": -7}
        assert a.parameter_units == {"d": "m"}


# -- clocks: refused, naming the connector -----------------------------------------------------------


def test_a_clock_connector_is_refused_naming_it(tmp_path):
    text = fmi3_system([("f", None, "Float32")]).decode()
    text = text.replace(
        '<ssd:Connector name="f" kind="output">\n            <ssc:Float32/>',
        '<ssd:Connector name="tick" kind="output">\n            <ssc:Clock intervalVariability="triggered"/>',
    )
    assert_valid(text.encode(), ".ssd", "2.0", "clock")
    path = write(tmp_path, text)
    with open_system(path) as system:
        expected = (
            f"{path}: ssd:Connector A.tick (line 7): is an SSP 2.0 ssc:Clock connector: clocked and "
            "scheduled execution are not supported by this master"
        )
        assert expected in system.problems
        assert expected in check_system(system)  # so nothing runs


def test_a_connector_on_a_clock_is_refused_naming_both(tmp_path):
    text = fmi3_system([("f", None, "Float32")]).decode()
    text = text.replace("<ssc:Float32/>", '<ssc:Float32/>\n<ssd:Clock name="tick"/>', 1)
    assert_valid(text.encode(), ".ssd", "2.0", "clocked")
    with open_system(write(tmp_path, text)) as system:
        assert any(
            "ssd:Connector A.f (line 7): is associated with the clock 'tick': clocked and scheduled "
            "execution are not supported" in p
            for p in system.problems
        ), system.problems


def test_scheduled_execution_is_refused(tmp_path):
    text = (
        fmi3_system().decode().replace('implementation="CoSimulation"', 'implementation="ScheduledExecution"')
    )
    with open_system(write(tmp_path, text)) as system:
        assert any(
            "ssd:Component 'A'" in p and "implementation='ScheduledExecution' is not supported" in p
            for p in system.problems
        )


# -- a 2.0 system runs as its 1.0 twin -------------------------------------------------------------


@pytest.mark.slow
def test_the_2_0_fmi3_system_runs_as_its_1_0_twin(built_native_ssp, native_fmus, tmp_path):
    ssp2 = built_native_ssp[3]
    with open_system(ssp2) as system:
        assert system.version == "2.0"
    ssp1 = fmi3_ssp1_twin(native_fmus[("Plant", 3)].parent, tmp_path / "twin")
    with open_system(ssp1) as system:
        assert system.version == "1.0"
    a = run_ssp(ssp2, "paper-simulation", stop_time=3.0)
    b = run_ssp(ssp1, "paper-simulation", stop_time=3.0)
    assert list(a.values) == list(b.values) and len(a.values) > 20
    assert np.array_equal(a.time, b.time)
    for name in a.values:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    moving = [n for n in a.values if np.ptp(a[n]) > 1e-6]
    assert "Plant.x2" in moving or "Plant.x1" in moving, moving  # the loop runs, not only its inputs


# -- array connectors against a real array FMU (the Reference FMUs' StateSpace, FMI 3.0) ------------


def state_space_pair(tmp_path, dims=(3,)) -> Path:
    """SS1.y -> SS2.u, both the StateSpace Reference FMU (u, y: Float64 arrays of 3), as SSP 2.0."""
    (tmp_path / "resources").mkdir(parents=True)
    (tmp_path / "resources" / "StateSpace.fmu").write_bytes(reference_fmu(3, "StateSpace").read_bytes())
    port = ("y", None, "Real", dims) if dims else ("y", None, "Float32")  # Float32: forces 2.0
    components = {
        "SS1": ("StateSpace", [], [port]),
        "SS2": ("StateSpace", [("u", *port[1:])], []),
    }
    data = writer.system_document("pair", "", components, {}, [("SS1", "y", "SS2", "u")], "2.0")
    if not dims:  # a scalar Float64 connector (no ssc:Dimension)
        data = data.replace(b"<ssc:Float32/>", b"<ssc:Float64/>")
    return write(tmp_path, data, "SystemStructure.ssd")


def test_array_connectors_are_checked_against_the_fmu_dimensions(tmp_path):
    ssd = state_space_pair(tmp_path / "ok")
    with open_system(ssd) as system:
        assert check_system(system) == []
    for dims, declared in (((4,), "[4]"), ((3, 1), "[3, 1]"), ((), "none (a scalar)")):
        ssd = state_space_pair(tmp_path / str(len(dims)) / declared.replace(" ", ""), dims)
        with open_system(ssd) as system:
            problems = check_system(system)
        assert (
            f"{ssd}: ssd:Connector SS1.y: declared dimensions {declared} but the FMU variable's are [3]"
        ) in problems, problems


def test_an_array_connection_of_a_2_0_file_runs_whole(tmp_path):
    names = ["SS1.y", "SS2.u"]  # whole arrays: one column per element
    r = run_ssp(state_space_pair(tmp_path), stop_time=0.01, record=names)
    assert r.complete, list(r.values)
    for k in (1, 2, 3):
        assert np.array_equal(r[f"SS2.u[{k}]"], r[f"SS1.y[{k}]"])
    # the three elements differ (1, 2, 3 at t = 0, growing): not one element copied thrice
    assert [r[f"SS2.u[{k}]"][0] for k in (1, 2, 3)] == [1.0, 2.0, 3.0]
    assert np.ptp(r["SS2.u[3]"]) > 0


def test_the_clocks_reference_fmu_in_a_2_0_system_is_refused_naming_each_clock(tmp_path):
    (tmp_path / "resources").mkdir()
    (tmp_path / "resources" / "Clocks.fmu").write_bytes(reference_fmu(3, "Clocks").read_bytes())
    ports = [("outClock", None, "Int8"), ("inClock1Ticks", None, "Integer")]
    data = writer.system_document("clocks", "", {"C": ("Clocks", [], ports)}, {}, [], "2.0").decode()
    data = data.replace("<ssc:Int8/>", '<ssc:Clock intervalVariability="triggered"/>')
    data = data.replace("<ssc:Int32/>", '<ssc:Int32/>\n<ssd:Clock name="inClock1"/>')
    assert_valid(data.encode(), ".ssd", "2.0", "clocks")
    ssd = write(tmp_path, data, "SystemStructure.ssd")
    with open_system(ssd) as system:
        problems = check_system(system)
    assert f"{ssd}: ssd:Connector C.outClock (line 7): is an SSP 2.0 ssc:Clock connector" in "\n".join(
        problems
    )
    assert any(
        "ssd:Connector C.inClock1Ticks" in p and "associated with the clock 'inClock1'" in p for p in problems
    )
    assert (
        f"{ssd}: ssd:Component 'C': FMU 'resources/Clocks.fmu' has the FMI 3.0 Clock variable 'inClock1' "
        "(and 3 more): clocked and scheduled execution are not supported by this master"
    ) in problems, problems
