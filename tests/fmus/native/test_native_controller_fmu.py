"""The native EscMracController FMU (FMI 2.0 and 3.0 CS) against the Python one, through fmpy.

Both FMUs get the same inputs at every step of 20 s closed loops (the Python Plant and
ContactEnvironment models, driven by the native u) with the `paper-simulation`, `siso` and `hil`
parameter sets of ssp/resources: u, J, a_hat and alarm agree to <= 1e-10. Then what only the FMU
wrapper does: the step size fixed at the first doStep, FMU state roll-back, alarms in the log,
and misuse answered by fmi2Error with a log line.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from escmrac.controllers import presets
from escmrac.fmus.toolchain.build import build_fmu
from escmrac.fmus.models.environment import LinearContact
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.models.reference import EngravingDemonstration, ReferenceModel

from native_core_harness import parameter_set
from native_fmus import open_any
from fmpy_fmu import CTRL_IN, CTRL_OUT

TOL = 1e-10

#: what both controllers log for alarm 9 (bits 1 and 8)
ALARM_9 = (
    "alarm 9: J above j_max (J = J1 + J2, the weighted squared tracking error of Eq. (13) the ESC "
    "minimises, exceeded the alarm bound j_max: the tracking is poor); |u_i| clipped at u_max"
)


@pytest.fixture(scope="module")
def python_controller(tmp_path_factory):
    return build_fmu("escmrac.fmus.slaves.escmrac_controller", tmp_path_factory.mktemp("ctrl"))


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def open_fmu(request, python_controller, native_fmus):
    """open_fmu("python" | "native", ...): the Python FMU (FMI 2) or the native one (FMI 2, then 3)."""
    opened = []
    paths = {
        "python": (python_controller, 2),
        "native": (native_fmus[("EscMracController", request.param)], request.param),
    }

    def _open(kind, **kwargs):
        path, version = paths[kind]
        f = open_any(path, version, instance=f"{kind}{len(opened)}", **kwargs)
        opened.append(f)
        return f

    yield _open
    for f in opened:
        try:
            f.close()
        except FMICallException:
            f.slave.freeInstance()


def lockstep(open_fmu, parameters, stop=20.0, h=1e-3, corrupt=None):
    """Both FMUs on the same inputs; returns the worst |Δ| of u, J (relative), a_hat; alarms equal."""
    py, nat = open_fmu("python", parameters=parameters), open_fmu("native", parameters=parameters)
    plant, env = ImpedancePlant(), LinearContact()
    ref, signal = ReferenceModel(presets.A_STAR_PAPER, presets.B_STAR_PAPER, True), EngravingDemonstration()
    ref.r = np.asarray(signal(0.0), float)
    worst = {"u": 0.0, "J": 0.0, "a_hat": 0.0}
    alarms = []
    for k in range(int(round(stop / h)) + 1):
        r_k = np.asarray(signal(k * h), float)
        x = plant.state.copy()
        f_e = env.force(x[0::2], x[1::2])
        acc = ref.acceleration()
        meas = corrupt(k, x.copy()) if corrupt else x
        s = ref.state
        inputs = [meas[0], meas[1], meas[2], meas[3], s[0], s[1], acc[0], s[2], s[3], acc[1]]
        for f in (py, nat):
            f.set_real(CTRL_IN, inputs)
            if k == 0:
                f.slave.exitInitializationMode()  # outputs of Initialization Mode compared below
            f.slave.doStep(k * h, h)
        a, b = py.get(CTRL_OUT), nat.get(CTRL_OUT)
        worst["u"] = max(worst["u"], float(np.max(np.abs(a[:2] - b[:2]))))
        worst["J"] = max(worst["J"], abs(a[2] - b[2]) / max(abs(a[2]), 1e-300))
        worst["a_hat"] = max(worst["a_hat"], float(np.max(np.abs(a[3:] - b[3:]))))
        alarms.append((py.get_int("alarm"), nat.get_int("alarm")))
        plant.step(b[:2], f_e, h)
        ref.step(r_k, h)
    assert all(p == n for p, n in alarms), [k for k, (p, n) in enumerate(alarms) if p != n][:5]
    return worst, [n for _, n in alarms], plant.state


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-simulation", "siso", "hil", "device-paper-experiment"])
def test_parameter_set_closed_loop_equal_to_the_python_fmu(open_fmu, name):
    worst, _, final = lockstep(open_fmu, parameter_set(name))
    print(name, worst)
    assert worst["u"] <= TOL and worst["a_hat"] <= TOL and worst["J"] <= 1e-9, worst
    assert np.all(np.isfinite(final)) and np.max(np.abs(final)) > 1e-4  # the loop moved


def test_initialization_mode_outputs_equal(open_fmu):
    params = parameter_set("siso")
    inputs = [1e-3, 0.0, -2e-3, 1e-2, 0.0, 0.0, 0.5, 0.0, 0.0, -0.25]
    got = []
    for kind in ("python", "native"):
        f = open_fmu(kind, parameters=params, start_time=0.0105)  # tick of the start time: 10 (half to even)
        f.set_real(CTRL_IN, inputs)
        got.append(f.get(CTRL_OUT))
    assert np.max(np.abs(got[0] - got[1])) <= TOL and abs(got[0][0]) > 0


def test_bad_measurements_hold_the_last_u_as_the_python_fmu(open_fmu):
    bad = {300: math.nan, 301: math.inf, 800: -math.inf}

    def corrupt(k, x):
        if k in bad:
            x[1] = bad[k]
        return x

    worst, alarms, _ = lockstep(open_fmu, {"u_max": 5e-4}, stop=1.5, corrupt=corrupt)
    assert worst["u"] <= TOL and worst["a_hat"] <= TOL
    assert all(alarms[k] & 4 for k in bad) and any(a & 8 for a in alarms)


def test_distinct_loops_equal_the_python_fmu(open_fmu):
    worst, _, _ = lockstep(open_fmu, {"distinct_loops": True, "mimo": False}, stop=3.0)
    assert worst["u"] <= TOL and worst["a_hat"] <= TOL


def test_a_step_size_other_than_the_default_rebuilds_for_it(open_fmu):
    worst, _, _ = lockstep(open_fmu, parameter_set("paper-simulation"), stop=4.0, h=2e-3)
    assert worst["u"] <= TOL and worst["a_hat"] <= TOL


def test_fmu_state_rolls_back_exactly(open_fmu):
    f = open_fmu("native")
    f.slave.exitInitializationMode()
    inputs = lambda k: [1e-3 * math.sin(k / 50), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # noqa: E731
    for k in range(100):
        f.set_real(CTRL_IN, inputs(k))
        f.slave.doStep(k * 1e-3, 1e-3)
    saved = f.slave.getFMUstate()
    blob = f.slave.serializeFMUstate(saved)
    run = []
    for k in range(100, 200):
        f.set_real(CTRL_IN, inputs(k))
        f.slave.doStep(k * 1e-3, 1e-3)
        run.append(f.get(CTRL_OUT))
    for state in (saved, f.slave.deSerializeFMUstate(blob)):
        f.slave.setFMUstate(state)
        again = []
        for k in range(100, 200):
            f.set_real(CTRL_IN, inputs(k))
            f.slave.doStep(k * 1e-3, 1e-3)
            again.append(f.get(CTRL_OUT))
        assert np.array_equal(np.array(run), np.array(again))  # eta, tick, last u all restored
    f.slave.freeFMUstate(saved)


def test_new_alarms_are_logged_as_warnings_as_the_python_fmu(open_fmu):
    logged = {}
    for kind in ("python", "native"):
        f = open_fmu(kind, parameters={"u_max": 1e-4, "j_max": 1e-6}, logging=True)
        f.slave.exitInitializationMode()
        f.set_real(CTRL_IN, [1e-2, 0, 0, 0, 0, 0, 0, 0, 0, 0])
        f.slave.doStep(0.0, 1e-3)
        f.slave.doStep(1e-3, 1e-3)  # the same alarm again: not logged twice
        f.set_real(CTRL_IN, [math.nan, 0, 0, 0, 0, 0, 0, 0, 0, 0])
        f.slave.doStep(2e-3, 1e-3)
        logged[kind] = [m.split(": ", 1)[1] for s, m in f.messages if s == 1]  # without the instance name
    assert logged["native"] == logged["python"]
    assert len(logged["native"]) == 2 and ALARM_9 in logged["native"][0]


def test_a_toggling_alarm_is_logged_once_a_second_as_the_python_fmu(open_fmu):
    # u at the clip every second step (x1 = 1 cm, then the reference state): bits 1 and 8 rise 1250
    # times in 2.5 s; each is logged when raised at least ALARM_LOG_INTERVAL = 1 s after its last log
    from escmrac.fmus.slaves.escmrac_controller import ALARM_LOG_INTERVAL

    assert ALARM_LOG_INTERVAL == 1.0
    logged, alarms = {}, {}
    for kind in ("python", "native"):
        f = open_fmu(kind, parameters={"u_max": 1e-4, "j_max": 1e-6}, logging=True)
        f.slave.exitInitializationMode()
        seen = []
        for k in range(2500):
            f.set_real(CTRL_IN, [1e-2 if k % 2 == 0 else 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
            f.slave.doStep(k * 1e-3, 1e-3)
            seen.append(f.get_int("alarm"))
        alarms[kind] = seen
        logged[kind] = [m.split(": ", 1)[1] for s, m in f.messages if s == 1]
    assert alarms["native"] == alarms["python"] and alarms["native"][:4] == [9, 0, 9, 0]
    assert logged["native"] == logged["python"]
    assert [m.split(" s:")[0] for m in logged["native"]] == ["t = 0", "t = 1", "t = 2"], logged["native"]
    assert all(ALARM_9 in m for m in logged["native"])


def status_of(call):
    try:
        call()
        return 0
    except FMICallException as exc:
        return exc.status


def test_misuse_is_fmi2error_with_a_log_line(open_fmu):
    f = open_fmu("native", parameters={"omega[3]": math.inf}, logging=True)
    assert status_of(f.slave.exitInitializationMode) == 3  # fmi2Error
    assert any("omega must be 10 finite values" in m for s, m in f.messages if s == 3), f.messages
    g = open_fmu("native", logging=True)
    g.slave.exitInitializationMode()
    assert status_of(lambda: g.slave.doStep(0.0, 1e-3)) == 0
    assert status_of(lambda: g.slave.doStep(1e-3, 2e-3)) == 3  # a different step size
    assert any("step size" in m for s, m in g.messages if s == 3), g.messages
    o = open_fmu("native", logging=True)
    assert status_of(lambda: o.set_real(["u1"], [1.0])) == 3  # an output
    assert any("u1" in m and "output" in m for s, m in o.messages if s == 3), o.messages
