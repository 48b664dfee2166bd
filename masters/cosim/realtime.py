"""Real-time pacing of a fixed-step co-simulation (like libcosim's ``real_time_timer``).

The master calls ``timer.start(t0)`` once, then ``timer.sleep_until(t)`` once per macro step
with the simulation time the step has reached. The timer maps simulation time to wall-clock time,

    wall(t) = wall_0 + (t − t0) / factor,

sleeps until wall(t) (a coarse ``time.sleep`` then a short spin for the last ``spin`` seconds,
because ``time.sleep`` alone overshoots by 0.1–0.5 ms here), and measures every step:

* **latency**: the step's work, from waking for step k to the call for step k + 1 [s];
* **jitter**: how late step k + 1 starts with respect to wall(t_{k+1}) (wake-up overshoot, or the
  overrun of a late step);
* **deadline miss**: the step's work ended after wall(t_{k+1}), so it could not wait at all.

An occasional miss is tolerated: with ``catch_up=False`` (the default, right for hardware in the
loop) the schedule is shifted by the overrun so the following steps keep their period instead of
rushing to catch up (libcosim catches up). ``max_consecutive_misses`` misses in a row raise
:class:`RealTimeError`: the system cannot keep real time on this machine.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import RealTimeError, SimulationError  # noqa: F401
from ...fmus.hil.scheduling import set_realtime_priority  # noqa: F401


def _summary(values_s) -> dict:
    a = np.asarray(values_s, float) * 1e3
    if a.size == 0:
        return {"mean": math.nan, "p50": math.nan, "p99": math.nan, "max": math.nan}
    p50, p99 = np.percentile(a, [50, 99])
    return {"mean": float(a.mean()), "p50": float(p50), "p99": float(p99), "max": float(a.max())}


#: Model names of the FMUs whose far end is a device that runs in real time (the HIL adapters): a
#: run that holds one must run at real-time factor 1 (the device cannot slow down: at 0.5 each
#: 1 ms step of the master would see 2 ms of the device's motion).
DEVICE_ADAPTERS = ("ThrustTubeAdapter",)


#: How many miss times a timer keeps (the first ones; `statistics()['first_miss_times']`).
FIRST_MISSES = 20


class RealTimeTimer:
    """Paces `sleep_until(t)` calls to wall clock at `factor` × real time and keeps statistics.

    Parameters
    ----------
    factor : real-time factor target (1 = real time, 2 = twice as fast).
    max_consecutive_misses : stop (RealTimeError) after this many deadline misses in a row.
    tolerance : a step is a miss only when its work ends more than this late [s].
    spin : busy-wait the last `spin` seconds of each sleep for precise wake-up [s] (0: sleep only).
    catch_up : after a miss, run the following steps early to regain the schedule (libcosim's
        behaviour) instead of shifting the schedule by the overrun.
    """

    def __init__(
        self,
        factor: float = 1.0,
        max_consecutive_misses: int = 10,
        tolerance: float = 0.0,
        spin: float = 2e-4,
        catch_up: bool = False,
        clock=time.perf_counter,
    ):
        if not (factor > 0 and math.isfinite(factor)):
            raise ValueError(f"real-time factor must be a positive number, got {factor!r}")
        if int(max_consecutive_misses) < 1:
            raise ValueError(f"max consecutive misses must be ≥ 1, got {max_consecutive_misses!r}")
        if tolerance < 0 or spin < 0:
            raise ValueError("tolerance and spin must be ≥ 0 s")
        self.factor = float(factor)
        self.max_consecutive_misses = int(max_consecutive_misses)
        self.tolerance = float(tolerance)
        self.spin = float(spin)
        self.catch_up = bool(catch_up)
        self.clock = clock
        self._started = False

    def start(self, t0: float) -> None:
        self.t0 = float(t0)
        self.wall0 = self.clock()
        self.started_at = self.wall0
        self.wake = self.wall0
        self.t_last = self.t0
        self.latency: list[float] = []
        self.jitter: list[float] = []
        self.misses = 0
        self.consecutive = 0
        self.max_consecutive = 0
        self.slip = 0.0  # total shift of the schedule by overruns [s]
        self.miss_times: list[float] = []  # simulation times of the first misses (for reports)
        self._started = True

    def target(self, t: float) -> float:
        """Wall-clock time (this timer's clock) at which simulation time t is due."""
        return self.wall0 + (t - self.t0) / self.factor

    def sleep_until(self, t: float) -> None:
        if not self._started:
            raise RuntimeError("RealTimeTimer.sleep_until called before start")
        now = self.clock()
        if t <= self.t_last:  # t0 itself or a repeated call: no step was taken
            return
        target = self.target(t)
        self.latency.append(now - self.wake)
        period = (t - self.t_last) / self.factor
        self.t_last = t
        late = now - target
        if late > self.tolerance:
            self.misses += 1
            self.consecutive += 1
            self.max_consecutive = max(self.max_consecutive, self.consecutive)
            if len(self.miss_times) < FIRST_MISSES:
                self.miss_times.append(t)
            self.jitter.append(late)
            if not self.catch_up:
                self.wall0 += late
                self.slip += late
            self.wake = now
            if self.consecutive >= self.max_consecutive_misses:
                raise self.give_up(t, period)
            return
        self.consecutive = 0
        coarse = target - now - self.spin
        if coarse > 0:
            time.sleep(coarse)
        while self.clock() < target:
            pass
        self.wake = self.clock()
        self.jitter.append(self.wake - target)

    def give_up(self, t: float, period: float) -> RealTimeError:
        """The error for too many consecutive misses up to t (also raised by the compiled kernel,
        which paces with this timer's rule and state: masters/cosim/kernel.py)."""
        return RealTimeError(
            f"real-time: {self.consecutive} consecutive deadline misses up to t = {t:.6g} s (last step's "
            f"work {self.latency[-1] * 1e3:.3f} ms for a {period * 1e3:.3f} ms period at real-time factor "
            f"{self.factor:g}); this system cannot keep real time here: allow more consecutive misses, "
            f"use native FMUs, or (without a device in the loop) lower the real-time factor"
        )

    @property
    def steps(self) -> int:
        return len(self.latency) if self._started else 0

    def measured_factor(self) -> float:
        """Simulated time advanced per wall-clock second since start."""
        elapsed = self.clock() - self.started_at
        return (self.t_last - self.t0) / elapsed if elapsed > 0 else math.nan

    def statistics(self) -> dict:
        """Per-step statistics in ms (mean, p50, p99, max) and deadline misses; JSON-able."""
        n = self.steps
        return {
            "factor": self.factor,
            "steps": n,
            "latency_ms": _summary(self.latency if n else []),
            "jitter_ms": _summary(self.jitter if n else []),
            "deadline_misses": self.misses if n else 0,
            "miss_rate": (self.misses / n) if n else 0.0,
            "max_consecutive_misses": self.max_consecutive if n else 0,
            "max_consecutive_misses_allowed": self.max_consecutive_misses,
            "slip_ms": (self.slip * 1e3) if n else 0.0,
            "measured_factor": self.measured_factor() if n else math.nan,
            "first_miss_times": list(self.miss_times) if n else [],
        }


def format_statistics(stats: dict) -> str:
    """One human-readable block for the screen."""
    lat, jit = stats["latency_ms"], stats["jitter_ms"]
    return (
        f"real-time x{stats['factor']:g}: {stats['steps']} steps, measured factor "
        f"{stats['measured_factor']:.4f}\n"
        f"  step latency ms: mean {lat['mean']:.3f}  p50 {lat['p50']:.3f}  p99 {lat['p99']:.3f}  "
        f"max {lat['max']:.3f}\n"
        f"  start jitter ms: mean {jit['mean']:.3f}  p50 {jit['p50']:.3f}  p99 {jit['p99']:.3f}  "
        f"max {jit['max']:.3f}\n"
        f"  deadline misses: {stats['deadline_misses']} ({stats['miss_rate'] * 100:.3f} %), "
        f"at most {stats['max_consecutive_misses']} in a row, schedule slip {stats['slip_ms']:.3f} ms"
    )
