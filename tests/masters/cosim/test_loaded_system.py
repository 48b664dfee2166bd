"""A LoadedSystem runs a system many times on the same FMU instances (reset between runs), and each
run is bit-identical to a fresh `run_ssp` of the same run: on every shipped system that runs
without a device (FMI 2.0 and 3.0, native and Python FMUs, Gauss-Seidel and Jacobi), also when
runs with other parameters, start values, algorithms and step sizes come in between. An instance
whose reset fails, or does not bring back a fresh instance's values, is re-created."""

from __future__ import annotations

import numpy as np
import pytest

from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.cosim.loaded import LoadedSystem
from escmrac.masters.cosim.slave import Slave

RECORD = ["Plant.x1", "Plant.x2", "EscMracController.u1", "EscMracController.J"]

#: runs that follow each other on one loaded system; each differs from the one before (the plant
#: rests for the first second unless it starts off its reference, hence the start values)
RUNS = [
    {"Plant.x_start[1]": 1e-3},
    {"Plant.x_start[1]": 1.5e-3, "EscMracController.c[0]": 0.3, "EscMracController.g[0]": 5e8},
    {},  # at rest: a state left over from the runs before would show
    {"EscMracController.mimo": False, "Plant.x_start[2]": 2e-3},
    {"Plant.x_start[1]": 1e-3, "ContactEnvironment.k_e": 3.0},
]


def assert_identical(a, b):
    assert np.array_equal(a.time, b.time)
    assert a.values.keys() == b.values.keys()
    for k in a.values:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def check_sequence(ssp, parameter_set, stop, algorithms=("gauss-seidel",), record=RECORD, runs=RUNS):
    """Every run of `runs` on one loaded system against a fresh run_ssp; returns the results."""
    out = []
    with LoadedSystem(ssp, parameter_set, record=record) as system:
        for i, values in enumerate(runs):
            algorithm = algorithms[i % len(algorithms)]
            a = system.run(start_values=values, stop_time=stop, algorithm=algorithm)
            b = run_ssp(
                ssp, parameter_set, start_values=values, stop_time=stop, algorithm=algorithm, record=record
            )
            assert_identical(a, b)
            assert a.metadata["recreated"] == {}, a.metadata["recreated"]  # all reset, none re-created
            out.append(a)
        assert system.runs == len(runs) and system.recreated == []
    for before, after in zip(out, out[1:]):  # consecutive runs differ: a stale state would show
        assert any(not np.array_equal(before[k], after[k]) for k in before.values)
    return out


@pytest.mark.one_case_quick
@pytest.mark.parametrize(
    "fmi,algorithms",
    [(2, ("gauss-seidel",)), (2, ("jacobi",)), (3, ("gauss-seidel",)), (3, ("jacobi", "gauss-seidel"))],
)
def test_native_runs_on_a_loaded_system_equal_fresh_runs(built_native_ssp, fmi, algorithms):
    check_sequence(built_native_ssp[fmi], "paper-simulation", 3.0, algorithms)


@pytest.mark.slow
@pytest.mark.parametrize("algorithms", [("gauss-seidel",), ("jacobi",), ("gauss-seidel", "jacobi")])
def test_python_runs_on_a_loaded_system_equal_fresh_runs(built_ssp, algorithms):
    check_sequence(built_ssp, "paper-simulation", 0.6, algorithms)


@pytest.mark.slow
def test_unilateral_runs_on_a_loaded_system_equal_fresh_runs(built_ssp_unilateral):
    check_sequence(built_ssp_unilateral, "paper-simulation", 0.6, ("gauss-seidel", "jacobi"))


@pytest.mark.slow
def test_modelica_runs_on_a_loaded_system_equal_fresh_runs(fmu_dir, modelica_fmus, tmp_path):
    from fmu_files import copy_fmus

    from escmrac.masters.structure import packer

    copy_fmus([*fmu_dir.glob("*.fmu"), *modelica_fmus.values()], tmp_path)
    ssp = packer.build_modelica_ssp(tmp_path, tmp_path / "engraving_modelica.ssp")
    check_sequence(ssp, "paper-simulation", 0.4, ("gauss-seidel", "jacobi"), runs=RUNS[:3])


@pytest.mark.slow
def test_device_runs_on_a_loaded_system_equal_fresh_runs(fmu_dir, tmp_path):
    from escmrac.masters.structure.shipped import SYSTEM_DIR
    from escmrac.masters.structure.packer import build_ssp

    ssp = build_ssp(fmu_dir, tmp_path / "engraving_device.ssp", SYSTEM_DIR / "engraving_device.ssd")
    record = ["ThrustTubeDevice.x1", "EscMracController.u1", "EscMracController.J"]
    runs = [{}, {"EscMracController.c[0]": 0.3, "EscMracController.g[0]": 5e8}, {}]
    with LoadedSystem(ssp, "paper-experiment", record=record) as system:
        for values in runs:
            a = system.run(start_values=values, stop_time=3.0)
            assert_identical(
                a, run_ssp(ssp, "paper-experiment", start_values=values, stop_time=3.0, record=record)
            )
        assert system.recreated == []


def test_settings_change_between_runs(built_native_ssp):
    """Step size, stop time and start time of a run are its own; a bad one fails that run only."""
    ssp = built_native_ssp[2]
    with LoadedSystem(ssp, "paper-simulation", record=RECORD) as system:
        for kw in (
            {"stop_time": 1.0},
            {"stop_time": 2.0, "step_size": 5e-4},
            {"stop_time": 1.5, "start_time": 0.5},
        ):
            assert_identical(system.run(**kw), run_ssp(ssp, "paper-simulation", record=RECORD, **kw))
        with pytest.raises(ValueError, match="not a whole number of steps"):
            system.run(stop_time=1.00037)
        with pytest.raises(ValueError, match="no variable 'nope'"):
            system.run(start_values={"Plant.nope": 1.0}, stop_time=1.0)
        assert_identical(
            system.run(stop_time=1.0), run_ssp(ssp, "paper-simulation", record=RECORD, stop_time=1.0)
        )


def test_a_failed_run_leaves_the_next_run_fresh(built_native_ssp):
    """A run stopped by the divergence guard mid-run (the Sec. IV-B gains on the Sec. IV-A plant);
    the failure and the next run on the same instances are those of fresh runs."""
    from escmrac.masters.errors import SimulationError

    ssp = built_native_ssp[2]
    with LoadedSystem(ssp, "paper-experiment", record=RECORD) as system:
        with pytest.raises(SimulationError, match="divergence: ") as failed:
            system.run(stop_time=20.0)
        with pytest.raises(SimulationError, match="divergence: ") as fresh:
            run_ssp(ssp, "paper-experiment", stop_time=20.0, record=RECORD)
        assert str(failed.value) == str(fresh.value)
        assert_identical(failed.value.result, fresh.value.result)
        assert 0 < failed.value.result.time[-1] < 20
        values = {"Plant.x_start[1]": 1e-3}  # it diverges too, after 0.03 s
        a = system.run(start_values=values, stop_time=0.025)
        assert_identical(
            a, run_ssp(ssp, "paper-experiment", start_values=values, stop_time=0.025, record=RECORD)
        )
        assert system.recreated == []


# --- reset that fails or does not reset: the instance is re-created -------------------------------


def test_an_instance_whose_reset_fails_is_recreated(built_native_ssp, monkeypatch):
    ssp = built_native_ssp[2]
    real_reset = Slave.reset

    def reset(self):
        if self.name == "Plant":
            raise RuntimeError("fmi2Reset returned error (deliberately broken)")
        real_reset(self)

    monkeypatch.setattr(Slave, "reset", reset)
    with LoadedSystem(ssp, "paper-simulation", record=RECORD) as system:
        for values in RUNS[:3]:
            a = system.run(start_values=values, stop_time=2.0)
            assert_identical(
                a, run_ssp(ssp, "paper-simulation", start_values=values, stop_time=2.0, record=RECORD)
            )
        assert [(n, c) for n, c, _ in system.recreated] == [(2, "Plant"), (3, "Plant")]
        assert "reset failed" in system.recreated[0][2] and "deliberately broken" in system.recreated[0][2]
        assert a.metadata["recreated"] == {"Plant": system.recreated[-1][2]}


def forgetful_reset(monkeypatch, component: str, variable: str, value: float):
    """fmi2Reset that returns OK but leaves `variable` of `component` at `value` (a broken FMU)."""
    real_reset = Slave.reset

    def reset(self):
        real_reset(self)
        if self.name == component:
            self.fmu.setReal([self.variables[variable].valueReference], [value])

    monkeypatch.setattr(Slave, "reset", reset)


def test_an_instance_whose_reset_does_not_reproduce_a_fresh_one_is_recreated(built_native_ssp, monkeypatch):
    ssp = built_native_ssp[2]
    forgetful_reset(monkeypatch, "ContactEnvironment", "k_e", 7.0)
    with LoadedSystem(ssp, "paper-simulation", record=RECORD) as system:
        for values in ({}, {"ContactEnvironment.d_e": 0.5}, {}):
            a = system.run(start_values=values, stop_time=2.0)
            assert_identical(
                a, run_ssp(ssp, "paper-simulation", start_values=values, stop_time=2.0, record=RECORD)
            )
        assert [(n, c) for n, c, _ in system.recreated] == [
            (2, "ContactEnvironment"),
            (3, "ContactEnvironment"),
        ]
        assert "differ from a fresh instance" in system.recreated[0][2]


def test_without_the_check_a_forgetful_reset_would_change_the_results(built_native_ssp, monkeypatch):
    """The check above is what keeps those runs exact: trusting the same reset gives other results."""
    import escmrac.masters.cosim.execution as execution

    ssp = built_native_ssp[2]
    forgetful_reset(monkeypatch, "Plant", "x_start[1]", 2e-3)
    monkeypatch.setattr(execution, "_same_values", lambda a, b: True)
    with LoadedSystem(ssp, "paper-simulation", record=RECORD) as system:
        system.run(stop_time=2.0)
        a = system.run(stop_time=2.0)
        assert system.recreated == []
    b = run_ssp(ssp, "paper-simulation", stop_time=2.0, record=RECORD)
    assert not np.array_equal(a["Plant.x1"], b["Plant.x1"])


def test_python_fmu_reset_is_checked_too(built_ssp, monkeypatch):
    forgetful_reset(monkeypatch, "ContactEnvironment", "k_e", 7.0)
    with LoadedSystem(built_ssp, "paper-simulation", record=RECORD) as system:
        for _ in range(2):
            a = system.run(stop_time=0.3)
        assert [(n, c) for n, c, _ in system.recreated] == [(2, "ContactEnvironment")]
    assert_identical(a, run_ssp(built_ssp, "paper-simulation", stop_time=0.3, record=RECORD))


def test_closed_system_refuses_to_run(built_native_ssp):
    system = LoadedSystem(built_native_ssp[2], "paper-simulation", record=RECORD)
    system.run(stop_time=0.5)
    system.close()
    system.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        system.run(stop_time=0.5)


def test_an_fmu_error_on_a_loaded_system_keeps_its_text_whatever_took_the_logger_since(built_native_ssp):
    """fmpy's native logger proxy (FMI 2.0) has one process-wide slot. Other code in the process
    may point it elsewhere after a loaded system was made (fmpy's default callbacks do, as a
    newer run's logger did): the loaded system's FMU messages must still reach it, so that a
    refusal is reported with the FMU's own words."""
    import ctypes

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    from escmrac.masters.errors import SimulationError

    with LoadedSystem(built_native_ssp[2], "paper-simulation", record=RECORD) as system:
        system.run(stop_time=0.01)
        elsewhere = []
        other = fmi2CallbackFunctions()
        other.logger = keep = fmi2CallbackLoggerTYPE(
            lambda env, name, status, cat, msg: elsewhere.append(msg)
        )
        addLoggerProxy(ctypes.byref(other))  # as fmpy.fmi2 does for an FMU on its default callbacks
        singular = {f"Plant.M_d[{i},{j}]": 0.0 for i in (1, 2) for j in (1, 2)}
        with pytest.raises(SimulationError, match=r"M_d is singular") as failed:
            system.run(stop_time=0.01, start_values=singular)
        assert str(failed.value).startswith("component Plant: ") and elsewhere == [], elsewhere
        del keep
