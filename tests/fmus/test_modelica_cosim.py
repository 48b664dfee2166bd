"""The Modelica-built Plant and ContactEnvironment in the closed loop: escmrac's master, libcosim, ecos.

Reference: the same loop with the Python FMUs (engraving.ssp), which reproduces the monolithic
loop exactly (tests of the master). Measured here: max |x error| 5e-16 m over 20 s at 1 ms for
internal RK4 steps of 1, 0.5 and 0.25 ms (round-off; the RK4 order is shown open loop in
test_modelica_build).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymoca")

from escmrac.masters.structure import packer, writer

REC = ["Plant.x1", "Plant.x2"]


@pytest.fixture(scope="module")
def ssps(built_fmus, modelica_fmus, tmp_path_factory):
    """(engraving.ssp, engraving_modelica.ssp) packed from one folder of Python + Modelica FMUs
    (copies of the session's)."""
    from fmu_files import copy_fmus

    from escmrac.masters.structure.packer import build_ssp

    fmus = tmp_path_factory.mktemp("all_fmus")
    copy_fmus([*built_fmus.values(), *modelica_fmus.values()], fmus)
    out = tmp_path_factory.mktemp("ssp")
    return build_ssp(fmus, out / "engraving.ssp"), packer.build_modelica_ssp(
        fmus, out / "engraving_modelica.ssp"
    )


def test_committed_ssd_is_the_generated_one():
    assert writer.modelica_ssd_path().read_bytes() == writer.modelica_ssd()


@pytest.mark.long
@pytest.mark.slow
def test_closed_loop_reproduces_the_python_fmus(ssps):
    from escmrac.masters.cosim.execution import run_ssp

    python, modelica = ssps
    ref = run_ssp(python, "paper-simulation", record=REC)
    assert ref["Plant.x1"].shape == (20001,)
    errors = {}
    for step in (1e-3, 5e-4, 2.5e-4):
        got = run_ssp(modelica, "paper-simulation", record=REC, start_values={"Plant.solver_step": step})
        errors[step] = max(float(np.max(np.abs(got[k] - ref[k]))) for k in REC)
    print("closed loop, 20 s at 1 ms: max |x error| [m] per internal step:", errors)
    assert all(e <= 1e-6 for e in errors.values())
    assert max(errors.values()) <= 1e-12  # what is measured: round-off
    assert float(np.max(np.abs(ref["Plant.x2"]))) > 0.04  # the loop did engrave the 5 cm sweep


def _libcosim(ssp: Path, steps: int) -> np.ndarray:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(1e6))
    obs = CosimObserver.create_time_series(buffer_size=steps + 10)
    ex.add_observer(obs)
    idx = ex.slave_index_from_instance_name("Plant")
    vrs = {
        (v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
        for v in ex.slave_variables(idx)
    }
    cols = []
    for name in ("x1", "x2"):
        obs.start_time_series(idx, vrs[name], CosimVariableType.REAL)
    ex.step(steps)
    for name in ("x1", "x2"):
        _times, _step_numbers, values = obs.time_series_real_samples(idx, vrs[name], 1, steps)
        cols.append(np.asarray(values, float))
    return np.column_stack(cols)


def _ecos(ssp: Path, steps: int) -> np.ndarray:
    from ecospy import EcosSimulation

    rows = []
    with EcosSimulation(ssp_path=str(ssp), step_size=1e-3) as sim:
        sim.init(parameter_set="paper-simulation")
        for _ in range(steps):
            sim.step()
            rows.append((sim.get_real("Plant::x1"), sim.get_real("Plant::x2")))
    return np.array(rows)


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_closed_loop_runs_in_libcosim_and_ecos(ssps, engine):
    """Both engines step Jacobi: compare with escmrac's Jacobi run of the same archive."""
    from escmrac.masters.cosim.execution import run_ssp

    python, modelica = ssps
    steps = 5000  # 5 s: into the path, the sweep started
    want = run_ssp(modelica, "paper-simulation", record=REC, algorithm="jacobi", stop_time=steps * 1e-3)
    want = np.column_stack([want[k] for k in REC])[1:]  # after step k = 1..steps
    # In this process, after the other tests' FMUs. This used to run in a child process: libcosim's
    # worker threads calling the pythonfmu slaves crashed a pytest process that had run other FMUs.
    # The cause was pythonfmu 0.7.0's findClass defect (each fmi2Instantiate drops a borrowed
    # reference to the slave module's namespace; the Modelica slave modules hold about five), which
    # escmrac.fmus.slaves.base neutralises since (tests/fmus/test_fmus_memory.py; measured: with that
    # countermeasure removed the in-process Modelica state test segfaults, rc 139).
    got = {"libcosim": _libcosim, "ecos": _ecos}[engine](modelica, steps)
    assert got.shape == want.shape
    assert float(np.max(np.abs(got - want))) <= 1e-9
    py = run_ssp(python, "paper-simulation", record=REC, algorithm="jacobi", stop_time=steps * 1e-3)
    py = np.column_stack([py[k] for k in REC])[1:]
    assert float(np.max(np.abs(got - py))) <= 1e-6  # and the Python FMUs' Jacobi loop
    assert float(np.max(np.abs(got[:, 0]))) > 1e-3  # in the material
