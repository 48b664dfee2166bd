"""`escmrac sweep` on the local default cluster (worker processes = cores): the same metrics as
each run alone (monolithic `simulate`; `escmrac run` for the cosim engine); failing and
worker-killing runs recorded with their error while the rest complete; `--resume` reruns only
those; an interrupted sweep keeps what finished."""

from __future__ import annotations

import csv
import os
import shlex
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from signal_helpers import default_sigint
from sweep_helpers import WINDOWS, assert_row_matches, escmrac_run_alone, fault_spec, simulate_alone

from escmrac import cli
from escmrac.masters.sweep.runner import read_table, run_sweep
from escmrac.masters.sweep.spec import load_spec

STOP = 1.5  # s: the demonstration's first depth step starts at 1 s


def rows_by_id(table):
    return {r["run_id"]: r for r in read_table(table)}


@pytest.mark.slow
def test_local_default_monolithic_matches_simulate_alone(tmp_path, capfd):
    spec = tmp_path / "mono.toml"
    spec.write_text(
        textwrap.dedent(f"""
        [sweep]
        engine = "monolithic"
        stop_time = {STOP}
        [grid]
        "ContactEnvironment.k_e" = [1.0, 3.0]
        "EscMracController.mimo" = [true, false]
        [parameters]
        "ContactEnvironment.d_e" = 0.7
        """)
        + WINDOWS
    )
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--output", str(out), "--plots"]) == 0  # no --workers: one per core
    assert (out / "late_rms_mimo_siso.png").stat().st_size > 10_000
    rows = read_table(out / "results.csv")
    assert len(rows) == 4
    for row in rows:
        expected = simulate_alone(
            STOP, mimo=row["EscMracController.mimo"], k_e=row["ContactEnvironment.k_e"], d_e=0.7
        )
        assert_row_matches(row, expected)
    err = capfd.readouterr().err
    assert f", {os.cpu_count()} workers, dashboard" in err, err  # one worker per core
    assert 1 <= len({r["worker"] for r in rows}) <= os.cpu_count()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary table left behind


@pytest.mark.slow
def test_local_cosim_matches_escmrac_run_alone(tmp_path, built_ssp, sweep_client):
    spec = tmp_path / "cosim.toml"
    spec.write_text(
        textwrap.dedent(f"""
        [sweep]
        engine = "cosim"
        ssp = "{built_ssp}"
        parameter_set = "paper-simulation"
        stop_time = {STOP}
        [grid]
        "ContactEnvironment.k_e" = [1.0, 3.0]
        "EscMracController.mimo" = [true, false]
        """)
        + WINDOWS
    )
    result = run_sweep(load_spec(spec), output=tmp_path / "out", client=sweep_client)
    assert result.counts == {"ok": 4}
    for row in read_table(result.table):
        expected = escmrac_run_alone(
            built_ssp,
            tmp_path / f"alone-{row['index']}",
            STOP,
            {
                "ContactEnvironment.k_e": row["ContactEnvironment.k_e"],
                "EscMracController.mimo": row["EscMracController.mimo"],
            },
            parameter_set="paper-simulation",
        )
        assert_row_matches(row, expected)


@pytest.mark.long
@pytest.mark.slow
def test_failing_and_killing_runs_are_recorded_and_resume_reruns_only_them(tmp_path):
    spec = fault_spec(tmp_path, STOP)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--workers", "2", "--output", str(out)]) == 3  # 3: some runs failed
    first = rows_by_id(out / "results.csv")
    assert len(first) == 6
    by_status = {}
    for row in first.values():
        by_status.setdefault(row["status"], []).append(row)
    assert len(by_status["ok"]) == 4, [r["error"] for r in first.values()]
    assert all(r["rms_e_late"] > 0 for r in by_status["ok"])
    (err,) = by_status["error"]
    assert "omega" in err["error"] and "finite" in err["error"] and "ValueError" in err["error"]
    (killed,) = by_status["killed"]
    assert "KilledWorker" in killed["error"] and "died" in killed["error"]

    # without --resume an existing table is never overwritten
    assert cli.main(["sweep", str(spec), "--output", str(out)]) == 1

    result = run_sweep(load_spec(spec), workers=2, output=out, resume=True)
    assert sorted(result.executed) == sorted([err["run_id"], killed["run_id"]])
    assert len(result.skipped) == 4
    second = rows_by_id(out / "results.csv")
    for rid, row in first.items():
        if row["status"] == "ok":
            assert second[rid] == row  # untouched, not rerun
    assert second[err["run_id"]]["status"] == "error" and second[killed["run_id"]]["status"] == "killed"


@pytest.mark.slow
def test_resume_keeps_ok_and_diverged_rows_and_reruns_the_others(tmp_path, sweep_client):
    # docs/sweep.md: --resume continues a sweep; finished runs (ok or diverged) are kept as they
    # are, every other row (error, killed, or missing) runs again. The table is edited by hand to
    # hold each case, so the rule is tested without waiting for a real divergence.
    spec = tmp_path / "small.toml"
    spec.write_text(
        textwrap.dedent("""
        [sweep]
        engine = "monolithic"
        stop_time = 0.3
        [grid]
        "ContactEnvironment.k_e" = [1.0, 2.0, 3.0, 4.0, 5.0]
        """)
        + WINDOWS
    )
    out = tmp_path / "out"
    first = run_sweep(load_spec(spec), output=out, client=sweep_client)
    assert first.counts["ok"] == 5
    before = rows_by_id(out / "results.csv")
    ids = [r["run_id"] for r in sorted(before.values(), key=lambda r: r["index"])]
    with (out / "results.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    marked = {
        ids[0]: ("diverged", "diverged: |x| > bound"),
        ids[1]: ("error", "ValueError: x"),
        ids[2]: ("killed", "KilledWorker: y"),
    }
    for row in table:
        if row["run_id"] in marked:
            row["status"], row["error"] = marked[row["run_id"]]
            row["rms_e_late"] = "123.0"  # a value no run gives: a rerun row would not keep it
    table = [r for r in table if r["run_id"] != ids[3]]  # and one row missing (interrupted)
    for row in table:
        row["note"] = f"kept {row['index']}"  # a column the user added: kept by --resume
    with (out / "results.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    result = run_sweep(load_spec(spec), output=out, resume=True, client=sweep_client)
    assert sorted(result.executed) == sorted([ids[1], ids[2], ids[3]])
    assert sorted(result.skipped) == sorted([ids[0], ids[4]])
    after = rows_by_id(out / "results.csv")
    assert after[ids[0]]["status"] == "diverged" and after[ids[0]]["rms_e_late"] == 123.0  # kept
    for rid in ids[1:4]:
        assert after[rid]["status"] == "ok" and after[rid]["rms_e_late"] != 123.0  # rerun
    assert {k: v for k, v in after[ids[4]].items() if k != "note"} == before[ids[4]]  # ok: untouched
    assert after[ids[0]]["note"] == "kept 0" and after[ids[4]]["note"] == "kept 4"
    assert [r["index"] for r in read_table(out / "results.csv")] == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("header", ["status,index\n", "run_id,index\n", "index\n", ""])
def test_resume_refuses_a_table_that_is_not_a_sweep_table(tmp_path, header):
    spec = tmp_path / "s.toml"
    spec.write_text(
        '[sweep]\nengine = "monolithic"\nstop_time = 0.1\n[grid]\n"ContactEnvironment.k_e" = [1.0]\n'
    )
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text(header + ("x,0\n" if "," in header else ""))
    with pytest.raises(ValueError, match="results.csv: not a sweep results table"):
        run_sweep(load_spec(spec), output=out, resume=True)


@pytest.mark.slow
def test_interrupted_sweep_keeps_finished_runs(tmp_path, sweep_client):
    spec = tmp_path / "long.toml"
    spec.write_text(
        textwrap.dedent("""
        [sweep]
        engine = "monolithic"
        stop_time = 4.0
        [grid]
        "ContactEnvironment.k_e" = { start = 1.0, stop = 3.0, num = 30 }
        """)
    )
    out = tmp_path / "out"
    table = out / "results.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "escmrac.cli", "sweep", str(spec), "--workers", "2", "--output", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=default_sigint,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if table.exists() and len(table.read_text().splitlines()) >= 1 + 3:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the workers get it too
        log = proc.communicate(timeout=60)[0].decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, log
    assert "Traceback" not in log and "Error" not in log, log  # not from the workers, not from Dask
    line = next(x for x in log.splitlines() if x.startswith("escmrac sweep: interrupted"))
    hinted = shlex.split(line.split("to run the others: ", 1)[1])
    assert hinted == ["escmrac", "sweep", str(spec), "--output", str(out), "--resume", "--workers", "2"], line
    with table.open() as f:
        kept = list(csv.DictReader(f))
    assert 3 <= len(kept) < 30, log  # 30 runs: not all done before the interrupt even on an idle machine
    assert all(r["status"] == "ok" for r in kept)
    result = run_sweep(load_spec(spec), output=out, resume=True, client=sweep_client)
    assert len(result.executed) == 30 - len(kept) and result.counts == {"ok": 30 - len(kept)}
    assert len(read_table(table)) == 30
