"""Sweep throughput of the cosim engine on loaded systems, against the kernel-only floor (issue 19).

    python benchmarks/sweep_throughput.py [--runs 48] [--python-runs 8] [--monolithic-runs 4] [--repeats 5]

All figures are measured in this one invocation, side by side, on runs of 20 s at 1 ms:

    native_runs_per_s_per_core    `run_sweep` of engraving_native.ssp on 1 local worker pinned to one
                                  core: wall time of the sweep call (a new worker plugin, so the
                                  worker loads the system again: set-up, Dask, metrics and the table
                                  included; the cluster's start-up not)              target ≥ 40
    kernel_runs_per_s             the same runs on one already loaded `LoadedSystem` in this process,
                                  pinned to the worker's core: per run the reset, the parameters
                                  and the kernel's stepping (no Dask, no metrics): the floor of
                                  this design
    ratio_to_kernel               native_runs_per_s_per_core / kernel_runs_per_s      target ≥ 0.7
    python_runs_per_s_per_core    the same sweep on engraving.ssp (Python FMUs)
    python_ratio_to_kernel        against the kernel-only loop on the Python FMUs     target ≥ 0.8
    monolithic_runs_per_s_per_core  the numpy loop's sweep (engine = "monolithic"), for comparison
    speedup_2_workers             native sweep on 2 workers (one core each) / on 1    target ≥ 1.85
    kernel_speedup_2_processes    the kernel-only loop of the same runs split over 2 processes (a
                                  core each, no Dask) / in 1: what the machine's two cores give
                                  this work, the ceiling of the figure above

The machine has 2 cores; the client and the scheduler share them with the workers, so other load
(see the load average printed before and after) lowers every figure. The best of ``--repeats``
(``--python-repeats``) interleaved repeats counts. Each sweep prints how much of its wall time the
runs themselves took (the rows' wall_time: the run and its metrics), the rest being Dask, the
client and the table. The last line is JSON.
"""

from __future__ import annotations

import argparse
import io
import json
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import sweep_scaling  # benchmarks/: its spec and cluster

from escmrac.masters.cosim.loaded import LoadedSystem
from escmrac.masters.sweep.runner import RECORD, read_table, run_sweep
from escmrac.masters.sweep.spec import load_spec

STEP = 1e-3


def make_spec(folder: Path, name: str, runs: int, ssp: Path | None, stop: float, engine="cosim") -> Path:
    """sweep_scaling's spec (k_e × mimo, `runs` runs) in a folder of its own."""
    (folder / name).mkdir()
    return sweep_scaling.make_spec(folder / name, runs, stop, engine, ssp)


class Cluster(sweep_scaling.Cluster):
    """sweep_scaling's warmed LocalCluster, each worker process pinned to a core of its own."""

    def __init__(self, workers: int):
        super().__init__(workers)
        cores = sorted(os.sched_getaffinity(0))
        for i, address in enumerate(sorted(self.client.nthreads())):
            self.client.run(os.sched_setaffinity, 0, {cores[i % len(cores)]}, workers=[address])

    def sweep(self, spec, out: Path) -> float:
        """Wall time of one `run_sweep` (the worker loads the system anew: a new plugin)."""
        t0 = time.perf_counter()
        result = run_sweep(spec, output=out, client=self.client, stream=io.StringIO())
        wall = time.perf_counter() - t0
        assert result.failed == 0 and len(result.executed) == len(spec.runs()), result.counts
        rows = read_table(out / "results.csv")
        in_runs = sum(r["wall_time"] for r in rows)
        print(
            f"  {spec.path.parent.name} sweep on {len(self.client.nthreads())} worker(s): {wall:.2f} s, "
            f"of which the runs' own wall time (run + metrics) {in_runs:.2f} s summed over workers"
        )
        return wall


def kernel_loop(spec) -> float:
    """Wall time of the spec's runs on one already loaded system in this process, pinned to the
    first core as the 1-worker sweep's worker is (so that both get the same share of a core)."""
    runs = spec.runs()
    mine = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(mine)})
    try:
        return _kernel_loop(spec, runs)
    finally:
        os.sched_setaffinity(0, mine)


def _kernel_loop(spec, runs) -> float:
    with LoadedSystem(spec.ssp, spec.parameter_set, record=list(RECORD)) as system:
        system.run(stop_time=1.0)  # loaded and instantiated before the clock starts
        t0 = time.perf_counter()
        for run in runs:
            system.run(
                start_values=dict(run.values),
                stop_time=run.stop_time,
                step_size=run.step_size,
                algorithm=run.algorithm,
            )
        wall = time.perf_counter() - t0
        assert system.recreated == [], system.recreated
    return wall


def _pinned_kernel_loop(spec_path: Path, core: int, part: int, parts: int) -> float:
    """In a pool process: the kernel-only loop of every `parts`-th run of the spec, pinned to `core`."""
    os.sched_setaffinity(0, {core})
    spec = load_spec(spec_path)
    return _kernel_loop(spec, spec.runs()[part::parts])


def kernel_speedup(spec, pool) -> tuple[float, float]:
    """(one process, two in parallel) wall times of the kernel-only loop of the spec's runs, each
    process pinned to a core of its own: what two cores give this work with no Dask at all (the
    ceiling of `speedup_2_workers`)."""
    cores = sorted(os.sched_getaffinity(0))
    one = pool.submit(_pinned_kernel_loop, spec.path, cores[0], 0, 1).result()
    halves = [pool.submit(_pinned_kernel_loop, spec.path, cores[i % len(cores)], i, 2) for i in range(2)]
    return one, max(f.result() for f in halves)


def main(argv=None) -> int:
    import logging

    logging.getLogger("distributed").setLevel(logging.WARNING)
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=48, help="native runs (even, ≥ 48 for the issue's figure)")
    p.add_argument("--python-runs", type=int, default=8)
    p.add_argument("--monolithic-runs", type=int, default=4)
    p.add_argument("--repeats", type=int, default=5, help="interleaved repeats of the native figures")
    p.add_argument("--python-repeats", type=int, default=2, help="the same for the Python FMU figures")
    p.add_argument("--stop-time", type=float, default=20.0, help="s per run (the issue's figures: 20)")
    args = p.parse_args(argv)
    for n in (args.runs, args.python_runs, args.monolithic_runs):
        if n < 2 or n % 2:
            p.error("run counts must be even and ≥ 2")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        from escmrac.fmus.toolchain.build import build_fmus
        from escmrac.fmus.toolchain.native_build import build_native_fmus
        from escmrac.masters.structure.systems import NATIVE_SYSTEMS
        from escmrac.masters.structure.packer import build_native_ssp, build_ssp

        build_fmus(tmp / "fmus")
        python_ssp = build_ssp(tmp / "fmus", tmp / "engraving.ssp")
        native_fmus = build_native_fmus(tmp / "native-build")
        root = next(iter(native_fmus.values())).parents[2]
        native_ssp = build_native_ssp(root, tmp / "native-ssp")[NATIVE_SYSTEMS[2]]
        native = load_spec(make_spec(tmp, "native", args.runs, native_ssp, args.stop_time))
        python = load_spec(make_spec(tmp, "python", args.python_runs, python_ssp, args.stop_time))
        mono = load_spec(
            make_spec(tmp, "monolithic", args.monolithic_runs, None, args.stop_time, "monolithic")
        )
        load0 = os.getloadavg()[0]
        print(
            f"{args.runs} native / {args.python_runs} Python / {args.monolithic_runs} monolithic runs of "
            f"{args.stop_time} s at {STEP} s; {os.cpu_count()} cores; load average {load0:.2f}; "
            f"best of {args.repeats}"
        )
        clusters = {w: Cluster(w) for w in (1, 2)}
        pool = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"))
        times: dict[str, list[float]] = {"kernel": [], 1: [], 2: [], "one": [], "two": []}
        try:
            for rep in range(args.repeats):  # interleaved: a burst of other load hits all alike
                times["kernel"].append(kernel_loop(native))
                for w, cl in clusters.items():
                    times[w].append(cl.sweep(native, tmp / f"native-{w}-{rep}"))
                one, two = kernel_speedup(native, pool)
                times["one"].append(one)
                times["two"].append(two)
            python_kernel, python_sweep = [], []
            for rep in range(args.python_repeats):
                python_kernel.append(kernel_loop(python))
                python_sweep.append(clusters[1].sweep(python, tmp / f"python-{rep}"))
            python_kernel, python_sweep = min(python_kernel), min(python_sweep)
            mono_sweep = clusters[1].sweep(mono, tmp / "monolithic")
        finally:
            pool.shutdown()
            for cl in clusters.values():
                cl.close()
        best = {k: min(v) for k, v in times.items()}
        n = len(native.runs())
        native_rate, kernel_rate = n / best[1], n / best["kernel"]
        python_rate = len(python.runs()) / python_sweep
        python_kernel_rate = len(python.runs()) / python_kernel
        mono_rate = len(mono.runs()) / mono_sweep
        speedup = best[1] / best[2]
        load1 = os.getloadavg()[0]
        for label, rate, target in (
            ("native sweep, 1 worker", native_rate, "≥ 40 runs/s"),
            ("native kernel-only loop", kernel_rate, ""),
            ("Python FMU sweep, 1 worker", python_rate, ""),
            ("Python FMU kernel-only loop", python_kernel_rate, ""),
            ("monolithic sweep, 1 worker", mono_rate, ""),
        ):
            print(f"{label:28s}: {rate:8.2f} runs/s  {1e3 / rate:8.1f} ms/run  {target}")
        print(
            f"native: all sweeps 1 worker {', '.join(f'{t:.2f}' for t in times[1])} s, 2 workers "
            f"{', '.join(f'{t:.2f}' for t in times[2])} s, kernel "
            f"{', '.join(f'{t:.2f}' for t in times['kernel'])} s"
        )
        print(
            f"ratio to the kernel: native {native_rate / kernel_rate:.3f} (target ≥ 0.7), Python "
            f"{python_rate / python_kernel_rate:.3f} (target ≥ 0.8)"
        )
        ceiling = best["one"] / best["two"]
        print(
            f"speedup 1 -> 2 workers: {speedup:.3f} (target ≥ 1.85); the kernel-only loop in 2 processes "
            f"(a core each, no Dask) against 1: {ceiling:.3f}"
        )
        print(f"load average before/after: {load0:.2f}/{load1:.2f} (above ~1 other jobs share the 2 cores)")
        print(
            json.dumps(
                {
                    "native_runs_per_s_per_core": round(native_rate, 3),
                    "kernel_runs_per_s": round(kernel_rate, 3),
                    "ratio_to_kernel": round(native_rate / kernel_rate, 4),
                    "python_runs_per_s_per_core": round(python_rate, 4),
                    "python_ratio_to_kernel": round(python_rate / python_kernel_rate, 4),
                    "monolithic_runs_per_s_per_core": round(mono_rate, 4),
                    "speedup_2_workers": round(speedup, 4),
                    "kernel_speedup_2_processes": round(ceiling, 4),
                    "runs": {"native": n, "python": len(python.runs()), "monolithic": len(mono.runs())},
                    "stop_time": args.stop_time,
                    "step_size": STEP,
                    "repeats": args.repeats,
                    "startup_s_2_workers": round(clusters[2].startup, 3),
                    "load_average": [round(load0, 2), round(load1, 2)],
                }
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
