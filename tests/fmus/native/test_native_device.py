"""The native ThrustTubeDevice FMU against its Python twin (fmus/slaves/escmrac_thrusttube_device.py):
bit-identical outputs, the seeded sensor noise included (the C model reproduces CPython's
random.Random(seed).gauss), through contact and plastic flow, stiction, the cross-coupling,
gravity on and off, the drive limit and the hard stops, the sensor delay; FMU state restores the
run, its noise and the delayed measurements."""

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
UNDELAYED = ("x1_undelayed", "x2_undelayed")  # the encoder positions before the sensor delay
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
    "delayed": ("contact", 0.0, {"seed": 12, "delay_steps": 3}),
    "delayed-most": ("limits", 0.0, {"seed": 13, "delay_steps": 100}),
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
    reference = simulate(built_fmus[NAME], OUTPUTS + UNDELAYED, **run)
    native = simulate(native_fmus[(NAME, version)], OUTPUTS + UNDELAYED, **run)
    assert np.array_equal(native["time"], reference["time"])
    # the case exercises what it is for
    assert reference["groove"][-1] > 1e-4 and np.max(reference["f1"]) > 1.0  # contact, plastic flow
    assert np.ptp(reference["x2"]) > 1e-3
    if "velocity_noise" in start:
        still = (reference["v1"] == 0.0) & (reference["v2"] == 0.0)
        assert np.count_nonzero(still[: int(0.4 / STEP)]) > 100  # stuck below breakaway
        assert np.count_nonzero(still[int(0.4 / STEP) :] == 0) > 100
    else:
        assert np.std(np.diff(reference["f1"][150:250])) > 1e-3  # noise on (after a delay of 100)
    if profile == "limits":
        seen = np.bitwise_or.reduce(reference["status"].astype(int))
        assert seen == 1 | 2 | 64, f"limit switches and clamp not all seen: {seen}"
    for name in OUTPUTS + UNDELAYED:
        diff = np.abs(native[name].astype(float) - reference[name].astype(float))
        assert np.array_equal(native[name], reference[name]), (
            f"{case} FMI {version}: {name} differs at {np.count_nonzero(diff)} points, max {diff.max():.3g}"
        )


def _instance(path, version, folder, tag, start, initialize=True):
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
        if isinstance(value, int):
            (slave.setInteger if version == 2 else slave.setInt32)([vrs[name]], [value])
        else:
            (slave.setReal if version == 2 else slave.setFloat64)([vrs[name]], [value])
    if initialize:
        slave.exitInitializationMode()
    return slave, vrs


def _steps(slave, version, vrs, forces, k0, k1, h=STEP):
    put = slave.setReal if version == 2 else slave.setFloat64
    get = slave.getReal if version == 2 else slave.getFloat64
    out = []
    for k in range(k0, k1):
        put([vrs["u1"], vrs["u2"]], [float(forces["u1"][k]), float(forces["u2"][k])])
        slave.doStep(k * h, h)
        out.append(get([vrs[n] for n in OUTPUTS[:-1]]))
    return np.array(out)


def _python_model(start):
    """The Python twin's device model (fmus/hil/device.py) with the FMU's parameters ``start``."""
    from escmrac.fmus.hil.device import ThrustTubeDevice
    from escmrac.fmus.toolchain.native_codegen import slave_instance

    slave = slave_instance(NAME)
    slave.values.update(start)
    return ThrustTubeDevice(slave.device_parameters(), int(slave["seed"]))


@pytest.mark.parametrize(
    "h,start",
    [
        (1e-3, {"seed": 2**31 - 1}),
        (
            2e-3,
            {"seed": -(2**31), "substep": 3e-4, "x_start[2]": 0.05, "x_start[3]": 0.01, "x_start[4]": -0.2},
        ),
        (5e-4, {"seed": 1, "mass[1]": 0.9, "plasticine_tilt": 0.0, "plasticine_groove_friction": 0.0}),
    ],
    ids=["max-seed", "min-seed-2ms-moving-start", "light-axis-0.5ms"],
)
def test_seeds_steps_and_start_states_equal_the_python_model(h, start, native_fmus, tmp_path):
    """The C model against ThrustTubeDevice in Python: Int32 seeds at both ends, a step that is not
    a multiple of the substep, a moving start, per-axis parameters; the measurements bit for bit."""
    forces = _forces("contact")
    slave, vrs = _instance(native_fmus[(NAME, 2)], 2, tmp_path, "seeds", start)
    initial = slave.getReal([vrs[n] for n in OUTPUTS[:-1]])
    native = _steps(slave, 2, vrs, forces, 0, 1500, h)
    slave.terminate()
    slave.freeInstance()
    model = _python_model(start)
    expected = [[*model.measure(), model.contact.plastic_depth]]
    for k in range(1500):
        model.set_force(forces["u1"][k], forces["u2"][k])
        model.advance(h)
        expected.append([*model.measure(), model.contact.plastic_depth])
    assert np.max(np.array(expected)[:, 6]) > 0.0  # in contact
    assert np.array_equal(np.array([initial, *native]), np.array(expected))


@pytest.mark.parametrize("delay", [1, 7])
@pytest.mark.parametrize("fmu", ["python", "native-2", pytest.param("native-3", marks=pytest.mark.slow)])
def test_delay_steps_shows_the_measurement_of_d_steps_before(fmu, delay, native_fmus, built_fmus):
    """simulate_device_loop(delay_steps=d)'s sensor delay: at t_k the sensors x1 ... f2 are those an
    undelayed device of the same seed shows at t_(k-d) (at t_0 until then); x*_undelayed are its x*
    at t_k; the device itself (groove) does not feel the delay. Reference: the same FMU at d = 0."""
    path = built_fmus[NAME] if fmu == "python" else native_fmus[(NAME, int(fmu[-1]))]
    run = {"stop_time": 1.0, "step": STEP, "inputs": _forces("contact")}
    plain = simulate(path, OUTPUTS + UNDELAYED, **run, start_values={"seed": 21})
    delayed = simulate(path, OUTPUTS + UNDELAYED, **run, start_values={"seed": 21, "delay_steps": delay})
    shown = np.maximum(np.arange(len(plain)) - delay, 0)
    for name in ("x1", "v1", "x2", "v2", "f1", "f2"):
        assert np.array_equal(delayed[name], plain[name][shown]), name
        assert not np.array_equal(delayed[name], plain[name]), f"{name}: no delay seen"
    for k in "12":
        assert np.array_equal(delayed[f"x{k}_undelayed"], plain[f"x{k}"])
        assert np.array_equal(plain[f"x{k}_undelayed"], plain[f"x{k}"])  # d = 0: no difference
    assert np.array_equal(delayed["groove"], plain["groove"]) and np.ptp(plain["x2"]) > 1e-3


@pytest.mark.parametrize("delay", [-1, 101])
@pytest.mark.parametrize("version", [2, 3])
def test_a_delay_outside_0_to_100_steps_is_refused_by_both_twins(delay, version, native_fmus, tmp_path):
    from fmpy.fmi1 import FMICallException

    from escmrac.fmus.toolchain.native_codegen import slave_instance
    from escmrac.fmus.slaves.escmrac_thrusttube_device import MAX_DELAY_STEPS

    assert MAX_DELAY_STEPS == 100
    slave = slave_instance(NAME)
    slave.values["delay_steps"] = delay
    with pytest.raises(ValueError, match=r"delay_steps must be in 0\.\.100"):
        slave.build()
    path = native_fmus[(NAME, version)]
    native, _ = _instance(path, version, tmp_path, "delay", {"delay_steps": delay}, initialize=False)
    with pytest.raises(FMICallException) as info:
        native.exitInitializationMode()
    assert info.value.status == 3
    native.freeInstance()


@pytest.mark.parametrize(
    "bad",
    [
        {"stiction[1]": 0.5},  # below the Coulomb force
        {"travel_min[2]": 0.2},  # min >= max
        {"mass[2]": -1.0},
        {"stribeck_velocity[1]": 0.0},
        {"velocity_noise": -1e-3},
        {"substep": 0.0},
        {"plasticine_yield_force": 0.0},
        {"plasticine_damping": -1.0},
    ],
    ids=lambda bad: next(iter(bad)),
)
@pytest.mark.parametrize("version", [2, 3])
def test_parameters_the_python_model_refuses_are_refused(bad, version, native_fmus, tmp_path):
    from fmpy.fmi1 import FMICallException

    with pytest.raises(ValueError):
        _python_model(bad)
    slave, _ = _instance(native_fmus[(NAME, version)], version, tmp_path, "bad", bad, initialize=False)
    with pytest.raises(FMICallException) as info:
        slave.exitInitializationMode()
    assert info.value.status == 3  # Error (logged), not Fatal
    slave.freeInstance()


@pytest.mark.parametrize("delay", [0, 40])
@pytest.mark.parametrize("fmu", [2, 3, "python"])
def test_fmu_state_restores_the_device_and_its_noise(fmu, delay, native_fmus, built_fmus, tmp_path):
    """0..600 straight; and 0..300, save, run on, restore, 300..600 again: the same, noise too (and
    with a delay, the measurements waiting in the delay line), native and Python."""
    version = 2 if fmu == "python" else fmu
    path = built_fmus[NAME] if fmu == "python" else native_fmus[(NAME, version)]
    forces = _forces("contact")
    start = {"seed": 4, "delay_steps": delay}
    straight, vrs = _instance(path, version, tmp_path, f"straight{delay}", start)
    expected = _steps(straight, version, vrs, forces, 0, 600)
    slave, vrs = _instance(path, version, tmp_path, f"restored{delay}", start)
    _steps(slave, version, vrs, forces, 0, 300)
    state = slave.getFMUstate() if version == 2 else slave.getFMUState()
    _steps(slave, version, vrs, forces, 300, 450)
    (slave.setFMUstate if version == 2 else slave.setFMUState)(state)
    assert np.array_equal(_steps(slave, version, vrs, forces, 300, 600), expected[300:])
    (slave.freeFMUstate if version == 2 else slave.freeFMUState)(state)
    for s in (straight, slave):
        s.terminate()
        s.freeInstance()


def test_committed_native_device_ssd_is_engraving_device_with_another_name():
    from lxml import etree

    from escmrac.masters.structure import shipped, systems, writer
    from escmrac.masters.structure.reader import NS

    path = shipped.SYSTEM_DIR / f"{systems.NATIVE_DEVICE_SYSTEM}.ssd"
    assert path.read_bytes() == writer.native_device_ssd(), (
        "stale: run python -m escmrac.masters.structure.writer"
    )
    native = etree.parse(str(path)).getroot()
    python = etree.parse(str(shipped.SYSTEM_DIR / "engraving_device.ssd")).getroot()
    for root in (native, python):  # all but the names and the description: the same system
        for el in (root, root.find("ssd:System", NS)):
            for attr in ("name", "description", "generationTool"):
                el.attrib.pop(attr, None)
    assert etree.tostring(native) == etree.tostring(python)


@pytest.mark.slow
def test_native_device_system_equals_the_python_fmus(fmu_dir, native_fmus, tmp_path):
    """``engraving_device_native.ssp`` (every component native, FMI 2.0) against ``engraving_device.ssp``
    (Python FMUs): the master's paper-experiment run over 2 s, every recorded variable."""
    from escmrac.masters.cosim.execution import run_ssp
    from escmrac.masters.structure.systems import NATIVE_DEVICE_SYSTEM
    from escmrac.masters.structure.shipped import SYSTEM_DIR
    from escmrac.masters.structure.packer import build_native_ssp, build_ssp

    python_ssp = build_ssp(fmu_dir, tmp_path / "engraving_device.ssp", SYSTEM_DIR / "engraving_device.ssd")
    root = next(iter(native_fmus.values())).parents[2]  # <root>/native/fmi<v>/<Name>.fmu
    native_ssp = build_native_ssp(root, tmp_path / "native")[NATIVE_DEVICE_SYSTEM]
    python = run_ssp(python_ssp, "paper-experiment", stop_time=2.0)
    native = run_ssp(native_ssp, "paper-experiment", stop_time=2.0)
    assert python.complete and native.complete and np.array_equal(native.time, python.time)
    assert all("native C" in c["generation_tool"] for c in native.metadata["components"].values())
    assert np.ptp(python["ThrustTubeDevice.x1"]) > 1e-4  # the tool moved into the material
    assert set(native.values) == set(python.values)
    for key in python.values:
        assert np.allclose(native[key], python[key], rtol=1e-9, atol=1e-12), key
