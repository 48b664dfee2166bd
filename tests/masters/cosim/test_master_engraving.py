"""The engraving system end to end: the master against the monolithic loop (Gauss-Seidel) and
against two independent FMI engines, libcosim and ecos (Jacobi), on the same ``engraving.ssp``."""

from __future__ import annotations

import numpy as np
import pytest
from engraving_engines import STOP, N, X, ecos_positions, libcosim_positions

from escmrac.masters.cosim.execution import run_ssp


@pytest.mark.slow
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


@pytest.mark.long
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
