"""Model Exchange FMUs as components (masters/cosim/model_exchange.py): the Reference FMUs
(FMI 2.0 and 3.0) integrated by the master's CVode between communication points, against fmusim's
Model Exchange run of the same FMU with its own CVode (an independent host; its default solver is
explicit Euler, so the tests ask for ``--solver cvode``), both at relative tolerance 1e-8.

Why the comparison tolerance is the solver's: both hosts run CVode (BDF, dense linear solver,
root finding on the event indicators) with relative tolerance 1e-8 and absolute tolerance 1e-8
times each state's nominal, so each is within about that of the exact solution, and the two are
within it of each other. Measured (2026-12-25): they agree to 5e-13 (BouncingBall's v, after 11
bounces), 2e-14 (VanDerPol) and 2e-16 (Dahlquist), as both take nearly the same internal steps;
the bound asserted is the tolerance itself, 1e-8, absolute (the values are of order 1). A missed
or misplaced event is far outside it: a bounce off by one communication step moves h by ~1e-2.
The tests skip with the reason where ../shared is absent.
"""

from __future__ import annotations

import json
import shutil
import zipfile

import numpy as np
import pytest
from reference_fmus import as_numbers, assert_equal_to_fmusim, fmusim_run, reference_fmu, write_ssd

from escmrac import cli
from escmrac.masters.cosim import model_exchange as me
from escmrac.masters.cosim.execution import Execution, run_ssp
from escmrac.masters.cosim.loaded import LoadedSystem
from escmrac.masters.errors import SimulationError
from escmrac.masters.structure import reader

RTOL = 1e-8
#: (start, stop, communication step) of each run
RUNS = {"BouncingBall": (0.0, 3.0, 0.01), "VanDerPol": (0.0, 20.0, 0.05), "Dahlquist": (0.0, 10.0, 0.1)}
#: largest |master - fmusim| allowed: the solver's tolerance (module docstring)
ATOL = RTOL
SOLVER = me.SolverSettings(relative_tolerance=RTOL)


def _me_system(tmp_path, version: int, name: str):
    fmu = reference_fmu(version, name)
    start, stop, step = RUNS[name]
    folder = write_ssd(
        tmp_path / "system",
        {name: fmu},
        start_time=start,
        stop_time=stop,
        step=step,
        implementation={name: "ModelExchange"},
    )
    return fmu, folder


def _fmusim_me(fmu, tmp_path, name: str):
    start, stop, step = RUNS[name]
    return fmusim_run(
        fmu, tmp_path / "fmusim.csv", start_time=start, stop_time=stop, step=step, cvode_tolerance=RTOL
    )


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", sorted(RUNS))
def test_reference_fmu_as_model_exchange_equals_fmusim(version, name, tmp_path):
    fmu, folder = _me_system(tmp_path, version, name)
    result = run_ssp(folder, solver=SOLVER, loop="kernel")
    assert result.complete, result.metadata["error"]
    meta = result.metadata
    assert meta["components"][name]["interface"] == "ModelExchange"
    assert meta["loop"] == "python" and name in meta["loop_reason"]
    want = _fmusim_me(fmu, tmp_path, name)
    compared = assert_equal_to_fmusim(result, want, name, rtol=0.0, atol=ATOL)
    assert compared == len(want) - 1 > 0  # every variable fmusim recorded
    if name == "BouncingBall":  # the bounces are state events, each iterated and restarted
        events = meta["components"][name]["events"]
        assert events["state"] >= 5, events
        assert meta["components"][name]["solver_restarts"] > events["state"]


@pytest.mark.parametrize("version", (2, 3))
def test_time_events_equal_fmusim(version, tmp_path):
    """Stair: no continuous state, a time event every second (nextEventTime) that counts up; the
    communication step 0.3 s puts the events between communication points. (At t = 9 s, counter
    10, it asks to terminate: the run stops before.)"""
    fmu = reference_fmu(version, "Stair")
    folder = write_ssd(
        tmp_path / "system", {"S": fmu}, stop_time=8.7, step=0.3, implementation={"S": "ModelExchange"}
    )
    result = run_ssp(folder)
    assert result.complete, result.metadata["error"]
    want = fmusim_run(fmu, tmp_path / "f.csv", stop_time=8.7, step=0.3, cvode_tolerance=RTOL)
    np.testing.assert_array_equal(result["S.counter"], as_numbers(want["counter"]))
    assert result.metadata["components"]["S"]["events"]["time"] == 8
    assert np.ptp(result["S.counter"]) == 8  # it did count


def test_a_request_to_terminate_fails_the_run_naming_it(tmp_path):
    fmu = reference_fmu(3, "Stair")
    folder = write_ssd(
        tmp_path / "system", {"S": fmu}, stop_time=10.0, step=0.5, implementation={"S": "ModelExchange"}
    )
    terminated = r"component S: .* at t = 8.5 s: the FMU asked to terminate at t = 9 s"
    with pytest.raises(SimulationError, match=terminated):
        run_ssp(folder)


def test_co_simulation_stays_the_default_and_model_exchange_is_chosen_by_name(tmp_path):
    fmu = reference_fmu(3, "BouncingBall")
    folder = write_ssd(tmp_path / "system", {"B": fmu}, stop_time=1.0, step=0.01, implementation={"B": "any"})
    cs = run_ssp(folder)
    assert cs.metadata["components"]["B"]["interface"] == "CoSimulation"
    chosen = run_ssp(folder, model_exchange=["B"], solver=SOLVER)
    assert chosen.metadata["components"]["B"]["interface"] == "ModelExchange"
    # the same ball, two integrators: BouncingBall's CS steps by explicit Euler at 1e-3 s
    np.testing.assert_allclose(chosen["B.h"], cs["B.h"], atol=0.02)
    with pytest.raises(ValueError, match="unknown component"):
        run_ssp(folder, model_exchange=["nobody"])


def test_model_exchange_and_co_simulation_components_connected(tmp_path):
    """BouncingBall (ME) -> Feedthrough (CS) -> Feedthrough (ME), and Stair (CS) counting into the
    ME Feedthrough's Int32 input, a discrete input it takes in Event Mode: every value arrives."""
    fmus = {
        "Ball": reference_fmu(3, "BouncingBall"),
        "FtCs": reference_fmu(3, "Feedthrough"),
        "FtMe": reference_fmu(3, "Feedthrough"),
        "Stair": reference_fmu(3, "Stair"),
    }
    folder = write_ssd(
        tmp_path / "system",
        fmus,
        [
            ("Ball.h", "FtCs.Float64_continuous_input"),
            ("FtCs.Float64_continuous_output", "FtMe.Float64_continuous_input"),
            ("Stair.counter", "FtMe.Int32_input"),
        ],
        stop_time=3.0,
        step=0.01,
        implementation={"Ball": "ModelExchange", "FtMe": "ModelExchange"},
    )
    result = run_ssp(folder, solver=SOLVER)
    assert result.complete, result.metadata["error"]
    alone = run_ssp(_me_system(tmp_path / "alone", 3, "BouncingBall")[1], solver=SOLVER)
    np.testing.assert_array_equal(result["Ball.h"], alone["BouncingBall.h"])
    order = result.metadata["step_order"]
    # each Feedthrough's output is its input, its source's value as the step order lets it read
    np.testing.assert_array_equal(
        result["FtCs.Float64_continuous_output"], _as_read(result["Ball.h"], order, "Ball", "FtCs")
    )
    np.testing.assert_array_equal(
        result["FtMe.Float64_continuous_output"], result["FtCs.Float64_continuous_output"]
    )
    np.testing.assert_array_equal(
        result["FtMe.Int32_output"], _as_read(result["Stair.counter"], order, "Stair", "FtMe")
    )
    assert result.metadata["components"]["FtMe"]["events"]["input"] >= 2
    jacobi = run_ssp(folder, solver=SOLVER, algorithm="jacobi")  # every input from the last step
    np.testing.assert_array_equal(jacobi["Ball.h"], alone["BouncingBall.h"])
    delayed = np.r_[alone["BouncingBall.h"][:1], alone["BouncingBall.h"][:-1]]
    np.testing.assert_array_equal(jacobi["FtCs.Float64_continuous_output"], delayed)


def test_a_state_set_again_gives_the_same_step_across_a_bounce(tmp_path):
    """get/set FMU state (what solving an algebraic loop does) includes the adapter's time and
    restarts CVode: the same step from the same state gives the same values, to the bit when both
    start from a set state; and the bounce at t = 0.45 s is inside the step."""
    _, folder = _me_system(tmp_path, 3, "BouncingBall")
    with reader.open_system(folder) as system, Execution(system, solver=SOLVER) as ex:
        ex.initialize()
        for _ in range(40):
            ex.step()
        ball, t = ex.slaves["BouncingBall"], ex.time
        vrs = [ball.variables[v].valueReference for v in ("h", "v")]
        state = ball.get_state()
        after = []
        for _ in range(3):
            assert ball.do_step(ball.c, t, 0.2) == 0
            after.append(ball.fmu.getFloat64(vrs))
            ball.set_state(state)
        ball.free_state(state)
    assert after[2] == after[1]
    np.testing.assert_allclose(after[0], after[1], atol=1e-7)
    assert after[0][1] > 0  # going up again: it bounced


def _stepped(folder, steps: int, completed=None, **kw):
    """h of BouncingBall at each communication point, its fmi2CompletedIntegratorStep replaced by
    ``completed`` (a step event on demand: the Reference FMUs ask for none)."""
    with reader.open_system(folder) as system, Execution(system, solver=SOLVER, **kw) as ex:
        ball = ex.slaves["BouncingBall"]
        if completed is not None:
            ball.fmu.completedIntegratorStep = completed
        ex.initialize()
        h = [ex.value("BouncingBall.h")]
        for _ in range(steps):
            ex.step()
            h.append(ex.value("BouncingBall.h"))
        return np.array(h), dict(ball.counts)


def test_step_events_are_iterated_and_a_request_to_terminate_fails_the_step(tmp_path):
    fmu, folder = _me_system(tmp_path, 2, "BouncingBall")
    want = as_numbers(_fmusim_me(fmu, tmp_path, "BouncingBall")["h"])
    calls = []

    def every_step_an_event(*args):
        calls.append(args)
        return True, False  # enterEventMode, terminateSimulation

    h, counts = _stepped(folder, len(want) - 1, every_step_an_event)
    assert counts["step"] == len(calls) >= len(want) - 1
    # an event iteration that changes nothing, then CVode restarted (as after every event): the
    # same ball, but each restart begins again with CVode's first-order start and its error
    # estimate from scratch, which costs up to a few times rtol each (measured: 8e-6 after 312
    # restarts, where the 12 restarts of the bounces alone give 5e-13); bound: 10 rtol a restart
    assert counts["restarts"] > counts["step"]
    np.testing.assert_allclose(h, want, rtol=0, atol=10 * RTOL * counts["restarts"])
    with pytest.raises(SimulationError, match="asked to terminate"):
        _stepped(folder, 10, lambda *args: (False, True))


def _as_read(values, order, src: str, dst: str):
    """A source's recorded values as its destination reads them under Gauss-Seidel: at the same
    communication point if the source steps first, else one step late (an output without direct
    feedthrough does not order its reader)."""
    return values if order.index(src) < order.index(dst) else np.r_[values[:1], values[:-1]]


@pytest.mark.parametrize("version", (2, 3))
def test_a_loaded_system_runs_model_exchange_again_the_same(tmp_path, version, monkeypatch):
    """FMI 2.0 too: the FMI 2.0 Reference FMUs refuse the loaded system's snapshot right after
    instantiation (fmi2GetReal before Initialization Mode) and every call after it, so that
    instance is replaced by a new one, re-created for each run, and never asked again."""
    _, folder = _me_system(tmp_path, version, "BouncingBall")
    shutil.make_archive(str(tmp_path / "bb"), "zip", folder)
    (tmp_path / "bb.zip").rename(tmp_path / "bb.ssp")
    snapshots = []
    real_snapshot = me.ModelExchangeSlave.snapshot
    monkeypatch.setattr(
        me.ModelExchangeSlave, "snapshot", lambda slave: snapshots.append(1) or real_snapshot(slave)
    )
    with LoadedSystem(tmp_path / "bb.ssp") as system:
        first, second, third = system.run(), system.run(), system.run()
    # FMI 2.0: the one refused snapshot; FMI 3.0: after instantiation, then after each reset
    assert len(snapshots) == (1 if version == 2 else 3)
    np.testing.assert_array_equal(third["BouncingBall.h"], first["BouncingBall.h"])
    meta = [r.metadata["components"]["BouncingBall"] for r in (first, second)]
    assert meta[0]["interface"] == "ModelExchange"
    assert meta[0]["events"] == meta[1]["events"] and meta[0]["events"]["state"] > 0  # each run's own
    for key in first.values:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)


def _without(fmu, tmp_path, *elements: str):
    """A copy of ``fmu`` whose modelDescription.xml lacks the interface ``elements``."""
    import re  # only this helper edits XML text

    out = tmp_path / f"No{'_'.join(elements)}.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                for element in elements:
                    pattern = rf"<{element}\b[^>]*/>|<{element}\b.*?</{element}>"
                    text = re.sub(pattern, "", text, count=1, flags=re.S)
                data = text.encode("utf-8")
            dst.writestr(item, data)
    return out


def test_an_fmu_with_neither_interface_is_a_clear_error(tmp_path):
    fmu = _without(reference_fmu(2, "Dahlquist"), tmp_path, "ModelExchange", "CoSimulation")
    folder = write_ssd(tmp_path / "system", {"D": fmu}, stop_time=1.0, step=0.1, implementation={"D": "any"})
    with pytest.raises(ValueError, match="neither a CoSimulation nor a ModelExchange interface"):
        run_ssp(folder)


def test_model_exchange_asked_of_an_fmu_without_it_is_a_clear_error(tmp_path):
    fmu = _without(reference_fmu(3, "Dahlquist"), tmp_path, "ModelExchange")
    folder = write_ssd(
        tmp_path / "system", {"D": fmu}, stop_time=1.0, step=0.1, implementation={"D": "ModelExchange"}
    )
    with pytest.raises(ValueError, match="implementation='ModelExchange', but FMU .* has no ModelExchange"):
        run_ssp(folder)
    with pytest.raises(ValueError, match="has no ModelExchange interface"):
        run_ssp(write_ssd(tmp_path / "s2", {"D": fmu}, stop_time=1.0, step=0.1), model_exchange=["D"])


def test_solver_settings_are_checked():
    for bad in ({"relative_tolerance": 0.0}, {"relative_tolerance": 2.0}, {"max_step": 0.0}):
        with pytest.raises(ValueError, match="solver"):
            me.SolverSettings(**bad)


def test_the_command_line_chooses_model_exchange_and_its_tolerance(tmp_path):
    fmu = reference_fmu(2, "BouncingBall")
    folder = write_ssd(tmp_path / "system", {"B": fmu}, stop_time=1.0, step=0.01, implementation={"B": "any"})
    out = tmp_path / "run"
    argv = ["run", str(folder), "--model-exchange", "B", "--solver-tolerance", "1e-7", "-o", str(out), "-q"]
    assert cli.main(argv) == 0
    meta = json.loads((out / "results.json").read_text())
    meta = meta.get("metadata", meta)
    assert meta["components"]["B"]["interface"] == "ModelExchange"
    assert meta["components"]["B"]["solver"]["relative_tolerance"] == 1e-7
    assert meta["loop"] == "python"
    assert cli.main([*argv[:2], "--model-exchange", "Nobody", "-o", str(out), "-q"]) != 0
