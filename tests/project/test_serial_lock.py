"""Under pytest-xdist a test marked ``realtime`` runs alone and one marked ``serial`` beside no other
serial one (tests/conftest.py, tests/helpers/serial_lock.py): on an inner suite of two workers, the
realtime test's interval overlaps no other test's and the serial tests' intervals overlap no other
serial one's, while ordinary tests run side by side with each other and with the serial ones."""

from __future__ import annotations

import pytest
from inner_pytest import run_inner

pytest_plugins = ["pytester"]
pytest.importorskip("xdist")

BODY = """
import glob, os, time
import pytest

LOG = {log!r}

def span(name):
    t0 = time.monotonic()
    time.sleep(0.2)
    with open(LOG, "a") as f:
        f.write(f"{{name}} {{t0}} {{time.monotonic()}}\\n")

def both_workers_started():
    # on a loaded machine one worker may start a second after the other: wait for it (each
    # worker's first test is an ordinary one, which holds the lock shared: no deadlock)
    open(f"{{LOG}}.{{os.environ['PYTEST_XDIST_WORKER']}}", "w").close()
    deadline = time.monotonic() + 60
    while len(glob.glob(LOG + ".gw*")) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)

# --dist loadgroup, in file order: worker one runs ordinary0, serial0, serial1, ordinary1-4;
# worker two ordinary5, serial2, ordinary6-7, realtime. After the start both want the serial
# lock (it parts them), a serial test then runs while the other worker has an ordinary one, and
# the realtime test comes while worker one still has ordinary tests to run (it must wait).
one = pytest.mark.xdist_group("one")
two = pytest.mark.xdist_group("two")

@one
def test_first_one():
    both_workers_started()
    span("ordinary0")

@one
@pytest.mark.serial
@pytest.mark.parametrize("i", range(2))
def test_serial_one(i):
    span(f"serial{{i}}")

@one
@pytest.mark.parametrize("i", range(1, 5))
def test_ordinary_one(i):
    span(f"ordinary{{i}}")

@two
def test_first_two():
    both_workers_started()
    span("ordinary5")

@two
@pytest.mark.serial
def test_serial_two():
    span("serial2")

@two
@pytest.mark.parametrize("i", range(6, 8))
def test_ordinary_two(i):
    span(f"ordinary{{i}}")

@two
@pytest.mark.realtime
def test_realtime():
    span("realtime")
"""


def spans(log):
    rows = [line.split() for line in log.read_text().splitlines()]
    return {name: (float(a), float(b)) for name, a, b in rows}


def overlap(a, b) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def test_realtime_tests_run_alone_and_serial_ones_one_at_a_time_under_xdist(pytester, tmp_path):
    log = tmp_path / "spans.txt"
    result = run_inner(
        pytester, BODY.format(log=str(log)), "-n", "2", "--dist", "loadgroup", "-p", "no:randomly"
    )
    assert result.ret == 0, result.outlines
    s = spans(log)
    assert len(s) == 12
    beside_realtime = [m for m in s if m != "realtime" and overlap(s["realtime"], s[m])]
    assert beside_realtime == []
    serial = [n for n in s if n.startswith("serial")]
    assert not any(overlap(s[a], s[b]) for a in serial for b in serial if a < b), "two serial tests at once"
    ordinary = [n for n in s if n.startswith("ordinary")]
    assert any(overlap(s[a], s[b]) for a in ordinary for b in ordinary if a < b), "no parallelism at all"
    assert any(overlap(s[a], s[b]) for a in serial for b in ordinary), "serial tests held back the others"
