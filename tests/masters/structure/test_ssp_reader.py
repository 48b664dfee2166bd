"""The SSP reader on small hand-written systems: units, linear transformations, parameter sets, experiment.

These need no FMUs: ``open_system`` reads structure only (``check_system`` compares with FMUs).
Expected numbers are written out by hand from the SSP definitions, not computed by the reader's
helpers: value_SI = factor·value + offset for a unit, and end = F·(converted start) + O.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from tiny_ssd import tiny

from escmrac.masters.structure.reader import SspError, open_system


def write(tmp_path: Path, text: str, name: str = "tiny.ssd") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def only_connection(tmp_path, text):
    with open_system(write(tmp_path, text)) as system:
        assert system.problems == []
        (conn,) = system.connections
        return conn.factor, conn.offset


# -- units and linear transformations ------------------------------------------------------------


def test_metres_to_millimetres_is_exactly_1000(tmp_path):
    assert only_connection(tmp_path, tiny("m", "mm")) == (1000.0, 0.0)


def test_millimetres_to_metres_then_factor_and_offset(tmp_path):
    lt = '<ssc:LinearTransformation factor="2.0" offset="0.5"/>'
    factor, offset = only_connection(tmp_path, tiny("mm", "m", lt))
    # 0.001 m per mm, then end = 2 v + 0.5: 4 mm -> 2 * 0.004 + 0.5
    assert (factor, offset) == (0.002, 0.5)
    assert factor * 4.0 + offset == 2.0 * 0.004 + 0.5


def test_omitted_factor_means_one(tmp_path):
    lt = '<ssc:LinearTransformation offset="0.25"/>'
    assert only_connection(tmp_path, tiny(None, None, lt)) == (1.0, 0.25)


def test_omitted_offset_means_zero(tmp_path):
    lt = '<ssc:LinearTransformation factor="-3.5"/>'
    assert only_connection(tmp_path, tiny("m", "m", lt)) == (-3.5, 0.0)


def test_transformation_without_units_is_kept_bit_for_bit(tmp_path):
    lt = '<ssc:LinearTransformation factor="0.1" offset="-1.25"/>'
    assert only_connection(tmp_path, tiny("m", "m", lt)) == (0.1, -1.25)


def test_affine_unit_offset_then_transformation(tmp_path):
    # degC -> K: v_K = v_degC + 273.15; then end = 2 v_K + 1
    lt = '<ssc:LinearTransformation factor="2" offset="1"/>'
    factor, offset = only_connection(tmp_path, tiny("degC", "K", lt))
    assert factor == 2.0
    assert offset == 2.0 * 273.15 + 1.0


def test_suppress_unit_conversion_uses_the_transformation_alone(tmp_path):
    lt = '<ssc:LinearTransformation factor="0.001" offset="0"/>'
    text = tiny("mm", "m", lt, connection_attrs='suppressUnitConversion="true"')
    assert only_connection(tmp_path, text) == (0.001, 0.0)


def test_no_conversion_when_one_side_has_no_unit(tmp_path):
    assert only_connection(tmp_path, tiny("mm", None)) == (1.0, 0.0)


def test_inconvertible_units_are_a_problem_naming_the_connection(tmp_path):
    with open_system(write(tmp_path, tiny("m", "s"))) as system:
        (problem,) = system.problems
    assert "tiny.ssd" in problem and "A.y -> B.u" in problem and "not convertible" in problem


def test_undefined_unit_is_a_problem(tmp_path):
    with open_system(write(tmp_path, tiny("furlong", "m"))) as system:
        assert any("'furlong' is not defined in ssd:Units" in p for p in system.problems)


def test_other_transformations_are_refused(tmp_path):
    mapping = (
        '<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
        "</ssc:BooleanMappingTransformation>"
    )
    with open_system(write(tmp_path, tiny(None, None, mapping))) as system:
        assert any("BooleanMappingTransformation is not supported" in p for p in system.problems)


# -- connections and structure ---------------------------------------------------------------------


def test_connection_to_undeclared_connector_or_component(tmp_path):
    text = tiny().replace('endElement="B" endConnector="u"', 'endElement="B" endConnector="nope"')
    with open_system(write(tmp_path, text)) as system:
        assert any("declares no connector 'nope'" in p for p in system.problems)
    text = tiny().replace('endElement="B"', 'endElement="C"')
    with open_system(write(tmp_path, text)) as system:
        assert any("no component named 'C'" in p for p in system.problems)


def test_unsupported_structure_is_reported_not_ignored(tmp_path):
    nested = '<ssd:System name="inner"/>'
    text = tiny().replace("</ssd:Elements>", nested + "</ssd:Elements>")
    with open_system(write(tmp_path, text)) as system:
        assert any(
            ": ssd:System 'inner' (line " in p and "nested systems are not supported" in p
            for p in system.problems
        )


def test_uri_sources_are_refused(tmp_path):
    text = tiny().replace('source="resources/A.fmu"', 'source="http://example.com/A.fmu"')
    with open_system(write(tmp_path, text)) as system:
        assert any("only paths relative to the .ssd" in p for p in system.problems)


def test_fmu_paths_are_relative_to_the_ssd(tmp_path):
    with open_system(write(tmp_path, tiny())) as system:
        assert system.components["A"].fmu_path == tmp_path / "resources" / "A.fmu"
        assert system.components["A"].connectors["y"].kind == "output"
        assert system.components["B"].connectors["u"].unit == "m"


def test_schema_invalid_ssd_is_one_line_naming_file_and_line(tmp_path):
    text = tiny().replace('<ssd:Connector name="u" kind="input">', '<ssd:Connector name="u">')
    with pytest.raises(SspError) as err:
        with open_system(write(tmp_path, text)):
            pass
    msg = str(err.value)
    assert (
        "\n" not in msg
        and "tiny.ssd" in msg
        and "line" in msg
        and "not valid against" in msg
        and "kind" in msg
    )


def test_malformed_xml_is_one_line(tmp_path):
    with pytest.raises(SspError) as err:
        with open_system(write(tmp_path, tiny()[:-40])):
            pass
    assert "\n" not in str(err.value) and "malformed XML" in str(err.value)


def test_wrong_root_element(tmp_path):
    text = (
        '<?xml version="1.0"?><ssv:ParameterSet '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="x"/>'
    )
    with pytest.raises(SspError, match="root element must be ssd:SystemStructureDescription"):
        with open_system(write(tmp_path, text)):
            pass


def test_not_a_system_file(tmp_path):
    with pytest.raises(SspError, match="no such file"):
        with open_system(tmp_path / "absent.ssp"):
            pass
    with pytest.raises(SspError, match="not an SSP system"):
        with open_system(write(tmp_path, "x", "system.txt")):
            pass


# -- experiment and multi-rate -------------------------------------------------------------------


EXPERIMENT = """
  <ssd:DefaultExperiment startTime="1.5" stopTime="4">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.002"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
"""


def test_default_experiment_and_osp_step_size(tmp_path):
    with open_system(write(tmp_path, tiny(after=EXPERIMENT))) as system:
        assert (system.start_time, system.stop_time, system.step_size) == (1.5, 4.0, 0.002)
    with open_system(write(tmp_path, tiny())) as system:
        assert (system.start_time, system.stop_time, system.step_size) == (0.0, None, None)


def annotation(body, kind="org.escmrac.cosim"):
    return f'<ssd:Annotations><ssc:Annotation type="{kind}">{body}</ssc:Annotation></ssd:Annotations>'


def test_step_multiple_annotation(tmp_path):
    text = tiny(b_extra=annotation('<escmrac:StepMultiple value="3"/>'), after=EXPERIMENT)
    with open_system(write(tmp_path, text)) as system:
        assert system.components["A"].step_multiple == 1
        assert system.components["B"].step_multiple == 3


def test_osp_step_size_hint_as_multiple(tmp_path):
    hint = annotation('<osp:StepSizeHint value="0.008"/>', "com.opensimulationplatform")
    with open_system(write(tmp_path, tiny(b_extra=hint, after=EXPERIMENT))) as system:
        assert system.components["B"].step_multiple == 4
    hint = annotation('<osp:StepSizeHint value="0.003"/>', "com.opensimulationplatform")
    with open_system(write(tmp_path, tiny(b_extra=hint, after=EXPERIMENT))) as system:
        assert any("not an integer multiple" in p for p in system.problems)


def test_bad_step_multiple_is_a_problem(tmp_path):
    text = tiny(b_extra=annotation('<escmrac:StepMultiple value="0"/>'))
    with open_system(write(tmp_path, text)) as system:
        assert any("StepMultiple value '0'" in p for p in system.problems)
        assert system.components["B"].step_multiple == 1


# -- parameter sets ---------------------------------------------------------------------------------


def ssv(name, params):
    rows = "".join(f'<ssv:Parameter name="{n}"><ssv:{t} value="{v}"/></ssv:Parameter>' for n, t, v in params)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        f'version="1.0" name="{name}"><ssv:Parameters>{rows}</ssv:Parameters></ssv:ParameterSet>\n'
    )


def bindings(*entries):
    return "<ssd:ParameterBindings>" + "".join(entries) + "</ssd:ParameterBindings>"


def inline(params, name="inline"):
    body = ssv(name, params).split("\n", 1)[1]
    return f"<ssd:ParameterBinding><ssd:ParameterValues>{body}</ssd:ParameterValues></ssd:ParameterBinding>"


def by_file(source, prefix=None):
    extra = f' prefix="{prefix}"' if prefix else ""
    return f'<ssd:ParameterBinding source="{source}"{extra}/>'


@pytest.fixture
def with_sets(tmp_path):
    (tmp_path / "resources").mkdir()
    (tmp_path / "resources" / "fast.ssv").write_text(
        ssv("fast", [("k", "Real", "2.5"), ("n", "Integer", "7"), ("on", "Boolean", "true")])
    )
    (tmp_path / "resources" / "slow.ssv").write_text(
        ssv("slow", [("k", "Real", "0.5"), ("label", "String", "s")])
    )
    (tmp_path / "resources" / "prefixed.ssv").write_text(
        ssv("fast", [("B.k", "Real", "9"), ("A.k", "Real", "-1")])
    )
    extra = bindings(
        inline([("k", "Real", "1"), ("base", "Real", "3")]),
        by_file("resources/fast.ssv"),
        by_file("resources/slow.ssv"),
    )
    b_extra = bindings(by_file("resources/prefixed.ssv", prefix="B."))
    return write(tmp_path, tiny(a_extra=extra, b_extra=b_extra))


def test_inline_bindings_apply_without_a_set(with_sets):
    with open_system(with_sets) as system:
        assert system.parameter_sets == ["fast", "slow"]
        assert system.components["A"].parameters == {"k": 1.0, "base": 3.0}
        assert system.components["B"].parameters == {}


def test_chosen_set_overrides_inline_values(with_sets):
    with open_system(with_sets, "fast") as system:
        assert system.parameter_set == "fast"
        a = system.components["A"].parameters
        assert a == {"k": 2.5, "base": 3.0, "n": 7, "on": True}
        assert type(a["n"]) is int and type(a["on"]) is bool
        assert system.components["B"].parameters == {"k": 9.0}  # prefix "B." stripped, "A.k" not for B
    with open_system(with_sets, "slow") as system:
        assert system.components["A"].parameters == {"k": 0.5, "base": 3.0, "label": "s"}
        assert system.components["A"].parameter_sets["fast"]["k"] == 2.5  # every set kept for checking


def test_unknown_parameter_set_names_the_available_ones(with_sets):
    with pytest.raises(SspError) as err:
        with open_system(with_sets, "medium"):
            pass
    assert str(err.value).endswith("parameter set 'medium': not found (available: fast, slow)")


def test_missing_parameter_file_is_a_problem(tmp_path):
    text = tiny(a_extra=bindings(by_file("resources/gone.ssv")))
    with open_system(write(tmp_path, text)) as system:
        assert any("parameter file 'resources/gone.ssv' not found" in p for p in system.problems)


def test_schema_invalid_parameter_file(tmp_path):
    (tmp_path / "bad.ssv").write_text(ssv("x", [("k", "Real", "1")]).replace('version="1.0" name=', "name="))
    with pytest.raises(
        SspError, match=r"bad\.ssv: line \d+: not valid against SystemStructureParameterValues"
    ):
        with open_system(write(tmp_path, tiny(a_extra=bindings(by_file("bad.ssv"))))):
            pass


def test_invalid_integer_value_is_refused(tmp_path):
    (tmp_path / "b.ssv").write_text(ssv("x", [("on", "Integer", "1.5")]))
    with pytest.raises(SspError, match="not valid against"):  # the schema types Integer values
        with open_system(write(tmp_path, tiny(a_extra=bindings(by_file("b.ssv"))))):
            pass
