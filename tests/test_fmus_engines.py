"""The FMUs in two independent FMI engines: libcosim (libcosimpy) and ecos (ecospy).

Each FMU alone, with constant inputs set as initial values, must reproduce its model; the
five connected must reproduce a Jacobi-stepped loop of the model classes (both engines step
Jacobi: every component reads the others' outputs of the previous communication point).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from escmrac.controllers.escmrac import EscMracController, EscMracSettings
from escmrac.fmus.models.environment import LinearContact
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.models.reference import EngravingDemonstration, ReferenceModel

H = 1e-3
TOL = 1e-12


@pytest.fixture(scope="module")
def fmus(built_fmus):
    """The session's build (read only here; was a second build of the same five FMUs)."""
    return built_fmus


def run_libcosim(fmus, instances, connections, initial, stop, read):
    """Simulate with libcosim; returns {"inst::var": value} at `stop` for the names in `read`."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    vr = {
        i: {v.name: v.valueReference for v in read_model_description(fmus[i]).modelVariables}
        for i in instances
    }
    ex = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    index = {
        i: ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmus[i]), instance_name=i)) for i in instances
    }
    for src, dst in connections:
        (a, av), (b, bv) = src.split("::"), dst.split("::")
        ex.connect_real_variables(index[a], vr[a][av], index[b], vr[b][bv])
    for name, value in initial.items():
        i, v = name.split("::")
        assert ex.real_initial_value(index[i], vr[i][v], float(value))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    assert ex.simulate_until(target_time=int(round(stop * 1e9)))
    out = {}
    for name in read:
        i, v = name.split("::")
        out[name] = observer.last_real_values(index[i], [vr[i][v]])[0]
    return out


def run_ecos(fmus, instances, connections, initial, stop, read):
    pytest.importorskip("ecospy")
    from ecospy import EcosSimulation, EcosSimulationStructure

    ss = EcosSimulationStructure()
    for i in instances:
        ss.add_model(i, str(fmus[i]))
    for src, dst in connections:
        ss.make_real_connection(src, dst)
    if initial:
        ss.add_parameter_set("initial", {k: float(v) for k, v in initial.items()})
    sim = EcosSimulation(structure=ss, step_size=H)
    assert sim.init(parameter_set="initial" if initial else None)
    sim.step(int(round(stop / H)))
    assert sim.get_time() == pytest.approx(stop, abs=1e-9)
    out = {name: sim.get_real(name) for name in read}
    sim.terminate()
    return out


ENGINES = {"libcosim": run_libcosim, "ecos": run_ecos}


def _steps(stop):
    return int(round(stop / H))


def expected_single(name, stop):
    """{"inst::var": value} after stepping the wrapped model with the inputs held constant."""
    n = _steps(stop)
    if name == "ReferenceSignal":
        r = EngravingDemonstration()(n * H)
        return {}, {"ReferenceSignal::r1": r[0], "ReferenceSignal::r2": r[1]}
    if name == "ReferenceModel":
        r = np.array([2e-3, -1e-3])
        m = ReferenceModel()
        for _ in range(n):
            m.step(r, H)
        dx = m.derivative()
        return (
            {"ReferenceModel::r1": r[0], "ReferenceModel::r2": r[1]},
            {
                "ReferenceModel::x1_ref": m.state[0],
                "ReferenceModel::v2_ref": m.state[3],
                "ReferenceModel::a1_ref": dx[1],
            },
        )
    if name == "Plant":
        u, fe = np.array([0.01, -0.005]), np.array([0.002, 0.0])
        p = ImpedancePlant()
        for _ in range(n):
            p.step(u, fe, H)
        return (
            {"Plant::u1": u[0], "Plant::u2": u[1], "Plant::fe1": fe[0]},
            {"Plant::x1": p.state[0], "Plant::v2": p.state[3], "Plant::a1": p.acceleration()[0]},
        )
    if name == "ContactEnvironment":
        x = np.array([1e-3, 2e-3, -1e-3, 0.5e-3])
        f = LinearContact().force(x[[0, 2]], x[[1, 3]])
        names = ("x1", "v1", "x2", "v2")
        return (
            {f"ContactEnvironment::{k}": v for k, v in zip(names, x)},
            {"ContactEnvironment::fe1": f[0], "ContactEnvironment::fe2": f[1]},
        )
    # EscMracController with constant measurements: u at the last tick, after n − 1 updates
    state, ref, acc = [1e-3, 0.0, -5e-4, 0.0], [1.2e-3, 0.0, 0.0, 1e-4], [0.01, 0.0]
    c = EscMracController(EscMracSettings(h=H))
    for _ in range(n):
        out = c.step(state, ref, acc)
    inputs = dict(zip(("x1", "v1", "x2", "v2"), state)) | dict(
        zip(("x1_ref", "v1_ref", "x2_ref", "v2_ref"), ref)
    )
    inputs |= {"a1_ref": acc[0], "a2_ref": acc[1]}
    return (
        {f"EscMracController::{k}": v for k, v in inputs.items()},
        {
            "EscMracController::u1": out.u[0],
            "EscMracController::u2": out.u[1],
            "EscMracController::J": out.cost,
            "EscMracController::a_hat[2]": out.a_hat[2],
        },
    )


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    "name", ["ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment", "EscMracController"]
)
def test_each_fmu_steps_in_engine(fmus, engine, name):
    stop = 2.5 if name == "ReferenceSignal" else 0.3
    initial, expect = expected_single(name, stop)
    got = ENGINES[engine](fmus, [name], [], initial, stop, list(expect))
    for key, value in expect.items():
        assert abs(got[key] - value) <= TOL * max(1.0, abs(value)), (key, got[key], value)


LOOP = [("ReferenceSignal::r1", "ReferenceModel::r1"), ("ReferenceSignal::r2", "ReferenceModel::r2")]
LOOP += [
    (f"ReferenceModel::{n}", f"EscMracController::{n}")
    for n in ("x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref")
]
LOOP += [
    (f"Plant::{n}", f"{dst}::{n}")
    for n in ("x1", "v1", "x2", "v2")
    for dst in ("EscMracController", "ContactEnvironment")
]
LOOP += [(f"EscMracController::{n}", f"Plant::{n}") for n in ("u1", "u2")]
LOOP += [(f"ContactEnvironment::{n}", f"Plant::{n}") for n in ("fe1", "fe2")]


def jacobi_reference(stop):
    """The loop stepped Jacobi: all components read the outputs at t_k, then all advance."""
    sig, ref, plant = EngravingDemonstration(), ReferenceModel(), ImpedancePlant()
    env, ctrl = LinearContact(), EscMracController(EscMracSettings(h=H))
    r = sig(0.0)
    ref.r = r
    ref_out = (ref.state.copy(), ref.derivative()[[1, 3]])
    x = plant.state.copy()
    fe = env.force(x[[0, 2]], x[[1, 3]])
    out = ctrl.output(x, *ref_out)  # Initialization Mode outputs
    u = out.u
    for k in range(_steps(stop)):
        x = plant.state.copy()
        out = ctrl.step(x, *ref_out)
        fe_next = env.force(x[[0, 2]], x[[1, 3]])
        plant.step(u, fe, H)
        ref.step(r, H)
        ref_out = (ref.state.copy(), ref.derivative()[[1, 3]])
        r, u, fe = sig((k + 1) * H), out.u, fe_next
    return {
        "Plant::x1": plant.state[0],
        "Plant::x2": plant.state[2],
        "Plant::v1": plant.state[1],
        "EscMracController::J": out.cost,
        "EscMracController::u1": out.u[0],
        "EscMracController::a_hat[0]": out.a_hat[0],
        "ReferenceModel::x2_ref": ref.state[2],
    }


@pytest.mark.one_case_quick
@pytest.mark.parametrize("engine", ENGINES)
def test_closed_loop_in_engine_matches_jacobi_reference(fmus, engine):
    stop = 3.0  # through the first depth change and into the sweep
    expect = jacobi_reference(stop)
    assert abs(expect["Plant::x1"]) > 1e-3
    names = ["ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment", "EscMracController"]
    got = ENGINES[engine](fmus, names, LOOP, {}, stop, list(expect))
    for key, value in expect.items():
        assert abs(got[key] - value) <= TOL * max(1.0, abs(value)), (key, got[key], value)
