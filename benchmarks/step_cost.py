"""Where the time of one macro step goes: the FMI calls alone, the compiled kernel, the Python loop.

One `Execution` of ``engraving.ssp`` (parameter set ``paper-simulation``, every output recorded),
stepped in 1000-step chunks, interleaved: the floor (``Kernel.floor``: setReal, doStep, getReal
per FMU from fixed buffers, no connection logic, no recording; on a second set of instances, as
it feeds them stale inputs), the kernel (``escmrac_run``: connections, recording every output) and
the Python loop (``Execution.advance`` plus the recorder), which continue one run
between them (the same semantics, 20 s for the default 20 chunks). Per step, the minimum over the
chunks of each [µs] (the least disturbed by other processes) and the median. Run it pinned for stable figures:

    taskset -c 0 python benchmarks/step_cost.py [--ssp build/ssp/engraving.ssp] [--chunks 20]

The last line is JSON: floor_us, kernel_us, python_loop_us (minima), kernel_over_floor_us,
python_over_kernel_us.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time

CHUNK = 1000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ssp", help="engraving.ssp (default: build one into a temporary folder)")
    ap.add_argument("--chunks", type=int, default=20, help="1000-step chunks per variant (default 20)")
    args = ap.parse_args(argv)

    from escmrac.masters.cosim import kernel
    from escmrac.masters.cosim.execution import Execution
    from escmrac.masters.cosim.observers import Recorder
    from escmrac.masters.structure.reader import open_system

    ssp = args.ssp
    if ssp is None:
        sys.path.insert(0, __file__.rsplit("/", 1)[0])
        from cosim_engines import build_ssp

        ssp = build_ssp(tempfile.mkdtemp(prefix="escmrac-bench-"))
    n = 2 * args.chunks * CHUNK
    with open_system(ssp, "paper-simulation") as system:
        # the floor feeds the FMUs stale inputs, so it steps its own instances
        ex, floor_ex = (Execution(system, step_size=1e-3, stop_time=n * 1e-3) for _ in range(2))
        try:
            ex.initialize()
            floor_ex.initialize()
            rec = Recorder(ex.recorded)
            rec.start(ex, n)
            rec.observe(0, 0.0)
            kern = kernel.Kernel(kernel.choose("kernel"), ex)
            kern.record_into(rec)
            floor = kernel.Kernel(kernel.choose("kernel"), floor_ex)
            times = {"floor": [], "kernel": [], "python": []}
            k = k_floor = 0
            for _ in range(args.chunks):
                for variant in times:
                    t0 = time.perf_counter()
                    if variant == "floor":
                        floor.floor(k_floor, k_floor + CHUNK)
                        k_floor += CHUNK
                    elif variant == "kernel":
                        kern.k.rec_n = rec.n_rows
                        code, _ = kern.run(k, k + CHUNK, False)
                        kern.drain()
                        assert code == kernel.DONE, code
                        k += CHUNK
                    else:
                        for j in range(k, k + CHUNK):
                            ex.advance(j, j * 1e-3)
                            rec.observe(j + 1, (j + 1) * 1e-3)
                        k += CHUNK
                    times[variant].append((time.perf_counter() - t0) / CHUNK * 1e6)
        finally:
            ex.close()
            floor_ex.close()
    n_fmus = len(ex.slaves)
    print(
        f"engraving.ssp, {n_fmus} FMUs, {len(ex.recorded)} recorded variables; per macro step [µs] over "
        f"{args.chunks} chunks of {CHUNK} steps each:"
    )
    print(f"{'':34s}{'min':>9s}{'median':>9s}")
    labels = {
        "floor": "FMI calls only (floor, C)",
        "kernel": "kernel (connections + recording)",
        "python": "Python loop (+ recorder)",
    }
    for v, label in labels.items():
        print(f"{label:34s}{min(times[v]):9.2f}{statistics.median(times[v]):9.2f}")
    lo = {v: min(t) for v, t in times.items()}
    print(
        json.dumps(
            {
                "floor_us": lo["floor"],
                "kernel_us": lo["kernel"],
                "python_loop_us": lo["python"],
                "kernel_over_floor_us": lo["kernel"] - lo["floor"],
                "python_over_kernel_us": lo["python"] - lo["kernel"],
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
