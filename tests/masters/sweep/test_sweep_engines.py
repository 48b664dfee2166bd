"""The two sweep engines give the same row for the same run: the monolithic loop (through the
MONOLITHIC_TABLE mapping and the SSP's parameter set) and the co-simulation master on the FMUs.
Run in-process with `execute_run` (the Dask side is covered by test_sweep_local/cluster).
Also each engine's names against the FMUs' modelDescriptions (read with fmpy), the monolithic
engine's contact models and its reading of an SSP."""

from __future__ import annotations

import textwrap
import xml.etree.ElementTree as ET

import fmpy
import pytest
from fmpy import read_model_description

from escmrac.masters.sweep.runner import execute_run
from escmrac.masters.structure.shipped import SYSTEM_DIR
from escmrac.masters.sweep import spec as sweep_spec
from escmrac.masters.sweep.spec import build_scenario, load_spec, monolithic_namespace

METRIC_PREFIXES = ("rms_", "peak_", "settling", "final_J", "u_rms", "u_peak")


def rows(tmp_path, engine, ssp, parameter_set, grid):
    spec = tmp_path / f"{engine}.toml"
    spec.write_text(
        textwrap.dedent(f"""
        [sweep]
        engine = "{engine}"
        ssp = "{ssp}"
        parameter_set = "{parameter_set}"
        stop_time = 1.6
        [grid]
        """)
        + grid
    )
    s = load_spec(spec)
    return [execute_run(r, s.ssp_bytes) for r in s.runs()]


@pytest.mark.slow
@pytest.mark.parametrize(
    "system, parameter_set, grid, n_runs",
    [
        ("built_ssp", "siso", '"ContactEnvironment.k_e" = [1.0, 3.0]\n"EscMracController.q[2]" = [0.1]\n', 2),
        (
            "built_ssp",
            "paper-simulation",
            '"EscMracController.auto_phi" = [false]\n"EscMracController.phi[0]" = [0.3]\n',
            1,
        ),
        ("built_ssp_unilateral", "paper-simulation", '"ContactEnvironment.depth_scale" = [1e-3, 3e-3]\n', 2),
        ("built_ssp", "paper-simulation", '"EscMracController.distinct_loops" = [true]\n', 1),
    ],
)
def test_monolithic_rows_equal_cosim_rows(tmp_path, request, system, parameter_set, grid, n_runs):
    ssp = request.getfixturevalue(system)
    mono = rows(tmp_path, "monolithic", ssp, parameter_set, grid)
    cosim = rows(tmp_path, "cosim", ssp, parameter_set, grid)
    assert len(mono) == len(cosim) == n_runs  # the grid's product
    for m, c in zip(mono, cosim):
        assert m["status"] == c["status"] == "ok", (m["error"], c["error"])
        keys = [k for k in m if k.startswith(METRIC_PREFIXES)]
        assert len(keys) >= 15
        for k in keys:
            assert m[k] == pytest.approx(c[k], rel=1e-9, abs=1e-15), k
        assert m["rms_e_all"] > 1e-7


def test_monolithic_on_an_ssp_refuses_names_it_cannot_map(tmp_path, built_ssp_unilateral):
    # the unilateral contact is ours; a parameter the loop cannot take is refused by name
    spec = tmp_path / "bad.toml"
    spec.write_text(
        textwrap.dedent(f"""
        [sweep]
        engine = "monolithic"
        ssp = "{built_ssp_unilateral}"
        stop_time = 1.0
        [grid]
        "Plant.x_start[1]" = [0.0, 1e-3]
        """)
    )
    with pytest.raises(
        ValueError, match=r"\[grid\] 'Plant.x_start\[1\]': the monolithic engine .* cannot set"
    ):
        load_spec(spec)


def fmu_parameters(fmus: dict) -> dict[str, str]:
    """{Component.variable: type} of the Real, Integer and Boolean parameters of {component: FMU path},
    read from the modelDescriptions with fmpy (not through spec.py)."""
    out = {}
    for comp, path in fmus.items():
        for v in read_model_description(str(path)).modelVariables:
            if v.causality == "parameter" and v.type in ("Real", "Integer", "Boolean"):
                out[f"{comp}.{v.name}"] = v.type
    return out


@pytest.mark.parametrize(
    "contact, environment", [("linear", "ContactEnvironment"), ("unilateral", "UnilateralContactEnvironment")]
)
def test_every_monolithic_name_is_a_parameter_of_our_fmus_of_the_same_type(built_fmus, contact, environment):
    # docs/sweep.md: the FMU names (their index bases and sizes) map onto the loop's fields, so the
    # monolithic engine takes only names the FMUs have; a name beyond an array's end is refused
    fmus = {c: built_fmus[c] for c in ("ReferenceSignal", "ReferenceModel", "EscMracController", "Plant")}
    fmus["ContactEnvironment"] = built_fmus[environment]
    fmu = fmu_parameters(fmus)
    mono = monolithic_namespace(contact).variables
    assert {n: fmu.get(n) for n in mono} == mono
    assert "Plant.x_start[1]" in fmu and "Plant.x_start[1]" not in mono  # documented: not mappable
    assert ("ContactEnvironment.depth_scale" in mono) == (contact == "unilateral")


def test_a_unilateral_scenario_takes_the_fmus_start_values_and_the_values_given(built_fmus):
    # docs/sweep.md: with UnilateralContactEnvironment the loop runs that FMU's model (its depth_scale
    # settable too); what a run does not set keeps the FMU's start value
    start = {
        v.name: float(v.start)
        for v in read_model_description(str(built_fmus["UnilateralContactEnvironment"])).modelVariables
        if v.causality == "parameter"
    }
    values = {"ContactEnvironment.depth_scale": 3e-3, "EscMracController.g[0]": 5e7}
    sc = build_scenario(values, 1.0, 1e-3, "unilateral")
    env = sc.environment
    assert (env.k_e, env.d_e, env.depth_scale) == (start["k_e"], start["d_e"], 3e-3)
    assert sc.controller.g[0] == 5e7  # the other components' values still reach the loop
    env = build_scenario(
        {"ContactEnvironment.k_e": 6.0, "ContactEnvironment.d_e": 0.5}, 1.0, 1e-3, "unilateral"
    ).environment
    assert (env.k_e, env.d_e, env.depth_scale) == (6.0, 0.5, start["depth_scale"])
    with pytest.raises(ValueError, match="unknown contact model 'sticky'"):
        build_scenario({}, 1.0, 1e-3, "sticky")


OURS = ("ReferenceSignal", "ReferenceModel", "EscMracController", "Plant", "ContactEnvironment")


def test_the_cosim_names_are_the_fmus_parameters_and_components_their_model_identifiers(
    built_ssp, built_fmus, monkeypatch
):
    # docs/sweep.md: cosim sets any parameter of the archive's FMUs (causality parameter, of a
    # settable type: not an output or a local); a component is known by its FMU's model identifier
    ns, base, _ = sweep_spec.ssp_namespace(built_ssp, "cosim", None)
    assert ns.variables == fmu_parameters({c: built_fmus[c] for c in OURS}) and base == {}
    read = fmpy.read_model_description

    def renamed(path, *args, **kwargs):  # a modelName that is not the model identifier
        md = read(path, *args, **kwargs)
        md.modelName = "renamed " + md.modelName
        return md

    monkeypatch.setattr(fmpy, "read_model_description", renamed)
    assert sweep_spec._open_system(built_ssp, None)["components"] == {c: c for c in OURS}


def test_a_monolithic_spec_on_an_ssp_starts_from_its_parameter_set(tmp_path, built_ssp):
    # docs/sweep.md: monolithic on an ssp: its parameter set is applied (here the committed .ssv files)
    expected = {}
    for ssv in (SYSTEM_DIR / "resources").glob("*.siso.ssv"):
        for par in (
            ET.parse(ssv)
            .getroot()
            .iter("{http://ssp-standard.org/SSP1/SystemStructureParameterValues}Parameter")
        ):
            (typed,) = list(par)
            text = typed.get("value")
            value = text == "true" if typed.tag.endswith("Boolean") else float(text)
            expected[f"{ssv.name.split('.')[0]}.{par.get('name')}"] = value
    assert len(expected) == 2 + 64 + 12
    path = tmp_path / "mono.toml"
    path.write_text(
        f'[sweep]\nengine = "monolithic"\nssp = "{built_ssp}"\nparameter_set = "siso"\nstop_time = 1.0\n'
    )
    (run,) = load_spec(path).runs()
    assert run.values == expected
