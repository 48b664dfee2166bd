"""check_system against the real FMUs: each kind of inconsistency gives one line naming file, element,
problem.

The systems are the committed ``ssp/engraving.ssd`` with one edit each (``make_system`` in conftest).
"""

from __future__ import annotations

from typing import Callable

import pytest

from escmrac.masters.structure.reader import check_system, open_system
from escmrac.masters.structure.shipped import SYSTEM_DIR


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
    bogus = "".join(
        f'<ssd:Connector name="{n}" kind="output"><ssc:Real unit="m"/></ssd:Connector>' for n in ("x9", "x8")
    )
    ssd = make_system(
        lambda t: t.replace(
            '<ssd:Connector name="a1" kind="output">', bogus + '<ssd:Connector name="a1" kind="output">', 1
        )
    )
    assert problems_of(ssd) == [
        f"{ssd}: ssd:Connector Plant.{n}: the FMU 'resources/Plant.fmu' has no variable '{n}'"
        for n in ("x9", "x8")
    ]  # every one, in the file's order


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
        return (
            head
            + '<ssd:Component name="ContactEnvironment"'
            + tail.replace('name="fe1" kind="output"', 'name="fe1" kind="input"', 1)
        )

    ssd = make_system(edit)
    problems = problems_of(ssd)
    assert (
        f"{ssd}: ssd:Connector ContactEnvironment.fe1: "
        "declared kind 'input' but the FMU variable has causality 'output'" in problems
    )
    assert any(
        "ssd:Connection ContactEnvironment.fe1 -> Plant.fe1" in p and "not an output" in p for p in problems
    )
    assert len(problems) == 2


def test_type_mismatch_on_a_connector_and_a_connection(make_system):
    def edit(text):
        # EscMracController.alarm (Integer) wired to Plant.u2 (Real) instead of u2.
        return text.replace(
            'startElement="EscMracController" startConnector="u2"',
            'startElement="EscMracController" startConnector="alarm"',
        )

    ssd = make_system(edit)
    assert problems_of(ssd) == [
        f"{ssd}: ssd:Connection EscMracController.alarm -> Plant.u2: type mismatch: Integer -> Real"
    ]
    ssd = make_system(
        lambda t: t.replace(
            '<ssd:Connector name="fe2" kind="input">\n            <ssc:Real unit="N"/>',
            '<ssd:Connector name="fe2" kind="input">\n            <ssc:Integer/>',
        )
    )
    assert (
        f"{ssd}: ssd:Connector Plant.fe2: declared type Integer but the FMU variable is Real"
        in problems_of(ssd)
    )


def _x1_in_unit(name: str, base_extra: str = "") -> Callable[[str], str]:
    """An .ssd edit: a unit `name` (the metre times `base_extra`'s factor) on ContactEnvironment.x1."""

    def edit(text):
        text = text.replace(
            "</ssd:Units>",
            f'<ssc:Unit name="{name}"><ssc:BaseUnit m="1"{base_extra}/></ssc:Unit></ssd:Units>',
        )
        head, tail = text.split('<ssd:Component name="ContactEnvironment"', 1)
        tail = tail.replace(
            '<ssd:Connector name="x1" kind="input">\n            <ssc:Real unit="m"/>',
            f'<ssd:Connector name="x1" kind="input">\n            <ssc:Real unit="{name}"/>',
            1,
        )
        return head + '<ssd:Component name="ContactEnvironment"' + tail

    return edit


def test_connector_unit_must_match_the_fmu(make_system):
    ssd = make_system(_x1_in_unit("mm", ' factor="0.001"'))
    with open_system(ssd) as system:
        (conn,) = [c for c in system.connections if str(c) == "Plant.x1 -> ContactEnvironment.x1"]
        assert (conn.factor, conn.offset) == (1000.0, 0.0)  # the SSD converts m -> mm
    assert problems_of(ssd) == [
        f"{ssd}: ssd:Connector ContactEnvironment.x1: unit 'mm' differs from the FMU variable's unit 'm'"
    ]


def test_a_connector_unit_of_another_name_and_the_same_definition_is_no_problem(make_system):
    # "unit (same name, or same definition)": metre, defined as the SI metre, on the FMU's m
    ssd = make_system(_x1_in_unit("metre"))
    with open_system(ssd) as system:
        (conn,) = [c for c in system.connections if str(c) == "Plant.x1 -> ContactEnvironment.x1"]
        assert (conn.factor, conn.offset) == (1.0, 0.0)
    assert problems_of(ssd) == []


def test_a_connector_unit_on_an_fmu_variable_without_one_is_no_problem(make_system):
    # the FMU says nothing against the connector's unit: it is taken as the variable's
    ssd = make_system()
    edit_model_description(ssd.parent / "resources" / "Plant.fmu", _variable_edit("x1", 'unit="m" ', ""))
    assert problems_of(ssd) == []


def test_an_fmi3_system_is_checked_in_fmi2_types(make_system, native_fmus):
    # FMI 3.0 Float64 is SSP 2.0's ssc:Float64 and the master's Real, Int32 (the alarm) ssc:Int32
    # and Integer (fmi_types); the shipped FMI 3.0 system is SSP 2.0
    fmi3 = native_fmus[("Plant", 3)].parent
    assert problems_of(make_system(name="engraving_native_fmi3", fmus=fmi3)) == []
    fe2 = '<ssd:Connector name="fe2" kind="input">\n            <ssc:Float64 unit="N"/>'
    assert fe2 in (SYSTEM_DIR / "engraving_native_fmi3.ssd").read_text()
    ssd = make_system(
        lambda t: t.replace(fe2, '<ssd:Connector name="fe2" kind="input">\n            <ssc:Int32/>'),
        name="engraving_native_fmi3",
        fmus=fmi3,
    )
    assert (
        f"{ssd}: ssd:Connector Plant.fe2: declared type Integer but the FMU variable is Real"
        in problems_of(ssd)
    )


def test_an_input_connected_twice(make_system):
    extra = (
        '<ssd:Connection startElement="EscMracController" startConnector="u1" '
        'endElement="Plant" endConnector="fe1"/>'
    )
    ssd = make_system(lambda t: t.replace("</ssd:Connections>", extra + "</ssd:Connections>"))
    (problem,) = problems_of(ssd)
    assert (
        "ssd:Connection EscMracController.u1 -> Plant.fe1: input Plant.fe1 is connected more than once"
        in problem
    )


MISMATCHED = (
    '<ssd:Connection startElement="EscMracController" startConnector="alarm" '
    'endElement="Plant" endConnector="u2"/>'
)


def _connections_first(*connections: str):
    """An .ssd edit: ``connections`` before the others, and Plant.u2 fed by the controller's Integer alarm."""

    def edit(text):
        text = text.replace(
            '<ssd:Connection startElement="EscMracController" startConnector="u2" '
            'endElement="Plant" endConnector="u2"/>',
            "",
        )
        return text.replace("<ssd:Connections>", "<ssd:Connections>" + "".join(connections) + MISMATCHED, 1)

    return edit


@pytest.mark.parametrize(
    "first, reported",
    [
        (
            '<ssd:Connection startElement="Nobody" startConnector="u1" '
            'endElement="Plant" endConnector="fe1"/>',
            "no component named 'Nobody'",
        ),
        (
            '<ssd:Connection startElement="EscMracController" startConnector="u1" '
            'endElement="Nobody" endConnector="fe1"/>',
            "no component named 'Nobody'",
        ),
        (
            '<ssd:Connection startElement="EscMracController" startConnector="u9" '
            'endElement="Plant" endConnector="fe1"/>',
            "declares no connector 'u9'",
        ),
    ],
)
def test_a_connection_the_reader_refused_does_not_end_the_checks(make_system, first, reported):
    ssd = make_system(_connections_first(first))
    problems = problems_of(ssd)
    assert len(problems) == 2 and reported in problems[0]
    assert (
        problems[1]
        == f"{ssd}: ssd:Connection EscMracController.alarm -> Plant.u2: type mismatch: Integer -> Real"
    )


def test_a_connection_from_a_connector_the_fmu_lacks_does_not_end_the_checks(make_system):
    def edit(text):
        text = text.replace(
            '<ssd:Connector name="a1" kind="output">',
            '<ssd:Connector name="x9" kind="output"><ssc:Real unit="m"/></ssd:Connector>'
            '<ssd:Connector name="a1" kind="output">',
            1,
        )
        return _connections_first(
            '<ssd:Connection startElement="Plant" startConnector="x9" '
            'endElement="ContactEnvironment" endConnector="x1"/>'
        )(
            text.replace(
                '<ssd:Connection startElement="Plant" startConnector="x1" '
                'endElement="ContactEnvironment" endConnector="x1"/>',
                "",
            )
        )

    ssd = make_system(edit)
    assert problems_of(ssd) == [
        f"{ssd}: ssd:Connector Plant.x9: the FMU 'resources/Plant.fmu' has no variable 'x9'",
        f"{ssd}: ssd:Connection EscMracController.alarm -> Plant.u2: type mismatch: Integer -> Real",
    ]


def _integer_link(transformation: str):
    """An .ssd edit: the controller's Integer alarm, its connector typeless, to an Integer input
    ``mode`` of the Plant (added to its FMU below), through ``transformation``."""

    def edit(text):
        text = text.replace(
            '<ssd:Connector name="alarm" kind="output">\n            <ssc:Integer/>\n'
            "          </ssd:Connector>",
            '<ssd:Connector name="alarm" kind="output"/>',
        )
        text = text.replace(
            '<ssd:Connector name="a1" kind="output">',
            '<ssd:Connector name="mode" kind="input"/><ssd:Connector name="a1" kind="output">',
            1,
        )
        link = (
            f'<ssd:Connection startElement="EscMracController" startConnector="alarm" endElement="Plant" '
            f'endConnector="mode">{transformation}</ssd:Connection>'
        )
        return text.replace("</ssd:Connections>", link + "</ssd:Connections>")

    return edit


@pytest.mark.parametrize(
    "transformation, refused",
    [
        ('<ssc:LinearTransformation factor="2"/>', True),
        ('<ssc:LinearTransformation offset="1"/>', True),
        ('<ssc:LinearTransformation factor="1" offset="0"/>', False),  # the identity is no transformation
        ("", False),
    ],
)
def test_a_linear_transformation_only_on_real(make_system, transformation, refused):
    # the connectors declare no type (so the reader cannot tell): the FMUs' variable types decide
    ssd = make_system(_integer_link(transformation))
    edit_model_description(
        ssd.parent / "resources" / "Plant.fmu",
        lambda md: md.replace(
            "</ModelVariables>",
            '<ScalarVariable name="mode" valueReference="999" causality="input" variability="discrete">'
            '<Integer start="0"/></ScalarVariable></ModelVariables>',
        ),
    )
    expected = [
        f"{ssd}: ssd:Connection EscMracController.alarm -> Plant.mode: "
        "a linear transformation on a connection of type Integer"
    ]
    assert problems_of(ssd) == (expected if refused else [])


@pytest.mark.parametrize(
    "name, value, expected",
    [
        ("k_x", '<ssv:Real value="1"/>', "'k_x': the FMU has no such variable"),
        (
            "fe1",
            '<ssv:Real value="1"/>',
            "'fe1': not a parameter (causality 'output', variability 'continuous')",
        ),
        ("k_e", '<ssv:Boolean value="true"/>', "'k_e': a Boolean value for a Real variable"),
    ],
)
def test_bad_parameter_bindings(make_system, name, value, expected):
    ssd = make_system()
    ssv = ssd.parent / "resources" / "ContactEnvironment.paper-experiment.ssv"
    text = ssv.read_text().replace(
        "</ssv:Parameters>", f'<ssv:Parameter name="{name}">{value}</ssv:Parameter></ssv:Parameters>'
    )
    ssv.write_text(text)
    # checked in every set, not only the chosen one
    for chosen in (None, "siso"):
        (problem,) = problems_of(ssd, chosen)
        assert (
            problem
            == f"{ssd}: ssd:Component 'ContactEnvironment': parameter set 'paper-experiment': {expected}"
        )


def test_inline_binding_of_an_unknown_parameter(make_system):
    binding = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        '<ssv:ParameterSet version="1.0" name="inline"><ssv:Parameters>'
        '<ssv:Parameter name="gain"><ssv:Real value="2"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )

    def edit(text):
        head, tail = text.split('<ssd:Component name="ReferenceSignal"', 1)
        first, rest = tail.split("</ssd:Connectors>", 1)
        return head + '<ssd:Component name="ReferenceSignal"' + first + "</ssd:Connectors>" + binding + rest

    ssd = make_system(edit)
    assert problems_of(ssd) == [
        f"{ssd}: ssd:Component 'ReferenceSignal': parameter binding: 'gain': the FMU has no such variable"
    ]


def edit_model_description(fmu, edit) -> None:
    """Rewrite ``fmu``'s modelDescription.xml through ``edit(text) -> text`` (the rest of the archive
    kept)."""
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    entries["modelDescription.xml"] = edit(entries["modelDescription.xml"].decode()).encode()
    with zipfile.ZipFile(fmu, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)


def _variable_edit(name: str, old: str, new: str):
    """A modelDescription edit: ``old`` → ``new`` once, inside the ScalarVariable ``name``."""

    def edit(md):
        at = md.index(f'<ScalarVariable name="{name}"')
        assert old in md[at : md.index("</ScalarVariable>", at)], (name, old)
        return md[:at] + md[at:].replace(old, new, 1)

    return edit


def test_unconnected_input_without_a_start_value(make_system):
    ssd = make_system(
        lambda t: t.replace(
            '<ssd:Connection startElement="Plant" startConnector="x1" '
            'endElement="ContactEnvironment" endConnector="x1"/>',
            "",
        )
    )
    edit_model_description(
        ssd.parent / "resources" / "ContactEnvironment.fmu",
        _variable_edit("x1", '<Real unit="m" start="0.0" />', '<Real unit="m" />'),
    )
    # FMI 2.0 (and 3.0) require a start value on every input, so fmpy's reading refuses the FMU:
    # this is the check of "every FMU input is connected, has a start value, or is bound".
    (problem,) = problems_of(ssd)
    assert problem.startswith(
        f"{ssd}: ssd:Component 'ContactEnvironment': resources/ContactEnvironment.fmu: "
    )
    assert 'Variable "x1"' in problem and "no start value" in problem


def _add_parameters(ssv, parameters: str, at_start: bool) -> None:
    text = ssv.read_text()
    if at_start:
        text = text.replace("<ssv:Parameters>", "<ssv:Parameters>" + parameters, 1)
    else:
        text = text.replace("</ssv:Parameters>", parameters + "</ssv:Parameters>", 1)
    ssv.write_text(text)


@pytest.mark.parametrize("set_name", ["paper-experiment", "paper-fig3", "paper-simulation", "siso"])
def test_a_bad_binding_after_repeated_values_is_reported(make_system, set_name):
    # the later sets repeat values of the earlier ones (k_e, d_e): a repeat is skipped, not the rest
    ssd = make_system()
    _add_parameters(
        ssd.parent / "resources" / f"ContactEnvironment.{set_name}.ssv",
        '<ssv:Parameter name="k_x"><ssv:Real value="1"/></ssv:Parameter>',
        at_start=False,
    )
    assert problems_of(ssd) == [
        f"{ssd}: ssd:Component 'ContactEnvironment': parameter set {set_name!r}: "
        "'k_x': the FMU has no such variable"
    ]


@pytest.mark.parametrize(
    "names, expected",
    [
        (("k_x", "k_y"), "the FMU has no such variable"),
        (("fe1", "fe2"), "not a parameter (causality 'output', variability 'continuous')"),
    ],
)
def test_every_bad_binding_of_a_set_is_reported(make_system, names, expected):
    ssd = make_system()
    _add_parameters(
        ssd.parent / "resources" / "ContactEnvironment.siso.ssv",
        "".join(f'<ssv:Parameter name="{n}"><ssv:Real value="1"/></ssv:Parameter>' for n in names),
        at_start=True,
    )
    assert problems_of(ssd) == [
        f"{ssd}: ssd:Component 'ContactEnvironment': parameter set 'siso': {n!r}: {expected}" for n in names
    ]


def _bind_set_file(component: str, ssv_name: str):
    """An .ssd edit: ``component`` binds the parameter set file ``resources/<ssv_name>``."""
    binding = f'<ssd:ParameterBinding source="resources/{ssv_name}"/>'

    def edit(text):
        head, tail = text.split(f'<ssd:Component name="{component}"', 1)
        first, rest = tail.split("</ssd:Connectors>", 1)
        if 0 <= rest.find("<ssd:ParameterBindings>") < rest.index("</ssd:Component>"):  # add to its bindings
            rest = rest.replace("<ssd:ParameterBindings>", "<ssd:ParameterBindings>" + binding, 1)
        else:
            rest = "<ssd:ParameterBindings>" + binding + "</ssd:ParameterBindings>" + rest
        return head + f'<ssd:Component name="{component}"' + first + "</ssd:Connectors>" + rest

    return edit


def _parameter_set(name: str, parameters: str) -> str:
    return (
        f'<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        f'version="1.0" name="{name}"><ssv:Parameters>{parameters}</ssv:Parameters></ssv:ParameterSet>'
    )


def test_only_real_values_are_checked_for_finiteness(make_system):
    # a String parameter reading "nan" is a file name like any other (csv_file)
    ssd = make_system(_bind_set_file("ReferenceSignal", "ReferenceSignal.nan.ssv"))
    (ssd.parent / "resources" / "ReferenceSignal.nan.ssv").write_text(
        _parameter_set("nan", '<ssv:Parameter name="csv_file"><ssv:String value="nan"/></ssv:Parameter>')
    )
    assert problems_of(ssd) == []


def test_a_bound_parameter_in_another_unit_is_reported(make_system):
    # an inline binding (always applied) gives k_e in s; the FMU's k_e is in N/m
    ssd = make_system(_bind_set_file("ContactEnvironment", "ContactEnvironment.unit.ssv"))
    (ssd.parent / "resources" / "ContactEnvironment.unit.ssv").write_text(
        _parameter_set("unit", '<ssv:Parameter name="k_e"><ssv:Real value="1" unit="s"/></ssv:Parameter>')
    )
    problems = problems_of(ssd, "unit")
    assert (
        f"{ssd}: ssd:Component 'ContactEnvironment': parameter set 'unit': "
        "'k_e': unit 's' differs from the FMU variable's unit 'N/m'" in problems
    )


@pytest.mark.parametrize(
    "kind, value, fits",
    [
        ("Real", 1.5, True),
        ("Real", 2, True),
        ("Real", True, False),
        ("Real", "1", False),
        ("Integer", 3, True),
        ("Integer", True, False),
        ("Integer", 3.0, False),
        ("Enumeration", 2, True),
        ("Boolean", False, True),
        ("Boolean", 0, False),
        ("String", "x", True),
        ("String", 1, False),
        ("Binary", b"x", False),
    ],
)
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


@pytest.mark.parametrize(
    "value, start, refused",
    [
        (float("nan"), "1.0", True),
        (float("nan"), "INF", True),  # NaN always
        (float("inf"), "1.0", True),
        (-float("inf"), None, True),
        ("1e999", "0.0", True),  # ±inf, 1e999 reads as inf
        (float("inf"), "INF", False),
        (-float("inf"), "-inf", False),  # the FMU's own start is infinite
        (1e308, "1.0", False),
        (2.0, None, False),
        ("abc", "1.0", False),  # finite, or no number at all
        (float("inf"), "not a number", True),  # a start that is no number gives infinity no meaning
    ],
)
def test_non_finite_values_are_refused_unless_the_fmu_start_is_infinite(value, start, refused):
    # check.non_finite_refused's docstring (fmpy gives start values as strings)
    from types import SimpleNamespace

    from escmrac.masters.structure.check import non_finite_refused

    assert non_finite_refused(SimpleNamespace(start=start), value) is refused
