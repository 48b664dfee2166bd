"""Killed runs and result sets (issue 13; Ctrl-C: test_cli_interrupt.py): a result set is
written as a whole and a reader tells a complete set from one a kill interrupted; the output
folder is checked before running; a sweep with an unreachable scheduler leaves no table; a huge
grid needs --max-runs. Real processes, real signals, real FMUs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from escmrac.masters.results.files import read_results, result_set_status, write_results

CLI = [sys.executable, "-m", "escmrac.cli"]


# Ctrl-C during `run` and `demo` at chosen points: tests/cli/test_cli_interrupt.py.


def _result(n=50, status="completed"):
    from escmrac.masters.cosim.execution import RunResult

    t = np.arange(n) * 1e-3
    return RunResult(
        time=t, values={"Plant.x1": np.sin(t), "Plant.x2": np.cos(t)}, metadata={"status": status}
    )


def test_result_set_is_complete_only_as_a_whole(tmp_path):
    paths = write_results(_result(), tmp_path)
    assert result_set_status(tmp_path) == "complete"
    meta = json.loads(open(paths["json"]).read())
    assert set(meta["digests"]) == {"npz"}  # the default format alone
    assert meta["units"] == {"time": "s", "Plant.x1": "", "Plant.x2": ""}
    # another run's data file beside the old JSON (what a kill between the renames used to leave)
    write_results(_result(80), tmp_path / "other")
    os.replace(tmp_path / "other" / "results.npz", paths["npz"])
    assert result_set_status(tmp_path) == "incomplete"
    os.unlink(paths["json"])
    assert result_set_status(tmp_path) == "incomplete"
    assert result_set_status(tmp_path / "nothing-here") == "missing"


def test_a_folder_holds_one_result_set_stale_files_are_removed_saying_so(tmp_path):
    said = []
    write_results(_result(10, status="failed"), tmp_path)  # a failed run: results.partial.*
    write_results(_result(30), tmp_path, formats=("npz", "csv"))  # an earlier run with --csv
    assert not list(tmp_path.glob("results.partial.*")), sorted(os.listdir(tmp_path))  # removed, ...
    (tmp_path / f".results.npz.{2**22 + 1}.abc.tmp").write_bytes(b"x")  # a killed writer's (no such pid)
    write_results(_result(20), tmp_path, say=said.append)  # the default format alone
    assert sorted(os.listdir(tmp_path)) == ["results.json", "results.npz"]
    assert len(said) == 1 and "results.csv" in said[0] and f".results.npz.{2**22 + 1}.abc.tmp" in said[0], (
        said
    )
    assert result_set_status(tmp_path) == "complete" and len(read_results(tmp_path / "results.npz")[0]) == 20
    # a failed run after a complete one keeps the complete set (it is still the last result)
    write_results(_result(5, status="failed"), tmp_path, say=said.append)
    assert (
        result_set_status(tmp_path) == "complete"
        and result_set_status(tmp_path, "results.partial") == "complete"
    )


def test_a_writer_killed_mid_write_leaves_an_old_complete_set_or_an_incomplete_one(tmp_path):
    out = tmp_path / "o"
    write_results(_result(10), out)  # the old, complete set
    script = textwrap.dedent(f"""
        import os, signal, numpy as np
        from escmrac.masters.results import files
        from escmrac.masters.cosim.execution import RunResult
        real = os.replace
        calls = []
        def replace(src, dst):
            calls.append(dst)
            if len(calls) == int(os.environ["KILL_AT"]):
                os.kill(os.getpid(), signal.SIGKILL)  # killed between two renames
            real(src, dst)
        os.replace = replace
        t = np.arange(2000) * 1e-3
        result = RunResult(time=t, values={{"Plant.x1": t}}, metadata={{"status": "completed"}})
        files.write_results(result, {str(out)!r})
    """)
    seen = set()
    for kill_at in (1, 2):  # before the data file's rename, before the JSON's
        p = subprocess.run([sys.executable, "-c", script], env={**os.environ, "KILL_AT": str(kill_at)})
        assert p.returncode == -signal.SIGKILL
        status = result_set_status(out)
        seen.add(status)
        if status == "complete":  # then it is the old set, whole
            assert len(read_results(out / "results.npz")[0]) == 10
    assert "incomplete" in seen
    leftovers = [n for n in os.listdir(out) if n.endswith(".tmp")]
    assert leftovers  # the killed writers' temporary files ...
    write_results(_result(20), out)
    assert not [n for n in os.listdir(out) if n.endswith(".tmp")]  # ... removed by the next writer
    assert result_set_status(out) == "complete"


def test_output_folder_is_checked_before_running(built_ssp, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")  # results would go into a folder below a file: cannot be created
    p = subprocess.run(
        [*CLI, "run", built_ssp, "--stop-time", "20", "-q", "-o", blocker / "res"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 1 and "cannot write results there" in p.stderr and "nothing was run" in p.stderr
    assert "steps to t" not in p.stdout


def test_output_that_is_a_file_is_refused_before_running(built_ssp, tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    p = subprocess.run(
        [*CLI, "run", built_ssp, "--stop-time", "20", "-q", "-o", target], capture_output=True, text=True
    )
    assert p.returncode == 1 and "is not a folder" in p.stderr and "steps to t" not in p.stdout


SPEC = """
[sweep]
engine = "monolithic"
stop_time = 0.01
[grid]
"ContactEnvironment.k_e" = {{ start = 1.0, stop = 3.0, num = {n} }}
"ContactEnvironment.d_e" = {{ start = 0.5, stop = 1.5, num = {n} }}
"""


@pytest.mark.slow
def test_unreachable_scheduler_leaves_no_table(tmp_path):
    import socket

    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.format(n=2))
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "out"
    t0 = time.monotonic()
    p = subprocess.run(
        [
            *CLI,
            "sweep",
            spec,
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--output",
            out,
            "--connect-timeout",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    waited = time.monotonic() - t0
    assert p.returncode == 1 and f"cannot connect to the Dask scheduler at tcp://127.0.0.1:{port}" in p.stderr
    assert not (out / "results.csv").exists()
    assert waited < 20, waited  # the 2 s asked for, not the default 20 s (+ the interpreter's start)
    for bad in ("0", "-1", "nan", "inf"):
        p = subprocess.run(
            [
                *CLI,
                "sweep",
                spec,
                "--scheduler",
                "tcp://127.0.0.1:1",
                "--connect-timeout",
                bad,
                "--output",
                out,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == 1 and "--connect-timeout must be a finite number of seconds > 0" in p.stderr, (
            p.stderr
        )


@pytest.mark.slow
def test_a_huge_grid_needs_max_runs(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.format(n=1000))  # 10^6 runs
    out = tmp_path / "out"
    p = subprocess.run([*CLI, "sweep", spec, "--output", out], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert (
        "the sweep has 1000000 runs, more than --max-runs 10000" in p.stderr
        and "--max-runs 1000000" in p.stderr
    )
    assert not out.exists()
    small = tmp_path / "small.toml"
    small.write_text(SPEC.format(n=3))  # 9 runs: allowed with --max-runs 9, refused with 8
    p = subprocess.run(
        [*CLI, "sweep", small, "--output", out, "--max-runs", "8"], capture_output=True, text=True
    )
    assert p.returncode == 1 and "9 runs, more than --max-runs 8" in p.stderr
