"""Ctrl-C (SIGINT) during `escmrac run` and `escmrac demo`: always "interrupted", exit status 130,
and whatever result files exist are readable (never an FMU failure, never a traceback).

Where it matters, the interrupt lands at a chosen point, every time (tests/helpers/
interrupt_hooks.py: the child sends SIGINT to itself from inside a chosen call): loading an FMU,
its initialization, a Python FMU's doStep inside the compiled kernel and inside the Python loop,
and the write of a finished run's results. A few tries at random moments of the command's own
run time (measured first, uninterrupted) are in the full tier: each must end interrupted or
finished, never anything else."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from interrupt_hooks import PYTHON_DOSTEP, sigint_env
from signal_helpers import default_sigint

from escmrac.masters.results.files import read_results, result_set_status

#: Random tries per command (full tier); the deterministic cases carry the claims.
TRIES = 5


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


def run_cmd(ssp, out, stop_time=2.0):
    return [sys.executable, "-m", "escmrac.cli", "run", str(ssp), "-p", "paper-simulation",
            "--stop-time", str(stop_time), "-q", "-o", str(out)]  # fmt: skip


def run_hooked(cmd, env) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=300, env=env, preexec_fn=default_sigint
    )


#: Where a Ctrl-C lands (module, attribute, options of sigint_env, $ESCMRAC_LOOP) and what it keeps:
#: "none" (no samples yet), "partial" (the samples so far), "complete" (the finished run's set).
PHASES = {
    "loading": (("fmpy.fmi2", "FMU2Slave.instantiate"), {"nth": 2}, None, "none"),
    "initialization": (("fmpy.fmi2", "FMU2Slave.exitInitializationMode"), {}, None, "none"),
    "kernel-stepping": (PYTHON_DOSTEP, {"at_time": 1.0}, "kernel", "partial"),
    "python-loop-stepping": (PYTHON_DOSTEP, {"at_time": 1.0}, "python", "partial"),
    "result-write": (("escmrac.masters.results.files", "write_npz"), {"after": True}, None, "complete"),
}


@pytest.mark.one_case_quick
@pytest.mark.parametrize("phase", ["kernel-stepping", *[k for k in PHASES if k != "kernel-stepping"]])
def test_ctrl_c_at_a_chosen_point_of_run_ends_interrupted(built_ssp, tmp_path, phase):
    """The same Ctrl-C at each phase: 130, "interrupted", no traceback, no FMU failure; while
    stepping the run stops at the next step boundary (the samples end one step after the doStep
    that saw it, t = 1.001 s); during the write of a finished run the set is still written whole."""
    (target, options, loop, kept) = PHASES[phase]
    env = sigint_env(tmp_path / "hook", *target, **options)
    if loop:
        env["ESCMRAC_LOOP"] = loop
    out = tmp_path / "o"
    p = run_hooked(run_cmd(built_ssp, out), env)
    assert p.returncode == 130, (p.returncode, p.stderr[-2000:])
    assert "interrupted" in p.stderr, p.stderr
    for bad in ("Traceback", "returned", "fatal", "KeyboardInterrupt"):
        assert bad not in p.stderr, p.stderr[-2000:]
    files = sorted(f.name for f in out.glob("results*")) if out.exists() else []
    if kept == "none":
        assert files == [] and "kept in" not in p.stderr, (files, p.stderr)
    elif kept == "partial":
        assert files == ["results.partial.json", "results.partial.npz"], files
        meta = json.loads((out / "results.partial.json").read_text())
        t, cols = read_results(out / "results.partial.npz")
        assert meta["status"] == "interrupted" and meta["samples"] == len(t)
        assert t[-1] == pytest.approx(1.001, abs=1e-9), t[-1]
        assert "samples up to t = 1.001 s kept in" in p.stderr, p.stderr
        assert np.all(np.isfinite(cols["Plant.x1"]))
        assert result_set_status(out, "results.partial") == "complete"
    else:
        assert files == ["results.json", "results.npz"], files
        meta = json.loads((out / "results.json").read_text())
        t, _ = read_results(out / "results.npz")
        assert meta["status"] == "completed" and t[-1] == pytest.approx(2.0)
        assert "after the last step; the results above are complete" in p.stderr, p.stderr


@pytest.mark.slow
def test_ctrl_c_in_a_demo_run_ends_interrupted_with_its_samples(tmp_path):
    """In the demo's first run (mimo), at a doStep of t = 0.5 s: 130, its samples kept."""
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "escmrac.cli", "demo", "--build-dir", str(tmp_path / "build"),
           "--stop-time", "1", "-q", "-o", str(out)]  # fmt: skip
    p = run_hooked(cmd, sigint_env(tmp_path / "hook", *PYTHON_DOSTEP, at_time=0.5))
    assert p.returncode == 130, (p.returncode, p.stderr[-2000:])
    assert "escmrac demo: interrupted; samples up to t = 0.501 s kept in" in p.stderr, p.stderr[-2000:]
    assert "Traceback" not in p.stderr and "fatal" not in p.stderr, p.stderr[-2000:]
    assert json.loads((out / "mimo.partial.json").read_text())["status"] == "interrupted"


@pytest.mark.slow
@pytest.mark.serial  # moments of wall time: one at a time under pytest-xdist
def test_ctrl_c_during_run_at_random_moments_ends_interrupted_or_finished(built_ssp, tmp_path):
    seen = tries(lambda out: run_cmd(built_ssp, out, 6), tmp_path, ["results"])
    print("escmrac run, Ctrl-C at random moments:", seen)
    assert seen["interrupted"] + seen["finished"] == TRIES


@pytest.mark.slow
@pytest.mark.serial  # moments of wall time: one at a time under pytest-xdist
def test_ctrl_c_during_demo_at_random_moments_ends_interrupted_or_finished(tmp_path):
    build = tmp_path / "build"

    def cmd(out):
        return [sys.executable, "-m", "escmrac.cli", "demo", "--build-dir", str(build),
                "--stop-time", "1", "-q", "-o", str(out)]  # fmt: skip

    # the window: from the end of the build to the end of the last run (five runs of 1 s, stepping
    # most of that time; the figures drawn after it take longer and keep no samples)
    seen = tries(
        cmd,
        tmp_path,
        ["mimo", "siso", "fig3", "experiment_mimo", "experiment_siso"],
        window=("built", "experiment_siso ("),
    )
    print("escmrac demo, Ctrl-C at random moments:", seen)
    assert seen["interrupted"] + seen["finished"] == TRIES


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
