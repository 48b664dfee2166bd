"""`escmrac design SSP [-p SET]`: the paper's tuning check printed for the shipped parameter sets."""

import numpy as np
import pytest

from escmrac.cli import main
from escmrac.masters.studies.design_check import design_reports


@pytest.mark.slow
def test_design_prints_the_check_for_every_set_and_which_satisfy_it(built_ssp, capsys):
    assert main(["design", str(built_ssp)]) == 0
    out = capsys.readouterr().out
    for name in ("paper-simulation", "paper-experiment", "siso", "paper-fig3"):
        assert f"parameter set {name!r}" in out
    assert "E Hurwitz: yes" in out and "condition (28) satisfied by: none (of 4 set(s))" in out
    assert "whether a set tracks is what `escmrac run` measures" in out  # what the "none" means


def test_the_reading_note_is_only_for_sets_that_miss_28():
    from types import SimpleNamespace

    from escmrac.masters.studies.design_check import summary_line

    def report(name, ok):
        return SimpleNamespace(parameter_set=name, check=SimpleNamespace(satisfied=lambda: ok))

    assert summary_line([report("a", True)]) == "condition (28) satisfied by: a (of 1 set(s))"
    assert "escmrac run" in summary_line([report("a", True), report("b", False)])


def test_design_report_uses_the_sets_values(built_ssp):
    (report,) = design_reports(built_ssp, "paper-simulation")
    # β0 = β4 = 25, β1 = β5 = 10 (double pole at −5 rad/s per direction), â2(0) = â7(0) = 0.7
    np.testing.assert_allclose(sorted(report.check.eigenvalues.real), [-5.0] * 4, atol=1e-6)
    assert report.inertias == (0.7, 0.7)
    # d_j = 0 in the shipped sets: the right side of (28) vanishes, the left side does not
    np.testing.assert_allclose(report.check.rhs, 0.0)
    assert report.check.relative_residual == 1.0


def test_design_unknown_set_is_one_clear_line(built_ssp, capsys):
    assert main(["design", str(built_ssp), "-p", "nope"]) == 1
    err = capsys.readouterr().err
    assert "escmrac design: error:" in err and "nope" in err and "Traceback" not in err
