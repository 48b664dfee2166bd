"""The real-time timer: pacing to wall clock, latency/jitter statistics, deadline misses, and
`escmrac run --realtime` on the simulated engraving system."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from realtime_helpers import realtime_bound

from escmrac.masters.cosim.realtime import RealTimeError, RealTimeTimer, format_statistics

# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = pytest.mark.serial

H = 1e-3


def paced(timer, steps, work=lambda k: None, h=H):
    timer.start(0.0)
    t0 = time.perf_counter()
    for k in range(steps):
        work(k)
        timer.sleep_until((k + 1) * h)
    return time.perf_counter() - t0


@pytest.mark.realtime
def test_steps_never_start_before_their_wall_clock_slot():
    timer = RealTimeTimer()
    wakes = []
    timer.start(0.0)
    start = timer.wall0
    for k in range(200):
        timer.sleep_until((k + 1) * H)
        wakes.append(time.perf_counter() - start)
    stats = timer.statistics()
    assert stats["steps"] == 200
    # slot k + 1 is due at (k + 1) h (later if an overrun shifted the schedule), never earlier
    assert all(w >= (k + 1) * H for k, w in enumerate(wakes))
    assert min(timer.jitter) >= 0.0
    realtime_bound(stats["jitter_ms"]["p50"], 1.0, "median wake-up jitter", "ms")


def test_real_time_factor_scales_the_schedule():
    fast = paced(RealTimeTimer(factor=4.0), 200)
    slow = paced(RealTimeTimer(factor=1.0), 200)
    # Lower bounds only (1 ms for clock granularity): pacing never runs ahead of its schedule;
    # upper bounds would measure the machine's load, not the timer.
    assert fast >= 0.05 - 1e-3 and slow >= 0.2 - 1e-3
    assert fast < slow


def test_an_occasional_late_step_is_a_miss_and_the_run_goes_on():
    timer = RealTimeTimer(max_consecutive_misses=3)
    slow_steps = {20, 50, 80}
    paced(timer, 100, work=lambda k: time.sleep(0.003) if k in slow_steps else None)
    s = timer.statistics()
    assert s["steps"] == 100 and s["deadline_misses"] >= len(slow_steps)
    assert s["slip_ms"] >= 3 * 2.0  # each late step shifted the schedule by its overrun (≈ 2 ms)
    assert s["latency_ms"]["max"] >= 3.0
    assert s["miss_rate"] == s["deadline_misses"] / 100
    text = format_statistics(s)
    assert "deadline misses" in text and "p99" in text


def test_catch_up_mode_regains_the_schedule_after_a_late_step():
    timer = RealTimeTimer(catch_up=True, max_consecutive_misses=100)
    elapsed = paced(timer, 100, work=lambda k: time.sleep(0.01) if k == 10 else None)
    # the 10 ms overrun was absorbed by running the next steps early: no slip of the schedule
    assert timer.statistics()["slip_ms"] == 0.0
    assert elapsed >= 0.1 - 1e-3


def test_a_run_of_misses_stops_with_a_clear_error():
    timer = RealTimeTimer(max_consecutive_misses=5)
    with pytest.raises(RealTimeError, match=r"5 consecutive deadline misses up to t = 0\.005 s"):
        paced(timer, 100, work=lambda k: time.sleep(0.002))
    s = timer.statistics()
    assert s["steps"] == 5 and s["deadline_misses"] == 5 and s["max_consecutive_misses"] == 5


def test_bad_settings_are_refused():
    for kw in ({"factor": 0.0}, {"factor": float("inf")}, {"max_consecutive_misses": 0}, {"spin": -1.0}):
        with pytest.raises(ValueError):
            RealTimeTimer(**kw)


# ---------------------------------------------------------------------------------------------
# escmrac run --realtime (the simulated system: no device needed)


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "escmrac.cli", "run", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_run_realtime_writes_latency_statistics(built_ssp, tmp_path):
    r = run_cli(
        str(built_ssp),
        "-p",
        "paper-simulation",
        "--stop-time",
        "0.5",
        "--realtime",
        "-q",
        "-o",
        str(tmp_path),
    )
    assert r.returncode == 0, r.stderr
    assert "step latency ms" in r.stdout and "deadline misses" in r.stdout
    meta = json.loads((tmp_path / "results.json").read_text())
    rt = meta["realtime"]
    assert rt["steps"] == 500 and rt["factor"] == 1.0
    for key in ("latency_ms", "jitter_ms"):
        assert set(rt[key]) == {"mean", "p50", "p99", "max"}
        assert 0.0 <= rt[key]["p50"] <= rt[key]["p99"] <= rt[key]["max"]
    assert rt["miss_rate"] == rt["deadline_misses"] / 500
    assert rt["max_consecutive_misses"] <= rt["deadline_misses"]
    assert rt["max_consecutive_misses"] < rt["max_consecutive_misses_allowed"]  # the run completed
    assert len(rt["first_miss_times"]) == min(20, rt["deadline_misses"])
    # no bound on the miss rate: that measures the machine's load (48 % at load 10.8 on 2 cores),
    # not this code; benchmarks/realtime_loop.py measures it
    assert meta["wall_time_s"] >= 0.5  # paced: not faster than real time


@pytest.mark.slow
def test_run_realtime_that_cannot_keep_up_stops_with_one_line(built_ssp, tmp_path):
    # 1000x real time leaves 1 µs per step: every step misses
    r = run_cli(
        str(built_ssp),
        "-p",
        "paper-simulation",
        "--stop-time",
        "1",
        "--realtime",
        "--realtime-factor",
        "1000",
        "--max-misses",
        "3",
        "-q",
        "-o",
        str(tmp_path),
    )
    assert r.returncode == 1
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("escmrac run: error: ")]
    assert len(errors) == 1 and errors[0].startswith(
        "escmrac run: error: real-time: 3 consecutive deadline misses"
    )
    assert "Traceback" not in r.stderr
    partial = json.loads((tmp_path / "results.partial.json").read_text())
    assert partial["realtime"]["deadline_misses"] == 3 and partial["status"] == "failed"


def test_ten_consecutive_misses_stop_a_run_by_default():
    """docs/hil.md: `--max-misses N` (default 10) misses in a row stop the run with "real-time: N
    consecutive deadline misses". A fake clock makes every step 1 ms late, deterministically."""
    from escmrac.cli import build_parser
    from escmrac.cli.run import timer_from_args

    class LateClock:  # each reading 2 ms after the last: every 1 ms step ends 1 ms late
        now = 0.0

        def __call__(self):
            self.now += 2e-3
            return self.now

    def late_steps(timer):
        timer.start(0.0)
        for k in range(100):
            try:
                timer.sleep_until((k + 1) * H)
            except RealTimeError as exc:
                return k + 1, str(exc)
        return None, ""

    n, message = late_steps(RealTimeTimer(clock=LateClock()))
    assert n == 10 and message.startswith("real-time: 10 consecutive deadline misses"), (n, message)
    args = build_parser().parse_args(["run", "x.ssp", "--realtime"])
    timer = timer_from_args(args)
    timer.clock = LateClock()
    assert late_steps(timer)[0] == 10  # what `escmrac run --realtime` paces with
    args = build_parser().parse_args(["run", "x.ssp", "--realtime", "--max-misses", "3"])
    timer = timer_from_args(args)
    timer.clock = LateClock()
    assert late_steps(timer)[0] == 3
