"""The native archives ``engraving_native.ssp`` (FMI 2.0) and ``engraving_native_fmi3.ssp`` (FMI
3.0): the master's engraving run with them equals the run with the Python FMUs (Gauss-Seidel,
20 s at 1 ms), libcosim (FMI 2.0 only) and ecos run them as the master's Jacobi mode does (the FMI
3.0 system is SSP 2.0, which ecos refuses: it runs the system's SSP 1.0 twin), and an FMI 3.0
failure is reported naming component, FMI 3.0 function and time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from engraving_engines import STOP, N, X, ecos_positions, libcosim_positions
from ssp_twins import fmi3_ssp1_twin

from escmrac.masters.cosim.execution import SimulationError, run_ssp


@pytest.mark.slow
@pytest.mark.parametrize("parameter_set", ["paper-simulation", "siso"])
def test_native_archives_equal_the_python_fmus(parameter_set, built_ssp, built_native_ssp):
    python = run_ssp(built_ssp, parameter_set, stop_time=STOP)
    assert python.complete and len(python.time) == N + 1
    assert np.max(np.abs(python["Plant.x1"])) > 1e-4  # the tool moved into the material
    for version, archive in built_native_ssp.items():
        native = run_ssp(archive, parameter_set, stop_time=STOP)
        assert native.complete and np.array_equal(native.time, python.time)
        dx = max(float(np.max(np.abs(native[k] - python[k]))) for k in X)
        assert dx <= 1e-10, f"FMI {version}: max |dx| = {dx:.3g} m"  # goal 1e-12 (docs/fmus.md: measured)
        for key in python.values:
            assert np.allclose(native[key], python[key], rtol=1e-9, atol=1e-12), (version, key)


@pytest.mark.slow
@pytest.mark.parametrize("engine,version", [("libcosim", 2), ("ecos", 2), ("ecos", 3)])
def test_engines_run_the_native_archives_as_the_jacobi_mode(
    engine, version, built_native_ssp, native_fmus, tmp_path
):
    archive = built_native_ssp[version]
    r = run_ssp(archive, "paper-simulation", stop_time=STOP, algorithm="jacobi", record=X)
    ours = np.column_stack([r[n] for n in X])
    if version == 3:  # SSP 2.0: ecos reads 1.0 only, so it runs the 1.0 twin of the same system
        with pytest.raises(Exception, match="Unsupported SSP version: '2.0'"):
            ecos_positions(archive)
        archive = fmi3_ssp1_twin(native_fmus[("Plant", 3)].parent, tmp_path / "ssp1")
    theirs = {"libcosim": libcosim_positions, "ecos": ecos_positions}[engine](archive)
    assert ours.shape == theirs.shape == (N + 1, 2)
    assert np.max(np.abs(ours)) > 1e-4
    assert np.max(np.abs(ours - theirs)) <= 1e-9


@pytest.mark.parametrize("loop", ["kernel", "python"])
def test_an_fmi3_failure_names_component_function_and_time(loop, built_native_ssp):
    # a NaN in Plant.x1 after the step to t = 0.25 s: the controller holds its last force (an
    # alarm, a warning), the contact environment's fmi3SetFloat64 refuses it with fmi3Error
    from escmrac.masters.cosim.observers import Observer

    class Poison(Observer):
        every = 1

        def start(self, execution, n_steps):
            self.ex = execution

        def observe(self, k, t):
            if k == 250:
                self.ex.values[self.ex.index["Plant.x1"]] = math.nan

    with pytest.raises(SimulationError) as err:
        run_ssp(built_native_ssp[3], "paper-simulation", stop_time=1.0, observers=[Poison()], loop=loop)
    assert "component ContactEnvironment: fmi3SetFloat64 returned error at t = 0.25 s: " in str(err.value), (
        str(err.value)
    )


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_fmi3_kernel_and_python_loop_are_bit_identical(algorithm, built_native_ssp):
    # the kernel calls the FMI 3.0 functions from C, the Python loop through slave.Fmi3Call
    runs = [
        run_ssp(built_native_ssp[3], "paper-simulation", stop_time=2.0, algorithm=algorithm, loop=loop)
        for loop in ("kernel", "python")
    ]
    assert [r.metadata["loop"] for r in runs] == ["kernel", "python"]
    assert set(runs[0].values) == set(runs[1].values)
    for key in runs[0].values:
        assert np.array_equal(runs[0][key], runs[1][key]), key
    assert np.max(np.abs(runs[0]["Plant.x1"])) > 1e-4
