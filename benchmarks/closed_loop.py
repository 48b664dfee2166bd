"""Closed-loop speed: the monolithic loop and each FMU's doStep through fmpy.

    python benchmarks/closed_loop.py [--runs 3] [--fmu-steps 5000]

Prints µs per step of `escmrac.masters.monolithic.simulate` (default scenario, 20 s at 1 ms,
median of --runs runs), µs per doStep of each FMU through fmpy with its inputs set every step
(setReal of all inputs + doStep, median of --runs blocks of --fmu-steps steps), the cost of
reading all of an FMU's Real outputs and of an FMU state get + set, and the whole Gauss-Seidel
FMU loop (5 FMUs, fmpy). For the native (C) FMUs (FMI 2.0, Linux binary): µs per setReal(inputs)
+ doStep through raw calls from C (benchmarks/native_dostep.c, no Python in the loop) and through
fmpy, side by side with the Python FMUs in the same run.
The last line is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import statistics
import tempfile
import time
from pathlib import Path

H = 1e-3


def monolithic_us_per_step(runs: int) -> float:
    from escmrac.masters.monolithic import Scenario, simulate

    times = []
    for _ in range(runs):
        sc = Scenario(stop_time=20.0, step_size=H)
        t0 = time.perf_counter()
        simulate(sc)
        times.append((time.perf_counter() - t0) / (sc.steps + 1))
    return statistics.median(times) * 1e6


class Slave:
    def __init__(self, path: Path, name: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        self.outputs = [
            v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"
        ]
        self.dir = extract(str(path))
        self.s = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.s.instantiate()
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()

    def close(self):
        self.s.terminate()
        self.s.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def fmu_figures(path: Path, name: str, steps: int, runs: int) -> tuple[float, float, float]:
    """(µs per setReal(inputs) + doStep, µs per getReal(all Real outputs), µs per FMU state
    get + set + free)."""
    f = Slave(path, name)
    f.s.exitInitializationMode()
    set_real, do_step, get_real = f.s.setReal, f.s.doStep, f.s.getReal
    ins, outs = f.inputs, f.outputs
    values = [[1e-3 * math.sin(0.001 * k + i) for i in range(len(ins))] for k in range(steps)]
    step_times, get_times = [], []
    k0 = 0
    for _ in range(runs):
        t0 = time.perf_counter()
        for k in range(steps):
            if ins:
                set_real(ins, values[k])
            do_step((k0 + k) * H, H)
        step_times.append((time.perf_counter() - t0) / steps)
        k0 += steps
        t0 = time.perf_counter()
        for _ in range(steps):
            get_real(outs)
        get_times.append((time.perf_counter() - t0) / steps)
    state_times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(200):
            state = f.s.getFMUstate()
            f.s.setFMUstate(state)
            f.s.freeFMUstate(state)
        state_times.append((time.perf_counter() - t0) / 200)
    f.close()
    return tuple(statistics.median(x) * 1e6 for x in (step_times, get_times, state_times))


def fmpy_loop_us_per_step(paths: dict[str, Path], seconds: float) -> float:
    """The five FMUs in the Gauss-Seidel order (controller, environment, plant, reference model,
    signal), through fmpy: the cost a Python master pays per communication step."""
    f = {n: Slave(p, n) for n, p in paths.items()}
    sig, ref, plant, env, ctrl = (
        f[n]
        for n in ("ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment", "EscMracController")
    )
    vr = lambda s, names: [s.vr[n] for n in names]  # noqa: E731
    pos, refs = ["x1", "v1", "x2", "v2"], ["x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref"]
    p_out, r_out, c_in_pos, c_in_ref = vr(plant, pos), vr(ref, refs), vr(ctrl, pos), vr(ctrl, refs)
    e_in, e_out, c_u = vr(env, pos), vr(env, ["fe1", "fe2"]), vr(ctrl, ["u1", "u2"])
    p_in, s_out, r_in = vr(plant, ["u1", "u2", "fe1", "fe2"]), vr(sig, ["r1", "r2"]), vr(ref, ["r1", "r2"])
    for s in f.values():
        s.s.exitInitializationMode()
    n = int(round(seconds / H))
    t0 = time.perf_counter()
    for k in range(n):
        t = k * H
        x = plant.s.getReal(p_out)
        ctrl.s.setReal(c_in_pos, x)
        ctrl.s.setReal(c_in_ref, ref.s.getReal(r_out))
        ctrl.s.doStep(t, H)
        env.s.setReal(e_in, x)
        env.s.doStep(t, H)
        plant.s.setReal(p_in, ctrl.s.getReal(c_u) + env.s.getReal(e_out))
        plant.s.doStep(t, H)
        ref.s.setReal(r_in, sig.s.getReal(s_out))
        ref.s.doStep(t, H)
        sig.s.doStep(t, H)
    elapsed = (time.perf_counter() - t0) / n
    for s in f.values():
        s.close()
    return elapsed * 1e6


def _native_driver(folder: Path) -> Path | None:
    """Compile benchmarks/native_dostep.c (system cc, else zig cc); None if neither works here."""
    import subprocess
    import sys

    from escmrac.fmus.toolchain.native_build import zig_command
    from escmrac.fmus.toolchain.native_codegen import NATIVE_DIR

    if not sys.platform.startswith("linux"):
        return None
    source = Path(__file__).with_name("native_dostep.c")
    exe = folder / "native_dostep"
    cc = shutil.which("cc")
    compiler = [cc] if cc else ([*zig_command(), "cc"] if zig_command() else None)
    if compiler is None:
        return None
    subprocess.run(
        [
            *compiler,
            "-O2",
            "-std=c99",
            f"-I{NATIVE_DIR / 'include'}",
            str(source),
            "-o",
            str(exe),
            "-ldl",
            "-lm",
        ],
        check=True,
    )
    return exe


def native_raw_us_per_step(driver: Path, path: Path, steps: int, runs: int) -> float:
    """µs per fmi2SetReal(inputs) + fmi2DoStep of a native FMU's Linux binary, called from C."""
    import subprocess

    from fmpy import extract, read_model_description

    md = read_model_description(str(path))
    inputs = [str(v.valueReference) for v in md.modelVariables if v.causality == "input"]
    folder = Path(extract(str(path)))
    try:
        lib = folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
        out = subprocess.run(
            [str(driver), str(lib), md.guid, str(steps), str(runs), *inputs],
            capture_output=True,
            text=True,
            check=True,
        )
        return float(out.stdout) * 1e-3
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="repetitions (median); ≥ 3")
    ap.add_argument("--fmu-steps", type=int, default=5000, help="doSteps per FMU and run")
    ap.add_argument("--loop-seconds", type=float, default=5.0, help="simulated time of the FMU loop")
    args = ap.parse_args(argv)
    runs = max(3, args.runs)

    from escmrac.fmus.toolchain.build import build_fmus

    mono = monolithic_us_per_step(runs)
    print(f"monolithic closed loop (20 s at 1 ms, median of {runs}): {mono:.1f} us/step")
    with tempfile.TemporaryDirectory(prefix="escmrac-bench-") as tmp:
        t0 = time.perf_counter()
        paths = build_fmus(Path(tmp))
        build_s = time.perf_counter() - t0
        print(f"escmrac build (5 FMUs + native twins): {build_s:.2f} s")
        step_us, get_us, state_us = {}, {}, {}
        for name, path in paths.items():
            step_us[name], get_us[name], state_us[name] = fmu_figures(path, name, args.fmu_steps, runs)
            print(
                f"{name:>20}: {step_us[name]:6.1f} us per setReal(inputs) + doStep, "
                f"{get_us[name]:5.1f} us per getReal(outputs), {state_us[name]:5.1f} us per "
                "FMU state get + set (fmpy)"
            )
        loop = fmpy_loop_us_per_step(paths, args.loop_seconds)
        print(f"Gauss-Seidel loop of the 5 FMUs through fmpy: {loop:.1f} us/step")
        from escmrac.fmus.toolchain.build import native_fmu_paths

        # the HIL adapter's step is a network round trip to a device (docs/hil.md has its figures)
        native = {
            k.rsplit("/", 1)[1]: p
            for k, p in native_fmu_paths(Path(tmp)).items()
            if k.startswith("native/fmi2/") and not k.endswith("/ThrustTubeAdapter")
        }
        driver = _native_driver(Path(tmp))
        native_raw, native_fmpy = {}, {}
        for name, path in native.items():
            native_fmpy[name] = fmu_figures(path, f"{name}_native", args.fmu_steps, runs)[0]
            if driver is not None:
                native_raw[name] = native_raw_us_per_step(
                    driver, path, 10 * args.fmu_steps, max(15, runs)
                )  # cheap: more runs, steadier median
            raw = f"{native_raw[name]:6.3f} us raw from C, " if name in native_raw else ""
            print(
                f"{name + ' (native)':>30}: {raw}{native_fmpy[name]:6.2f} us through fmpy "
                "per setReal(inputs) + doStep"
            )
    print(
        json.dumps(
            {
                "monolithic_us_per_step": round(mono, 2),
                "fmu_us_per_step": {k: round(v, 2) for k, v in step_us.items()},
                "fmu_get_outputs_us": {k: round(v, 2) for k, v in get_us.items()},
                "fmu_state_get_set_us": {k: round(v, 2) for k, v in state_us.items()},
                "fmpy_loop_us_per_step": round(loop, 2),
                "build_seconds": round(build_s, 2),
                "native_fmu_us_per_step": {k: round(v, 3) for k, v in native_raw.items()},
                "native_fmu_us_per_step_fmpy": {k: round(v, 2) for k, v in native_fmpy.items()},
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
