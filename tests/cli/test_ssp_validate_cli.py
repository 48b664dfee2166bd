"""``escmrac validate FILE``: every problem on its own line, exit 1 if any, 0 if clean, never a traceback."""

from __future__ import annotations

import pytest

import shutil
import zipfile

from escmrac.cli import main


def run(capsys, *args):
    status = main(["validate", *map(str, args)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return status, out.splitlines(), err


@pytest.mark.slow
def test_clean_archive_and_fmu(capsys, built_ssp, built_fmus):
    status, out, err = run(capsys, built_ssp, built_fmus["EscMracController"])
    assert status == 0 and err == ""
    assert out == [
        f"{built_ssp}: 5 components, 20 connections, parameter sets: "
        "paper-experiment, paper-fig3, paper-simulation, siso: OK",
        f"{built_fmus['EscMracController']}: FMU: OK",
    ]


def test_every_problem_is_printed(capsys, make_system):
    def edit(text):
        text = text.replace('endConnector="fe2"', 'endConnector="fe9"')
        return text.replace('source="resources/ReferenceModel.fmu"', 'source="resources/Gone.fmu"')

    ssd = make_system(edit)
    status, out, err = run(capsys, ssd)
    assert status == 1
    assert len(out) == 2 and all(line.startswith(f"{ssd}: ") for line in out)
    assert any("ssd:Component 'ReferenceModel': FMU 'resources/Gone.fmu' not found" in line for line in out)
    assert any("declares no connector 'fe9'" in line for line in out)
    assert err.strip() == "escmrac validate: 2 problems found"


def test_unknown_parameter_set(capsys, built_ssp):
    status, out, _ = run(capsys, built_ssp, "--parameter-set", "paper")
    assert status == 1
    assert out == [
        f"{built_ssp}/SystemStructure.ssd: parameter set 'paper': not found "
        "(available: paper-experiment, paper-fig3, paper-simulation, siso)"
    ]


def test_broken_ssd_is_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.ssd"
    bad.write_text("<ssd:SystemStructureDescription")
    status, out, _ = run(capsys, bad)
    assert status == 1 and len(out) == 1 and out[0].startswith(f"{bad}: line 1: malformed XML")


def test_fmu_problems_from_fmpy(capsys, built_fmus, tmp_path):
    # Drop the ModelStructure from a copy: fmpy's validate_fmu must report it.
    src = built_fmus["Plant"]
    fmu = tmp_path / "Plant.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(fmu, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                start, end = (
                    text.index("<ModelStructure>"),
                    text.index("</ModelStructure>") + len("</ModelStructure>"),
                )
                data = (text[:start] + text[end:]).encode()
            zout.writestr(info, data)
    status, out, _ = run(capsys, fmu)
    assert status == 1 and out and all(line.startswith(f"{fmu}: ") for line in out)
    assert any("ModelStructure" in line for line in out)


def test_not_a_system(capsys, tmp_path, built_fmus):
    other = tmp_path / "x.txt"
    shutil.copy(built_fmus["Plant"], other)
    status, out, _ = run(capsys, other)
    assert status == 1 and out == [f"{other}: not an .ssp, .ssd or .fmu file"]
    status, out, _ = run(capsys, tmp_path / "missing.fmu")
    assert status == 1 and out == [f"{tmp_path / 'missing.fmu'}: no such file"]


def test_a_shipped_source_ssd_says_once_where_its_fmus_come_from(capsys, make_system):
    from escmrac.masters.structure.shipped import SYSTEM_DIR

    status, out, err = run(capsys, SYSTEM_DIR / "engraving.ssd")  # the source: no FMUs beside it
    missing = [ln for ln in out + err.splitlines() if "not found" in ln]
    assert status == 1 and len(missing) == 5, missing
    assert (
        sum("`escmrac build` packs each with its FMUs into build/ssp/<name>.ssp" in ln for ln in missing) == 1
    )
    # a user's own .ssd with a missing FMU gets the plain message
    ssd = make_system(
        lambda text: text.replace('source="resources/Plant.fmu"', 'source="resources/Gone.fmu"')
    )
    status, out, err = run(capsys, ssd)
    assert status == 1 and not any("escmrac build" in ln for ln in out + err.splitlines())
