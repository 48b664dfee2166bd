"""Real-time HIL loop: 20 s at 1 kHz against the ThrustTube emulator (a separate process, UDP loopback).

First a bare 1 kHz loop making one UDP round trip per step (`escmrac.fmus.hil.protocol.DeviceLink`,
no FMUs; ``--loop-only``: that alone), which separates the transport and the machine from the
master; then, in the same invocation, ``ssp/engraving_hil.ssd`` (parameter set ``hil``) through
the master with `escmrac.masters.cosim.realtime.RealTimeTimer`: the per-step start jitter (how
late each step starts against its wall-clock slot), the step latency (the step's work: four FMUs
and one UDP round trip) and the deadline-miss rate. The master steps and paces in the
compiled kernel (`escmrac.masters.cosim.kernel`) where a C compiler is available.

Targets (issue 10, with ``--rt-priority 20``): p99 start jitter ≤ 0.1 ms, step latency p99
≤ 0.2 ms, miss rate ≤ 1.5× the bare loop's.

Target on this 2-core machine (issue 4): p99 jitter ≤ 0.5 ms, misses ≤ 0.1 %. Other processes on
the machine disturb it; ``--rt-priority P`` runs master and emulator with SCHED_FIFO (if allowed).

    python benchmarks/realtime_loop.py [--duration 20] [--rt-priority 0] [--loop-only]

Last, the machine's floor: the same paced loop and round trip all in C, against a C echo process
(benchmarks/udp_floor.c, compiled with the system's cc; keys c_floor_*): what no master and no
device program of this machine can beat.

The last line is JSON with keys miss_rate, bare_miss_rate, p99_jitter_ms, p99_latency_ms (the
master's; bare_p99_jitter_ms, bare_p99_latency_ms the bare loop's), p50_jitter_ms, ...,
c_floor_rtt_p50_ms, c_floor_rtt_p99_ms, c_floor_p99_jitter_ms, c_floor_miss_rate (+ more).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from escmrac.fmus.hil import protocol as proto
from escmrac.masters.cosim.realtime import RealTimeTimer, format_statistics, set_realtime_priority
from escmrac.fmus.hil.emulator import EmulatorProcess
from escmrac.masters.structure.packer import build_hil_ssp


def run_loop_only(
    port: int, duration: float, h: float, timer: RealTimeTimer, key: bytes | None = None
) -> dict:
    link = proto.DeviceLink("127.0.0.1", port, key=key)
    try:
        link.exchange(0.0, 0.0, 0.0, proto.FLAG_HELLO)
        rtt = []
        timer.start(0.0)
        for k in range(int(round(duration / h))):
            link.exchange(k * h, 0.05, 0.0, proto.FLAG_ENABLE)
            rtt.append(link.last_rtt)
            timer.sleep_until((k + 1) * h)
        link.send_final(duration)
        return {
            "rtt_ms_p50": float(np.percentile(rtt, 50) * 1e3),
            "rtt_ms_p99": float(np.percentile(rtt, 99) * 1e3),
            "link": link.counters.as_dict(),
        }
    finally:
        link.close()


def run_system(
    port: int, duration: float, h: float, timer: RealTimeTimer, build_dir: Path, ssp: str | None = None
) -> dict:
    from escmrac.masters.results import metrics
    from escmrac.masters.cosim.execution import run_ssp

    ssp_path = ssp or build_hil_ssp(build_dir / "fmus", build_dir / "engraving_hil.ssp")
    res = run_ssp(
        ssp_path,
        "hil",
        stop_time=duration,
        step_size=h,
        timer=timer,
        start_values={"ThrustTubeAdapter.port": port},
    )
    state = np.column_stack([res[f"ThrustTubeAdapter.{n}"] for n in ("x1", "v1", "x2", "v2")])
    ref = np.column_stack([res[f"ReferenceModel.{n}"] for n in ("x1_ref", "v1_ref", "x2_ref", "v2_ref")])
    rtt = res["ThrustTubeAdapter.rtt"][1:]
    return {
        "rms_error_mm": metrics.rms_error(res.time, metrics.position_errors(state, ref)) * 1e3,
        "rtt_ms_p50": float(np.percentile(rtt, 50) * 1e3),
        "rtt_ms_p99": float(np.percentile(rtt, 99) * 1e3),
        "adapter_rejected": int(res["ThrustTubeAdapter.rejected"][-1]),
        "adapter_retries": int(res["ThrustTubeAdapter.retries"][-1]),
        "step_order": res.metadata["step_order"],
        "loop": res.metadata["loop"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated = wall seconds (default 20)")
    ap.add_argument("--step", type=float, default=1e-3, help="macro step [s] (default 1 ms = 1 kHz)")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority for master and emulator")
    ap.add_argument("--spin-us", type=float, default=200.0, help="busy-wait before each deadline [µs]")
    ap.add_argument("--loop-only", action="store_true", help="bare protocol exchange, no FMUs")
    ap.add_argument(
        "--build-dir", type=Path, default=None, help="where to build the FMUs/SSP (default: temp)"
    )
    ap.add_argument(
        "--ssp",
        help="the HIL system to run (default: engraving_hil.ssp built from the Python "
        "FMUs; e.g. one with the native FMUs and adapter swapped in by `escmrac swap`)",
    )
    ap.add_argument(
        "--native",
        action="store_true",
        help="run engraving_hil.ssp with the native FMI 2.0 adapter, controller and reference FMUs "
        "swapped in (escmrac swap)",
    )
    ap.add_argument(
        "--emulator-spin-ms",
        type=float,
        default=0.0,
        help="the emulator's --spin-ms: poll for the next command instead of sleeping (default 0)",
    )
    ap.add_argument("--emulator-catch-up-ms", type=float, default=0.25, help="the emulator's --catch-up-ms")
    args = ap.parse_args(argv)

    build_dir = args.build_dir or Path(tempfile.mkdtemp(prefix="escmrac-bench-"))
    if args.native:
        args.ssp = str(native_hil_ssp(build_dir))
    if not os.environ.get(proto.KEY_ENV):  # protocol version 2 on both ends, as a real set-up runs it
        os.environ[proto.KEY_ENV] = proto.make_key(Path(tempfile.mkdtemp(prefix="escmrac-key-")) / "hil.key")
    emu_args = ["--rt-priority", str(args.rt_priority + 1)] if args.rt_priority > 0 else []
    emu_args += ["--spin-ms", str(args.emulator_spin_ms), "--catch-up-ms", str(args.emulator_catch_up_ms)]
    sched = set_realtime_priority(args.rt_priority)
    load_before = os.getloadavg()
    # the bare loop first, the master second: this virtual machine has noisy periods (its host's),
    # and a run is only as good as its period; the master is not given the first one (docs/master.md)
    modes = ["loop-only"] if args.loop_only else ["loop-only", "system"]
    measured = {mode: measure(mode, args, emu_args, build_dir) for mode in modes}
    main_mode = modes[-1]
    floor = c_floor(args.duration, args.step, args.spin_us, args.rt_priority, build_dir)
    print(
        f"{sched}; load average before {load_before[0]:.2f}, after {os.getloadavg()[0]:.2f}; "
        f"cores {os.cpu_count()}"
    )
    for mode, (stats, extra, wall, error, emu_summary) in measured.items():
        bare = "bare loop: one UDP round trip per step, no FMUs"
        print(f"-- {'engraving_hil.ssp through the master' if mode == 'system' else bare}")
        print(format_statistics(stats))
        print(
            f"round trip ms: p50 {extra['rtt_ms_p50']:.3f}  p99 {extra['rtt_ms_p99']:.3f}; wall {wall:.2f} s"
        )
        if error:
            print(f"run stopped early: {error}")
        if "rms_error_mm" in extra:
            print(
                f"tracking rms |e| {extra['rms_error_mm']:.4f} mm; "
                f"adapter rejected {extra['adapter_rejected']}, "
                f"retries {extra['adapter_retries']}; master loop: {extra['loop']}"
            )
        if emu_summary:
            print(
                f"emulator: accepted {emu_summary['accepted']}, rejected {emu_summary['rejected']}, "
                f"watchdog trips {emu_summary['watchdog_trips']}"
            )
    if floor:
        print("-- the machine's floor: the same loop in C against a C echo process (benchmarks/udp_floor.c)")
        print(
            f"round trip ms: p50 {floor['c_floor_rtt_p50_ms']:.3f}  p99 {floor['c_floor_rtt_p99_ms']:.3f}  "
            f"max {floor['c_floor_rtt_max_ms']:.3f}; "
            f"start jitter ms p99 {floor['c_floor_p99_jitter_ms']:.3f}; "
            f"misses {100 * floor['c_floor_miss_rate']:.3f} %"
        )
    stats, extra, wall, error, emu_summary = measured[main_mode]
    jit = stats["jitter_ms"]
    out = {
        "p50_jitter_ms": jit["p50"],
        "p99_jitter_ms": jit["p99"],
        "max_jitter_ms": jit["max"],
        "miss_rate": stats["miss_rate"],
        "deadline_misses": stats["deadline_misses"],
        "steps": stats["steps"],
        "p50_latency_ms": stats["latency_ms"]["p50"],
        "p99_latency_ms": stats["latency_ms"]["p99"],
        "max_latency_ms": stats["latency_ms"]["max"],
        "rtt_p50_ms": extra["rtt_ms_p50"],
        "rtt_p99_ms": extra["rtt_ms_p99"],
        "mode": main_mode,
        "loop": extra.get("loop"),
        "scheduling": sched,
        "load_average": load_before[0],
        "watchdog_trips": emu_summary["watchdog_trips"] if emu_summary else None,
        "completed": error is None,
        "error": error,
        "native": args.native,
        "ssp": args.ssp,
        "emulator_spin_ms": args.emulator_spin_ms,
        "emulator_catch_up_ms": args.emulator_catch_up_ms,
    }
    if main_mode != "loop-only":
        bare = measured["loop-only"][0]
        out.update(
            {
                "bare_miss_rate": bare["miss_rate"],
                "bare_p99_jitter_ms": bare["jitter_ms"]["p99"],
                "bare_p99_latency_ms": bare["latency_ms"]["p99"],
                "miss_rate_to_bare": (stats["miss_rate"] / bare["miss_rate"]) if bare["miss_rate"] else None,
            }
        )
    out.update(floor)
    print(json.dumps(out))
    return 0


def c_floor(duration: float, step: float, spin_us: float, priority: int, build_dir: Path) -> dict:
    """benchmarks/udp_floor.c compiled with the system's cc and run for the same steps: {} without cc."""
    import shutil
    import subprocess

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        print("no C compiler: the C floor is not measured")
        return {}
    exe = build_dir / "udp_floor"
    subprocess.run(
        [cc, "-O2", "-o", str(exe), str(Path(__file__).with_name("udp_floor.c")), "-lm"], check=True
    )
    run = subprocess.run(
        [str(exe), str(int(round(duration / step))), str(step * 1e6), str(spin_us), str(priority)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(run.stdout.strip().splitlines()[-1])


def native_hil_ssp(build_dir: Path) -> Path:
    """engraving_hil.ssp with the native FMI 2.0 twins of its four components swapped in."""
    from escmrac.fmus.toolchain.native_build import build_native_fmus
    from escmrac.masters.structure.swap import swap

    names = ("ThrustTubeAdapter", "EscMracController", "ReferenceModel", "ReferenceSignal")
    native = build_native_fmus(build_dir / "native-build", names)
    ssp = build_hil_ssp(build_dir / "fmus", build_dir / "engraving_hil_native.ssp")
    for name in names:
        swap(ssp, name, native[(name, 2)])
    return ssp


def measure(mode: str, args, emu_args, build_dir: Path):
    """One paced run against a fresh emulator: (statistics, extra, wall s, error or None, emulator
    summary)."""
    timer = RealTimeTimer(spin=args.spin_us * 1e-6, max_consecutive_misses=10**9)
    error = None
    with EmulatorProcess(*emu_args) as emu:
        t0 = time.perf_counter()
        try:
            if mode == "loop-only":
                extra = run_loop_only(
                    emu.port, args.duration, args.step, timer, proto.load_key(os.environ[proto.KEY_ENV])
                )
            else:
                extra = run_system(emu.port, args.duration, args.step, timer, build_dir, args.ssp)
        except (proto.LinkLost, RuntimeError) as exc:  # a lost link or real time given up: report it
            error = str(exc).splitlines()[0][:400]
            extra = {"rtt_ms_p50": float("nan"), "rtt_ms_p99": float("nan")}
        wall = time.perf_counter() - t0
        emu_summary = emu.stop()
    return timer.statistics(), extra, wall, error, emu_summary


if __name__ == "__main__":
    sys.exit(main())
