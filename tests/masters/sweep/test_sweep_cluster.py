"""`escmrac sweep --scheduler`: a real `dask scheduler` and two `dask worker` processes on loopback
(subprocesses, random free ports via --port 0 and a scheduler file, always cleaned up).

The cosim sweep ships the SSP archive to the workers as bytes (each run extracts it into its own
temporary folder), and gives the same metrics for the same runs as `escmrac run` alone; the
monolithic sweep matches `simulate` alone. A run that kills its worker is detected with the
scheduler's own retry setting (default allowed-failures = 3) and recorded; the others complete.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from sweep_helpers import WINDOWS, assert_row_matches, escmrac_run_alone, fault_spec, simulate_alone

from escmrac import cli
from escmrac.masters.sweep.runner import read_table, run_sweep
from escmrac.masters.sweep.spec import load_spec

STOP = 1.5


def _dask() -> str:
    exe = Path(sys.executable).parent / "dask"
    return str(exe) if exe.exists() else "dask"


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """(address, [worker processes]) of a scheduler + 2 single-thread workers; all stopped after.

    One cluster for this file (starting one costs ~10 s): the matching sweep first, on workers
    nobody has used; the killed-worker sweep, which leaves restarted workers behind, last."""
    tmp_path = tmp_path_factory.mktemp("dask_cluster")
    sched_file = tmp_path / "scheduler.json"
    procs = []
    logs = []
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    def start(args, name):
        log = (tmp_path / f"{name}.log").open("w")
        logs.append(log)
        p = subprocess.Popen(
            args, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=tmp_path, start_new_session=True
        )  # own process group: cleanup reaches the nanny's child
        procs.append(p)
        return p

    try:
        start(
            [
                _dask(),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--dashboard-address",
                "127.0.0.1:0",
                "--scheduler-file",
                str(sched_file),
            ],
            "scheduler",
        )
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sched_file.exists(), (tmp_path / "scheduler.log").read_text()
        address = json.loads(sched_file.read_text())["address"]
        workers = [
            start(
                [
                    _dask(),
                    "worker",
                    "--scheduler-file",
                    str(sched_file),
                    "--host",
                    "127.0.0.1",
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                    "--name",
                    f"w{i}",
                ],
                f"worker{i}",
            )
            for i in range(2)
        ]
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=90)
        yield address, workers
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for log in logs:
            log.close()


@pytest.mark.slow
def test_scheduler_sweep_matches_runs_alone(tmp_path, dask_cluster, built_ssp, capfd):
    address, _ = dask_cluster
    spec = tmp_path / "cluster.toml"
    # a copy of the archive that the workers could only reach through the filesystem
    ssp = tmp_path / "client-only" / "engraving.ssp"
    ssp.parent.mkdir()
    ssp.write_bytes(built_ssp.read_bytes())
    spec.write_text(
        textwrap.dedent(f"""
        [sweep]
        engine = "cosim"
        ssp = "client-only/engraving.ssp"
        stop_time = {STOP}
        [grid]
        "ContactEnvironment.d_e" = [0.5, 1.5]
        "EscMracController.mimo" = [true, false]
        """)
        + WINDOWS
    )
    out = tmp_path / "out"
    loaded = load_spec(spec)  # what `escmrac sweep` does first: the archive is read into bytes here
    ssp.unlink()  # and gone before any run starts: a worker that looked for it would fail
    ssp.parent.rmdir()
    result = run_sweep(loaded, scheduler=address, output=out)
    assert result.counts == {"ok": 4}, result.counts
    err = capfd.readouterr().err
    assert f"scheduler {address}" in err and "dashboard http://127.0.0.1:" in err
    rows = read_table(out / "results.csv")
    assert len(rows) == 4
    assert len({r["worker"] for r in rows}) == 2  # both workers took runs
    for row in rows:
        expected = escmrac_run_alone(
            built_ssp,
            tmp_path / f"alone-{row['index']}",
            STOP,
            {
                "ContactEnvironment.d_e": row["ContactEnvironment.d_e"],
                "EscMracController.mimo": row["EscMracController.mimo"],
            },
        )
        assert_row_matches(row, expected)


@pytest.mark.slow
def test_scheduler_sweep_records_a_killed_worker_and_goes_on(tmp_path, dask_cluster):
    address, workers = dask_cluster
    spec = fault_spec(tmp_path, STOP, k_values=(1.0, 2.0, 3.0), invalid=False)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--scheduler", address, "--output", str(out)]) == 3
    rows = {r["index"]: r for r in read_table(out / "results.csv")}
    assert rows[3]["status"] == "killed" and "KilledWorker" in rows[3]["error"]
    for i, k_e in enumerate((1.0, 2.0, 3.0)):
        assert_row_matches(rows[i], simulate_alone(STOP, k_e=k_e))
    assert all(p.poll() is None for p in workers)  # the nannies restarted the killed worker processes
