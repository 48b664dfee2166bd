"""The engraving system's positions x1, x2 at every step from two independent FMI engines,
libcosim and ecos (both Jacobi), run on an engraving archive: 20 s at 1 ms."""

from __future__ import annotations

import numpy as np
import pytest

STOP, H = 20.0, 1e-3
N = int(round(STOP / H))
X = ["Plant.x1", "Plant.x2"]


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
