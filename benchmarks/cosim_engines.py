"""Co-simulation engines on the same ``engraving.ssp``: 20 s at 1 ms, pinned and unpinned.

Engines: this master (Gauss-Seidel and Jacobi in the compiled kernel, and Gauss-Seidel in the
Python loop it falls back to: `escmrac.masters.cosim.execution.run_ssp`, every output recorded
at every step), the floor (the same FMI calls from a C loop with no connection logic and no
recording: `escmrac.masters.cosim.kernel.Kernel.floor`), fmpy's ``simulate_ssp``, libcosimpy,
ecospy, and the monolithic Python loop (`escmrac.masters.monolithic.simulate`, no FMI). With
``--native-ssp`` (default: the one built beside the temporary ``engraving.ssp``, else
``build/ssp/engraving_native.ssp`` if it exists) the master, the floor, fmpy, libcosim and ecos also
run the native FMUs' system (FMI 2.0, rows ``native:...``). Every timed run is a subprocess (so that
``taskset -c 0`` pins it to one core; the unpinned runs may use both), which first does an untimed
0.01 s warm-up run (imports, first loads); ``--repeat`` rounds (≥ 5) each run every engine pinned
and unpinned, interleaved, and the table shows the medians. A run is timed from opening the SSP to
the last step (archive extraction, instantiation and initialization included; interpreter start and imports
excluded). The last line is JSON with the Gauss-Seidel master's median divided by the others'
(pinned): ``ratio_to_ecos_pinned``, ``ratio_to_libcosim_pinned``, ``ratio_to_monolithic``,
``ratio_to_floor``, ``python_loop_ratio_to_ecos_pinned`` (the fallback loop) and, on the native
system, ``native_ratio_to_ecos_pinned``, ``native_ratio_to_libcosim_pinned``,
``native_ratio_to_floor`` and ``native_master_us_per_step`` (the master's µs per macro step on it,
the pinned median over the whole run; null without a native system).

    python benchmarks/cosim_engines.py [--ssp build/ssp/engraving.ssp] [--repeat 5] [--stop-time 20]

Without ``--ssp`` the FMUs and the archive are built into a temporary folder first. An engine
that fails (e.g. an FMU refusing a step) is reported with the simulated time it reached; its
median is then scaled to the full stop time and marked "extrapolated" in the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

H = 1e-3
PARAMETER_SET = "paper-simulation"
ENGINES = (
    "master-gs",
    "master-jacobi",
    "master-gs-python",
    "floor",
    "fmpy",
    "libcosim",
    "ecos",
    "monolithic",
)
# engines also run on the native FMUs' system (--native-ssp), as "native:<engine>"
NATIVE_ENGINES = ("master-gs", "floor", "fmpy", "libcosim", "ecos")
MARK = "@@RESULT@@ "
NOTES: list[str] = []  # why an engine stopped early (no exception raised)


# --- one engine, one run (inside the worker process) ---------------------------------------------


def run_master(ssp: str, stop: float, algorithm: str, loop: str = "kernel") -> float:
    from escmrac.masters.cosim.execution import run_ssp

    # every output of every component recorded at every step (the default record)
    r = run_ssp(ssp, PARAMETER_SET, stop_time=stop, step_size=H, algorithm=algorithm, loop=loop)
    return float(r.time[-1])


def run_floor(ssp: str, stop: float) -> float:
    """The floor: the same FMI calls as a Gauss-Seidel step (setReal, doStep, getReal per FMU,
    same value references and buffers) from a C loop with no connection logic, no recording;
    the setup (open, check, load, instantiate, initialize) as the master's `run_ssp`."""
    from escmrac.masters.cosim import kernel
    from escmrac.masters.cosim.execution import Execution, steps_between
    from escmrac.masters.structure.reader import check_system, open_system

    with open_system(ssp, PARAMETER_SET) as system:
        assert not check_system(system)
        ex = Execution(system, step_size=H, stop_time=stop)
        try:
            ex.initialize()
            n = steps_between(ex.start_time, ex.stop_time, H)
            kernel.Kernel(kernel.choose("kernel"), ex).floor(0, n)
        finally:
            ex.close()
    return n * H


def run_fmpy(ssp: str, stop: float) -> float:
    from fmpy.ssp.simulation import simulate_ssp

    # fmpy takes a ParameterSet object, not a name; the FMUs' start values are the same values
    # as "paper-simulation". It steps Jacobi, one get/set call per variable.
    r = simulate_ssp(ssp, stop_time=stop, step_size=H)
    return float(r["time"][-1] + H)


def run_libcosim(ssp: str, stop: float) -> float:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    # default parameter set = each component's first (.ssd order): "paper-simulation"
    ex = CosimExecution.from_ssp_file(ssp, step_size=int(round(H * 1e9)))
    if not ex.simulate_until(int(round(stop * 1e9))):
        from libcosimpy._internal import get_last_error_message

        NOTES.append(
            "libcosim: " + (get_last_error_message() or "simulate_until failed").splitlines()[0][:200]
        )
    reached = ex.status().current_time * 1e-9
    del ex
    return reached


def run_ecos(ssp: str, stop: float) -> float:
    from ecospy import EcosSimulation

    with EcosSimulation(ssp_path=ssp, step_size=H) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        sim.step(int(round(stop / H)))
        reached = sim.get_time()
        sim.terminate()
    return reached


def run_monolithic(ssp: str, stop: float) -> float:
    from escmrac.masters.monolithic import Scenario, simulate

    tr = simulate(Scenario(stop_time=stop, step_size=H))
    return float(tr.time[-1])


def run_engine(engine: str, ssp: str, stop: float) -> float:
    engine = engine.removeprefix("native:")
    if engine == "master-gs":
        return run_master(ssp, stop, "gauss-seidel")
    if engine == "master-jacobi":
        return run_master(ssp, stop, "jacobi")
    if engine == "master-gs-python":
        return run_master(ssp, stop, "gauss-seidel", loop="python")
    return {
        "fmpy": run_fmpy,
        "libcosim": run_libcosim,
        "ecos": run_ecos,
        "monolithic": run_monolithic,
        "floor": run_floor,
    }[engine](ssp, stop)


def worker(engine: str, ssp: str, stop: float, repeat: int) -> None:
    """Imports first (not timed), then ``repeat`` timed runs; prints one marked JSON line."""
    run_engine(engine, ssp, min(stop, 0.01))  # warm-up: imports, first-load costs
    runs, reached, error = [], [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        try:
            t_end = run_engine(engine, ssp, stop)
        except Exception as exc:  # keep the figures of an engine that stops early
            error = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
            t_end = float("nan")
        runs.append(time.perf_counter() - t0)
        reached.append(t_end)
    if NOTES and not error:
        error = NOTES[-1]
    print(MARK + json.dumps({"engine": engine, "runs": runs, "reached": reached, "error": error}), flush=True)


# --- the driver ----------------------------------------------------------------------------------


def spawn(engine: str, ssp: str, stop: float, repeat: int, pinned: bool, timeout: float) -> dict:
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--worker",
        engine,
        "--ssp",
        ssp,
        "--stop-time",
        repr(stop),
        "--repeat",
        str(repeat),
    ]
    if pinned:
        cmd = ["taskset", "-c", "0", *cmd]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"engine": engine, "runs": [], "reached": [], "error": f"timed out after {timeout:.0f} s"}
    for line in reversed(p.stdout.splitlines()):
        if line.startswith(MARK):
            return json.loads(line[len(MARK) :])
    tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or ["no output"]
    return {"engine": engine, "runs": [], "reached": [], "error": f"exit {p.returncode}: {tail[0][:300]}"}


def summarize(res: dict, stop: float) -> dict:
    runs = res["runs"]
    if not runs:
        return {
            "median_s": None,
            "min_s": None,
            "n": 0,
            "reached_s": None,
            "extrapolated": False,
            "error": res["error"],
        }
    reached = [r for r in res["reached"] if r == r]  # drop NaN
    reached_s = min(reached) if reached else 0.0
    med = statistics.median(runs)
    extrapolated = bool(res["error"]) or reached_s < stop - 1e-6
    full = med * stop / reached_s if extrapolated and reached_s > 0 else (None if extrapolated else med)
    return {
        "median_s": med,
        "min_s": min(runs),
        "n": len(runs),
        "reached_s": reached_s,
        "full_run_s": full,
        "extrapolated": extrapolated,
        "error": res["error"],
    }


def build_ssp(folder: str) -> tuple[str, str]:
    """engraving.ssp and engraving_native.ssp (FMI 2.0) built into ``folder``."""
    from escmrac.fmus.toolchain.build import build_fmus
    from escmrac.masters.structure.packer import build_native_ssp
    from escmrac.masters.structure.packer import build_ssp as pack

    build_fmus(os.path.join(folder, "fmus"))  # the native twins too (fmus/native/fmi2, fmi3)
    native = build_native_ssp(os.path.join(folder, "fmus"), folder)["engraving_native"]
    return str(pack(os.path.join(folder, "fmus"), os.path.join(folder, "engraving.ssp"))), str(native)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ssp", help="engraving.ssp to run (default: build one into a temporary folder)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per engine and pinning (default 5)")
    ap.add_argument("--stop-time", type=float, default=20.0, help="simulated seconds (default 20)")
    ap.add_argument(
        "--native-ssp",
        help="engraving_native.ssp (the native FMUs): also run "
        + ", ".join(NATIVE_ENGINES)
        + " on it (default: build/ssp/engraving_native.ssp if present)",
    )
    ap.add_argument("--engines", nargs="+", choices=ENGINES, default=list(ENGINES))
    ap.add_argument("--timeout", type=float, default=1800.0, help="per engine subprocess [s]")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker, args.ssp, args.stop_time, args.repeat)
        return 0
    tmp = built_native = None
    ssp = args.ssp
    if ssp is None:
        tmp = tempfile.mkdtemp(prefix="escmrac-bench-")
        ssp, built_native = build_ssp(tmp)
    native = (
        args.native_ssp
        or built_native
        or ("build/ssp/engraving_native.ssp" if os.path.exists("build/ssp/engraving_native.ssp") else None)
    )
    jobs = [(e, ssp) for e in args.engines] + (
        [(f"native:{e}", native) for e in NATIVE_ENGINES] if native else []
    )
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    pin_ok = shutil.which("taskset") is not None
    pinnings = (True, False) if pin_ok else (False,)
    # Rounds interleave the engines (one timed run per subprocess and round), so that a change of
    # the machine's load during the benchmark spreads over all engines instead of biasing one.
    raw: dict[tuple[str, bool], dict] = {
        (e, p): {"engine": e, "runs": [], "reached": [], "error": None} for e, _ in jobs for p in pinnings
    }
    try:
        for rnd in range(args.repeat):
            for engine, path in jobs:
                for pinned in pinnings:
                    print(
                        f"  round {rnd + 1}/{args.repeat}: {engine:14s} {'pinned' if pinned else 'unpinned'}",
                        file=sys.stderr,
                        flush=True,
                    )
                    res = spawn(engine, path, args.stop_time, 1, pinned, args.timeout)
                    acc = raw[(engine, pinned)]
                    acc["runs"] += res["runs"]
                    acc["reached"] += res["reached"]
                    acc["error"] = acc["error"] or res["error"]
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    table: dict[str, dict[str, dict]] = {
        e: {("pinned" if p else "unpinned"): summarize(raw[(e, p)], args.stop_time) for p in pinnings}
        for e, _ in jobs
    }

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"engraving.ssp, {args.stop_time:g} s at {H * 1e3:g} ms ({int(round(args.stop_time / H))} steps), "
        f"median of {args.repeat} runs per cell [s]; cpu count {os.cpu_count()}, "
        f"load average {load0:.2f} at the start, {load:.2f} at the end"
    )
    print(f"{'engine':22s}{'pinned (taskset -c 0)':>24s}{'unpinned':>14s}   note")
    for engine, cells in table.items():

        def cell(c):
            if not c or c["median_s"] is None:
                return "failed"
            return f"{c['median_s']:.3f}" + ("*" if c["extrapolated"] else "")

        notes = {c["error"] for c in cells.values() if c and c["error"]}
        reached = {
            c["reached_s"] for c in cells.values() if c and c["extrapolated"] and c["reached_s"] is not None
        }
        note = "; ".join(sorted(notes))
        if reached:
            note = f"* stopped at t = {min(reached):.3f} s: " + note
        print(f"{engine:22s}{cell(cells.get('pinned')):>24s}{cell(cells.get('unpinned', {})):>14s}   {note}")

    def full(engine, key="pinned"):
        c = table.get(engine, {}).get(key) or table.get(engine, {}).get("unpinned")
        return None if not c else c.get("full_run_s")

    def ratio(a, b):
        x, y = full(a), full(b)
        return (x / y) if x and y else None

    # master-gs steps in the compiled kernel; master-gs-python is the Python loop (the fallback)
    out = {
        "ratio_to_ecos_pinned": ratio("master-gs", "ecos"),
        "ratio_to_libcosim_pinned": ratio("master-gs", "libcosim"),
        "ratio_to_monolithic": ratio("master-gs", "monolithic"),
        "ratio_to_floor": ratio("master-gs", "floor"),
        "python_loop_ratio_to_ecos_pinned": ratio("master-gs-python", "ecos"),
        "native_ratio_to_ecos_pinned": ratio("native:master-gs", "native:ecos"),
        "native_ratio_to_libcosim_pinned": ratio("native:master-gs", "native:libcosim"),
        "native_ratio_to_floor": ratio("native:master-gs", "native:floor"),
        "native_master_us_per_step": (
            full("native:master-gs") / round(args.stop_time / H) * 1e6 if full("native:master-gs") else None
        ),
        "native_ssp": native,
    }
    out["extrapolated"] = sorted(
        e for e, cells in table.items() if any(c and c.get("extrapolated") for c in cells.values())
    )
    out["medians_s"] = {e: {k: c["median_s"] for k, c in cells.items()} for e, cells in table.items()}
    out["stop_time_s"] = args.stop_time
    out["repeat"] = args.repeat
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
