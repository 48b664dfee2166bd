"""Every FMU runs the code it carries, in any host, in any order, beside any other Python code.

Each scenario runs in a fresh child process (tests/helpers/isolation_driver.py) of a fresh venv with only
numpy and fmpy installed (libcosim and ecos: numpy, libcosimpy and ecospy; the driver never
imports escmrac, and none of these venvs has it), and must give exactly what a fresh process
running one FMU (or SSP) alone gives. fmuCheck, a plain C host, must load and run every
Python FMU with no Python preloaded.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

DRIVER = Path(__file__).resolve().parents[1] / "helpers" / "isolation_driver.py"


@pytest.fixture(scope="module")
def fmu_set(built_fmus, modelica_fmus, tmp_path_factory):
    """(folder, {name: FMU}, engraving.ssp, engraving_modelica.ssp): the session's FMUs, the
    Modelica FMUs and the two systems packed from them (the folder also holds ThrustTubeAdapter,
    which needs a device to step: only the fmuCheck test runs it)."""
    from fmu_files import copy_fmus

    from escmrac.fmus.toolchain.build import build_fmu
    from escmrac.masters.structure.packer import build_modelica_ssp, build_ssp

    folder = tmp_path_factory.mktemp("isolation_fmus")
    copy_fmus([*built_fmus.values(), *modelica_fmus.values()], folder)
    build_fmu("escmrac.fmus.slaves.escmrac_thrusttube_adapter", folder)
    ssp = tmp_path_factory.mktemp("isolation_ssp")
    python_ssp = build_ssp(folder, ssp / "engraving.ssp")
    modelica_ssp = build_modelica_ssp(folder, ssp / "engraving_modelica.ssp")
    fmus = {p.stem: p for p in sorted(folder.glob("*.fmu")) if p.stem != "ThrustTubeAdapter"}
    return folder, fmus, python_ssp, modelica_ssp


def drive(python, *args, env=None, cwd=None) -> dict:
    """Run the driver in a fresh process; its JSON report."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "ESCMRAC_"))}
    proc = subprocess.run(
        [str(python), str(DRIVER), *map(str, args)],
        env={**base, **(env or {})},
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def every_ordered_pair(names: list[str]) -> list[str]:
    """A sequence in which every ordered pair (a, b), a != b, appears as neighbours (an Eulerian
    circuit of the complete digraph, Hierholzer)."""
    left = {a: [b for b in names if b != a] for a in names}
    stack, circuit = [names[0]], []
    while stack:
        if left[stack[-1]]:
            stack.append(left[stack[-1]].pop())
        else:
            circuit.append(stack.pop())
    return circuit[::-1]


@pytest.fixture(scope="module")
def alone(fmu_set, minimal_python):
    """{name: results} of each FMU simulated alone in a fresh process."""
    _, fmus, _, _ = fmu_set
    return {name: drive(minimal_python, "fmus", path)["results"][0] for name, path in fmus.items()}


@pytest.mark.long
@pytest.mark.slow
def test_every_pair_of_fmus_one_after_the_other_in_simulate_fmu(fmu_set, alone, minimal_python):
    _, fmus, _, _ = fmu_set
    order = every_ordered_pair(sorted(fmus))
    assert len(order) == len(fmus) * (len(fmus) - 1) + 1
    report = drive(minimal_python, "fmus", *(fmus[n] for n in order))  # fmpy removes each extraction
    for k, (name, got) in enumerate(zip(order, report["results"])):
        assert got == alone[name], f"{name} after {order[k - 1] if k else 'nothing'}"
    assert report["escmrac"] is None  # no FMU imported a package named escmrac
    assert len(report["bundles"]) >= 2  # the Python FMUs' and each Modelica FMU's own bundle


@pytest.mark.slow
def test_two_builds_of_one_fmu_run_their_own_code_in_one_process(
    fmu_set, alone, minimal_python, tmp_path, monkeypatch
):
    """A second build of ReferenceModel from changed code (its ZOH input term doubled), loaded in
    one process before, after and between the first build's: each runs the code it carries."""
    from escmrac.fmus.toolchain import bundle
    from escmrac.fmus.toolchain.build import build_fmu

    real_sources = bundle._package_sources
    line = "self.state = phi @ self.state + gamma @ self.r"

    def changed_sources():
        out = []
        for src, rel in real_sources():
            if rel == "fmus/models/reference.py":
                text = src.read_text()
                assert text.count(line) == 1
                src = tmp_path / "reference.py"
                src.write_text(text.replace(line, "self.state = phi @ self.state + 2.0 * (gamma @ self.r)"))
            out.append((src, rel))
        return out

    monkeypatch.setattr(bundle, "_package_sources", changed_sources)
    other = build_fmu("escmrac.fmus.slaves.escmrac_reference_model", tmp_path / "other-build")
    monkeypatch.setattr(bundle, "_package_sources", real_sources)
    _, fmus, _, _ = fmu_set
    ours = fmus["ReferenceModel"]
    other_alone = drive(minimal_python, "fmus", other)["results"][0]
    assert other_alone != alone["ReferenceModel"]  # the change shows in the outputs
    report = drive(minimal_python, "fmus", ours, other, ours, other)
    assert report["results"] == [alone["ReferenceModel"], other_alone] * 2
    assert len(report["bundles"]) == 2 and report["escmrac"] is None  # two bundles, side by side


@pytest.mark.slow
def test_fmus_run_their_own_code_after_an_unrelated_escmrac(fmu_set, alone, minimal_python, tmp_path):
    _, fmus, _, _ = fmu_set
    impostor = tmp_path / "impostor" / "escmrac"
    for sub in ("", "controllers", "fmus", "fmus/slaves", "fmus/models"):
        (impostor / sub).mkdir(parents=True, exist_ok=True)
        (impostor / sub / "__init__.py").write_text(
            "raise ImportError('an unrelated package named escmrac')\n"
            if sub
            else "__version__ = 'impostor'\n"
        )
    report = drive(
        minimal_python, "fmus", *fmus.values(), env={"IMPOSTOR": "1", "PYTHONPATH": str(impostor.parent)}
    )
    assert report["escmrac"] == str(impostor / "__init__.py")
    assert dict(zip(fmus, report["results"])) == alone


@pytest.mark.slow
def test_simulate_ssp_of_two_systems_one_after_the_other(fmu_set, minimal_python):
    _, _, python_ssp, modelica_ssp = fmu_set
    first = drive(minimal_python, "ssp", python_ssp)["results"][0]
    second = drive(minimal_python, "ssp", modelica_ssp)["results"][0]
    both = drive(minimal_python, "ssp", python_ssp, modelica_ssp)["results"]
    assert both == [first, second]
    assert any(abs(v) > 0 for row in first for v in row[1:])  # the loop moved


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_two_executions_one_after_the_other(fmu_set, engine, engine_python):
    _, _, python_ssp, modelica_ssp = fmu_set
    first = drive(engine_python, engine, python_ssp)
    second = drive(engine_python, engine, modelica_ssp)["results"][0]
    both = drive(engine_python, engine, python_ssp, modelica_ssp)
    assert both["results"] == [first["results"][0], second]
    again = drive(engine_python, engine, python_ssp, python_ssp)["results"]  # the same FMUs twice
    assert again == [first["results"][0]] * 2
    assert both["escmrac"] is None and first["escmrac"] is None  # the installed project stayed out


@pytest.mark.slow
def test_fmu_state_serialized_in_one_process_restores_in_another(fmu_set, minimal_python, tmp_path):
    _, fmus, _, _ = fmu_set
    for name in ("EscMracController", "Plant", "ReferenceModel"):
        file = tmp_path / f"{name}.state"
        continued = drive(minimal_python, "state-save", fmus[name], file)["results"][0]
        restored = drive(minimal_python, "state-load", fmus[name], file)["results"][0]
        assert restored == continued, name


# -- a plain C host ----------------------------------------------------------------------------
def _shared_tools() -> Path:
    return Path(
        os.environ.get("ESCMRAC_SHARED_TOOLS", Path(__file__).resolve().parents[3] / "shared" / "tools")
    )


FMUCHECK = _shared_tools() / "fmucheck" / "fmuCheck.linux64"
needs_fmucheck = pytest.mark.skipif(not FMUCHECK.is_file(), reason=f"{FMUCHECK} absent (../shared not here)")


def fmucheck(fmu: Path, work: Path, **env) -> tuple[subprocess.CompletedProcess, Path]:
    """fmuCheck as a plain process: no LD_PRELOAD, no Python variables; only PATH and ``env``."""
    out = work / f"{fmu.stem}.csv"
    proc = subprocess.run(
        [str(FMUCHECK), "-k", "cs", "-l", "3", "-h", "1e-3", "-s", "0.05", "-o", str(out), str(fmu)],
        env={"PATH": "/usr/bin:/bin", **env},
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
    )
    return proc, out


@needs_fmucheck
@pytest.mark.slow
def test_fmucheck_runs_every_python_fmu_with_no_python_preloaded(fmu_set, tmp_path):
    import fmpy

    _, fmus, _, _ = fmu_set
    for name, fmu in fmus.items():
        proc, out = fmucheck(fmu, tmp_path)
        text = proc.stdout + proc.stderr
        assert proc.returncode == 0 and "\t0 Error(s)" in text and "Fatal" not in text, (name, text[-3000:])
        with open(out, newline="") as f:
            rows = list(csv.reader(f))
        ours = fmpy.simulate_fmu(fmu, stop_time=0.05, step_size=1e-3, output_interval=1e-3)
        last = dict(zip(rows[0], rows[-1]))
        assert float(last["time"]) == pytest.approx(0.05)
        for column in rows[0][1:]:  # what the C host computed is what fmpy computes
            assert float(last[column]) == pytest.approx(float(ours[column][-1]), rel=1e-12, abs=1e-300), (
                name,
                column,
            )


@needs_fmucheck
@pytest.mark.slow
def test_fmucheck_runs_the_hil_adapter_up_to_its_missing_device(fmu_set, tmp_path):
    """ThrustTubeAdapter loads and runs its Python in the C host: it looks for its device (none
    here) and says so; the checker counts no error of its own."""
    from escmrac.fmus.hil import protocol as proto

    folder = fmu_set[0]
    key = proto.make_key(tmp_path / "hil.key")  # protocol version 2 needs one to get as far as the device
    proc, _ = fmucheck(folder / "ThrustTubeAdapter.fmu", tmp_path, **{proto.KEY_ENV: str(key)})
    text = proc.stdout + proc.stderr
    assert "\t0 Error(s)" in text and "no device answering at 127.0.0.1" in text, text[-3000:]


@needs_fmucheck
def test_with_the_lookup_pointed_at_nothing_instantiate_fails_and_says_why(fmu_set, tmp_path):
    _, fmus, _, _ = fmu_set
    proc, _ = fmucheck(fmus["Plant"], tmp_path, ESCMRAC_LIBPYTHON=str(tmp_path / "nothing" / "libpython3.so"))
    text = proc.stdout + proc.stderr
    assert "Could not instantiate" in text
    lines = [line for line in text.splitlines() if "no Python library found" in line]
    assert len(lines) == 1, text[-3000:]
    assert str(tmp_path / "nothing") in lines[0] and "set ESCMRAC_LIBPYTHON" in lines[0]


def _system_python() -> tuple[Path, Path] | None:
    """(libpython, interpreter) of the distribution's Python of this minor version, or None."""
    version = f"3.{sys.version_info.minor}"
    exe = Path(f"/usr/bin/python{version}")
    for folder in ("/usr/lib/x86_64-linux-gnu", "/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib"):
        lib = Path(folder) / f"libpython{version}.so.1.0"
        if lib.is_file() and exe.is_file():
            return lib, exe
    return None


@pytest.mark.slow  # its fresh venv (minimal_python) takes ~20 s to make
@needs_fmucheck
@pytest.mark.skipif(_system_python() is None, reason="no distribution libpython of this Python version")
def test_escmrac_python_picks_the_interpreter_whose_numpy_is_used(fmu_set, minimal_python, tmp_path):
    """ESCMRAC_LIBPYTHON points at the distribution's libpython; its sys.path (and so numpy) is
    that of the interpreter ESCMRAC_PYTHON names: here a venv of it that sees numpy."""
    lib, exe = _system_python()
    if subprocess.run([str(exe), "-c", "import numpy"], capture_output=True).returncode == 0:
        pytest.skip(f"{exe} has numpy: the case without it cannot be shown")
    plant = fmu_set[1]["Plant"]
    proc, _ = fmucheck(plant, tmp_path, ESCMRAC_LIBPYTHON=str(lib))
    lines = [line for line in (proc.stdout + proc.stderr).splitlines() if "cannot import numpy" in line]
    assert len(lines) == 1 and "ESCMRAC_PYTHON" in lines[0], proc.stdout[-3000:]
    venv = tmp_path / "system-venv"
    subprocess.run([str(exe), "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    site = next(venv.glob("lib/python3.*/site-packages"))
    # numpy of the minimal venv (the same 3.X ABI), seen through a .pth file as an install would be
    (site / "numpy-from-minimal-venv.pth").write_text(
        str(next(minimal_python.parent.parent.glob("lib/python3.*/site-packages"))) + "\n"
    )
    proc, _ = fmucheck(
        plant, tmp_path, ESCMRAC_LIBPYTHON=str(lib), ESCMRAC_PYTHON=str(venv / "bin" / "python")
    )
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "\t0 Error(s)" in text and "Fatal" not in text, text[-3000:]
