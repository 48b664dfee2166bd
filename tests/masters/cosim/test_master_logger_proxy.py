"""fmpy's logger proxy has one process-wide slot: the master's logger put there must outlive its run.

Every FMU instantiated with fmpy's default callbacks logs through that slot. Before the fix, the
slot pointed at the freed callback of the last run's sink, and the next message of such an FMU
(``fmpy.simulate_fmu`` after ``escmrac``'s ``run_ssp`` in one process) called freed memory.
Run in a child process: a dangling slot may crash it, and a crash must fail this test, not the suite.
"""

from __future__ import annotations

import subprocess
import sys

CHILD = r"""
import gc, logging, sys
logging.basicConfig(level=logging.DEBUG, stream=sys.stdout, format="%(name)s %(message)s")
from fmpy.fmi2 import defaultCallbacks
from escmrac.masters.cosim.slave import LogSink

sink = LogSink()        # what every run of the master creates
del sink
gc.collect()             # the run is over, its sink is gone
for _ in range(3):       # an FMU on fmpy's default callbacks logs a warning
    defaultCallbacks.logger(None, b"later", 1, b"logStatusWarning", b"still here %d", 42)
print("survived")
"""


def test_a_message_after_the_masters_run_reaches_a_live_logger():
    p = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, f"child died (rc {p.returncode}): {p.stderr[-500:]}"
    # the slot points at the master's (kept) logger: the message arrives formatted, as a warning
    assert "escmrac.fmu later: still here 42" in p.stdout, p.stdout[-500:]
    assert p.stdout.rstrip().endswith("survived")


def test_a_message_that_names_its_instance_is_shown_with_the_name_once(caplog):
    # "EscMracController: EscMracController: t = 0 s: alarm 1: ..." was the master's prefix on the
    # FMU's own; a message without the name still gets it
    import logging

    from escmrac.masters.cosim.slave import LogSink

    sink = LogSink()
    with caplog.at_level(logging.WARNING, logger="escmrac.fmu"):
        sink._log(None, b"EscMracController", 1, b"logStatusWarning", b"EscMracController: t = 0 s: alarm 1")
        sink._log(None, b"Plant", 1, b"logStatusWarning", b"t = 0 s: something")
    assert [r.getMessage() for r in caplog.records] == [
        "EscMracController: t = 0 s: alarm 1",
        "Plant: t = 0 s: something",
    ]
