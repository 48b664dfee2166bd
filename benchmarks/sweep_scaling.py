"""Sweep throughput on Dask: 1 and 2 local worker processes against the same runs in a plain loop.

    python benchmarks/sweep_scaling.py [--runs 32] [--stop-time 6] [--engine monolithic|cosim]

Every figure is wall time on this machine, measured from the first submission to the last row
written (the table, progress and metrics included). Cluster start-up (processes spawning and
importing numpy/escmrac) is a one-off cost per sweep, reported apart. The loop baseline runs
`execute_run` for the same runs one after the other in this process.

    speedup_2_workers = throughput(2 workers) / throughput(1 worker)       target ≥ 1.85
    overhead_fraction = (T(1 worker) − T(loop)) / T(loop)                  target ≤ 0.05
    cpu_overhead_fraction: the same with CPU time (this process + the worker processes), which
    other load on the machine does not inflate

The machine has 2 cores; the client and the scheduler share them with the two workers, so other
load on the machine (e.g. other jobs) lowers the speedup. The last line is JSON.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from escmrac.masters.sweep.runner import execute_run, run_sweep, start_client
from escmrac.masters.sweep.spec import load_spec


def make_spec(folder: Path, runs: int, stop_time: float, engine: str, ssp: Path | None) -> Path:
    head = f'engine = "{engine}"\nstop_time = {stop_time}\n' + (f'ssp = "{ssp}"\n' if ssp else "")
    spec = folder / "bench.toml"
    spec.write_text(
        "[sweep]\n"
        + head
        + textwrap.dedent(f"""
        [grid]
        "ContactEnvironment.k_e" = {{ start = 1.0, stop = 3.0, num = {runs // 2} }}
        "EscMracController.mimo" = [true, false]
        """)
    )
    return spec


class Cluster:
    """A LocalCluster of `workers` single-thread processes, warmed (code imported) once."""

    def __init__(self, workers: int):
        t0 = time.perf_counter()
        self.client, self.cluster = start_client(None, workers)  # the local cluster `escmrac sweep` starts
        self.client.run(__import__, "escmrac.masters.sweep.runner")  # as on a warm cluster
        self.startup = time.perf_counter() - t0
        self.workers = workers
        self.pids = list(self.client.run(os.getpid).values())

    def _worker_cpu(self) -> float:
        import psutil  # a dependency of distributed

        return sum(sum(psutil.Process(pid).cpu_times()[:2]) for pid in self.pids)

    def sweep(self, spec, out: Path) -> tuple[float, float]:
        """(wall time, CPU time of this process + the workers) of one sweep."""
        t0, c0, w0 = time.perf_counter(), time.process_time(), self._worker_cpu()
        result = run_sweep(spec, output=out, client=self.client, stream=io.StringIO())
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0 + self._worker_cpu() - w0
        assert result.failed == 0 and len(result.executed) == len(spec.runs()), result.counts
        return wall, cpu

    def close(self):
        self.client.close()
        self.cluster.close()


def loop(spec, runs) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    for run in runs:
        row = execute_run(run, spec.ssp_bytes)
        assert row["status"] == "ok", row["error"]
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv=None) -> int:
    import logging

    logging.getLogger("distributed").setLevel(logging.WARNING)
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=32)
    p.add_argument("--stop-time", type=float, default=6.0)
    p.add_argument("--engine", choices=("monolithic", "cosim"), default="monolithic")
    p.add_argument("--repeats", type=int, default=2, help="interleaved repeats; the best time of each counts")
    args = p.parse_args(argv)
    if args.runs < 2 or args.runs % 2:
        p.error("--runs must be even and ≥ 2")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ssp = None
        if args.engine == "cosim":
            from escmrac.fmus.toolchain.build import build_fmus
            from escmrac.masters.structure.packer import build_ssp

            build_fmus(tmp / "fmus")
            ssp = build_ssp(tmp / "fmus", tmp / "engraving.ssp")
        spec = load_spec(make_spec(tmp, args.runs, args.stop_time, args.engine, ssp))
        runs = spec.runs()
        load0 = os.getloadavg()[0]
        print(
            f"{len(runs)} runs, {args.engine}, stop_time {args.stop_time} s, step {spec.step_size} s; "
            f"{os.cpu_count()} cores; load average {load0:.2f}; best of {args.repeats}"
        )
        execute_run(runs[0], spec.ssp_bytes)  # warm this process too (imports, caches)
        clusters = {w: Cluster(w) for w in (1, 2)}
        times = {"loop": [], 1: [], 2: []}
        try:
            for rep in range(args.repeats):  # interleaved, so that a burst of other load hits all alike
                times["loop"].append(loop(spec, runs))
                for w, cl in clusters.items():
                    times[w].append(cl.sweep(spec, tmp / f"out-{w}-{rep}"))
        finally:
            for cl in clusters.values():
                cl.close()
        best = {k: min(t for t, _ in v) for k, v in times.items()}
        cpu = {k: min(c for _, c in v) for k, v in times.items()}
        n = len(runs)
        print(
            f"plain loop : {best['loop']:7.2f} s  {n / best['loop'] * 60:7.1f} runs/min  "
            f"({best['loop'] / n * 1e3:.1f} ms/run; CPU {cpu['loop']:.2f} s)   "
            f"all: {', '.join(f'{t:.2f}' for t, _ in times['loop'])}"
        )
        for w in (1, 2):
            print(
                f"{w} worker{'s' if w > 1 else ' '}  : {best[w]:7.2f} s  {n / best[w] * 60:7.1f} runs/min  "
                f"(CPU {cpu[w]:.2f} s; start-up {clusters[w].startup:.2f} s, not included)   "
                f"all: {', '.join(f'{t:.2f}' for t, _ in times[w])}"
            )
        speedup = best[1] / best[2]
        overhead = (best[1] - best["loop"]) / best["loop"]
        per_run_ms = (best[1] - best["loop"]) / n * 1e3
        cpu_overhead = (cpu[1] - cpu["loop"]) / cpu["loop"]  # insensitive to other load on the machine
        load1 = os.getloadavg()[0]
        print(f"speedup 1 -> 2 workers: {speedup:.3f} (target >= 1.85)")
        print(
            f"overhead of 1 worker vs the loop: {overhead * 100:.2f} % = {per_run_ms:.2f} ms/run "
            "(target <= 5 %)"
        )
        print(
            "CPU overhead of 1 worker (client + scheduler + worker processes) vs the loop: "
            f"{cpu_overhead * 100:.2f} %"
        )
        print(f"load average before/after: {load0:.2f}/{load1:.2f} (above ~1 other jobs share the 2 cores)")
        print(
            json.dumps(
                {
                    "speedup_2_workers": round(speedup, 4),
                    "overhead_fraction": round(overhead, 4),
                    "runs": n,
                    "engine": args.engine,
                    "stop_time": args.stop_time,
                    "repeats": args.repeats,
                    "loop_runs_per_min": round(n / best["loop"] * 60, 2),
                    "runs_per_min_1_worker": round(n / best[1] * 60, 2),
                    "runs_per_min_2_workers": round(n / best[2] * 60, 2),
                    "overhead_ms_per_run": round(per_run_ms, 3),
                    "cpu_overhead_fraction": round(cpu_overhead, 4),
                    "startup_s_2_workers": round(clusters[2].startup, 3),
                    "load_average": [round(load0, 2), round(load1, 2)],
                }
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
