"""check_system against the real FMUs: each kind of inconsistency gives one line naming file, element, problem.

The systems are the committed ``ssp/engraving.ssd`` with one edit each (``make_system`` in conftest).
"""

from __future__ import annotations

import pytest

from escmrac.masters.structure.reader import check_system, open_system


def problems_of(ssd, parameter_set=None):
    with open_system(ssd, parameter_set) as system:
        problems = check_system(system)
    assert all("\n" not in p and p.startswith(str(ssd)) for p in problems)
    return problems


def test_committed_system_is_clean_in_every_set(make_system):
    ssd = make_system()
    for pset in (None, "paper-simulation", "paper-experiment", "siso"):
        assert problems_of(ssd, pset) == []


def test_unilateral_system_is_clean(make_system):
    assert problems_of(make_system(name="engraving_unilateral"), "siso") == []


def test_missing_fmu(make_system):
    ssd = make_system()
    (ssd.parent / "resources" / "Plant.fmu").unlink()
    assert problems_of(ssd) == [f"{ssd}: ssd:Component 'Plant': FMU 'resources/Plant.fmu' not found"]


def test_connector_that_is_not_an_fmu_variable(make_system):
    bogus = ''.join(f'<ssd:Connector name="{n}" kind="output"><ssc:Real unit="m"/></ssd:Connector>' for n in ("x9", "x8"))
    ssd = make_system(lambda t: t.replace('<ssd:Connector name="a1" kind="output">', bogus + '<ssd:Connector name="a1" kind="output">', 1))
    assert problems_of(ssd) == [f"{ssd}: ssd:Connector Plant.{n}: the FMU 'resources/Plant.fmu' has no variable '{n}'"
                                for n in ("x9", "x8")]  # every one, in the file's order


def test_connection_to_an_undeclared_connector(make_system):
    old = 'startElement="ContactEnvironment" startConnector="fe2"'
    ssd = make_system(lambda t: t.replace(old, 'startElement="ContactEnvironment" startConnector="fe3"'))
    (problem,) = problems_of(ssd)
    assert "ssd:Connection ContactEnvironment.fe3 -> Plant.fe2" in problem
    assert "component 'ContactEnvironment' declares no connector 'fe3'" in problem


def test_causality_mismatch(make_system):
    # Declare the environment's force output as an input: wrong against the FMU, and the connection
    # now starts at an input.
    def edit(text):
        head, tail = text.split('<ssd:Component name="ContactEnvironment"', 1)
        return head + '<ssd:Component name="ContactEnvironment"' + tail.replace('name="fe1" kind="output"', 'name="fe1" kind="input"', 1)

    ssd = make_system(edit)
    problems = problems_of(ssd)
    assert f"{ssd}: ssd:Connector ContactEnvironment.fe1: declared kind 'input' but the FMU variable has causality 'output'" in problems
    assert any("ssd:Connection ContactEnvironment.fe1 -> Plant.fe1" in p and "not an output" in p for p in problems)
    assert len(problems) == 2


def test_type_mismatch_on_a_connector_and_a_connection(make_system):
    def edit(text):
        # EscMracController.alarm (Integer) wired to Plant.u2 (Real) instead of u2.
        return text.replace(
            'startElement="EscMracController" startConnector="u2"', 'startElement="EscMracController" startConnector="alarm"'
        )

    ssd = make_system(edit)
    assert problems_of(ssd) == [f"{ssd}: ssd:Connection EscMracController.alarm -> Plant.u2: type mismatch: Integer -> Real"]
    ssd = make_system(lambda t: t.replace('<ssd:Connector name="fe2" kind="input">\n            <ssc:Real unit="N"/>',
                                          '<ssd:Connector name="fe2" kind="input">\n            <ssc:Integer/>'))
    assert f"{ssd}: ssd:Connector Plant.fe2: declared type Integer but the FMU variable is Real" in problems_of(ssd)


def _x1_in_unit(name: str, base_extra: str = "") -> "Callable[[str], str]":
    """An .ssd edit: a unit `name` (the metre times `base_extra`'s factor) on ContactEnvironment.x1."""
    def edit(text):
        text = text.replace("</ssd:Units>", f'<ssc:Unit name="{name}"><ssc:BaseUnit m="1"{base_extra}/></ssc:Unit></ssd:Units>')
        head, tail = text.split('<ssd:Component name="ContactEnvironment"', 1)
        tail = tail.replace('<ssd:Connector name="x1" kind="input">\n            <ssc:Real unit="m"/>',
                            f'<ssd:Connector name="x1" kind="input">\n            <ssc:Real unit="{name}"/>', 1)
        return head + '<ssd:Component name="ContactEnvironment"' + tail
    return edit


def test_connector_unit_must_match_the_fmu(make_system):
    ssd = make_system(_x1_in_unit("mm", ' factor="0.001"'))
    with open_system(ssd) as system:
        (conn,) = [c for c in system.connections if str(c) == "Plant.x1 -> ContactEnvironment.x1"]
        assert (conn.factor, conn.offset) == (1000.0, 0.0)  # the SSD converts m -> mm
    assert problems_of(ssd) == [f"{ssd}: ssd:Connector ContactEnvironment.x1: unit 'mm' differs from the FMU variable's unit 'm'"]


def test_a_connector_unit_of_another_name_and_the_same_definition_is_no_problem(make_system):
    # "unit (same name, or same definition)": metre, defined as the SI metre, on the FMU's m
    ssd = make_system(_x1_in_unit("metre"))
    with open_system(ssd) as system:
        (conn,) = [c for c in system.connections if str(c) == "Plant.x1 -> ContactEnvironment.x1"]
        assert (conn.factor, conn.offset) == (1.0, 0.0)
    assert problems_of(ssd) == []


def test_an_input_connected_twice(make_system):
    extra = '<ssd:Connection startElement="EscMracController" startConnector="u1" endElement="Plant" endConnector="fe1"/>'
    ssd = make_system(lambda t: t.replace("</ssd:Connections>", extra + "</ssd:Connections>"))
    (problem,) = problems_of(ssd)
    assert "ssd:Connection EscMracController.u1 -> Plant.fe1: input Plant.fe1 is connected more than once" in problem


@pytest.mark.parametrize(
    "name, value, expected",
    [
        ("k_x", '<ssv:Real value="1"/>', "'k_x': the FMU has no such variable"),
        ("fe1", '<ssv:Real value="1"/>', "'fe1': not a parameter (causality 'output', variability 'continuous')"),
        ("k_e", '<ssv:Boolean value="true"/>', "'k_e': a Boolean value for a Real variable"),
    ],
)
def test_bad_parameter_bindings(make_system, name, value, expected):
    ssd = make_system()
    ssv = ssd.parent / "resources" / "ContactEnvironment.paper-experiment.ssv"
    text = ssv.read_text().replace("</ssv:Parameters>", f'<ssv:Parameter name="{name}">{value}</ssv:Parameter></ssv:Parameters>')
    ssv.write_text(text)
    # checked in every set, not only the chosen one
    for chosen in (None, "siso"):
        (problem,) = problems_of(ssd, chosen)
        assert problem == f"{ssd}: ssd:Component 'ContactEnvironment': parameter set 'paper-experiment': {expected}"


def test_inline_binding_of_an_unknown_parameter(make_system):
    binding = (
        '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
        '<ssv:ParameterSet version="1.0" name="inline"><ssv:Parameters>'
        '<ssv:Parameter name="gain"><ssv:Real value="2"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )

    def edit(text):
        head, tail = text.split('<ssd:Component name="ReferenceSignal"', 1)
        first, rest = tail.split("</ssd:Connectors>", 1)
        return head + '<ssd:Component name="ReferenceSignal"' + first + "</ssd:Connectors>" + binding + rest

    ssd = make_system(edit)
    assert problems_of(ssd) == [f"{ssd}: ssd:Component 'ReferenceSignal': parameter binding: 'gain': the FMU has no such variable"]


def test_unconnected_input_without_a_start_value(make_system):
    import zipfile

    ssd = make_system(lambda t: t.replace(
        '<ssd:Connection startElement="Plant" startConnector="x1" endElement="ContactEnvironment" endConnector="x1"/>', ""))
    fmu = ssd.parent / "resources" / "ContactEnvironment.fmu"
    with zipfile.ZipFile(fmu) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    md = entries["modelDescription.xml"].decode()
    at = md.index('<ScalarVariable name="x1"')
    entries["modelDescription.xml"] = (md[:at] + md[at:].replace('<Real unit="m" start="0.0" />', '<Real unit="m" />', 1)).encode()
    with zipfile.ZipFile(fmu, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    # FMI 2.0 requires a start value on every input, so fmpy's schema-level reading already refuses the FMU.
    (problem,) = problems_of(ssd)
    assert problem.startswith(f"{ssd}: ssd:Component 'ContactEnvironment': resources/ContactEnvironment.fmu: ")
    assert 'Variable "x1"' in problem and "no start value" in problem


@pytest.mark.parametrize("kind, value, fits", [
    ("Real", 1.5, True), ("Real", 2, True), ("Real", True, False), ("Real", "1", False),
    ("Integer", 3, True), ("Integer", True, False), ("Integer", 3.0, False), ("Enumeration", 2, True),
    ("Boolean", False, True), ("Boolean", 0, False), ("String", "x", True), ("String", 1, False),
    ("Binary", b"x", False),
])
def test_parameter_values_fit_only_their_fmi_type(kind, value, fits):
    from escmrac.masters.structure.check import value_fits

    assert value_fits(kind, value) is fits


def test_a_variable_without_a_unit_takes_its_declared_types():
    # FMI 2.0: a variable's unit defaults to its declaredType's (fmpy leaves variable.unit None)
    from types import SimpleNamespace

    from escmrac.masters.structure.check import variable_unit

    assert variable_unit(SimpleNamespace(unit=None, declaredType=SimpleNamespace(unit="m"))) == "m"
    assert variable_unit(SimpleNamespace(unit="mm", declaredType=SimpleNamespace(unit="m"))) == "mm"
    assert variable_unit(SimpleNamespace(unit=None, declaredType=None)) is None


@pytest.mark.parametrize("value, start, refused", [
    (float("nan"), "1.0", True), (float("nan"), "INF", True),  # NaN always
    (float("inf"), "1.0", True), (-float("inf"), None, True), ("1e999", "0.0", True),  # ±inf, 1e999 reads as inf
    (float("inf"), "INF", False), (-float("inf"), "-inf", False),  # the FMU's own start is infinite
    (1e308, "1.0", False), (2.0, None, False), ("abc", "1.0", False),  # finite, or no number at all
    (float("inf"), "not a number", True),  # a start that is no number gives infinity no meaning
])
def test_non_finite_values_are_refused_unless_the_fmu_start_is_infinite(value, start, refused):
    # check.non_finite_refused's docstring (fmpy gives start values as strings)
    from types import SimpleNamespace

    from escmrac.masters.structure.check import non_finite_refused

    assert non_finite_refused(SimpleNamespace(start=start), value) is refused
