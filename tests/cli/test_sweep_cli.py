"""`escmrac sweep`'s documented defaults and refusals that need no cluster (docs/sweep.md, "The
command"): `--connect-timeout` 20 s, `--output` ./sweep-<name>, an existing table never
overwritten without `--resume`, exit status 1 with one line for an unreachable scheduler. The
Dask client is replaced by a stub that records what it was asked for, so these take milliseconds;
the end-to-end runs are in tests/masters/sweep/ and tests/cli/test_hardening_runs.py."""

from __future__ import annotations

import pytest

from escmrac import cli
from escmrac.masters.sweep import runner

SPEC = """
[sweep]
engine = "monolithic"
stop_time = 0.01
[grid]
"ContactEnvironment.k_e" = [1.0, 2.0]
"""


@pytest.fixture
def unreachable(monkeypatch):
    """start_client replaced: every call is recorded and fails as an unreachable scheduler does."""
    calls = []

    def start_client(scheduler, workers, connect_timeout=runner.DEFAULT_CONNECT_TIMEOUT):
        calls.append({"scheduler": scheduler, "workers": workers, "connect_timeout": connect_timeout})
        raise OSError(f"cannot connect to the Dask scheduler at {scheduler}: stub")

    monkeypatch.setattr(runner, "start_client", start_client)
    return calls


def test_connect_timeout_defaults_to_20_s_and_an_unreachable_scheduler_exits_1(tmp_path, unreachable, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    rc = cli.main(["sweep", str(spec), "--scheduler", "tcp://127.0.0.1:1", "--output", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert unreachable == [{"scheduler": "tcp://127.0.0.1:1", "workers": None, "connect_timeout": 20.0}]
    errors = [line for line in err if "error" in line]  # beside the line announcing the runs
    assert errors == [err[-1]] and "cannot connect to the Dask scheduler at tcp://127.0.0.1:1" in err[-1], err
    assert not out.exists()  # nothing is written until the client is connected
    rc = cli.main(["sweep", str(spec), "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "2.5"])
    assert rc == 1 and unreachable[-1]["connect_timeout"] == 2.5


def test_output_defaults_to_sweep_name_and_an_existing_table_needs_resume(
    tmp_path, unreachable, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    spec = tmp_path / "engraving-grid.toml"  # no name in [sweep]: the file's stem
    spec.write_text(SPEC)
    table = tmp_path / "sweep-engraving-grid" / "results.csv"
    table.parent.mkdir()
    table.write_text("run_id,index,status\n")
    assert cli.main(["sweep", str(spec)]) == 1
    err = capsys.readouterr().err
    assert f"{table} exists: pass --resume" in err, err
    assert unreachable == []  # refused before any client is started
    assert table.read_text() == "run_id,index,status\n"  # never overwritten


@pytest.mark.parametrize("command", ["sweep", "study"])
@pytest.mark.parametrize(
    "options, message",
    [
        (["--workers", "0"], "--workers must be ≥ 1"),
        (
            ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
            "with --scheduler the cluster has its own workers",
        ),
    ],
)
def test_batch_commands_refuse_a_worker_count_they_cannot_meet(
    tmp_path, unreachable, capsys, command, options, message
):
    """The same rule for both batch commands (cli.check_cluster_arguments), before any spec is read."""
    rc = cli.main([command, str(tmp_path / "absent.toml"), *options])
    err = capsys.readouterr().err
    assert rc == 1 and message in err and err.count("\n") == 1, err
    assert unreachable == []  # no cluster was asked for
