"""Native FMUs against their Python twins (the readable reference): the same outputs, through fmpy,
on identical inputs and parameters, FMI 2.0 and FMI 3.0 alike; FMU state get/set/serialize
continue a run exactly; the sources inside an FMU rebuild a binary that reproduces it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from escmrac.fmus.toolchain.native_build import rebuild_command
from native_helpers import random_inputs, simulate

GOAL, FAIL = 1e-12, 1e-10

#: case id -> (model, stop time [s], start values, input scale)
CASES = {
    "ReferenceSignal": ("ReferenceSignal", 20.0, {}, 1.0),
    "ReferenceModel": ("ReferenceModel", 2.0, {}, 3e-3),
    "ReferenceModel-no-prefilter": ("ReferenceModel", 2.0, {"prefilter": False, "A_star[2,1]": -30.0}, 3e-3),
    "Plant": ("Plant", 2.0, {}, 2.0),
    "Plant-coupled": (
        "Plant",
        2.0,
        {"M_d[1,2]": 0.2, "M_d[2,1]": 0.1, "x_start[1]": 1e-3, "x_start[4]": -0.5},
        2.0,
    ),
    "ContactEnvironment": ("ContactEnvironment", 2.0, {"k_e": 3.0}, 1e-2),
    "UnilateralContactEnvironment": ("UnilateralContactEnvironment", 2.0, {}, 2e-3),
    # random forces around the breakaway and the plasticine's yield, noise on (more: test_native_device.py)
    "ThrustTubeDevice": ("ThrustTubeDevice", 2.0, {"seed": 3}, 4.0),
    # a held-out scenario of `escmrac study` as the study sets it: material, friction, noise, delay
    "ThrustTubeDevice-study-scenario": ("ThrustTubeDevice", 2.0, "study-scenario", 4.0),
}


def _study_scenario() -> dict:
    from escmrac.fmus.slaves.escmrac_thrusttube_device import parameter_values
    from escmrac.masters.studies.comparison import scenario_device

    scenario = {"stiffness": 1.3, "yield_force": 0.6, "friction": 0.7, "velocity_noise": 1.7e-4}
    values = parameter_values(scenario_device({}, {**scenario, "force_noise": 0.015}))
    return {**values, "seed": 17, "delay_steps": 2}


def _ports(path):
    md = read_model_description(str(path), validate=False)
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    return inputs, outputs


def _max_difference(a, b, names):
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in names)


@pytest.fixture(scope="module")
def python_fmus(built_fmus):
    from escmrac.masters.structure.packer import build_variant_fmus  # noqa: F401  (built_fmus has them)

    return built_fmus


@pytest.mark.parametrize("version", [2, pytest.param(3, marks=pytest.mark.slow)])  # FMI 3.0 in the full tier
@pytest.mark.parametrize("case", list(CASES))
def test_native_equals_python_twin(case, version, native_fmus, python_fmus):
    name, stop, start_values, scale = CASES[case]
    start_values = _study_scenario() if start_values == "study-scenario" else start_values
    python_path = python_fmus[name]
    inputs, outputs = _ports(python_path)
    signals = random_inputs(inputs, stop, 1e-3, seed=hash(case) % 1000, scale=scale)
    reference = simulate(python_path, outputs, stop_time=stop, inputs=signals, start_values=start_values)
    native = simulate(
        native_fmus[(name, version)], outputs, stop_time=stop, inputs=signals, start_values=start_values
    )
    assert len(native) == len(reference) == int(round(stop / 1e-3)) + 1
    assert np.array_equal(native["time"], reference["time"])
    assert any(np.ptp(reference[n]) > 0 for n in outputs), "the case must exercise the outputs"
    diff = _max_difference(native, reference, outputs)
    assert diff <= FAIL, f"{case} FMI {version}: max |native - python| = {diff:.3g}"
    assert diff <= GOAL, f"{case} FMI {version}: max |native - python| = {diff:.3g} (goal {GOAL})"


@pytest.mark.parametrize("version", [2, 3])
def test_csv_demonstration_equals_python_twin(version, native_fmus, python_fmus, tmp_path):
    csv = tmp_path / "demo.csv"
    t = np.linspace(0.0, 3.0, 37).tolist()
    rows = ["time,r1,r2"] + [f"{a!r},{1e-3 * float(np.sin(a))!r},{2e-2 * a * a!r}" for a in t]
    csv.write_text("\n".join(rows) + "\n\n")
    start = {"csv_file": str(csv)}
    reference = simulate(python_fmus["ReferenceSignal"], ["r1", "r2"], stop_time=4.0, start_values=start)
    native = simulate(
        native_fmus[("ReferenceSignal", version)], ["r1", "r2"], stop_time=4.0, start_values=start
    )
    assert reference["r2"][-1] == pytest.approx(2e-2 * 9.0)  # held after the last sample
    assert _max_difference(native, reference, ["r1", "r2"]) <= GOAL


def _slave(path, version, tmp_path, tag):
    md = read_model_description(str(path), validate=False)
    folder = tmp_path / f"{tag}-{version}"
    with zipfile.ZipFile(path) as zf:
        zf.extractall(folder)
    cls = FMU2Slave if version == 2 else FMU3Slave
    slave = cls(
        guid=md.guid,
        unzipDirectory=str(folder),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=tag,
    )
    slave.instantiate()
    if version == 2:
        slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    return slave, vrs


def _run(slave, version, vrs, inputs, k0, k1, h=1e-3):
    get = slave.getReal if version == 2 else slave.getFloat64
    put = slave.setReal if version == 2 else slave.setFloat64
    out = []
    for k in range(k0, k1):
        put([vrs["u1"], vrs["u2"], vrs["fe1"], vrs["fe2"]], list(inputs[k]))
        slave.doStep(k * h, h)
        out.append(get([vrs[n] for n in ("x1", "v1", "x2", "v2", "a1", "a2")]))
    return np.array(out)


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_state_restores_and_serializes_exactly(version, native_fmus, tmp_path):
    """Run 0..400 straight; and 0..200, save (and serialize), run on, restore, run 200..400 again."""
    inputs = np.random.default_rng(3).uniform(-1, 1, (400, 4))
    path = native_fmus[("Plant", version)]
    straight, vrs = _slave(path, version, tmp_path, "straight")
    expected = _run(straight, version, vrs, inputs, 0, 400)
    straight.terminate()
    straight.freeInstance()

    slave, vrs = _slave(path, version, tmp_path, "restored")
    _run(slave, version, vrs, inputs, 0, 200)
    if version == 2:
        state = slave.getFMUstate()
        data = slave.serializeFMUstate(state)
    else:
        state = slave.getFMUState()
        data = slave.serializeFMUState(state)
    _run(slave, version, vrs, inputs, 200, 300)
    (slave.setFMUstate if version == 2 else slave.setFMUState)(state)
    again = _run(slave, version, vrs, inputs, 200, 400)
    assert np.array_equal(again, expected[200:])
    # a serialized state, deserialized in another instance of the FMU, continues the same way
    other, vrs = _slave(path, version, tmp_path, "other")
    copy = other.deSerializeFMUstate(data) if version == 2 else other.deserializeFMUState(data)
    (other.setFMUstate if version == 2 else other.setFMUState)(copy)
    assert np.array_equal(_run(other, version, vrs, inputs, 200, 400), expected[200:])
    for s, st in ((slave, state), (other, copy)):
        (s.freeFMUstate if version == 2 else s.freeFMUState)(st)
        s.terminate()
        s.freeInstance()


@pytest.mark.slow  # a compiler run
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the Linux rebuild command (docs/fmus.md)")
@pytest.mark.parametrize("version", [2, 3])
def test_sources_in_the_fmu_rebuild_a_binary_with_the_same_results(version, native_fmus, tmp_path):
    if shutil.which("cc") is None:
        pytest.skip("no system cc: the documented Linux command uses it")
    name = "Plant"
    shipped = native_fmus[(name, version)]
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(shipped) as zf:
        zf.extractall(folder)
        readme = zf.read("documentation/README.txt").decode()
    command = rebuild_command(name, "linux")
    assert command in readme  # the FMU documents the command this test runs
    subprocess.run(command, shell=True, cwd=folder, check=True)
    platform = "linux64" if version == 2 else "x86_64-linux"
    shutil.move(folder / f"{name}.so", folder / "binaries" / platform / f"{name}.so")
    rebuilt = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(folder).as_posix())
    inputs, outputs = _ports(shipped)
    signals = random_inputs(inputs, 2.0, 1e-3, seed=7, scale=2.0)
    a = simulate(shipped, outputs, stop_time=2.0, inputs=signals)
    b = simulate(rebuilt, outputs, stop_time=2.0, inputs=signals)
    assert _max_difference(a, b, outputs) <= GOAL


@pytest.mark.slow  # a compiler run
@pytest.mark.parametrize("version", [2, 3])
def test_documented_windows_command_builds_a_dll_exporting_the_fmi_functions(version, native_fmus, tmp_path):
    """The Windows command of docs/fmus.md (zig from pip) on the FMU's own sources: a PE that
    exports every FMI function (it cannot run here; the shipped win64 binary is built the same way)."""
    from escmrac.fmus.toolchain import native_build
    from escmrac.fmus.toolchain.native_build import zig_command
    from native_helpers import exported_functions, fmi_functions

    if zig_command() is None:
        pytest.skip("ziglang not installed")
    name = "ReferenceModel"
    with zipfile.ZipFile(native_fmus[(name, version)]) as zf:
        zf.extractall(tmp_path)
    command = rebuild_command(name, "windows").replace("python ", f'"{sys.executable}" ', 1)
    zig_cache = str(native_build._cache_root() / "zig")  # the build's: its Windows C library is built already
    env = {**os.environ, "ZIG_GLOBAL_CACHE_DIR": zig_cache, "ZIG_LOCAL_CACHE_DIR": zig_cache}
    subprocess.run(command, shell=True, cwd=tmp_path, check=True, env=env)
    arch, names = exported_functions((tmp_path / f"{name}.dll").read_bytes())
    assert arch == "x86_64" and fmi_functions(version) <= names
