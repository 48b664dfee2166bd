"""Under pytest-xdist a test marked ``serial`` or ``realtime`` runs alone (tests/conftest.py,
tests/helpers/serial_lock.py): on an inner suite of two workers, the intervals in which serial
tests ran overlap no other test's, while the ordinary tests do run side by side."""

from __future__ import annotations

import pytest
from inner_pytest import run_inner

pytest_plugins = ["pytester"]
pytest.importorskip("xdist")

BODY = """
import os, time
import pytest

LOG = {log!r}

def span(name):
    t0 = time.monotonic()
    time.sleep(0.3)
    with open(LOG, "a") as f:
        f.write(f"{{name}} {{t0}} {{time.monotonic()}}\\n")

@pytest.mark.parametrize("i", range(8))
def test_ordinary(i):
    span(f"ordinary{{i}}")

@pytest.mark.serial
@pytest.mark.parametrize("i", range(3))
def test_serial(i):
    span(f"serial{{i}}")

@pytest.mark.realtime
def test_realtime():
    span("realtime")
"""


def spans(log):
    rows = [line.split() for line in log.read_text().splitlines()]
    return {name: (float(a), float(b)) for name, a, b in rows}


def overlap(a, b) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def test_serial_tests_overlap_no_other_test_under_xdist(pytester, tmp_path):
    log = tmp_path / "spans.txt"
    result = run_inner(pytester, BODY.format(log=str(log)), "-n", "2", "-p", "no:randomly")
    assert result.ret == 0, result.outlines
    s = spans(log)
    assert len(s) == 12
    alone = [n for n in s if not n.startswith("ordinary")]
    for name in alone:
        others = [m for m in s if m != name and overlap(s[name], s[m])]
        assert others == [], (name, others)
    ordinary = [n for n in s if n.startswith("ordinary")]
    assert any(overlap(s[a], s[b]) for a in ordinary for b in ordinary if a < b), "no parallelism at all"
