"""The native FMUs in plain C hosts (FMU Compliance Checker, Reference-FMUs fmusim: no Python in the
process), fmpy's validation, and the four platform binaries' export tables."""

from __future__ import annotations

import re
import subprocess
import zipfile

import pytest
from fmpy.validation import validate_fmu

from escmrac.fmus.toolchain.native_codegen import MODELS
from native_helpers import device_for, exported_functions, fmi_functions, run_fmusim, shared_tool

FMUS = [(name, version) for name in MODELS for version in (2, 3)]


def _with_device(name, *rest):
    """A case whose FMU is the ThrustTubeAdapter talks to an emulator over UDP with a 20 ms link:
    one at a time under pytest-xdist (tests/helpers/serial_lock.py)."""
    marks = [pytest.mark.serial] if name == "ThrustTubeAdapter" else []
    return pytest.param(name, *rest, marks=marks, id="-".join(map(str, (name, *rest))))


FMUS_LINKED = [_with_device(name, version) for name, version in FMUS]
ARCHITECTURES = {
    2: {"linux64": "x86_64", "win64": "x86_64", "darwin64": "x86_64"},
    3: {
        "x86_64-linux": "x86_64",
        "x86_64-windows": "x86_64",
        "x86_64-darwin": "x86_64",
        "aarch64-darwin": "aarch64",
    },
}
#: The one warning fmuCheck gives (twice: setup and run) for canHandleVariableCommunicationStepSize="false",
#: documented in docs/fmus.md: the sampled/ZOH models run at one fixed step.
FIXED_STEP_WARNING = "FMU does not support variable communication stepsize"


@pytest.mark.parametrize("name", [_with_device(name) for name in MODELS])
def test_fmu_compliance_checker_reports_no_error(name, native_fmus, tmp_path):
    checker = shared_tool("fmucheck", "fmuCheck.linux64")
    log = tmp_path / "check.log"
    with device_for(name, default_port=True):
        result = subprocess.run(
            [
                str(checker),
                "-k",
                "cs",
                "-h",
                "1e-3",
                "-s",
                "2",
                "-l",
                "3",
                "-o",
                str(tmp_path / "out.csv"),
                "-e",
                str(log),
                str(native_fmus[(name, 2)]),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    text = log.read_text()
    assert result.returncode == 0, text
    assert re.search(r"\b0 Error\(s\)", text), text
    warnings = [line for line in text.splitlines() if "[WARNING]" in line]
    assert all(FIXED_STEP_WARNING in w for w in warnings), warnings
    rows = (tmp_path / "out.csv").read_text().strip().splitlines()
    assert 2.0 - 1e-9 <= float(rows[-1].split(",")[0]) <= 2.0 + 1.5e-3  # ran to the stop time


@pytest.mark.parametrize("name,version", FMUS_LINKED)
def test_fmusim_runs_every_fmu(name, version, native_fmus, tmp_path):
    out = tmp_path / "out.csv"
    with device_for(name) as options:
        result = run_fmusim(native_fmus[(name, version)], options, out)
    assert result.returncode == 0, result.stdout + result.stderr
    lines = out.read_text().strip().splitlines()
    assert len(lines) == 2002  # header + t = 0, 1 ms, ..., 2 s


@pytest.mark.parametrize("name,version", FMUS)
def test_fmpy_validation_finds_no_problem(name, version, native_fmus):
    assert validate_fmu(str(native_fmus[(name, version)])) == []


@pytest.mark.parametrize("name,version", FMUS)
def test_every_platform_binary_exports_the_fmi_functions(name, version, native_fmus):
    expected = fmi_functions(version)
    with zipfile.ZipFile(native_fmus[(name, version)]) as zf:
        binaries = {n.split("/")[1]: zf.read(n) for n in zf.namelist() if n.startswith("binaries/")}
        assert "modelDescription.xml" in zf.namelist()
        sources = {n for n in zf.namelist() if n.startswith("sources/")}
    assert set(binaries) == set(ARCHITECTURES[version])
    for platform, data in binaries.items():
        arch, names = exported_functions(data)
        assert arch == ARCHITECTURES[version][platform], platform
        assert expected <= names, f"{platform}: missing {sorted(expected - names)}"
        # hidden visibility: nothing of ours but the FMI functions (the linkers add Mach-O's two)
        assert names - expected <= {"__dso_handle", "_mh_dylib_header"}, (
            f"{platform}: {sorted(names - expected)}"
        )
    assert {"sources/model.c", "sources/config.h", f"sources/fmi{version}Functions.c"} <= sources
    if version == 3:
        assert "sources/buildDescription.xml" in sources
