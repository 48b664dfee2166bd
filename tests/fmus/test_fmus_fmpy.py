"""The five FMUs driven through fmpy against the model/controller code they wrap.

Every FMU, stepped with the same inputs, must reproduce its model to ≤ 1e-12; outputs must be
right in Initialization Mode; FMU state get/set/serialize must roll back exactly; and the
Gauss-Seidel loop ordered by declared feedthrough must reproduce `monolithic.simulate`.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy_fmu import CTRL_IN, CTRL_OUT, Fmu

from escmrac.controllers import presets
from escmrac.controllers.escmrac import EscMracController, EscMracSettings
from escmrac.fmus.models.environment import LinearContact
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.models.reference import CsvDemonstration, EngravingDemonstration, ReferenceModel
from escmrac.masters.monolithic import Scenario, simulate

H = 1e-3
TOL = 1e-12
PLANT_OUT = ["x1", "v1", "x2", "v2", "a1", "a2"]
REF_OUT = ["x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref"]


@pytest.fixture(scope="module")
def fmus(built_fmus):
    """The session's build (read only here; was a second build of the same five FMUs)."""
    return built_fmus


@pytest.fixture
def open_fmu(fmus):
    opened = []

    def _open(name, **kwargs):
        f = Fmu(fmus[name], instance=f"{name}{len(opened)}", **kwargs)
        opened.append(f)
        return f

    yield _open
    for f in opened:
        f.close()


def test_reference_signal_reproduces_demonstration(open_fmu):
    f = open_fmu("ReferenceSignal")
    sig = EngravingDemonstration()
    assert np.array_equal(f.get(["r1", "r2"]), sig(0.0))
    f.slave.exitInitializationMode()
    worst = 0.0
    for k in range(14000):  # through every segment of the path (ends at 14 s)
        f.slave.doStep(k * H, H)
        worst = max(worst, np.abs(f.get(["r1", "r2"]) - sig((k + 1) * H)).max())
    assert worst <= TOL


def test_reference_signal_csv(open_fmu, tmp_path):
    csv = tmp_path / "demo.csv"
    csv.write_text("time,r1,r2\n0,0,0\n0.01,0.001,0.002\n0.02,0.0015,0.001\n")
    f = open_fmu("ReferenceSignal", parameters={"csv_file": str(csv)})
    demo = CsvDemonstration(csv)
    assert np.array_equal(f.get(["r1", "r2"]), demo(0.0))
    f.slave.exitInitializationMode()
    got = {}
    for k in range(30):
        f.slave.doStep(k * H, H)
        got[k + 1] = f.get(["r1", "r2"])
        assert np.abs(got[k + 1] - demo((k + 1) * H)).max() <= TOL
    # by hand from the three samples: t = 5 ms, 15 ms between samples; 25 ms after the last
    for k, want in ((5, [0.0005, 0.001]), (15, [0.00125, 0.0015]), (25, [0.0015, 0.001])):
        assert got[k] == pytest.approx(want, rel=1e-9), k


def test_reference_model_reproduces_eq5(open_fmu):
    rng = np.random.default_rng(1)
    a_star = presets.A_STAR_PAPER.copy()
    a_star[1, 0] = -12.0  # a non-default parameter must reach the model
    params = {f"A_star[{i + 1},{j + 1}]": float(a_star[i, j]) for i in range(4) for j in range(4)}
    for prefilter in (True, False):
        f = open_fmu("ReferenceModel", parameters={**params, "prefilter": prefilter})
        ref = ReferenceModel(a_star, presets.B_STAR_PAPER, prefilter)
        r = rng.normal(0, 1e-3, 2)
        f.set_real(["r1", "r2"], r)
        ref.r = r
        assert np.abs(f.get(REF_OUT) - _ref_outputs(ref)).max() <= TOL
        f.slave.exitInitializationMode()
        for k in range(500):
            r = rng.normal(0, 1e-3, 2)
            f.set_real(["r1", "r2"], r)
            f.slave.doStep(k * H, H)
            ref.step(r, H)
            assert np.abs(f.get(REF_OUT) - _ref_outputs(ref)).max() <= TOL


def _ref_outputs(ref):
    x, dx = ref.state, ref.derivative()
    return np.array([x[0], x[1], dx[1], x[2], x[3], dx[3]])


def test_plant_reproduces_impedance_model(open_fmu):
    rng = np.random.default_rng(2)
    k_p = presets.K_P + np.array([[0.3, 0.1], [0.0, -0.2]])
    x0 = np.array([1e-3, -2e-3, 5e-4, 1e-3])
    params = {f"K_P[{i + 1},{j + 1}]": float(k_p[i, j]) for i in range(2) for j in range(2)}
    params.update({f"x_start[{k + 1}]": float(x0[k]) for k in range(4)})
    f = open_fmu("Plant", parameters=params)
    plant = ImpedancePlant(presets.M_D, presets.K_D, k_p, x0)
    u, fe = rng.normal(0, 0.01, 2), rng.normal(0, 0.01, 2)
    f.set_real(["u1", "u2", "fe1", "fe2"], [*u, *fe])
    acc = plant.acceleration(u - fe)
    assert np.abs(f.get(PLANT_OUT) - np.array([*plant.state, *acc])).max() <= TOL
    f.slave.exitInitializationMode()
    for k in range(500):
        u, fe = rng.normal(0, 0.01, 2), rng.normal(0, 0.01, 2)
        f.set_real(["u1", "u2", "fe1", "fe2"], [*u, *fe])
        f.slave.doStep(k * H, H)
        plant.step(u, fe, H)
        assert np.abs(f.get(PLANT_OUT) - np.array([*plant.state, *plant.acceleration()])).max() <= TOL


def test_contact_environment_reproduces_model(open_fmu):
    rng = np.random.default_rng(3)
    f = open_fmu("ContactEnvironment", parameters={"k_e": 3.0, "d_e": 0.5})
    env = LinearContact(3.0, 0.5)
    f.slave.exitInitializationMode()
    for k in range(200):
        s = rng.normal(0, 1e-2, 4)
        f.set_real(["x1", "v1", "x2", "v2"], s)
        f.slave.doStep(k * H, H)
        assert np.abs(f.get(["fe1", "fe2"]) - env.force(s[[0, 2]], s[[1, 3]])).max() <= TOL


CONTROLLER_CASES = {
    "mimo": ({}, {}),
    "siso": ({"mimo": False}, {"mimo": False}),
    "fixed phi, PD, saturation": (
        {
            "auto_phi": False,
            **{f"phi[{j}]": 0.1 * j for j in range(10)},
            "pd_kp[1]": 2.0,
            "pd_kd[2]": 0.5,
            "u_max": 0.005,
            "q[2]": 0.3,
        },
        {
            "phi": 0.1 * np.arange(10),
            "pd_kp": (2.0, 0.0),
            "pd_kd": (0.0, 0.5),
            "u_max": 0.005,
            "q": np.array([1.0, 0.3, 1.0, 0.2]),
        },
    ),
}


@pytest.mark.one_case_quick
@pytest.mark.parametrize("case", CONTROLLER_CASES)
def test_controller_reproduces_escmrac(open_fmu, case):
    fmu_params, settings = CONTROLLER_CASES[case]
    tr = simulate(Scenario(stop_time=3.0))  # realistic measurements, then perturbed
    rng = np.random.default_rng(4)
    f = open_fmu("EscMracController", parameters=fmu_params)
    ctrl = EscMracController(EscMracSettings(h=H, **settings))

    def inputs(k):
        return np.concatenate(
            [tr.state[k], tr.ref_state[k][:2], tr.ref_acc[k][:1], tr.ref_state[k][2:], tr.ref_acc[k][1:]]
        ) + rng.normal(0, 2e-5, 10)

    def expect(out):
        return np.array([*out.u, out.cost, *out.a_hat])

    x = inputs(0)
    f.set_real(CTRL_IN, x)
    out = ctrl.output(x[[0, 1, 2, 3]], x[[4, 5, 7, 8]], x[[6, 9]])
    assert np.abs(f.get(CTRL_OUT) - expect(out)).max() <= TOL
    f.slave.exitInitializationMode()
    alarms = 0
    for k in range(0, 3000):
        x = inputs(k)
        f.set_real(CTRL_IN, x)
        f.slave.doStep(k * H, H)
        out = ctrl.step(x[[0, 1, 2, 3]], x[[4, 5, 7, 8]], x[[6, 9]])
        got, want = f.get(CTRL_OUT), expect(out)
        assert np.abs(got - want).max() <= TOL * max(1.0, np.abs(want).max()), k
        assert f.get_int("alarm") == out.alarm
        alarms |= out.alarm
    if "saturation" in case:
        assert alarms & 8  # the u_max case did saturate


def test_outputs_follow_inputs_in_initialization_mode(open_fmu):
    env = open_fmu("ContactEnvironment")
    plant = open_fmu("Plant")
    ref = open_fmu("ReferenceModel")
    ctrl = open_fmu("EscMracController")
    for x1 in (1e-3, -2e-3):
        env.set_real(["x1", "v2"], [x1, 0.5])
        assert np.allclose(env.get(["fe1", "fe2"]), [presets.K_E * x1, presets.D_E * 0.5], rtol=0, atol=1e-15)
        plant.set_real(["u1", "fe2"], [x1, 0.25])
        acc = ImpedancePlant().acceleration(np.array([x1, -0.25]))
        assert np.abs(plant.get(["a1", "a2"]) - acc).max() <= TOL
        ref.set_real(["r1", "r2"], [x1, 2 * x1])
        model = ReferenceModel()
        assert np.abs(ref.get(["a1_ref", "a2_ref"]) - model.derivative([x1, 2 * x1])[[1, 3]]).max() <= TOL
        ctrl.set_real(["x1", "x2_ref"], [x1, 0.5 * x1])
        out = EscMracController().output([x1, 0, 0, 0], [0, 0, 0.5 * x1, 0], [0, 0])
        assert np.abs(ctrl.get(["u1", "u2", "J"]) - [*out.u, out.cost]).max() <= TOL
    # a parameter set in Initialization Mode takes effect at once
    env.set({"k_e": 10.0})
    assert env.get(["fe1"])[0] == pytest.approx(10.0 * -2e-3, abs=1e-15)
    plant.set({"x_start[3]": 0.004})
    assert plant.get(["x2"])[0] == 0.004


def _record(f, inputs_names, outputs, k0, n, rng_seed):
    rng = np.random.default_rng(rng_seed)
    rows = []
    for k in range(k0, k0 + n):
        if inputs_names:
            f.set_real(inputs_names, rng.normal(0, 1e-3, len(inputs_names)))
        f.slave.doStep(k * H, H)
        rows.append(f.get(outputs))
    return np.array(rows)


STATE_CASES = {
    "ReferenceSignal": ([], ["r1", "r2"]),
    "ReferenceModel": (["r1", "r2"], REF_OUT),
    "Plant": (["u1", "u2", "fe1", "fe2"], PLANT_OUT),
    "ContactEnvironment": (["x1", "v1", "x2", "v2"], ["fe1", "fe2"]),
    "EscMracController": (CTRL_IN, CTRL_OUT),
}


@pytest.mark.parametrize("name", STATE_CASES)
def test_fmu_state_rolls_back_exactly(open_fmu, name):
    ins, outs = STATE_CASES[name]
    f = open_fmu(name)
    f.slave.exitInitializationMode()
    _record(f, ins, outs, 0, 1500, 5)  # into the path, controller adapting
    state = f.slave.getFMUstate()
    saved = f.get(outs)
    first = _record(f, ins, outs, 1500, 200, 6)
    f.slave.setFMUstate(state)
    assert np.array_equal(f.get(outs), saved)
    again = _record(f, ins, outs, 1500, 200, 6)
    assert np.array_equal(first, again)
    # serialized, deserialized, restored after more steps, in a second instance too
    blob = f.slave.serializeFMUstate(state)
    _record(f, ins, outs, 1700, 50, 7)
    f.slave.setFMUstate(f.slave.deSerializeFMUstate(blob))
    assert np.array_equal(_record(f, ins, outs, 1500, 200, 6), first)
    g = open_fmu(name)
    g.slave.exitInitializationMode()
    g.slave.setFMUstate(g.slave.deSerializeFMUstate(blob))
    assert np.array_equal(_record(g, ins, outs, 1500, 200, 6), first)
    f.slave.freeFMUstate(state)


def test_controller_refuses_a_changed_step_size(open_fmu):
    f = open_fmu("EscMracController", logging=True)
    f.slave.exitInitializationMode()
    f.slave.doStep(0.0, H)
    u = f.get(["u1", "u2"])
    with pytest.raises(Exception, match="discard"):
        f.slave.doStep(H, 2 * H)
    assert any(status == 3 and "step size" in msg for status, msg in f.messages), f.messages
    assert np.array_equal(f.get(["u1", "u2"]), u)


def test_controller_step_size_is_the_communication_step(open_fmu):
    h = 2e-3
    f = open_fmu("EscMracController")
    f.set_real(["x1"], [1e-3])
    f.slave.exitInitializationMode()
    ctrl = EscMracController(EscMracSettings(h=h))
    for k in range(300):
        f.set_real(["x1"], [1e-3 * np.cos(k * h)])
        f.slave.doStep(k * h, h)
        out = ctrl.step([1e-3 * np.cos(k * h), 0, 0, 0], [0, 0, 0, 0], [0, 0])
        assert np.abs(f.get(CTRL_OUT) - [*out.u, out.cost, *out.a_hat]).max() <= TOL


@pytest.mark.slow
def test_gauss_seidel_loop_reproduces_monolithic(open_fmu):
    """Ordered by declared feedthrough: controller, environment, plant, reference model, signal."""
    stop = 3.0
    n = int(round(stop / H))
    sig, ref, plant = open_fmu("ReferenceSignal"), open_fmu("ReferenceModel"), open_fmu("Plant")
    env, ctrl = open_fmu("ContactEnvironment"), open_fmu("EscMracController")
    pos = ["x1", "v1", "x2", "v2"]
    ref.set_real(["r1", "r2"], sig.get(["r1", "r2"]))
    x = plant.get(pos)
    env.set_real(pos, x)
    ctrl.set_real(pos, x)
    ctrl.set_real(REF_OUT, ref.get(REF_OUT))
    plant.set_real(["fe1", "fe2", "u1", "u2"], [*env.get(["fe1", "fe2"]), *ctrl.get(["u1", "u2"])])
    for f in (sig, ref, plant, env, ctrl):
        f.slave.exitInitializationMode()
    states, us = np.zeros((n + 1, 4)), np.zeros((n, 2))
    for k in range(n + 1):
        t = k * H
        x = plant.get(pos)
        states[k] = x
        if k == n:
            break
        ctrl.set_real(pos, x)
        ctrl.set_real(REF_OUT, ref.get(REF_OUT))
        ctrl.slave.doStep(t, H)
        env.set_real(pos, x)
        env.slave.doStep(t, H)
        us[k] = u = ctrl.get(["u1", "u2"])
        plant.set_real(["u1", "u2", "fe1", "fe2"], [*u, *env.get(["fe1", "fe2"])])
        plant.slave.doStep(t, H)
        ref.set_real(["r1", "r2"], sig.get(["r1", "r2"]))
        ref.slave.doStep(t, H)
        sig.slave.doStep(t, H)
    tr = simulate(Scenario(stop_time=stop))
    assert np.abs(states - tr.state).max() <= TOL
    assert np.abs(us - tr.u[:n]).max() <= TOL
    assert np.abs(tr.state[:, 0]).max() > 1e-3  # the path did move
