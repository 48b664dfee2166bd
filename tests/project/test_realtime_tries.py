"""The tries of a `realtime` test (conftest.REALTIME_TRIES): it passes when one try passes and
fails when every try fails — a regression still fails, a host stall in one try does not."""

from __future__ import annotations

import pytest
from inner_pytest import run_inner

pytest_plugins = ["pytester"]


@pytest.mark.slow
def test_a_realtime_test_passing_on_its_last_try_passes(pytester):
    from realtime_helpers import REALTIME_TRIES

    counter = pytester.path / "tries"
    result = run_inner(
        pytester,
        f"""
import pytest
from pathlib import Path

import pytest

@pytest.mark.realtime
def test_stalls_then_passes():
    f = Path({str(counter)!r})
    n = int(f.read_text()) + 1 if f.exists() else 1
    f.write_text(str(n))
    assert n == {REALTIME_TRIES}, "a stall"
""",
    )
    outcomes = result.parseoutcomes()
    assert outcomes.get("passed") == 1 and outcomes.get("rerun") == REALTIME_TRIES - 1, outcomes
    assert "failed" not in outcomes, outcomes
    assert counter.read_text() == str(REALTIME_TRIES)


@pytest.mark.slow
def test_a_realtime_test_failing_every_try_fails_and_others_get_one_try(pytester):
    from realtime_helpers import REALTIME_TRIES

    result = run_inner(
        pytester,
        """
import pytest

@pytest.mark.realtime
def test_regression():
    assert False, "a regression"

def test_not_realtime():
    assert False, "fails once, no rerun"
""",
    )
    outcomes = result.parseoutcomes()
    assert outcomes.get("failed") == 2 and outcomes.get("rerun") == REALTIME_TRIES - 1, (
        outcomes
    )  # 2 reruns: the realtime one
