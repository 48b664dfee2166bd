"""The compiled stepping kernel (masters/cosim/kernel.c) against the Python loop it replaces.

Its twin is ``Execution``'s own Python loop (``run_system(loop="python")``), which the other
master tests check against the monolithic loop, libcosim and ecos: on every shipped system and on
the toy FMUs (multi-rate, linear transformations, integer connections, cut links, Jacobi) the
kernel's samples must be bit-identical to it (the native FMUs' system too), and a failure, a
real-time stop and the observers' ticks must be the same too.
"""

from __future__ import annotations

import numpy as np
import pytest
from toy_system import system

from escmrac.masters.cosim import kernel, stepping
from escmrac.masters.cosim.execution import SimulationError, run_ssp, run_system
from escmrac.masters.cosim.observers import Observer
from escmrac.masters.cosim.realtime import RealTimeError, RealTimeTimer

pytestmark = pytest.mark.skipif(
    kernel.library() is None, reason=f"no C compiler for the kernel: {kernel.unavailable()}"
)


def assert_identical(a, b):
    assert a.metadata["loop"] == "kernel" and b.metadata["loop"] == "python"
    assert list(a.values) == list(b.values) and a.values
    assert np.array_equal(a.time, b.time)
    for name in a.values:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.metadata["steps_completed"] == b.metadata["steps_completed"]


def both(run, *args, **kw):
    """The same run through the kernel and through the Python loop: (kernel result, Python result)."""
    return run(*args, loop="kernel", **kw), run(*args, loop="python", **kw)


@pytest.mark.slow
@pytest.mark.parametrize(
    "algorithm,parameter_set,stop",
    [
        ("gauss-seidel", "paper-simulation", 4.0),
        ("gauss-seidel", "paper-simulation", 20.0),
        ("jacobi", "paper-simulation", 4.0),
        ("gauss-seidel", "siso", 4.0),
        ("jacobi", "siso", 4.0),
    ],
)
def test_engraving_is_bit_identical(built_ssp, algorithm, parameter_set, stop):
    a, b = both(run_ssp, built_ssp, parameter_set, algorithm=algorithm, stop_time=stop)
    assert_identical(a, b)
    assert len(a.time) == int(round(stop / 1e-3)) + 1 and np.ptp(a["Plant.x2"]) > 1e-4  # it moved


@pytest.mark.slow
def test_engraving_unilateral_is_bit_identical(built_ssp_unilateral):
    assert_identical(*both(run_ssp, built_ssp_unilateral, "paper-simulation", stop_time=5.0))


@pytest.mark.slow
def test_engraving_modelica_is_bit_identical(fmu_dir, modelica_fmus, tmp_path):
    from fmu_files import copy_fmus

    from escmrac.masters.structure import packer

    copy_fmus([*fmu_dir.glob("*.fmu"), *modelica_fmus.values()], tmp_path)
    ssp = packer.build_modelica_ssp(tmp_path, tmp_path / "engraving_modelica.ssp")
    a, b = both(run_ssp, ssp, "paper-simulation", stop_time=2.0)
    assert_identical(a, b)
    assert "PlantModelica" in a.metadata["components"]["Plant"]["fmu"]


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_native_engraving_is_bit_identical(built_ssp, native_fmus, tmp_path, algorithm):
    from escmrac.masters.structure.swap import swap

    archive = built_ssp
    for i, name in enumerate(
        ("ReferenceSignal", "ReferenceModel", "EscMracController", "Plant", "ContactEnvironment")
    ):
        swap(archive, name, native_fmus[(name, 2)], tmp_path / f"step{i}.ssp")
        archive = tmp_path / f"step{i}.ssp"
    a, b = both(run_ssp, archive, "paper-simulation", algorithm=algorithm, stop_time=20.0)
    assert_identical(a, b)
    assert all("native C" in c["generation_tool"] for c in a.metadata["components"].values())
    assert np.ptp(a["Plant.x2"]) > 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("parameter_set", ["paper-experiment", "paper-experiment-siso"])
def test_engraving_device_is_bit_identical(fmu_dir, tmp_path, parameter_set):
    from escmrac.masters.structure.shipped import SYSTEM_DIR
    from escmrac.masters.structure.packer import build_ssp

    ssp = build_ssp(fmu_dir, tmp_path / "engraving_device.ssp", SYSTEM_DIR / "engraving_device.ssd")
    a, b = both(run_ssp, ssp, parameter_set, stop_time=3.0)
    assert_identical(a, b)
    assert (
        "ThrustTubeDevice" in a.metadata["components"] and np.ptp(a["ThrustTubeDevice.x1"]) > 1e-4
    )  # x2 starts later


def test_native_fmi3_engraving_is_bit_identical(built_native_ssp):
    a, b = both(run_ssp, built_native_ssp[3], "paper-simulation", stop_time=3.0)
    assert_identical(a, b)
    assert np.ptp(a["Plant.x2"]) > 1e-4


# engraving_hil.ssp is the one shipped system not compared here: its device answers depend on
# wall-clock time (a real device or the emulator process), so no two runs are alike.


# --- the toy FMUs: every feature of the plan --------------------------------------------------------

TOYS = {
    "multi-rate": (
        [
            ("F", "ToyClock", {}, 1),
            ("S", "ToyClock", {}, 3),
            ("G", "ToyGain", {"k": 10.0}, 2),
            ("R", "ToyClock", {}, 1),
        ],
        [("F", "y", "S", "u"), ("F", "y", "G", "u"), ("G", "y", "R", "u"), ("F", "n", "G", "i_in")],
    ),
    "linear transformation": (
        [
            ("A", "ToyClock", {"y_start": 0.25}, 1),
            ("G", "ToyGain", {"k": 2.0, "b": -1.0}, 1),
            ("C", "ToyClock", {}, 1),
        ],
        [("A", "y", "G", "u", 1000.0, 5.0), ("G", "y", "C", "u", -0.001, 0.1)],
    ),
    "cut links": (
        [("A", "ToyClock", {"y_start": 1.0}, 1), ("B", "ToyClock", {"y_start": 2.0}, 1)],
        [("A", "y", "B", "u"), ("B", "y", "A", "u")],
    ),
    "integers": (
        [("A", "ToyClock", {}, 1), ("G1", "ToyGain", {}, 1), ("G2", "ToyGain", {}, 2)],
        [("A", "n", "G1", "i_in"), ("G1", "i_out", "G2", "i_in"), ("A", "y", "G1", "u")],
    ),
}


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("case", TOYS)
def test_toy_systems_are_bit_identical(toy_fmus, case, algorithm):
    comps, conns = TOYS[case]
    s = system(toy_fmus, comps, conns, stop=3.0, step=0.1)
    start = {f"{comps[0][0]}.u": 0.7} if case != "cut links" else {}
    a, b = both(run_system, s, algorithm=algorithm, start_values=start)
    assert_identical(a, b)
    assert any(np.ptp(v) > 0 for v in a.values.values())


def test_output_interval_and_observers_see_the_same_ticks(toy_fmus):
    class Seen(Observer):
        def __init__(self):
            self.seen = []

        def start(self, execution, n_steps):
            self.every, self.ex = 7, execution

        def observe(self, k, t):
            self.seen.append((k, t, self.ex.value("A.y")))

    comps, conns = TOYS["multi-rate"]
    comps = [("A", "ToyClock", {}, 1), *comps]
    runs = [
        run_system(
            system(toy_fmus, comps, conns, stop=5.0, step=0.1),
            output_interval=0.3,
            start_values={"A.u": 1.5},
            observers=[ob],
            loop=loop,
        )
        for ob, loop in ((Seen(), "kernel"), (Seen(), "python"))
    ]
    assert_identical(*runs)
    assert len(runs[0].time) == 17


def test_a_failure_is_the_same_error_with_the_same_partial_result(toy_fmus):
    s = system(toy_fmus, [("Ok", "ToyClock", {}, 1), ("Bad", "ToyClock", {"fail_at": 0.35}, 1)], [], stop=1.0)
    errors = []
    for loop in ("kernel", "python"):
        with pytest.raises(SimulationError) as err:
            run_system(s, start_values={"Bad.u": 1.0}, loop=loop)
        errors.append(err.value)
    assert str(errors[0]) == str(errors[1])
    assert "component Bad: fmi2DoStep returned discard at t = 0.4 s" in str(errors[0])
    assert_identical(errors[0].result, errors[1].result)
    assert errors[0].result.metadata["status"] == "failed"


def test_an_fmi3_failure_is_named_by_its_fmi3_function_in_both_loops(built_native_ssp):
    # k_e = 1e250 without the divergence guard: the contact force overflows and the native FMI 3.0
    # ContactEnvironment refuses it in its doStep
    errors = []
    for loop in ("kernel", "python"):
        with pytest.raises(SimulationError) as err:
            run_ssp(
                built_native_ssp[3],
                "paper-simulation",
                stop_time=2.0,
                start_values={"ContactEnvironment.k_e": 1e250},
                guard=False,
                loop=loop,
            )
        errors.append(str(err.value))
    assert errors[0] == errors[1]
    assert "component ContactEnvironment: fmi3DoStep returned error at t = " in errors[0], errors[0]


def test_kernel_paces_real_time_with_the_timer_statistics(toy_fmus):
    s = system(
        toy_fmus,
        [("A", "ToyClock", {}, 1), ("G", "ToyGain", {}, 1)],
        [("A", "y", "G", "u")],
        stop=0.2,
        step=0.002,
    )
    timer = RealTimeTimer()
    import time

    t0 = time.perf_counter()
    a = run_system(s, timer=timer, start_values={"A.u": 1.0}, loop="kernel")
    wall = time.perf_counter() - t0
    stats = timer.statistics()
    assert wall >= 0.2 + timer.slip  # the last deadline t_N = 0.2 s (+ the overruns' shift) waited for
    assert stats["steps"] == 100 and len(timer.latency) == len(timer.jitter) == 100
    assert min(timer.jitter) >= 0 and stats["latency_ms"]["max"] > 0
    assert stats["measured_factor"] <= 1.0 + 1e-6  # never ahead of real time
    assert_identical(a, run_system(s, start_values={"A.u": 1.0}, loop="python"))


def test_a_default_clock_timer_is_paced_in_c_and_a_timer_on_another_clock_in_python(toy_fmus):
    """docs/master.md: the kernel paces a `RealTimeTimer` on its default clock itself (its
    sleep_until is never called); a timer on another clock is paced from Python, by that clock."""
    import time

    s = system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=0.05, step=0.005)  # 10 steps
    in_python = []
    timer = RealTimeTimer()
    timer.sleep_until = in_python.append  # Python's pacing: never called when C paces
    run_system(s, timer=timer, loop="kernel")
    assert in_python == [] and timer.statistics()["steps"] == 10
    two_steps = system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=0.1, step=0.05)
    timer = RealTimeTimer()
    run_system(two_steps, timer=timer, loop="kernel")
    assert time.perf_counter() >= timer.target(0.1)  # it returns after the last step's deadline
    reads = []

    def clock():
        reads.append(1)
        return time.perf_counter()

    timer = RealTimeTimer(clock=clock)
    run_system(s, timer=timer, loop="kernel")
    assert len(reads) > 10 and timer.statistics()["steps"] == 10  # read at every step, in Python


def test_both_loops_keep_the_first_20_miss_times_across_the_kernels_drains(toy_fmus):
    """RealTimeTimer.statistics' first_miss_times: the first 20 misses, also when the kernel hands
    its measurements over in several drains (every RT_BUFFER steps)."""
    steps = kernel.RT_BUFFER + 500
    s = system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=steps * 1e-3, step=1e-3)
    for loop in ("kernel", "python"):
        timer = RealTimeTimer(factor=1e9, max_consecutive_misses=10**9)  # 1 ps per step: all miss
        run_system(s, timer=timer, loop=loop)
        assert timer.misses == steps, loop
        assert timer.statistics()["first_miss_times"] == pytest.approx([1e-3 * (i + 1) for i in range(20)])


def test_too_many_misses_stop_both_loops_with_the_realtime_error(toy_fmus):
    s = system(toy_fmus, [("A", "ToyClock", {}, 1)], [], stop=1.0, step=0.1)
    results = []
    for loop in ("kernel", "python"):
        timer = RealTimeTimer(factor=1e7, max_consecutive_misses=3)  # 10 ns per step: every step misses
        with pytest.raises(RealTimeError, match="3 consecutive deadline misses up to t = 0.3 s") as err:
            run_system(s, timer=timer, loop=loop)
        results.append(err.value.result)
        assert timer.misses == 3 and timer.miss_times == pytest.approx([0.1, 0.2, 0.3])
    assert_identical(*results)
    assert len(results[0].time) == 4


def test_the_divergence_guard_stops_both_loops_at_the_same_step(toy_fmus):
    from escmrac.masters.cosim.divergence import DivergenceGuard

    # a bound on quantities in s: ToyClock's t_last (the time of its last doStep) crosses 1.5 s
    s = system(
        toy_fmus,
        [("A", "ToyClock", {}, 1), ("G", "ToyGain", {}, 1)],
        [("A", "y", "G", "u")],
        stop=3.0,
        step=0.1,
    )
    calls = {}

    class Counting(DivergenceGuard):
        def observe(self, k, t):
            calls.setdefault(self.loop, []).append(k)
            super().observe(k, t)

    errors = []
    for loop in ("kernel", "python"):
        guard = Counting({"s": 1.5})
        guard.loop = loop
        with pytest.raises(
            SimulationError, match=r"divergence: A.t_last = 1.6 s .* at t = 1.7 s \(step 17\)"
        ) as err:
            run_system(s, start_values={"A.u": 0.1}, observers=[guard], guard=False, loop=loop)
        errors.append(err.value)
    assert str(errors[0]) == str(errors[1])
    assert_identical(errors[0].result, errors[1].result)
    assert len(errors[0].result.time) == 18 and errors[0].result["A.t_last"][-1] == pytest.approx(1.6)
    assert calls["kernel"] == [0, calls["python"][-1]]  # the kernel called it only at t0 and at the failure
    assert len(calls["python"]) == calls["python"][-1] + 1


# --- the build: another compiler, or none ---------------------------------------------------------

CHILD = """
import json, sys
import numpy as np
from escmrac.masters.cosim.execution import run_ssp
r = run_ssp(sys.argv[1], "paper-simulation", stop_time=0.5)
np.savez(sys.argv[2], time=r.time, **r.values)
print(json.dumps({"loop": r.metadata["loop"]}))
"""


def run_child(ssp, out, tmp_path, cc, env=()):
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "ESCMRAC_CC": cc, "XDG_CACHE_HOME": str(tmp_path / "cache"), **dict(env)}
    env.pop("ESCMRAC_LOOP", None)
    p = subprocess.run(
        [sys.executable, "-c", CHILD, str(ssp), str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])["loop"], p.stderr, np.load(out)


@pytest.mark.slow
def test_without_a_compiler_the_master_says_so_once_and_steps_in_python(built_ssp, tmp_path):
    loop, err, got = run_child(built_ssp, tmp_path / "r.npz", tmp_path, "false")
    lines = [line for line in err.splitlines() if "C compiler" in line]
    assert loop == "python" and len(lines) == 1
    assert lines[0].startswith("escmrac: no C compiler worked, so the master steps in Python")
    want = run_ssp(built_ssp, "paper-simulation", stop_time=0.5, loop="kernel")
    assert all(np.array_equal(got[k], want[k]) for k in want.values) and np.array_equal(
        got["time"], want.time
    )


@pytest.mark.slow
def test_the_kernel_built_by_ziglang_is_bit_identical(built_ssp, tmp_path):
    import importlib.util
    import sys

    if importlib.util.find_spec("ziglang") is None:
        pytest.skip("ziglang is not installed (a dependency in pyproject.toml)")
    from escmrac.fmus.toolchain import native_build

    # zig's own cache (its C library for the host, built once) is the native build's, kept across
    # sessions and keyed by zig; the kernel's cache stays this test's own (XDG_CACHE_HOME below)
    zig_cache = str(native_build._cache_root() / "zig")
    loop, err, got = run_child(
        built_ssp,
        tmp_path / "r.npz",
        tmp_path,
        f"{sys.executable} -m ziglang cc",
        {"ZIG_GLOBAL_CACHE_DIR": zig_cache, "ZIG_LOCAL_CACHE_DIR": zig_cache},
    )
    assert loop == "kernel", err
    assert list((tmp_path / "cache" / "escmrac").glob("kernel-*.so"))
    want = run_ssp(built_ssp, "paper-simulation", stop_time=0.5, loop="python")
    assert all(np.array_equal(got[k], want[k]) for k in want.values)


def test_the_kernels_compiler_and_cache_are_the_documented_ones(monkeypatch, tmp_path):
    """docs/master.md ("Build and fallback"): $ESCMRAC_CC if set (alone), else the system cc (cc,
    gcc or clang on PATH: `fmus.toolchain.compilers`), else python -m ziglang cc; the library goes
    to ~/.cache/escmrac/ ($XDG_CACHE_HOME)."""
    import shutil
    import sys

    monkeypatch.setenv("ESCMRAC_CC", "my-cc -O1")
    assert kernel.compilers() == [["my-cc", "-O1"]]
    monkeypatch.delenv("ESCMRAC_CC")
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    expected = [[cc]] if cc else []
    expected += [[sys.executable, "-m", "ziglang", "cc"]]  # ziglang: a dependency of the project
    assert kernel.compilers() == expected
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert kernel.cache_dir() == tmp_path / "xdg" / "escmrac"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert kernel.cache_dir() == tmp_path / "home" / ".cache" / "escmrac"


def test_a_run_whose_sigint_handler_is_not_the_kernels_is_stepped_in_chunks_identically(toy_fmus):
    """With a SIGINT handler of its own (not Python's default) the kernel does not catch SIGINT and
    returns to Python every SAFE_CHUNK steps; the run is still the Python loop's, bit for bit."""
    import signal

    comps, conns = TOYS["multi-rate"]
    s = system(toy_fmus, comps, conns, stop=250.0, step=0.1)  # 2500 steps: three chunks
    old = signal.signal(signal.SIGINT, lambda *_: None)
    try:
        assert not stepping.owns_sigint()
        a, b = both(run_system, s, start_values={"F.u": 0.7})
    finally:
        signal.signal(signal.SIGINT, old)
    assert_identical(a, b)
    assert a.metadata["steps_completed"] == 2500 > 2 * stepping.SAFE_CHUNK
