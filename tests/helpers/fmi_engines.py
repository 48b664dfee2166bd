"""The FMUs in two independent FMI engines, libcosim (libcosimpy) and ecos (ecospy), and the
closed loop stepped Jacobi from the Python models: the reference the engine tests compare against."""

from __future__ import annotations

import pytest
from fmpy import read_model_description

from escmrac.controllers.escmrac import EscMracController, EscMracSettings
from escmrac.fmus.models.environment import LinearContact
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.models.reference import EngravingDemonstration, ReferenceModel


H = 1e-3
TOL = 1e-12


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


def steps(stop):
    return int(round(stop / H))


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
    for k in range(steps(stop)):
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
