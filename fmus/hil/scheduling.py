"""Real-time scheduling of this process (SCHED_FIFO), shared by the master and the device program."""

from __future__ import annotations

import os


def set_realtime_priority(priority: int) -> str:
    """Try SCHED_FIFO at `priority` for this process; return what happened (never raises)."""
    if priority <= 0:
        return "normal scheduling"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO priority {priority}"
    except (AttributeError, OSError) as exc:
        return f"normal scheduling (SCHED_FIFO refused: {exc})"
