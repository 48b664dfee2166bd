"""Hostile and careless input (issue 13): the FMUs inside an archive are held to the archive
limits, odd member names and corrupt streams give one line instead of a traceback, absurd times
and sizes are refused before anything runs, names with dots work, an archive cannot make an FMU
read a host file. Each case runs `escmrac run` on a real archive in a child process."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from cli_runs import escmrac, one_error_line, repack

from escmrac.masters.structure.reader import SSD_FILE


def fmu_with(src: Path, dest: Path, members: dict[str, bytes]) -> Path:
    shutil.copy(src, dest)
    with zipfile.ZipFile(dest, "a") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return dest


# -- archives -------------------------------------------------------------------------------------


@pytest.mark.slow
def test_zip_bomb_inside_an_fmu_of_the_archive_is_refused(built_ssp, built_fmus, tmp_path):
    bomb = tmp_path / "Plant.fmu"
    shutil.copy(built_fmus["Plant"], bomb)
    info = zipfile.ZipInfo("resources/zeros.bin")
    info.compress_type = zipfile.ZIP_DEFLATED
    with zipfile.ZipFile(bomb, "a", compresslevel=9) as zf, zf.open(info, "w", force_zip64=True) as f:
        zeros = bytes(2**20)
        for _ in range(300):  # 300 MiB of zeros: above the 256 MiB entry limit, deflated to < 1 MiB
            f.write(zeros)
    assert bomb.stat().st_size < 2 * 2**20
    ssp = repack(built_ssp, tmp_path / "bomb.ssp", replace={"resources/Plant.fmu": bomb})
    cache = tmp_path / "tmp"
    cache.mkdir()
    p = subprocess.run(
        [sys.executable, "-m", "escmrac.cli", "run", ssp, "-o", tmp_path / "o", "-q"],
        capture_output=True,
        text=True,
        env={**os.environ, "TMPDIR": str(cache)},
    )
    one_error_line(p, "component Plant", "'resources/zeros.bin': decompresses to more than 268435456 bytes")
    assert list(cache.iterdir()) == []  # nothing left behind (and nothing big was ever written)


@pytest.mark.slow
def test_member_name_with_a_colon_runs_as_validate_accepts_it(built_ssp, built_fmus, tmp_path):
    odd = fmu_with(
        built_fmus["ContactEnvironment"],
        tmp_path / "ContactEnvironment.fmu",
        {"resources/a:b.txt": b"harmless"},
    )
    ssp = repack(built_ssp, tmp_path / "colon.ssp", replace={"resources/ContactEnvironment.fmu": odd})
    assert escmrac("validate", ssp).returncode == 0
    p = escmrac("run", ssp, "--stop-time", "0.01", "-o", tmp_path / "o", "-q")
    assert p.returncode == 0 and p.stderr == "", p.stderr[-2000:]


def test_corrupt_deflate_stream_is_one_line(built_ssp, tmp_path):
    ssp = repack(built_ssp, tmp_path / "corrupt.ssp", compress={SSD_FILE: zipfile.ZIP_DEFLATED})
    data = bytearray(ssp.read_bytes())
    with zipfile.ZipFile(ssp) as zf:
        info = zf.getinfo(SSD_FILE)
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for i in range(start + 20, start + 60):  # garble the middle of the compressed stream
        data[i] ^= 0x5A
    ssp.write_bytes(bytes(data))
    one_error_line(
        escmrac("run", ssp, "-o", tmp_path / "o", "-q"), f"entry '{SSD_FILE}': cannot be extracted"
    )


# -- times and sizes --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "option, value, needle",
    [
        ("--stop-time", "inf", "stop time must be finite, got inf"),
        ("--stop-time", "nan", "stop time must be finite, got nan"),
        ("--stop-time", "1e9", "1e+12 steps, above the limit of 1e+09 steps per run"),
        ("--step-size", "1e-300", "2e+301 steps, above the limit of 1e+09 steps per run"),
        ("--output-interval", "nan", "output interval must be positive and finite"),
    ],
)
def test_absurd_times_are_refused_before_running(built_ssp, tmp_path, option, value, needle):
    out = tmp_path / "o"
    one_error_line(escmrac("run", built_ssp, option, value, "-o", out, "-q"), needle)
    assert not out.exists()


def test_a_recording_larger_than_memory_is_refused_before_running(built_ssp, tmp_path):
    out = tmp_path / "o"  # 10^9 samples of 30 variables: 240 GB
    p = escmrac("run", built_ssp, "--stop-time", "1e6", "-o", out, "-q")
    one_error_line(p, "more than half of this machine's memory", "--output-interval")
    assert not out.exists()


def edit_ssd(text: str, pattern: str, repl: str, count: int = 0) -> str:
    new, n = re.subn(pattern, repl, text, count=count)
    assert n, pattern
    return new


def test_a_200000_character_component_name_is_a_short_problem(built_ssp, tmp_path):
    long = "E" * 200_000
    ssp = repack(
        built_ssp, tmp_path / "long.ssp", edit=lambda t: t.replace('"ContactEnvironment"', f'"{long}"')
    )
    err = one_error_line(
        escmrac("run", ssp, "-o", tmp_path / "o", "-q"), "name is longer than 1000 characters"
    )
    assert len(err) < 5000  # the name is cut in every message


def test_nul_byte_in_a_source_is_a_problem(built_ssp, tmp_path):
    ssp = repack(
        built_ssp,
        tmp_path / "nul.ssp",
        edit=lambda t: t.replace('source="resources/Plant.fmu"', 'source="resources/Plant.fmu%00.txt"'),
    )
    one_error_line(
        escmrac("run", ssp, "-o", tmp_path / "o", "-q"),
        "source 'resources/Plant.fmu%00.txt' contains a NUL byte",
    )


def test_component_name_with_a_dot_runs_and_is_addressable(built_ssp, tmp_path):
    ssp = repack(
        built_ssp,
        tmp_path / "dot.ssp",
        edit=lambda t: t.replace('name="ContactEnvironment"', 'name="Env.A"').replace(
            'Element="ContactEnvironment"', 'Element="Env.A"'
        ),
    )
    out = tmp_path / "o"
    p = escmrac(
        "run",
        ssp,
        "--stop-time",
        "0.01",
        "-s",
        "Env.A.k_e=3",
        "--record",
        "Env.A.fe1",
        "Plant.x1",
        "--csv",
        "-o",
        out,
        "-q",
    )
    assert p.returncode == 0, p.stderr
    assert (out / "results.csv").read_text().splitlines()[0] == "time,Env.A.fe1,Plant.x1"
    meta = (out / "results.json").read_text()
    assert '"Env.A.k_e": "3"' in meta  # the -s value reached the dotted component


def _plant_step_multiple(value: str):
    """An edit giving Plant an escmrac:StepMultiple annotation (last in the component, schema order)."""
    mark = '<ssd:Component name="Plant" source="resources/Plant.fmu" implementation="CoSimulation">'
    ann = (
        '<ssd:Annotations><ssc:Annotation type="org.escmrac.cosim">'
        f'<escmrac:StepMultiple xmlns:escmrac="urn:escmrac:ssp-annotations:1" value="{value}"/>'
        "</ssc:Annotation></ssd:Annotations>"
    )

    def edit(text):
        head, tail = text.split(mark)
        body, rest = tail.split("</ssd:Component>", 1)
        return head + mark + body + ann + "</ssd:Component>" + rest

    return edit


def test_huge_step_multiple_is_a_problem(built_ssp, tmp_path):
    ssp = repack(built_ssp, tmp_path / "multiple.ssp", edit=_plant_step_multiple("99999999999999999999"))
    one_error_line(
        escmrac("run", ssp, "-o", tmp_path / "o", "-q"), "StepMultiple value '99999999999999999999'"
    )


def test_step_multiple_longer_than_the_run_is_refused(built_ssp, tmp_path):
    ssp = repack(built_ssp, tmp_path / "slow.ssp", edit=_plant_step_multiple("1000"))
    one_error_line(
        escmrac("run", ssp, "--stop-time", "0.5", "-o", tmp_path / "o", "-q"),
        "component Plant: step multiple 1000",
        "it would never step",
    )


def test_system_without_components_is_a_problem(built_ssp, tmp_path):
    def edit(text):
        text = edit_ssd(text, r"(?s)<ssd:Elements>.*</ssd:Elements>", "")
        return edit_ssd(text, r"(?s)<ssd:Connections>.*</ssd:Connections>", "")

    ssp = repack(built_ssp, tmp_path / "empty.ssp", edit=edit)
    one_error_line(escmrac("run", ssp, "-o", tmp_path / "o", "-q"), "has no components: nothing to simulate")


# -- data files of an archive --------------------------------------------------------------------


def _bind_csv(value: str):
    binding = (
        "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        'version="1.0" name="data"><ssv:Parameters><ssv:Parameter name="csv_file">'
        f'<ssv:String value="{value}"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
        "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    mark = (
        '<ssd:Component name="ReferenceSignal" source="resources/ReferenceSignal.fmu" '
        'implementation="CoSimulation">'
    )

    def edit(text):
        head, tail = text.split(mark)
        body, rest = tail.split("</ssd:Connectors>", 1)
        return head + mark + body + "</ssd:Connectors>" + binding + rest

    return edit


def test_archive_cannot_make_an_fmu_read_a_host_file(built_ssp, tmp_path):
    secret = tmp_path / "secret.csv"
    secret.write_text("time,r1,r2\nTOP-SECRET-LINE,0,0\n")
    for value in (str(secret), "secret.csv", "../../secret.csv"):
        ssp = repack(built_ssp, tmp_path / "steal.ssp", edit=_bind_csv(value))
        p = escmrac("run", ssp, "--stop-time", "0.01", "-o", tmp_path / "o", "-q", cwd=tmp_path)
        one_error_line(p, "parameter csv_file", "names a file outside the archive")
        assert "TOP-SECRET" not in p.stderr + p.stdout


def test_data_file_inside_the_archive_or_from_the_command_line_is_used(built_ssp, tmp_path):
    from escmrac.masters.results.files import read_results

    csv = b"time,r1,r2\n0,0.001,0.002\n1,0.001,0.002\n"
    ssp = repack(
        built_ssp,
        tmp_path / "data.ssp",
        edit=_bind_csv("resources/demo.csv"),
        replace={"resources/demo.csv": csv},
    )
    out = tmp_path / "o"
    p = escmrac(
        "run", ssp, "--stop-time", "0.01", "--record", "ReferenceSignal.r1", "-o", out, "-q", cwd=tmp_path
    )
    assert p.returncode == 0, p.stderr
    assert read_results(out / "results.npz")[1]["ReferenceSignal.r1"][0] == 0.001
    host = tmp_path / "mine.csv"
    host.write_bytes(csv.replace(b"0.001", b"0.003"))
    p = escmrac(
        "run",
        ssp,
        "--stop-time",
        "0.01",
        "--record",
        "ReferenceSignal.r1",
        "-s",
        f"ReferenceSignal.csv_file={host}",
        "-o",
        out,
        "-q",
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    assert read_results(out / "results.npz")[1]["ReferenceSignal.r1"][0] == 0.003
