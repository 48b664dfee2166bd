"""`escmrac design` (issue 20): the PD-augmented E, w2/P2 options, the averaged ESC and the ω-set check.

Hand computations are written out here independently of `masters/studies/design_check.py`.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from escmrac.cli import main
from escmrac.controllers import design, presets, tuning
from escmrac.masters.studies import p2_search
from escmrac.masters.studies.design_check import design_reports

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = sorted(p.name for p in (ROOT / "ssp").glob("*.ssd"))  # each packs into build/ssp/<name>.ssp
DEVICE = ROOT / "ssp" / "engraving_device.ssd"
COMPLEX = re.compile(r"(-?[\d.]+(?:e-?\d+)?) ([+-]) ([\d.]+(?:e-?\d+)?)i")


def _printed_pd_eigenvalues(out: str) -> np.ndarray:
    (line,) = [ln for ln in out.splitlines() if "(i)  E Hurwitz" in ln]
    assert "PD-augmented" in line
    values = line.split("eigenvalues [1/s]")[1]
    return np.array(
        [complex(float(a), float(b) * (1 if s == "+" else -1)) for a, s, b in COMPLEX.findall(values)]
    )


def _by_hand_eigenvalues() -> np.ndarray:
    """E with the PD folded in, from β, K_p, K_d and the inertia the law uses, â2(0) = 1.8, â7(0) = 3.

    With ǎ = a the law gives a2 ë1 = a2(−β0 e1 − β1 ė1) − K_p e1 − K_d ė1 (cross β = 0), so
    ë1 = −(β0 + K_p/a2) e1 − (β1 + K_d/a2) ė1, likewise direction 2 with a7.
    """
    b = presets.BETA_EXPERIMENT
    kp, kd = presets.PD_KP_EXPERIMENT, presets.PD_KD_EXPERIMENT
    a2, a7 = presets.A_HAT_START_EXPERIMENT[2], presets.A_HAT_START_EXPERIMENT[7]
    e = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-(b[0] + kp[0] / a2), -(b[1] + kd[0] / a2), 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, -(b[4] + kp[1] / a7), -(b[5] + kd[1] / a7)],
        ]
    )
    return np.linalg.eigvals(e)


def _sorted(v):
    return np.array(sorted(np.asarray(v, complex), key=lambda z: (round(z.real, 6), z.imag)))


def test_printed_pd_augmented_eigenvalues_of_paper_experiment_equal_the_hand_computation(capsys):
    assert main(["design", str(DEVICE), "-p", "paper-experiment"]) == 0
    out = capsys.readouterr().out
    printed = _printed_pd_eigenvalues(out)
    hand = _by_hand_eigenvalues()
    np.testing.assert_allclose(_sorted(printed), _sorted(hand), atol=1e-3)
    # closed form per direction: s = −(β1 + K_d/a2)/2 ± i sqrt((β0 + K_p/a2) − ((β1 + K_d/a2)/2)²)
    np.testing.assert_allclose(
        _sorted(hand),
        _sorted([-65.5556 + 36.8514j, -65.5556 - 36.8514j, -43.3333 + 39.4405j, -43.3333 - 39.4405j]),
        atol=1e-3,
    )
    assert "raw E (β alone, without the PD; not what runs): eigenvalues [1/s] [-10, -10, -10, -10]" in out


def test_the_report_checks_28_on_the_pd_augmented_e():
    (report,) = design_reports(DEVICE, "paper-experiment")
    np.testing.assert_allclose(_sorted(report.check.eigenvalues), _sorted(_by_hand_eigenvalues()), atol=1e-9)
    np.testing.assert_allclose(_sorted(report.raw_eigenvalues), [-10.0] * 4, atol=1e-5)


IV_A = [(4, 5, 0), (8, 9, 3), (9, 9, 0)]  # ω4 + ω5 = 2ω9 = ω0, ω8 + ω9 = ω3
IV_B = [(0, 9, 6), (3, 8, 9), (4, 4, 3), (9, 9, 0)]  # ω0 + ω9 = ω6, ω3 + ω8 = ω9, 2ω4 = ω3, 2ω9 = ω0


@pytest.mark.parametrize("rtol", [1e-9, 5e-3])
def test_triads_of_the_papers_frequency_sets(rtol):
    assert sorted(design.intermodulation_triads(presets.OMEGA_SIMULATION, rtol)) == IV_A
    assert sorted(design.intermodulation_triads(presets.OMEGA_EXPERIMENT, rtol)) == IV_B
    assert design.repeated_frequencies(presets.OMEGA_SIMULATION, rtol) == [(1, 6), (2, 7)]  # 8, 14 rad/s
    assert design.repeated_frequencies(presets.OMEGA_EXPERIMENT, rtol) == []


def test_a_set_with_no_relation_has_no_triad():
    # ratio 2.5: ω_a + ω_b ≤ 1.4 ω_b < ω_(b+1) and 2 ω_a = 0.8 ω_(a+1): 20 % from any relation
    omega = 0.5 * 2.5 ** np.arange(10)
    assert design.intermodulation_triads(omega, 5e-3) == []
    assert design.repeated_frequencies(omega, 5e-3) == []


def test_the_report_names_the_loops_a_triad_couples(capsys):
    assert main(["design", str(DEVICE), "-p", "paper-experiment"]) == 0
    out = capsys.readouterr().out
    assert (
        "triad 2ω4 = ω3 (2 x 5 = 10 rad/s): the dither of loop 4 (u1, v = ẋ2) -> a constant in the "
        "demodulation of loop 3 (u1, v = x2)" in out
    )
    assert "triad ω3 + ω8 = ω9 (10 + 40 = 50 rad/s)" in out and "loop 8 (u2, v = x1)" in out
    assert out.count("  triad ") == 4


# (28) on the hand case of tests/controllers/test_tuning.py: β = (2, 3) per direction, a2 = a7 = 1,
# P1 block [[5/4, 1/4], [1/4, 1/4]], w2 = 1: left side [5/4, 5/4, 5/4, 5/4]. With q = (1, 1, 1, 1),
# distinct ω, c = g = 1, φ = 0: right = 2 Q1ᵀ [y0, y1], y_i = ½ Σ_{j in direction i} p_j d_j.
# d = 1 in direction 1, 3 in direction 2: p = 1/4 there and 1/12 here solve it; no scalar P2 does.
BETA = [2.0, 3.0, 0.0, 0.0, 2.0, 3.0, 0.0, 0.0]
OMEGA = np.array([100.0, 8, 14, 110, 85, 15, 9, 13, 60, 50])


def _case(q=(1.0, 1.0, 1.0, 1.0), d=None):
    d = np.r_[np.ones(5), np.full(5, 3.0)] if d is None else d
    return (BETA, q, OMEGA, np.ones(10), np.ones(10), d, np.zeros(10))


def test_p2_search_finds_a_diagonal_positive_p2_that_satisfies_28():
    base = tuning.condition_28(*_case())
    assert not base.satisfied() and base.best_residual > 0.1  # no scalar P2 does it
    found = p2_search.search_p2(*_case())
    assert found.found
    p = found.p2_diagonal
    assert p.shape == (10,) and np.all(p > 0)
    check = tuning.condition_28(*_case(), p2=np.diag(p))
    assert check.satisfied()
    # the defining sums: ½ Σ p_j d_j = 5/8 in each direction
    assert 0.5 * p[:5].sum() == pytest.approx(5 / 8, rel=1e-6)
    assert 1.5 * p[5:].sum() == pytest.approx(5 / 8, rel=1e-6)


def test_p2_search_reports_none_where_28_cannot_hold():
    # q1/q2 = 1/2 ≠ p12/p22 = 1: the left side is outside range(Q B_e), no P2 reaches it
    found = p2_search.search_p2(*_case(q=(1.0, 2.0, 3.0, 4.0)))
    assert not found.found and "range(Q B_e)" in found.note
    # right direction, wrong sign: y_i = ½ Σ p_j d_j < 0 for every p > 0 while 5/8 is needed
    found = p2_search.search_p2(*_case(d=-np.ones(10)))
    assert not found.found and found.relative_residual > 0.5
    # d = 0: m = 0, nothing to search
    found = p2_search.search_p2(*_case(d=np.zeros(10)))
    assert not found.found and "right side is zero" in found.note


def test_cli_p2_search_on_a_shipped_set(capsys):
    assert main(["design", str(DEVICE), "-p", "paper-experiment", "--p2", "search"]) == 0
    out = capsys.readouterr().out
    assert "(iv) P2 search: no diagonal positive P2 satisfies (28)" in out
    assert "condition (28) NOT satisfied" in out


@pytest.mark.slow
def test_w2_summing_to_zero_warns_that_28_holds_vacuously(capsys):
    assert main(["design", str(DEVICE), "-p", "paper-experiment", "--w2", "1,-1,0,0,0,2,0,0,-2,0"]) == 0
    out = capsys.readouterr().out
    assert "WARNING: w2 sums to zero in both directions" in out and "vacuously" in out
    assert "condition (28) SATISFIED" in out  # d_j = 0: 0 = 0
    assert main(["design", str(DEVICE), "-p", "paper-experiment", "--w2", "1,-1,0,0,0,1,1,1,1,1"]) == 0
    out = capsys.readouterr().out
    assert "WARNING: w2 sums to zero in direction 1" in out and "both directions" not in out
    assert main(["design", str(DEVICE), "-p", "paper-experiment"]) == 0
    assert "WARNING: w2" not in capsys.readouterr().out


def test_w2_must_be_ten_weights(capsys):
    with pytest.raises(SystemExit):
        main(["design", str(DEVICE), "--w2", "1,2,3"])
    assert "10 comma-separated weights" in capsys.readouterr().err


def test_averaged_matrix_diagonal_is_each_loops_rate():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(10, 500))
    gram = v @ v.T / 500
    beta = presets.BETA_DEFAULT
    phi = design.demodulation_phases(beta, presets.Q_DEFAULT, presets.OMEGA_EXPERIMENT)  # distinct ω
    g, c = np.full(10, 3.0), np.full(10, 0.2)
    m = design.averaged_matrix(g, c, beta, presets.Q_DEFAULT, presets.OMEGA_EXPERIMENT, phi, gram, (0.7, 2.0))
    rates = design.averaged_rates(
        g, c, beta, presets.Q_DEFAULT, presets.OMEGA_EXPERIMENT, np.sqrt(np.diag(gram)), (0.7, 2.0)
    )
    np.testing.assert_allclose(np.diag(m), rates, rtol=1e-9)
    np.testing.assert_allclose(m[:5, 5:], 0.0, atol=1e-12)  # no cross β: directions apart


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_design_prints_the_new_sections_for_each_shipped_system(name, capsys):
    assert main(["design", str(ROOT / "ssp" / name)]) == 0
    out = capsys.readouterr().out
    sets = out.count("parameter set '")
    assert sets >= 1
    for section in (
        "(i)  E Hurwitz",
        "loop rates λ_j [1/s]",
        "averaged-system eigenvalues",  # [1/s], or "no adapted loop" (study-pd: adaptation off)
        "ω set [rad/s]",
    ):
        assert out.count(section) == sets, section
    for block in out.split("parameter set '")[1:]:
        if not block.startswith("study-"):  # the paper's ω sets; the study re-tunes ω per direction
            assert block.count("  triad ") >= 3, block.split("'")[0]
    if "device" in name or "hil" in name:
        assert "PD-augmented: the error dynamics the controller runs" in out
        assert "raw E (β alone" in out


def test_design_on_a_built_archive(built_ssp, capsys):
    assert main(["design", str(built_ssp), "-p", "paper-simulation"]) == 0
    out = capsys.readouterr().out
    assert "no PD: PD-augmented = raw E of β" in out and "repeated ω = 8: loop 1" in out
    assert "triad ω4 + ω5 = ω0" in out
