"""Ctrl-C (SIGINT) at random moments during `escmrac run` and `escmrac demo`: always "interrupted",
exit status 130, and whatever result files exist are readable (never an FMU failure, never a
traceback). The moments are drawn uniformly from the command's own run time (measured first,
uninterrupted), from the end of its imports on: loading, initialization, stepping in the kernel,
observers, writing. 20 tries each, short stop times."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from signal_helpers import default_sigint

from escmrac.masters.results.files import read_results

TRIES = 20


def timed(cmd, markers=()) -> tuple[float, dict]:
    """(wall time of an uninterrupted run, {marker: when its stdout first showed it})."""
    t0 = time.perf_counter()
    p = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    seen = {}
    for line in p.stdout:
        for marker in markers:
            if marker in line and marker not in seen:
                seen[marker] = time.perf_counter() - t0
    err = p.stderr.read()
    assert p.wait(timeout=300) == 0, err
    assert set(seen) == set(markers), (seen, markers)
    return time.perf_counter() - t0, seen


def interrupt_at(cmd, delay: float) -> subprocess.CompletedProcess:
    p = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint
    )
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def check_outcome(p, folder: Path, stems) -> str:
    """'interrupted' (and every result file readable) or 'finished' (the signal came after the end)."""
    if p.returncode == 0:
        return "finished"
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert "interrupted" in p.stderr and "Traceback" not in p.stderr and "returned" not in p.stderr, p.stderr
    for stem in stems:
        for data in sorted(folder.glob(f"{stem}*.npz")):
            t, cols = read_results(data)
            meta = json.loads(data.with_suffix(".json").read_text())
            assert meta["status"] in ("interrupted", "completed") and meta["samples"] == len(t) >= 1
            assert all(len(c) == len(t) for c in cols.values())
            if ".partial" in data.name:
                assert meta["status"] == "interrupted"
    return "interrupted"


def import_time() -> float:
    """Interpreter start and ``import escmrac.cli`` (before `main` runs nothing can catch Ctrl-C)."""
    return max(timed([sys.executable, "-c", "import escmrac.cli"])[0] for _ in range(3))


def tries(make_cmd, folder: Path, stems, window: tuple[str, str] | None = None) -> dict:
    """TRIES runs, each interrupted at a uniformly drawn moment of the command's run time; with
    `window` (two stdout lines), every second moment is drawn from between them (the stepping
    phase). The reference timing comes from a second uninterrupted run, so that what the first
    one built or cached is not in it (the tries find it built too)."""
    rng = random.Random(20261215)
    t_import = import_time()
    timed(make_cmd(folder / "warm-up"), window or ())
    t_total, at = timed(make_cmd(folder / "reference"), window or ())
    seen = {"interrupted": 0, "finished": 0, "kept": 0}
    for i in range(TRIES):
        out = folder / f"try{i}"
        lo, hi = (at[window[0]], at[window[1]]) if window and i % 2 else (t_import, t_total)
        p = interrupt_at(make_cmd(out), rng.uniform(lo, hi))
        seen[check_outcome(p, out, stems)] += 1
        seen["kept"] += "kept in" in p.stderr
    return seen


@pytest.mark.slow
def test_ctrl_c_during_run_always_ends_interrupted(built_ssp, tmp_path):
    def cmd(out):
        return [
            sys.executable,
            "-m",
            "escmrac.cli",
            "run",
            str(built_ssp),
            "-p",
            "paper-simulation",
            "--stop-time",
            "6",
            "-q",
            "-o",
            str(out),
        ]

    seen = tries(cmd, tmp_path, ["results"])
    print("escmrac run, Ctrl-C at random moments:", seen)
    assert seen["interrupted"] >= TRIES // 2 and seen["kept"] >= 1


@pytest.mark.slow
def test_ctrl_c_during_demo_always_ends_interrupted(tmp_path):
    build = tmp_path / "build"

    def cmd(out):
        return [
            sys.executable,
            "-m",
            "escmrac.cli",
            "demo",
            "--build-dir",
            str(build),
            "--stop-time",
            "1",
            "-q",
            "-o",
            str(out),
        ]

    # the window: from the end of the build to the end of the last run (five runs of 1 s, stepping
    # most of that time; the figures drawn after it take longer and keep no samples)
    seen = tries(
        cmd,
        tmp_path,
        ["mimo", "siso", "fig3", "experiment_mimo", "experiment_siso"],
        window=("built", "experiment_siso ("),
    )
    print("escmrac demo, Ctrl-C at random moments:", seen)
    assert seen["interrupted"] >= TRIES // 2 and seen["kept"] >= 1


def test_interrupt_inside_string_executed_code_still_exits_130(tmp_path):
    """A Ctrl-C that lands while a subcommand's import runs code built from a string (a dataclass's
    generated __init__) is a KeyboardInterrupt there; CPython then marks the interpreter as ended
    by SIGINT, and ``python -m`` would die of the signal (-2) after printing "interrupted". Made
    deterministic here: an import hook raises it from exec'd code as `validate` imports its library."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(
        "import sys\n"
        "class Interrupt:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'escmrac.masters.structure.validate':\n"
        "            exec('raise KeyboardInterrupt', {})\n"
        "sys.meta_path.insert(0, Interrupt())\n"
    )
    p = subprocess.run(
        [sys.executable, "-m", "escmrac.cli", "validate", str(tmp_path / "any.ssp")],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), os.environ.get("PYTHONPATH", "")])},
    )
    assert (p.returncode, p.stderr.strip()) == (130, "escmrac: interrupted"), (p.returncode, p.stderr)
