"""`escmrac swap`: refuses FMUs that do not fit the component, accepts the Modelica ones.

The bad FMUs are real FMUs, compiled here from edited copies of fmus/modelica/*.mo: one that
lacks a connected port, one with a port of the wrong causality, one with a unit of another
dimension, one missing a parameter the parameter sets bind.
"""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest

pytest.importorskip("pymoca")

from escmrac import cli  # noqa: E402
from escmrac.fmus import modelica_build as mb  # noqa: E402
from escmrac.masters.swap import SwapError, swap  # noqa: E402


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from escmrac.fmus.build import build_fmus

    out = tmp_path_factory.mktemp("swap_fmus")
    build_fmus(out)
    return {**mb.build_modelica_fmus(out), "dir": out}


@pytest.fixture(scope="module")
def engraving(fmus, tmp_path_factory):
    from escmrac.masters.ssp_write import build_ssp

    return build_ssp(fmus["dir"], tmp_path_factory.mktemp("swap_ssp") / "engraving.ssp")


def _variant(tmp_path, mo_name, model, edit, identifier):
    folder = tmp_path / identifier
    folder.mkdir()
    text = edit((mb.MODELICA_DIR / mo_name).read_text())
    (folder / mo_name).write_text(text)
    return mb.build_modelica_fmu(folder / mo_name, model, tmp_path, identifier)


def _members(path):
    with zipfile.ZipFile(path) as zf:
        return sorted(zf.namelist())


def test_accepts_the_modelica_components_and_the_result_runs(fmus, engraving, tmp_path):
    from escmrac.masters.execution import run_ssp

    step1 = tmp_path / "step1.ssp"
    report = swap(engraving, "Plant", fmus["PlantModelica"], step1)
    assert report.problems == [] and len(report.ports) == 8 and len(report.parameters) == 12
    out = tmp_path / "swapped.ssp"
    swap(step1, "ContactEnvironment", fmus["ContactEnvironmentModelica"], out)
    names = _members(out)
    assert "resources/PlantModelica.fmu" in names and "resources/ContactEnvironmentModelica.fmu" in names
    assert "resources/Plant.fmu" not in names and "resources/ContactEnvironment.fmu" not in names
    with zipfile.ZipFile(out) as zf:
        ssd = zf.read("SystemStructure.ssd").decode()
    assert 'source="resources/PlantModelica.fmu"' in ssd and "<ssd:Component" in ssd  # prefixes kept
    rec = ["Plant.x1", "Plant.x2"]
    a = run_ssp(engraving, "paper-simulation", record=rec, stop_time=2.0)
    b = run_ssp(out, "paper-simulation", record=rec, stop_time=2.0)
    assert max(float(np.max(np.abs(a[k] - b[k]))) for k in rec) <= 1e-12


def test_cli_accepts_and_writes_in_place_atomically(fmus, engraving, tmp_path, capsys):
    target = tmp_path / "inplace.ssp"
    target.write_bytes(engraving.read_bytes())
    assert cli.main(["swap", str(target), "--component", "ContactEnvironment",
                     "--fmu", str(fmus["ContactEnvironmentModelica"])]) == 0
    out = capsys.readouterr().out
    assert "ContactEnvironment: resources/ContactEnvironment.fmu -> resources/ContactEnvironmentModelica.fmu" in out
    assert "resources/ContactEnvironmentModelica.fmu" in _members(target)
    assert [p.name for p in tmp_path.iterdir()] == ["inplace.ssp"]  # no temporary file left


@pytest.mark.parametrize("case", ["missing port", "wrong causality", "unconvertible unit", "missing parameter"])
def test_refuses_an_fmu_that_does_not_fit(fmus, engraving, tmp_path, capsys, case):
    if case == "missing port":  # v2 renamed: the Plant's connected output v2 is gone
        fmu = _variant(tmp_path, "Plant.mo", "Plant", lambda t: re.sub(r"\bv2\b", "vel2", t), "NoV2")
        component, expected = "Plant", "missing port 'v2' (connected; expected output Real [m/s])"
    elif case == "wrong causality":  # the environment's input v2 made a parameter
        fmu = _variant(tmp_path, "ContactEnvironment.mo", "ContactEnvironment",
                       lambda t: t.replace('input Real v2(unit = "m/s", start = 0)',
                                           'parameter Real v2(unit = "m/s") = 0'), "ParamV2")
        component, expected = "ContactEnvironment", "port 'v2' has causality 'parameter', expected 'input'"
    elif case == "unconvertible unit":  # x1 declared in m/s
        fmu = _variant(tmp_path, "Plant.mo", "Plant",
                       lambda t: t.replace('output Real x1(unit = "m")', 'output Real x1(unit = "m/s")'), "X1Speed")
        component, expected = "Plant", "port 'x1' has unit 'm/s' (m.s-1), which cannot be converted to 'm' (m)"
    else:  # K_D renamed D: the parameter sets bind K_D[i,j]
        fmu = _variant(tmp_path, "Plant.mo", "Plant", lambda t: re.sub(r"\bK_D\b", "D", t), "NoKD")
        component = "Plant"
        expected = "missing parameter 'K_D[1,1]' (bound by parameter set(s) paper-experiment, paper-simulation, siso)"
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
    assert cli.main(["swap", str(engraving), "--component", "Robot", "--fmu", str(fmus["PlantModelica"])]) == 1
    err = capsys.readouterr().err
    assert "no component 'Robot'" in err and "Plant" in err
    bogus = tmp_path / "bogus.fmu"
    bogus.write_text("not a zip")
    assert cli.main(["swap", str(engraving), "--component", "Plant", "--fmu", str(bogus)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bogus.fmu" in err[0] and "not an FMU" in err[0]
