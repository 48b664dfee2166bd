"""After a fault that makes further steps useless, every ThrustTubeAdapter (Python, native FMI 2.0
and FMI 3.0) tells its host to stop as its standard defines: FMI 2.0 (4.2.3) fmi2Discard with
fmi2GetBooleanStatus(fmi2Terminated) true and fmi2GetRealStatus(fmi2LastSuccessfulTime) at the
last step that succeeded; FMI 3.0 doStep's terminateSimulation true. With no device (and no key)
fmusim and fmpy.simulate_fmu end within 5 s and the log says why once, not once per retry."""

from __future__ import annotations

import ctypes
import os
import subprocess
import time

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from escmrac.fmus.hil import protocol as proto
from native_helpers import run_fmusim

ADAPTER = "escmrac.fmus.slaves.escmrac_thrusttube_adapter"
VARIANTS = ["native-fmi2", "native-fmi3", "python"]  # the first, the quick tier's, starts no interpreter
NOWHERE = {"port": "9", "connect_timeout": "0.2", "receive_timeout": "0.01"}  # nothing listens on port 9


@pytest.fixture(scope="module")
def python_adapter(tmp_path_factory):
    from escmrac.fmus.toolchain.build import build_fmu

    return build_fmu(ADAPTER, tmp_path_factory.mktemp("adapter"))


@pytest.fixture
def adapter(request, python_adapter, native_fmus, monkeypatch):
    monkeypatch.delenv(proto.KEY_ENV, raising=False)  # no key either: the fault at initialization
    variant = request.param
    if variant == "python":
        return python_adapter
    return native_fmus[("ThrustTubeAdapter", int(variant[-1]))]


@pytest.mark.one_case_quick
@pytest.mark.parametrize("adapter", VARIANTS, indirect=True)
def test_fmusim_ends_within_5_s_with_a_short_log(adapter, tmp_path):
    options = [x for name, value in NOWHERE.items() for x in ("--start-value", name, value)]
    started = time.monotonic()
    result = run_fmusim(adapter, options, tmp_path / "out.csv", timeout=30)
    elapsed = time.monotonic() - started
    lines = (result.stdout + result.stderr).splitlines()
    assert elapsed < 5.0, f"fmusim ran {elapsed:.1f} s: {lines[-5:]}"
    assert len(lines) <= 100, f"{len(lines)} log lines: {lines[:5]} ... {lines[-5:]}"
    assert sum("step refused" in ln for ln in lines) <= 1, lines[:10]


@pytest.mark.one_case_quick
@pytest.mark.parametrize("adapter", VARIANTS, indirect=True)
def test_fmpy_simulate_fmu_ends_within_5_s_with_a_short_log(adapter, tmp_path):
    script = (
        "import sys, fmpy\n"
        "lines = []\n"
        "def logger(*args):\n"
        "    lines.append(args)\n"
        "try:\n"
        f"    fmpy.simulate_fmu({str(adapter)!r}, stop_time=2.0, output_interval=1e-3,\n"
        f"        start_values={{'port': 9, 'connect_timeout': 0.2, 'receive_timeout': 0.01}},\n"
        "        logger=logger, debug_logging=False)\n"
        "except Exception as exc:\n"
        "    print('ended:', type(exc).__name__, exc)\n"
        "print('log lines:', len(lines))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != proto.KEY_ENV}
    started = time.monotonic()
    result = subprocess.run(
        ["python", "-c", script], capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path
    )
    elapsed = time.monotonic() - started
    text = result.stdout + result.stderr
    assert elapsed < 5.0, f"fmpy ran {elapsed:.1f} s: {text[-1500:]}"
    count = int(text.split("log lines:")[1].split()[0])
    assert count + len(text.splitlines()) <= 100, text[-3000:]


def _status(function, *args) -> int:
    """The status an fmpy-wrapped FMI function returned (fmpy raises above Warning)."""
    try:
        return function(*args)
    except FMICallException as exc:
        return exc.status


def _instantiate(path, version, tmp_path):
    md = read_model_description(str(path))
    folder = tmp_path / "unzipped"
    import zipfile

    zipfile.ZipFile(path).extractall(folder)
    cls = FMU2Slave if version == 2 else FMU3Slave
    token = {"guid": md.guid}  # fmpy: the FMI 3.0 instantiationToken too
    fmu = cls(
        **token,
        unzipDirectory=str(folder),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="adapter",
    )
    messages = []
    if version == 2:
        fmu.instantiate(loggingOn=False, callbacks=None)
    else:
        fmu.instantiate(loggingOn=False, logMessage=lambda *a: messages.append(a))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, refs


@pytest.mark.parametrize("version", [2, 3])
def test_native_adapter_reports_the_end_as_its_standard_defines(version, native_fmus, tmp_path, monkeypatch):
    monkeypatch.delenv(proto.KEY_ENV, raising=False)
    fmu, refs = _instantiate(native_fmus[("ThrustTubeAdapter", version)], version, tmp_path)
    try:
        if version == 2:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            assert _status(fmu.fmi2DoStep, fmu.component, 0.0, 1e-3, 1) == 2  # fmi2Discard
            terminated = ctypes.c_int(0)
            assert fmu.fmi2GetBooleanStatus(fmu.component, 3, ctypes.byref(terminated)) == 0  # fmi2Terminated
            last = ctypes.c_double(-1.0)
            assert fmu.fmi2GetRealStatus(fmu.component, 2, ctypes.byref(last)) == 0  # fmi2LastSuccessfulTime
            assert terminated.value == 1 and last.value == 0.0
        else:
            fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
            flags = [ctypes.c_bool(False) for _ in range(3)]
            last = ctypes.c_double(-1.0)
            status = _status(
                fmu.fmi3DoStep,
                fmu.component,
                0.0,
                1e-3,
                True,
                *(ctypes.byref(f) for f in flags),
                ctypes.byref(last),
            )
            assert status == 2  # fmi3Discard
            assert flags[1].value is True and last.value == 0.0  # terminateSimulation, lastSuccessfulTime
    finally:
        fmu.freeInstance()
