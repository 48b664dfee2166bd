"""The native ThrustTubeDevice FMU against its Python twin (fmus/slaves/escmrac_thrusttube_device.py):
bit-identical outputs, the seeded sensor noise included (the C model reproduces CPython's
random.Random(seed).gauss), through contact and plastic flow, stiction, the cross-coupling,
gravity on and off, the drive limit and the hard stops; FMU state restores the run and its noise."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from native_helpers import simulate

NAME = "ThrustTubeDevice"
OUTPUTS = ("x1", "v1", "x2", "v2", "f1", "f2", "groove", "status")
STEP, STOP = 1e-3, 3.0
QUIET = {"velocity_noise": 0.0, "force_noise": 0.0}


def _forces(kind: str, hold: float = 0.0) -> np.ndarray:
    """u1, u2 [N] at every communication point: at rest below breakaway (stiction), pressed into
    the plasticine while sliding back and forth along the groove (contact, flow, stick at each
    reversal, cross-coupling), then (``limits``) driven past the drive limit into the hard stops.
    ``hold`` [N] is added to u1 (-weight: the drive holds the normal axis' weight)."""
    n = int(round(STOP / STEP)) + 1
    t = np.arange(n) * STEP
    u1 = hold + np.where(t < 0.4, 0.9 * np.sin(2 * np.pi * 3.0 * t), 2.0 + 1.5 * np.sin(2 * np.pi * 1.3 * t))
    u2 = np.where(t < 0.4, -1.5 * np.cos(2 * np.pi * 2.0 * t), 4.0 * np.sin(2 * np.pi * 0.9 * t))
    if kind == "limits":
        u1 = np.where(t > 2.0, 60.0, u1)  # clamped to 40 N: into the plasticine up to the stop
        u2 = np.where((t > 1.2) & (t < 1.6), -70.0, np.where(t > 2.4, 55.0, u2))
    signals = np.zeros(n, dtype=[("time", np.float64), ("u1", np.float64), ("u2", np.float64)])
    signals["time"], signals["u1"], signals["u2"] = t, u1, u2
    return signals


WEIGHT = 1.8 * 9.81  # N, the normal axis' default mass under gravity

#: case id -> (force profile, u1 hold [N], start values)
CASES = {
    "noisy": ("contact", 0.0, {"seed": 11}),
    "quiet": ("contact", 0.0, QUIET),
    "gravity": ("contact", -WEIGHT, {**QUIET, "gravity": 9.81}),
    "gravity-noisy": ("limits", -WEIGHT, {"gravity": 9.81, "seed": -5, "x_start[3]": 0.05}),
    "limits": (
        "limits",
        0.0,
        {**QUIET, "cross_stiffness": 200.0, "cross_damping": 5.0, "plasticine_tilt": -0.02},
    ),
}


@pytest.mark.parametrize("version", [2, pytest.param(3, marks=pytest.mark.slow)])
@pytest.mark.parametrize("case", list(CASES))
def test_native_device_is_bit_identical_to_the_python_fmu(case, version, native_fmus, built_fmus):
    profile, hold, start = CASES[case]
    signals = _forces(profile, hold)
    run = {"stop_time": STOP, "step": STEP, "inputs": signals, "start_values": start}
    reference = simulate(built_fmus[NAME], OUTPUTS, **run)
    native = simulate(native_fmus[(NAME, version)], OUTPUTS, **run)
    assert np.array_equal(native["time"], reference["time"])
    # the case exercises what it is for
    assert reference["groove"][-1] > 1e-4 and np.max(reference["f1"]) > 1.0  # contact, plastic flow
    assert np.ptp(reference["x2"]) > 1e-3
    if "velocity_noise" in start:
        still = (reference["v1"] == 0.0) & (reference["v2"] == 0.0)
        assert np.count_nonzero(still[: int(0.4 / STEP)]) > 100  # stuck below breakaway
        assert np.count_nonzero(still[int(0.4 / STEP) :] == 0) > 100
    else:
        assert np.std(np.diff(reference["f1"][:100])) > 1e-3  # noise on
    if profile == "limits":
        seen = np.bitwise_or.reduce(reference["status"].astype(int))
        assert seen == 1 | 2 | 64, f"limit switches and clamp not all seen: {seen}"
    for name in OUTPUTS:
        diff = np.abs(native[name].astype(float) - reference[name].astype(float))
        assert np.array_equal(native[name], reference[name]), (
            f"{case} FMI {version}: {name} differs at {np.count_nonzero(diff)} points, max {diff.max():.3g}"
        )


def _instance(path, version, folder, tag, start):
    md = read_model_description(str(path), validate=False)
    with zipfile.ZipFile(path) as zf:
        zf.extractall(folder / f"{tag}-{version}")
    cls = FMU2Slave if version == 2 else FMU3Slave
    slave = cls(
        guid=md.guid,
        unzipDirectory=str(folder / f"{tag}-{version}"),
        modelIdentifier=NAME,
        instanceName=tag,
    )
    slave.instantiate()
    if version == 2:
        slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    for name, value in start.items():
        (slave.setInteger if version == 2 else slave.setInt32)([vrs[name]], [value])
    slave.exitInitializationMode()
    return slave, vrs


def _steps(slave, version, vrs, forces, k0, k1):
    put = slave.setReal if version == 2 else slave.setFloat64
    get = slave.getReal if version == 2 else slave.getFloat64
    out = []
    for k in range(k0, k1):
        put([vrs["u1"], vrs["u2"]], [float(forces["u1"][k]), float(forces["u2"][k])])
        slave.doStep(k * STEP, STEP)
        out.append(get([vrs[n] for n in OUTPUTS[:-1]]))
    return np.array(out)


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_state_restores_the_device_and_its_noise(version, native_fmus, tmp_path):
    """0..600 straight; and 0..300, save, run on, restore, 300..600 again: the same, noise too."""
    forces, path = _forces("contact"), native_fmus[(NAME, version)]
    straight, vrs = _instance(path, version, tmp_path, "straight", {"seed": 4})
    expected = _steps(straight, version, vrs, forces, 0, 600)
    slave, vrs = _instance(path, version, tmp_path, "restored", {"seed": 4})
    _steps(slave, version, vrs, forces, 0, 300)
    state = slave.getFMUstate() if version == 2 else slave.getFMUState()
    _steps(slave, version, vrs, forces, 300, 450)
    (slave.setFMUstate if version == 2 else slave.setFMUState)(state)
    assert np.array_equal(_steps(slave, version, vrs, forces, 300, 600), expected[300:])
    (slave.freeFMUstate if version == 2 else slave.freeFMUState)(state)
    for s in (straight, slave):
        s.terminate()
        s.freeInstance()
