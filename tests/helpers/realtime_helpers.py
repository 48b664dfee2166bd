"""Wall-clock bounds for tests marked ``realtime``: a failure says what was measured and how loaded
the machine was.

Such a test still runs in CI; when it fails, its message carries the figure and the load average
(1, 5, 15 min) and the core count, so a slow run on a busy machine is told from a regression.
"""

from __future__ import annotations

import os

import pytest


def machine_load() -> str:
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:  # not available on this platform
        return f"load average unavailable, {os.cpu_count()} cores"
    return f"load average {one:.2f} / {five:.2f} / {fifteen:.2f} (1/5/15 min) on {os.cpu_count()} cores"


def realtime_bound(measured: float, bound: float, what: str, unit: str = "s") -> None:
    """Fail unless ``measured <= bound``, naming the figure and the machine's load."""
    if not measured <= bound:
        pytest.fail(
            f"{what} {measured:.6g} {unit}, bound {bound:.6g} {unit}; {machine_load()}", pytrace=False
        )


#: Tries of a test with a wall-clock bound (marker ``realtime``). This virtual machine has periods
#: in which its host stalls it for several to tens of ms (benchmarks/udp_floor.c, the same loop in
#: C, then misses 4-48 % of 1 kHz deadlines; docs/master.md): one such stall fails a bound that a
#: regression fails every time. So a realtime test fails only when all its tries fail, and the
#: summary counts the reruns ("R"; pytest-rerunfailures).
REALTIME_TRIES = 3
