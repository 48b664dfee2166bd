"""The engraving system end to end: the master against the monolithic loop (Gauss-Seidel) and
against two independent FMI engines, libcosim and ecos (Jacobi), on the same ``engraving.ssp``."""

from __future__ import annotations

import numpy as np
import pytest

from escmrac.masters.cosim.execution import run_ssp

STOP, H = 20.0, 1e-3
N = int(round(STOP / H))
X = ["Plant.x1", "Plant.x2"]


@pytest.mark.one_case_quick
@pytest.mark.parametrize("parameter_set,run", [("paper-simulation", "mimo"), ("siso", "siso")])
def test_gauss_seidel_reproduces_the_monolithic_loop(gauss_seidel_run, monolithic_run, parameter_set, run):
    # Claimed exact (README: 0.0 m difference): the same float operations in the same order.
    r = gauss_seidel_run(parameter_set)
    tr = monolithic_run(run)
    assert r.complete and len(r.time) == N + 1
    assert np.array_equal(r.time, tr.time)
    for name, col in (("Plant.x1", 0), ("Plant.x2", 2)):
        assert np.array_equal(r[name], tr.state[:, col]), np.max(np.abs(r[name] - tr.state[:, col]))
    assert np.max(np.abs(tr.state[:, [0, 2]])) > 1e-3  # the motion is not trivial
    # recorded at t_k: u_{k-1}, the force the plant held over [t_{k-1}, t_k)
    assert np.array_equal(r["EscMracController.u1"][1:], tr.u[:-1, 0])
    order = r.metadata["step_order"]
    assert order.index("EscMracController") < order.index("Plant") > order.index("ContactEnvironment")
    assert order.index("ReferenceModel") < order.index("ReferenceSignal")


def libcosim_positions(ssp) -> np.ndarray:
    """x1, x2 at t_k, k = 0..N from libcosim's fixed-step (Jacobi) algorithm."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    # libcosim applies each component's first parameter set ("paper-simulation" in our .ssd) by default
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(H * 1e9)))
    plant = {s.name.decode(): s.index for s in ex.slave_infos()}["Plant"]
    ref = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
    obs = CosimObserver.create_time_series(buffer_size=N + 10)
    ex.add_observer(obs)
    for n in ("x1", "x2"):
        obs.start_time_series(plant, ref[n], CosimVariableType.REAL)
    if not ex.simulate_until(int(round(STOP * 1e9))):
        from libcosimpy._internal import get_last_error_message

        pytest.fail(
            f"libcosim stopped at t = {ex.status().current_time * 1e-9:.6f} s: {get_last_error_message()}"
        )
    cols = []
    for n in ("x1", "x2"):
        # libcosimpy trims one sample per zero step number: read steps 0..N-1, then step N alone
        _, steps, head = obs.time_series_real_samples(plant, ref[n], from_step=0, sample_count=N + 1)
        _, last_step, last = obs.time_series_real_samples(plant, ref[n], from_step=N, sample_count=1)
        assert list(steps) == list(range(N)) and list(last_step) == [N]
        cols.append(np.array(list(head) + list(last)))
    del ex
    return np.column_stack(cols)


def ecos_positions(ssp) -> np.ndarray:
    from ecospy import EcosSimulation

    out = np.zeros((N + 1, 2))
    with EcosSimulation(ssp_path=str(ssp), step_size=H) as sim:
        sim.init(parameter_set="paper-simulation")  # ecos applies a .ssv only when named
        out[0] = sim.get_real("Plant::x1"), sim.get_real("Plant::x2")
        for k in range(1, N + 1):
            sim.step(1)
            out[k] = sim.get_real("Plant::x1"), sim.get_real("Plant::x2")
        sim.terminate()
    return out


@pytest.mark.slow
def test_jacobi_agrees_with_libcosim_and_ecos(built_ssp, gauss_seidel_run):
    r = run_ssp(built_ssp, "paper-simulation", stop_time=STOP, algorithm="jacobi", record=X)
    ours = np.column_stack([r[n] for n in X])
    lc = libcosim_positions(built_ssp)
    ec = ecos_positions(built_ssp)
    assert ours.shape == lc.shape == ec.shape == (N + 1, 2)
    assert np.max(np.abs(ours - lc)) <= 1e-9
    assert np.max(np.abs(ours - ec)) <= 1e-9
    assert np.max(np.abs(ours)) > 1e-3
    # and Jacobi is a different scheme from Gauss-Seidel (one step of delay through controller
    # and environment), so the comparison above is not vacuous
    gs = gauss_seidel_run("paper-simulation")
    assert np.max(np.abs(np.column_stack([gs[n] for n in X]) - ours)) > 1e-9
