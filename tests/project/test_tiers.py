"""The two tiers of tests/conftest.py: `python -m pytest -q` (quick) leaves out the tests marked
slow (and the further cases of a test marked one_case_quick); --full, a -m expression or a test
named by its id runs them."""

from __future__ import annotations

import pytest
from inner_pytest import run_inner

pytest_plugins = ["pytester"]

BODY = """
import pytest

def test_quick():
    pass

@pytest.mark.slow
def test_long():
    pass

@pytest.mark.parametrize("case", ["first", pytest.param("further", marks=pytest.mark.slow)])
def test_cases(case):
    pass

@pytest.mark.one_case_quick
@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_one_quick(case):
    pass
"""


def run(pytester, *args):
    return run_inner(pytester, BODY, "-vv", *args)  # after run_inner's -q: one line per test


def passed(result) -> set[str]:
    return {
        line.split(" ")[0].split("::", 1)[1]
        for line in result.outlines
        if line.endswith("PASSED") or " PASSED " in line
    }


def test_the_quick_tier_deselects_the_slow_tests_and_says_so(pytester):
    result = run(pytester)
    assert passed(result) == {"test_quick", "test_cases[first]", "test_one_quick[a]"}
    result.assert_outcomes(passed=3, deselected=4)
    result.stdout.fnmatch_lines(
        ["quick tier: 4 tests marked slow were deselected; --full runs the whole suite*"]
    )


def test_full_runs_every_test(pytester):
    result = run(pytester, "--full")
    assert passed(result) == {
        "test_quick",
        "test_long",
        "test_cases[first]",
        "test_cases[further]",
        "test_one_quick[a]",
        "test_one_quick[b]",
        "test_one_quick[c]",
    }
    assert "quick tier" not in result.stdout.str()


def test_a_marker_expression_is_taken_as_given(pytester):
    assert passed(run(pytester, "-m", "slow")) == {
        "test_long",
        "test_cases[further]",
        "test_one_quick[b]",
        "test_one_quick[c]",
    }


def test_a_test_named_by_its_id_runs_though_slow(pytester):
    assert passed(run(pytester, "test_inner.py::test_long", "test_inner.py::test_cases[further]")) == {
        "test_long",
        "test_cases[further]",
    }
    assert passed(run(pytester, "test_inner.py::test_cases")) == {"test_cases[first]", "test_cases[further]"}


def test_under_xdist_the_tiers_hold_and_the_quick_tier_still_says_so(pytester):
    pytest.importorskip("xdist")
    quick = run_inner(pytester, BODY, "-n", "2")
    quick.assert_outcomes(passed=3)
    quick.stdout.fnmatch_lines(
        ["quick tier: 4 tests marked slow were deselected; --full runs the whole suite*"]
    )
    full = run_inner(pytester, BODY, "-n", "2", "--full")
    full.assert_outcomes(passed=7)
    assert "quick tier" not in full.stdout.str()
