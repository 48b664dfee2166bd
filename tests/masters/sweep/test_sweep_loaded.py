"""The cosim engine of a sweep runs on one loaded system per archive and worker (masters/cosim/
loaded.py): its rows equal those of fresh `run_ssp` runs; a run stopped because a value left its
finite range is "diverged" with the quantity and the time; runs go to the workers in chunks."""

from __future__ import annotations

import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from sweep_helpers import WINDOWS

from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.errors import SimulationError
from escmrac.masters.sweep import runner
from escmrac.masters.sweep.runner import RECORD, SystemCache, divergence, execute_run, read_table, run_sweep
from escmrac.masters.sweep.spec import load_spec


def spec_file(tmp_path, ssp, body, parameter_set="paper-simulation", stop=1.5, name="s.toml"):
    """A spec without an engine (so: cosim) on `ssp`, with `body` after its [sweep] table."""
    head = ["[sweep]", f'ssp = "{ssp}"', f'parameter_set = "{parameter_set}"', f"stop_time = {stop}"]
    spec = tmp_path / name
    spec.write_text("\n".join(head) + "\n" + textwrap.dedent(body) + WINDOWS)
    return spec


def fresh_row(run, ssp):
    """The row of `run` from a fresh run_ssp (no loaded system), through the same metrics."""
    res = run_ssp(
        ssp,
        run.parameter_set,
        stop_time=run.stop_time,
        step_size=run.step_size,
        algorithm=run.algorithm,
        start_values=dict(run.values),
        record=list(RECORD),
    )
    col = lambda names: np.column_stack([res[n] for n in names])  # noqa: E731
    return run.metrics.evaluate(
        res.time, col(RECORD[:4]), col(RECORD[4:8]), col(RECORD[8:10])[1:], res[RECORD[10]][1:]
    )


@pytest.mark.one_case_quick
@pytest.mark.parametrize("fmi", [2, 3])
def test_rows_on_a_loaded_system_equal_fresh_runs(tmp_path, built_native_ssp, fmi):
    ssp = built_native_ssp[fmi]
    spec = load_spec(
        spec_file(
            tmp_path,
            ssp,
            """
            [grid]
            "ContactEnvironment.k_e" = [1.0, 3.0]
            "EscMracController.mimo" = [true, false]
            algorithm = ["gauss-seidel", "jacobi"]
            """,
        )
    )
    assert spec.engine == "cosim"  # the default engine
    systems = SystemCache()
    try:
        for run in spec.runs():
            row = execute_run(run, spec.ssp_bytes, systems)
            assert row["status"] == "ok", row["error"]
            expected = fresh_row(run, ssp)
            expected.pop("_why", None)
            assert {k: row[k] for k in expected} == expected  # exactly: the trajectories are bit-identical
        (system,) = systems._systems.values()  # one loaded system served every run
        assert system.runs == 8 and system.recreated == []
    finally:
        systems.close()


@pytest.mark.slow
def test_diverged_runs_are_diverged_with_quantity_and_time(tmp_path, built_native_ssp):
    """The Sec. IV-B gains on the Sec. IV-A plant, and a contact stiffness of 1e308 N/m, leave the
    guard's bounds: both are "diverged", naming what left its range and when (not "error"); the
    runs after them on the same loaded system are exact. (An FMU refusing a non-finite value:
    test_which_failures_are_divergence.)"""
    ssp = built_native_ssp[2]
    spec = load_spec(
        spec_file(
            tmp_path,
            ssp,
            """
            [[case]]
            "ContactEnvironment.k_e" = 1.0
            [[case]]
            "ContactEnvironment.k_e" = 1e308
            [[case]]
            "ContactEnvironment.k_e" = 2.0
            """,
        )
    )
    experiment = load_spec(
        spec_file(tmp_path, ssp, "", parameter_set="paper-experiment", stop=5.0, name="e.toml")
    )
    systems = SystemCache()
    try:
        rows = [execute_run(r, s.ssp_bytes, systems) for s in (experiment, spec) for r in s.runs()]
    finally:
        systems.close()
    bound, ok1, stiff, ok2 = rows
    assert bound["status"] == "diverged" and bound["diverged"] is True
    assert bound["error"].startswith("diverged: divergence: Plant.") and "left the bound" in bound["error"]
    assert " at t = " in bound["error"]
    assert stiff["status"] == "diverged" and stiff["error"].startswith("diverged: divergence: Plant.x1 = ")
    assert " at t = 1.0" in stiff["error"] and stiff["diverged"] is True and "rms_e_all" not in stiff
    for row, run in ((ok1, spec.runs()[0]), (ok2, spec.runs()[2])):
        assert row["status"] == "ok"
        expected = fresh_row(run, ssp)
        assert row["rms_e_all"] == expected["rms_e_all"] and row["final_J"] == expected["final_J"]


FAIL = "component Plant: fmi2DoStep returned error at t = 1 s: "


@pytest.mark.parametrize(
    "message, diverged",
    [
        ("divergence: Plant.v1 = 12.5 m/s left the bound |v1| <= 10 m/s at t = 0.031 s (step 31)", True),
        (
            "fmi2SetReal returned error at t = 3.2 s: setReal: input fe1 = -inf is not finite",
            True,
        ),
        (FAIL + "doStep at t = 1 s refused: force nan is not finite", True),
        (FAIL + "PlantModelica: step at t=1.0 refused: non-finite state or output", True),
        (
            "fmi2ExitInitializationMode returned error: zero-order hold failed (non-finite A)",
            False,
        ),
        ("component ReferenceSignal: fmi2EnterInitializationMode returned error: r.csv:3: non-finite", False),
        (FAIL + "out of memory", False),
    ],
)
def test_which_failures_are_divergence(message, diverged):
    assert bool(divergence(SimulationError(message))) == diverged
    assert divergence(ValueError(message)) == ""  # a bad input is never divergence


@pytest.mark.slow
def test_threads_get_loaded_systems_of_their_own(tmp_path, built_native_ssp):
    """A worker with several threads: two runs at once never share instances, and both are exact."""
    import threading

    ssp = built_native_ssp[2]
    spec = load_spec(
        spec_file(tmp_path, ssp, '[grid]\n"ContactEnvironment.k_e" = [1.0, 2.0, 3.0, 4.0]\n', stop=1.0)
    )
    runs = spec.runs()
    systems = SystemCache()
    rows = {}

    def work(mine):
        for run in mine:
            rows[run.index] = execute_run(run, spec.ssp_bytes, systems)

    try:
        threads = [threading.Thread(target=work, args=(runs[i::2],)) for i in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(systems._systems) == 2  # one loaded system per thread
    finally:
        systems.close()
    for run in runs:
        expected = fresh_row(run, ssp)
        assert rows[run.index]["rms_e_all"] == expected["rms_e_all"], run.index


def test_an_unexpected_failure_drops_the_loaded_system(tmp_path, built_native_ssp, monkeypatch):
    ssp = built_native_ssp[2]
    spec = load_spec(spec_file(tmp_path, ssp, '[grid]\n"ContactEnvironment.k_e" = [1.0, 2.0]\n', stop=0.5))
    systems = SystemCache()
    try:
        first, second = spec.runs()
        assert execute_run(first, spec.ssp_bytes, systems)["status"] == "ok"
        loaded = next(iter(systems._systems.values()))
        monkeypatch.setattr(type(loaded), "run", lambda self, **kw: (_ for _ in ()).throw(OSError("lost")))
        row = execute_run(second, spec.ssp_bytes, systems)
        assert row["status"] == "error" and "OSError: lost" in row["error"]
        assert systems._systems == {}  # the next run loads the archive afresh
        monkeypatch.undo()
        assert execute_run(second, spec.ssp_bytes, systems)["status"] == "ok"
    finally:
        systems.close()


@pytest.mark.slow
def test_a_sweep_sends_chunks_and_each_worker_keeps_its_loaded_system(
    tmp_path, built_native_ssp, sweep_client
):
    from distributed import get_task_stream

    ssp = built_native_ssp[2]
    spec = load_spec(
        spec_file(
            tmp_path,
            ssp,
            '[grid]\n"ContactEnvironment.k_e" = { start = 1.0, stop = 3.0, num = 40 }\n',
            stop=1.0,
        )
    )
    with get_task_stream(sweep_client) as ts:
        result = run_sweep(spec, output=tmp_path / "out", client=sweep_client)
    assert result.counts == {"ok": 40}
    tasks = [t for t in ts.data if str(t["key"]).startswith("escmrac-runs-")]
    sizes = [int(str(t["key"]).split("-")[3]) for t in tasks]
    assert sum(sizes) == 40 and len(tasks) < 40 and max(sizes) > 1, sizes  # several runs per task
    rows = read_table(tmp_path / "out" / "results.csv")
    by_index = {r["index"]: r for r in rows}
    for run in spec.runs()[::13]:
        expected = fresh_row(run, ssp)
        assert by_index[run.index]["rms_e_all"] == pytest.approx(expected["rms_e_all"], rel=1e-15)


def test_chunk_sizes_follow_the_run_time(monkeypatch):
    """A fake client: the first tasks hold one run; then chunks last about CHUNK_SECONDS, and never
    take more than their share of what is left. The first run took 50 runs' time (a worker's
    set-up): the median of the last runs, not their mean, sets the size, so chunks still reach it."""
    import distributed

    from escmrac.masters.sweep.spec import Run

    sizes = []

    class Future:
        def __init__(self, runs):
            self.key, self.runs = f"k{len(sizes)}", runs

        def result(self):
            return [
                {"run_id": r.run_id, "status": "ok", "wall_time": 0.5 if r.index == 0 else 0.01}
                for r in self.runs
            ]

        def release(self):
            pass

    class Client:
        status = "running"

        def nthreads(self):
            return {"w": 1}

        def subscribe_topic(self, topic, handler):
            pass

        def unsubscribe_topic(self, topic):
            pass

        def submit(self, fn, runs, ref, topic, **kw):
            sizes.append(len(runs))
            return Future(runs)

    class AsCompleted(list):
        def add(self, fut):
            self.append(fut)

    monkeypatch.setattr(distributed, "as_completed", AsCompleted)
    runs = [
        Run(i, "cosim", 1.0, 1e-3, "gauss-seidel", "none", None, "x", {"a": i}, {}, None, run_id=str(i))
        for i in range(100)
    ]
    rows = []
    assert runner._run_batch(Client(), runs, None, rows.append, limit_per_thread=2) == []
    assert sorted(r["run_id"] for r in rows) == sorted(str(i) for i in range(100))
    assert sizes[:2] == [1, 1] and max(sizes) == 15 and sizes[-1] < 15  # 0.15 s of 0.01 s runs


def test_a_chunk_sends_its_finished_rows_at_most_every_report_seconds(monkeypatch):
    """execute_chunk: while a chunk runs, the rows finished since the last event go as one event
    once REPORT_SECONDS have passed; the last rows only with the result. A fake clock: each run
    takes 1/16 s, so with 0.1 s an event holds two rows."""
    from types import SimpleNamespace

    now = [0.0]
    events = []

    def run(r, data, systems):
        now[0] += 0.0625
        return {"run_id": str(r)}

    monkeypatch.setattr(runner, "time", SimpleNamespace(monotonic=lambda: now[0]))
    monkeypatch.setattr(runner, "execute_run", run)
    monkeypatch.setattr(runner, "_report", lambda topic, rows: events.append([x["run_id"] for x in rows]))
    rows = runner.execute_chunk(list(range(10)), None, "topic")
    assert [r["run_id"] for r in rows] == [str(i) for i in range(10)]
    assert runner.REPORT_SECONDS == 0.1
    # 8 and 9 are due at 9's end, but 9 is the last run: both come with the result
    assert events == [["0", "1"], ["2", "3"], ["4", "5"], ["6", "7"]]
    events.clear()
    assert runner.execute_chunk(list(range(10)), None, None) and events == []  # no topic, no events


@pytest.mark.slow
def test_a_lost_worker_costs_only_the_unfinished_runs_of_its_chunk(tmp_path, built_native_ssp, monkeypatch):
    """A run in the middle of a chunk kills its worker: the runs of that chunk it had finished are
    kept (their rows came as Dask events, at most every REPORT_SECONDS); only the others run again,
    alone (quarantine), and only the killing run ends "killed"."""
    import distributed

    submitted = []
    real_submit = distributed.Client.submit

    def submit(self, fn, *args, **kw):
        if fn is runner.execute_chunk:
            submitted.append((kw["key"].split("-")[1], [r.index for r in args[0]]))
        return real_submit(self, fn, *args, **kw)

    monkeypatch.setattr(distributed.Client, "submit", submit)
    # chunks of 10 runs: the killing run (index 45) is the sixth of its chunk, [40, 49]
    cases = "".join(f'[[case]]\n"ContactEnvironment.k_e" = {1.0 + i / 10}\n' for i in range(45))
    cases += '[[case]]\n"ContactEnvironment.k_e" = 9.0\nfault_injection = "exit"\n'
    cases += "".join(f'[[case]]\n"ContactEnvironment.k_e" = {9.5 + i / 10}\n' for i in range(15))
    # runs of 60 s (≥ 30 ms each): the five before the killing one outlast REPORT_SECONDS
    spec = load_spec(spec_file(tmp_path, built_native_ssp[2], cases, stop=60.0))
    result = run_sweep(spec, output=tmp_path / "out", workers=2, chunk_size=10)
    assert result.counts == {"ok": 60, "killed": 1}
    rows = {r["index"]: r for r in read_table(tmp_path / "out" / "results.csv")}
    assert rows[45]["status"] == "killed" and len(rows) == 61
    (killing,) = [runs for kind, runs in submitted if kind == "runs" and 45 in runs]
    reran = [runs[0] for kind, runs in submitted if kind == "rerun"]
    assert killing == list(range(40, 50)), killing
    # 45..49 had not run: rerun. Of 40..44, which finished, those whose rows had arrived are kept
    # (not rerun); the rows finished since the last event, or still in flight when the worker died
    # (Dask sends events every few ms; longer when the machine is loaded), are rerun.
    kept = set(killing) - set(reran)
    assert {45, 46, 47, 48, 49} <= set(reran), reran
    assert kept and kept <= {40, 41, 42, 43, 44}, (kept, reran)
    assert kept == set(range(40, 40 + len(kept)))  # the rows arrive in order: a prefix is kept
    assert all(rows[i]["status"] == "ok" for i in kept)


def test_workers_keep_their_large_blocks():
    """glibc's mallopt takes the thresholds (the worker plugin sets them at its setup)."""
    import platform

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt is glibc's")
    assert runner.keep_large_allocations()


def test_a_worker_keeps_at_most_4_loaded_systems_closing_the_least_recently_used(monkeypatch):
    """docs/sweep.md: one loaded system per archive and parameter set (`runner.SystemCache`, at most
    4, the least recently used closed). LoadedSystem is a stub that records its life."""
    from types import SimpleNamespace

    from escmrac.masters.cosim import loaded

    opened, closed = [], []

    class Stub:
        def __init__(self, path, parameter_set, record=None, check=True):
            self.name = parameter_set
            opened.append(parameter_set)

        def close(self):
            closed.append(self.name)

    monkeypatch.setattr(loaded, "LoadedSystem", Stub)
    systems = SystemCache()

    def get(name):
        return systems.get(SimpleNamespace(ssp_sha256="ab" * 32, parameter_set=name), b"archive")

    try:
        first = {name: get(name) for name in "ABCD"}
        assert get("A") is first["A"] and opened == list("ABCD") and closed == []  # reused, not reloaded
        get("E")  # a fifth: B is now the least recently used
        assert closed == ["B"] and len(systems._systems) == 4
        get("B")
        assert opened == list("ABCDEB") and closed == ["B", "C"]
    finally:
        systems.close()
    assert sorted(closed) == sorted("ABCDEB")  # every one closed at the end


def test_the_spec_checks_the_archive_once_and_the_workers_do_not_check_it_again(
    tmp_path, built_native_ssp, monkeypatch
):
    """A cosim spec's archive must pass the master's check when the spec is read (a broken one is
    refused there, with the check's words); a worker then loads those bytes without checking them
    again (`SystemCache(checked=...)` -> `LoadedSystem(check=False)`), and checks any other."""
    from types import SimpleNamespace

    from cli_runs import repack

    from escmrac.masters.cosim import loaded

    old = 'startElement="ContactEnvironment" startConnector="fe2"'
    broken = repack(
        built_native_ssp[2],
        tmp_path / "broken.ssp",
        edit=lambda t: t.replace(old, 'startElement="ContactEnvironment" startConnector="fe3"'),
    )
    with pytest.raises(ValueError, match="declares no connector 'fe3'"):
        load_spec(spec_file(tmp_path, broken, "", name="broken.toml"))
    spec = load_spec(spec_file(tmp_path, built_native_ssp[2], ""))
    assert spec.ssp_checked
    payload = pickle.loads(pickle.dumps(runner.SspPayload.of(spec, "p")))  # as it reaches a worker
    assert payload.checked == {spec.ssp_sha256}  # its setup makes SystemCache(checked=payload.checked)
    checks = []

    class Stub:
        def __init__(self, path, parameter_set, record=None, check=True):
            checks.append(check)

        def close(self):
            pass

    monkeypatch.setattr(loaded, "LoadedSystem", Stub)
    systems = SystemCache(checked=frozenset([spec.ssp_sha256]))
    try:
        for sha in (spec.ssp_sha256, "cd" * 32):
            systems.get(SimpleNamespace(ssp_sha256=sha, parameter_set=None), b"archive")
    finally:
        systems.close()
    assert checks == [False, True]


@pytest.mark.slow
def test_a_sweep_of_diverging_runs_prints_no_fmu_warnings(tmp_path, built_native_ssp):
    """Runs whose controller raises alarms (gains far too large: the estimates clip and J leaves
    j_max) end "diverged" in the table, and the workers print none of the FMUs' warning lines:
    a sweep of thousands of such runs would flood the terminal (docs/sweep.md)."""
    spec = spec_file(
        tmp_path, built_native_ssp[2], '[grid]\n"EscMracController.g" = [1e11, 3e11]\n', stop=3.0
    )
    out = subprocess.run(
        [sys.executable, "-m", "escmrac", "sweep", str(spec), "--workers", "1", "--output", tmp_path / "o"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    rows = read_table(tmp_path / "o" / "results.csv")
    assert [r["status"] for r in rows] == ["diverged", "diverged"]
    assert "alarm" not in out.stderr, out.stderr
