"""The execution on small real FMUs (built with the project's pythonfmu base: conftest.py's
toy_fmus): stepping semantics, multi-rate, integer ticks, linear transformations, initialization
exchange, errors and partial results, recorder and timer protocol, and the same through
``escmrac run``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from toy_system import system

from escmrac.masters.cosim.algorithm import AlgebraicLoopError
from escmrac.masters.cosim.execution import SimulationError, run_system
from escmrac.masters.results.files import read_csv, read_results, write_results


def test_time_is_integer_ticks_not_accumulated(toy_fmus):
    n, h = 3000, 0.1
    s = system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=n * h, step=h)
    r = run_system(s, record=["A.t_last", "A.n"])
    k = np.arange(n + 1)
    assert np.array_equal(r.time, k * h)  # recorded sample times from ticks
    assert np.array_equal(r["A.t_last"][1:], (k[1:] - 1) * h)  # doStep(t_k) got exactly k h
    acc = 0.0
    for _ in range(n - 1):
        acc += h
    assert acc != (n - 1) * h  # ... which accumulating would not have given
    assert np.array_equal(r["A.n"], k)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_multi_rate_steps_a_component_every_m_ticks_with_m_h_and_holds_its_outputs(toy_fmus, algorithm):
    s = system(toy_fmus, [("F", "ToyClock", {}, 1), ("S", "ToyClock", {}, 3)], [], stop=1.0, step=0.1)
    r = run_system(s, start_values={"F.u": 1.0, "S.u": 1.0}, algorithm=algorithm)
    k = np.arange(11)
    # stepped at k = 0, 3, 6, 9; each step's end-of-step values appear when t reaches its end
    n_slow = k // 3
    assert np.array_equal(r["S.n"], n_slow)
    assert np.array_equal(r["S.t_last"][3:], (3 * (n_slow[3:] - 1)) * 0.1)  # exactly k h
    assert np.allclose(r["S.h_last"][3:], 0.3, rtol=0, atol=1e-15)
    assert np.allclose(r["S.y"], 0.3 * n_slow, rtol=0, atol=1e-12)  # = t at its own time points
    assert np.allclose(r["F.y"], 0.1 * k, rtol=0, atol=1e-12)
    assert r.metadata["components"]["S"]["step_multiple"] == 3


def test_slow_component_samples_its_inputs_at_its_own_steps(toy_fmus):
    # S (every 2nd tick, step 2h) integrates F.y = t: at its steps t_j it reads F.y(t_j) = j h,
    # and the result of the step from t_j is visible from t_j + 2h on
    h, n = 0.1, 9
    s = system(
        toy_fmus,
        [("F", "ToyClock", {}, 1), ("S", "ToyClock", {}, 2)],
        [("F", "y", "S", "u")],
        stop=n * h,
        step=h,
    )
    r = run_system(s, start_values={"F.u": 1.0})
    expect = [sum(2 * h * (j * h) for j in range(0, k - 1, 2)) for k in range(n + 1)]
    assert np.allclose(r["S.y"], expect, rtol=0, atol=1e-12)


def test_slow_sampled_output_is_held_from_its_step_on(toy_fmus):
    # slow gain G (every 3rd tick) samples the clock; its feedthrough output y = 10 x(t_j) is
    # published at t_j and held; a fast reader R integrates it
    h, n = 0.1, 9
    comps = [("A", "ToyClock", {}, 1), ("G", "ToyGain", {"k": 10.0}, 3), ("R", "ToyClock", {}, 1)]
    r = run_system(
        system(toy_fmus, comps, [("A", "y", "G", "u"), ("G", "y", "R", "u")], stop=n * h, step=h),
        start_values={"A.u": 1.0},
        record=["G.y", "R.y"],
    )
    held = np.array([10.0 * h * (k - k % 3) for k in range(n)])  # value R reads at t_k
    assert np.allclose(r["R.y"], np.concatenate([[0.0], np.cumsum(h * held)]), rtol=0, atol=1e-12)


def test_linear_transformation_and_unit_factor_are_applied_exactly(toy_fmus):
    # A.y in m -> G.u in mm with an extra offset: u = 1000 y + 5; G: y = 2 u - 1
    s = system(
        toy_fmus,
        [("A", "ToyClock", {"y_start": 0.25}, 1), ("G", "ToyGain", {"k": 2.0, "b": -1.0}, 1)],
        [("A", "y", "G", "u", 1000.0, 5.0)],
        stop=0.5,
        step=0.1,
    )
    r = run_system(s, start_values={"A.u": 0.5})
    y = r["A.y"]
    # G (feedthrough) steps before A (its source is end-of-step): it reads A.y at t_k
    assert np.array_equal(r["G.y"][0], 2.0 * (1000.0 * 0.25 + 5.0) - 1.0)
    assert np.array_equal(r["G.y"][1:], 2.0 * (1000.0 * y[:-1] + 5.0) - 1.0)


def test_gauss_seidel_reads_feedthrough_outputs_of_this_step_and_jacobi_of_the_last(toy_fmus):
    # integrator A -> sampled gain G (feedthrough) -> integrator C
    comps = [("A", "ToyClock", {}, 1), ("G", "ToyGain", {"k": 3.0}, 1), ("C", "ToyClock", {}, 1)]
    conns = [("A", "y", "G", "u"), ("G", "y", "C", "u")]
    h, n = 0.1, 8
    gs = run_system(system(toy_fmus, comps, conns, stop=n * h, step=h), start_values={"A.u": 1.0})
    ja = run_system(
        system(toy_fmus, comps, conns, stop=n * h, step=h), start_values={"A.u": 1.0}, algorithm="jacobi"
    )
    a = h * np.arange(n + 1)  # A.y_k
    c_gs = np.concatenate([[0.0], np.cumsum(h * 3.0 * a[:-1])])  # C integrates g_k = 3 y_k
    g_prev = np.concatenate([[3.0 * a[0]], 3.0 * a[:-2]])  # Jacobi: C sees g of the step before
    c_ja = np.concatenate([[0.0], np.cumsum(h * g_prev)])
    assert np.allclose(gs["C.y"], c_gs, rtol=0, atol=1e-12)
    assert np.allclose(ja["C.y"], c_ja, rtol=0, atol=1e-12)
    assert not np.allclose(c_gs, c_ja)
    assert gs.metadata["step_order"].index("G") < gs.metadata["step_order"].index("C")


def test_cut_soft_constraint_reads_the_start_of_step_value(toy_fmus):
    # two integrators feeding each other: whichever order, each must read the other's x_k
    comps = [("A", "ToyClock", {"y_start": 1.0}, 1), ("B", "ToyClock", {"y_start": 2.0}, 1)]
    conns = [("A", "y", "B", "u"), ("B", "y", "A", "u")]
    h, n = 0.1, 10
    r = run_system(system(toy_fmus, comps, conns, stop=n * h, step=h))
    a, b = [1.0], [2.0]
    for _ in range(n):
        a, b = a + [a[-1] + h * b[-1]], b + [b[-1] + h * a[-1]]
    assert np.allclose(r["A.y"], a, rtol=0, atol=1e-12) and np.allclose(r["B.y"], b, rtol=0, atol=1e-12)


def test_initial_outputs_are_exchanged_in_dependency_order(toy_fmus):
    # G2 listed first but fed by G1, fed by the clock: one pass in the wrong order would leave G2 stale
    comps = [
        ("G2", "ToyGain", {"k": 10.0}, 1),
        ("G1", "ToyGain", {"k": 2.0, "b": 1.0}, 1),
        ("A", "ToyClock", {"y_start": 3.0}, 1),
    ]
    conns = [
        ("G1", "y", "G2", "u"),
        ("A", "y", "G1", "u"),
        ("G1", "i_out", "G2", "i_in"),
        ("A", "n", "G1", "i_in"),
    ]
    r = run_system(
        system(toy_fmus, comps, conns, stop=0.2, step=0.1), start_values={"G1.b": 1.0, "A.n_start": 3}
    )
    assert r["G1.y"][0] == 7.0 and r["G2.y"][0] == 70.0
    assert r["G1.i_out"][0] == 6 and r["G2.i_out"][0] == 12  # integers cross connections too, in order


def test_integer_connections_carry_values(toy_fmus):
    comps = [("A", "ToyClock", {}, 1), ("G", "ToyGain", {}, 1)]
    r = run_system(system(toy_fmus, comps, [("A", "n", "G", "i_in")], stop=0.5, step=0.1))
    assert np.array_equal(r["G.i_out"][1:], 2 * np.arange(5))  # G reads A.n at t_k


def test_algebraic_loop_is_refused_before_anything_runs(toy_fmus):
    comps = [("G1", "ToyGain", {}, 1), ("G2", "ToyGain", {}, 1)]
    with pytest.raises(AlgebraicLoopError, match=r"G1\.y -> G2\.u.*G2\.y -> G1\.u"):
        run_system(
            system(toy_fmus, comps, [("G1", "y", "G2", "u"), ("G2", "y", "G1", "u")]), loop_tolerance=None
        )
    # Jacobi has no such constraint (every link is delayed)
    r = run_system(
        system(toy_fmus, comps, [("G1", "y", "G2", "u"), ("G2", "y", "G1", "u")]), algorithm="jacobi"
    )
    assert r.complete


def test_fmu_error_stops_the_run_naming_component_and_time_keeps_partial_results(toy_fmus, tmp_path):
    s = system(toy_fmus, [("Ok", "ToyClock", {}, 1), ("Bad", "ToyClock", {"fail_at": 0.35}, 1)], [], stop=1.0)
    with pytest.raises(SimulationError) as err:
        run_system(s, start_values={"Bad.u": 1.0})
    msg = str(err.value)
    assert "component Bad" in msg and "fmi2DoStep" in msg and "t = 0.4 s" in msg and "fail_at" in msg
    part = err.value.result
    assert part.metadata["status"] == "failed" and part.metadata["error"] == msg
    assert np.allclose(part.time, [0.0, 0.1, 0.2, 0.3, 0.4]) and part.metadata[
        "time_reached"
    ] == pytest.approx(0.4)
    assert not part.complete
    paths = write_results(part, tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "results.partial.json",
        "results.partial.npz",
    ]
    assert json.loads(Path(paths["json"]).read_text())["status"] == "failed"


def test_fmus_are_extracted_once_per_process_and_removed_by_clear(toy_fmus, tmp_path, monkeypatch):
    import tempfile

    from escmrac.masters.cosim import fmu_cache

    import subprocess

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    (tmp_path / "tmp" / f"escmrac-fmus-{dead}-left").mkdir()  # a killed process's cache
    fmu_cache.clear_fmu_cache()
    s = system(
        toy_fmus, [("A", "ToyClock", {}, 1), ("B", "ToyClock", {}, 1), ("G", "ToyGain", {}, 1)], [], stop=0.2
    )
    for _ in range(3):
        run_system(s)
    (root,) = list((tmp_path / "tmp").iterdir())
    assert len(list(root.iterdir())) == 2  # one folder per distinct FMU, whatever the runs and instances
    fmu_cache.clear_fmu_cache()
    assert list((tmp_path / "tmp").iterdir()) == []
    assert run_system(s).complete  # extracts again after a clear
    fmu_cache.clear_fmu_cache()  # later tests extract into the ordinary temporary folder


def test_start_value_errors_are_one_clear_value_error(toy_fmus):
    s = system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=0.2)
    with pytest.raises(ValueError, match="component A: no variable 'nope'"):
        run_system(s, start_values={"A.nope": 1})
    with pytest.raises(ValueError, match="no component 'Z'"):
        run_system(s, start_values={"Z.u": 1})
    with pytest.raises(ValueError, match="cannot be set"):
        run_system(s, start_values={"A.y": 1})
    with pytest.raises(ValueError, match="bad value 'abc' for u"):
        run_system(s, start_values={"A.u": "abc"})
    with pytest.raises(ValueError, match="not a whole number of steps"):
        run_system(s, stop_time=0.25)


def test_recorder_interval_and_csv_header(toy_fmus, tmp_path):
    s = system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=1.2, step=0.1)
    r = run_system(s, record=["A.y", "A.n"], output_interval=0.3, start_values={"A.u": 2.0})
    assert np.allclose(r.time, [0.0, 0.3, 0.6, 0.9, 1.2])
    assert np.allclose(r["A.y"], 2.0 * r.time, atol=1e-12)
    paths = write_results(r, tmp_path, formats=("npz", "csv"))
    header = Path(paths["csv"]).read_text().splitlines()[0]
    assert header == "time,A.y,A.n"
    t, cols = read_csv(paths["csv"])
    assert np.array_equal(t, r.time) and np.array_equal(cols["A.y"], r["A.y"])  # repr-exact
    npz = np.load(paths["npz"])
    assert np.array_equal(npz["A.n"], r["A.n"])
    meta = json.loads(Path(paths["json"]).read_text())
    assert meta["status"] == "completed" and meta["samples"] == 5 and "fmpy" in meta["versions"]
    with pytest.raises(ValueError, match="not a positive multiple"):
        run_system(s, output_interval=0.25)


def test_timer_protocol(toy_fmus):
    class Recording:
        def __init__(self):
            self.calls = []

        def start(self, t0):
            self.calls.append(("start", t0))

        def sleep_until(self, t):
            self.calls.append(("sleep", t))

    timer = Recording()
    run_system(system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=0.5, step=0.1), timer=timer)
    assert timer.calls == [("start", 0.0)] + [("sleep", k * 0.1) for k in range(1, 6)]


def test_timer_error_keeps_results(toy_fmus):
    class Late:
        def start(self, t0):
            pass

        def sleep_until(self, t):
            if t > 0.25:
                raise RuntimeError("fell behind real time")

    with pytest.raises(RuntimeError, match="fell behind") as err:
        run_system(system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=1.0), timer=Late())
    assert err.value.result.metadata["status"] == "failed" and len(err.value.result.time) == 4


# --- the same through `escmrac run` ------------------------------------------------------------


def write_ssd(folder: Path, toy_fmus, components, connections, stop=1.0, step=0.1) -> Path:
    """A minimal SSP 1.0 .ssd of toy components (FMUs copied under resources/)."""
    import shutil

    (folder / "resources").mkdir(parents=True, exist_ok=True)
    for fmu in toy_fmus.values():
        shutil.copy(fmu, folder / "resources" / fmu.name)
    ports = {
        "ToyClock": [("u", "input", "Real"), ("y", "output", "Real"), ("n", "output", "Integer")],
        "ToyGain": [("u", "input", "Real"), ("y", "output", "Real")],
    }
    elems = []
    for name, fmu, params in components:
        conns = "".join(
            f'<ssd:Connector name="{p}" kind="{k}"><ssc:{t}/></ssd:Connector>' for p, k, t in ports[fmu]
        )
        binding = ""
        if params:
            values = "".join(
                f'<ssv:Parameter name="{p}"><ssv:Real value="{v!r}"/></ssv:Parameter>'
                for p, v in params.items()
            )
            binding = (
                f"<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
                f'<ssv:ParameterSet version="1.0" name="inline"><ssv:Parameters>{values}'
                f"</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
                f"</ssd:ParameterBindings>"
            )
        elems.append(
            f'<ssd:Component name="{name}" source="resources/{fmu}.fmu" implementation="CoSimulation">'
            f"<ssd:Connectors>{conns}</ssd:Connectors>{binding}</ssd:Component>"
        )
    links = "".join(
        f'<ssd:Connection startElement="{a}" startConnector="{x}" endElement="{b}" endConnector="{y}"/>'
        for a, x, b, y in connections
    )
    text = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="toy">'
        f'<ssd:System name="toy"><ssd:Elements>{"".join(elems)}</ssd:Elements>'
        + (f"<ssd:Connections>{links}</ssd:Connections>" if links else "")
        + "</ssd:System>"
        f'<ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}"><ssd:Annotations>'
        '<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
        f'<osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm></ssc:Annotation>'
        "</ssd:Annotations></ssd:DefaultExperiment></ssd:SystemStructureDescription>\n"
    )
    path = folder / "SystemStructure.ssd"
    path.write_text(text)
    return path


def cli(*args) -> int:
    from escmrac.cli import main

    return main([str(a) for a in args])


def test_cli_failed_run_exits_1_with_one_line_and_keeps_partial_results(toy_fmus, tmp_path, capsys):
    ssd = write_ssd(tmp_path / "sys", toy_fmus, [("Bad", "ToyClock", {"fail_at": 0.35})], [])
    out = tmp_path / "out"
    assert cli("run", ssd, "-o", out, "-q", "-s", "Bad.u=1") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("escmrac run: error: component Bad: fmi2DoStep")
    assert "Traceback" not in err[0] and "results.partial.npz" in err[0]
    assert not (out / "results.npz").exists()
    t, cols = read_results(out / "results.partial.npz")
    assert np.allclose(t, [0, 0.1, 0.2, 0.3, 0.4]) and np.allclose(cols["Bad.y"], t)


def test_cli_a_run_after_a_failed_one_leaves_one_result_set_and_says_so(toy_fmus, tmp_path, capsys):
    out = tmp_path / "out"
    bad = write_ssd(tmp_path / "bad", toy_fmus, [("Bad", "ToyClock", {"fail_at": 0.35})], [])
    assert cli("run", bad, "-o", out, "-q", "-s", "Bad.u=1") == 1
    good = write_ssd(tmp_path / "good", toy_fmus, [("Bad", "ToyClock", {})], [])
    capsys.readouterr()
    assert cli("run", good, "-o", out, "-q", "-s", "Bad.u=1") == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"escmrac run: removed stale result files from {out}: results.partial.json, results.partial.npz"
    ], err
    assert sorted(p.name for p in out.iterdir()) == ["results.json", "results.npz"]
    meta = json.loads((out / "results.json").read_text())
    assert meta["units"]["time"] == "s" and set(meta["units"]) == {
        "time",
        *read_results(out / "results.npz")[1],
    }


def test_cli_algebraic_loop_exits_1_naming_it_and_writes_nothing(toy_fmus, tmp_path, capsys):
    ssd = write_ssd(
        tmp_path / "sys",
        toy_fmus,
        [("G1", "ToyGain", {}), ("G2", "ToyGain", {})],
        [("G1", "y", "G2", "u"), ("G2", "y", "G1", "u")],
    )
    out = tmp_path / "out"
    assert cli("run", ssd, "-o", out, "-q", "--refuse-loops") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and "algebraic loop" in err[0] and "G1.y -> G2.u" in err[0] and "G2.y -> G1.u" in err[0]
    )
    assert not out.exists()


def test_cli_run_start_values_and_parameters_from_the_ssd(toy_fmus, tmp_path, capsys):
    ssd = write_ssd(
        tmp_path / "sys",
        toy_fmus,
        [("A", "ToyClock", {"y_start": 1.5}), ("G", "ToyGain", {"k": 4.0})],
        [("A", "y", "G", "u")],
        stop=0.5,
    )
    out = tmp_path / "out"
    assert cli("run", ssd, "-o", out, "-q", "--start-value", "A.u=2", "--record", "A.y", "G.y") == 0
    t, cols = read_results(out / "results.npz")
    assert np.allclose(cols["A.y"], 1.5 + 2 * t, atol=1e-12)
    assert np.allclose(cols["G.y"][1:], 4 * cols["A.y"][:-1], atol=1e-12)
    meta = json.loads((out / "results.json").read_text())
    assert meta["start_values"]["A.u"] == "2" and meta["start_values"]["A.y_start"] == 1.5
    assert meta["algorithm"] == "gauss-seidel" and meta["ssp"].endswith("SystemStructure.ssd")
    assert cli("run", ssd, "-o", out, "-q", "--start-value", "A.u") == 1
    assert "expected COMPONENT.VARIABLE=VALUE" in capsys.readouterr().err


def test_initial_values_that_never_settle_stop_after_n_plus_2_passes_naming_them():
    """docs/master.md ("Initialization"): the exchange is repeated until no value changes — one pass
    and a check for an acyclic graph — and at most N + 2 passes, else the run stops naming the
    variables that did not settle. Stub components (no FMU): A.y = 7 feeds B, whose B.y = its input
    + 1 (acyclic); or each read moves the output (a loop that never converges)."""
    from escmrac.masters.cosim.execution import Execution

    def stub(moving: bool):
        ex = Execution.__new__(Execution)  # only what the exchange uses
        ex.values, ex.b_input = np.zeros(2), 0.0
        ex.n_values, ex.text, ex.index = 2, [], {"A.y": 0, "B.y": 1}
        ex.plans, ex.init_order = {"A": 0, "B": 1}, ["A", "B"]
        ex.sets = 0

        def get(plan, t, **kw):
            if moving:
                ex.values[plan] += 1.0
            else:
                ex.values[plan] = 7.0 if plan == 0 else ex.b_input + 1.0

        def set_(plan, t, initial=False):
            ex.sets += 1
            if plan == 1:
                ex.b_input = ex.values[0]

        ex._get, ex._set = get, set_
        return ex

    acyclic = stub(moving=False)
    acyclic._exchange_initial_values(0.0)
    assert acyclic.values.tolist() == [7.0, 8.0] and acyclic.sets == 2 * 2  # a pass, then the check
    loop = stub(moving=True)
    with pytest.raises(SimulationError, match=r"did not settle after 4 exchanges .*: A\.y, B\.y$"):
        loop._exchange_initial_values(0.0)
    assert loop.sets == (2 + 2) * 2 and loop.state == "failed"  # N + 2 = 4 passes of 2 components
