"""An inner pytest run under tests/conftest.py, for the tests of the suite's own machinery (tiers, tries)."""

from __future__ import annotations

import shutil
from pathlib import Path

CONFTEST = Path(__file__).resolve().parents[1] / "conftest.py"
#: The helper modules tests/conftest.py imports at its top, copied beside it.
CONFTEST_HELPERS = [Path(__file__).with_name(n) for n in ("realtime_helpers.py", "serial_lock.py")]


def run_inner(pytester, body: str, *args: str):
    """``body`` as test_inner.py beside a copy of tests/conftest.py, run by pytest in a subprocess."""
    shutil.copy(CONFTEST, pytester.path / "conftest.py")
    for helper in CONFTEST_HELPERS:
        shutil.copy(helper, pytester.path / helper.name)
    pytester.makeini(
        "[pytest]\nmarkers =\n    realtime: wall-clock bounds\n    slow: long\n    one_case_quick: first\n"
        "    serial: one at a time\n"
    )
    pytester.makepyfile(test_inner=body)
    return pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider", *args)
