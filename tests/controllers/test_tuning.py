"""The paper's tuning procedure (controllers/tuning.py) on a case computed by hand."""

import numpy as np
import pytest

from escmrac.controllers import tuning
from escmrac.controllers.law import error_matrix

BETA = [2.0, 3.0, 0.0, 0.0, 2.0, 3.0, 0.0, 0.0]  # each direction s² + 3 s + 2: poles −1, −2


def test_lyapunov_matrix_of_the_hand_case():
    # AᵀP + PA = −I for A = [[0, 1], [−2, −3]]: (1,1) −4 p12 = −1, (2,2) 2(p12 − 3 p22) = −1,
    # (1,2) p11 − 3 p12 − 2 p22 = 0  =>  P = [[5/4, 1/4], [1/4, 1/4]], per direction.
    p1 = tuning.lyapunov(error_matrix(BETA))
    block = np.array([[1.25, 0.25], [0.25, 0.25]])
    np.testing.assert_allclose(p1[:2, :2], block, atol=1e-12)
    np.testing.assert_allclose(p1[2:, 2:], block, atol=1e-12)
    np.testing.assert_allclose(p1[:2, 2:], 0.0, atol=1e-12)


def test_hurwitz_check():
    assert tuning.is_hurwitz(error_matrix(BETA))
    assert not tuning.is_hurwitz(error_matrix([2.0, -3.0, 0, 0, 2.0, 3.0, 0, 0]))
    report = tuning.condition_28(
        [-1.0, 1.0, 0, 0, 1, 1, 0, 0],
        [1, 1, 1, 1],
        np.arange(1, 11),
        np.ones(10),
        np.ones(10),
        np.zeros(10),
        np.zeros(10),
    )
    assert not report.hurwitz and not report.satisfied()


def test_condition_28_residual_of_the_hand_case():
    # w2 = 1, P2 = I, a2 = a7 = 1: left = [0, 5, 0, 5] P1 = [5/4, 5/4, 5/4, 5/4].
    # One loop with a compensator zero: d0 = 1, g0 = 2, c0 = 0.5, φ0 = 0, all ω distinct:
    # f = 2 sin(ω0 t), AVG(f P) = 0.5 at p0's place (row 0, column 0);
    # Q B_e AVG(fP) has column 0 = 0.5 Q[:, 1] = [1, 2, 0, 0] for q = (1, 2, 3, 4);
    # right = 2 · 1_6 · (that)ᵀ = [2, 4, 0, 0]; residual = [−0.75, −2.75, 1.25, 1.25].
    omega = np.array([100.0, 8, 14, 110, 85, 15, 9, 13, 60, 50])
    c = np.full(10, 0.2)
    c[0] = 0.5
    g = np.zeros(10)
    g[0] = 2.0
    d = np.zeros(10)
    d[0] = 1.0
    report = tuning.condition_28(BETA, [1.0, 2.0, 3.0, 4.0], omega, c, g, d, np.zeros(10))
    np.testing.assert_allclose(report.lhs, [1.25] * 4, atol=1e-12)
    np.testing.assert_allclose(report.rhs, [2.0, 4.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(report.residual, [-0.75, -2.75, 1.25, 1.25], atol=1e-12)
    assert not report.satisfied()
    # best scalar P2 scale: s = (lhs·rhs)/(rhs·rhs) = (2.5 + 5)/20 = 0.375
    assert report.best_p2_scale == pytest.approx(0.375)


def test_average_matches_a_numerical_time_average_with_shared_frequencies_and_quadrature():
    omega = np.array([100.0, 8, 14, 110, 85, 15, 8, 14, 60, 50])  # Sec. IV-A: ω1 = ω6, ω2 = ω7
    rng = np.random.default_rng(1)
    c, g, d, phi = (
        rng.uniform(0.1, 1, 10),
        rng.uniform(0.5, 2, 10),
        rng.uniform(0.1, 1, 10),
        rng.uniform(-3, 3, 10),
    )
    theta = np.zeros(10)
    theta[[6, 7]] = np.pi / 2
    w2, p2 = rng.uniform(-1, 1, 10), np.diag(rng.uniform(0.5, 2, 10))
    t = np.linspace(0.0, 2 * np.pi, 200001)[:-1]  # all ω integers: one common period of 2π
    f = (w2 @ p2 * g * d) @ np.sin(omega[:, None] * t + theta[:, None] - phi[:, None])
    numeric = np.zeros((2, 6))
    for j, (row, col) in enumerate(tuning.P_LAYOUT):
        numeric[row, col] = np.mean(f * c[j] * np.sin(omega[j] * t + theta[j]))
    np.testing.assert_allclose(tuning.average_f_p(omega, c, g, d, phi, w2, p2, theta), numeric, atol=1e-9)


def test_zero_compensator_zero_leaves_only_the_left_side():
    report = tuning.condition_28(
        BETA, [1, 0.2, 1, 0.2], np.arange(1.0, 11), np.ones(10), np.ones(10), np.zeros(10), np.zeros(10)
    )
    np.testing.assert_allclose(report.rhs, 0.0)
    assert report.relative_residual == pytest.approx(1.0)
    # a w2 summing to zero per direction makes the left side vanish: (28) then holds trivially
    w2 = np.array([1, -1, 0, 0, 0, 2, -2, 0, 0, 0.0])
    assert tuning.condition_28(
        BETA,
        [1, 0.2, 1, 0.2],
        np.arange(1.0, 11),
        np.ones(10),
        np.ones(10),
        np.zeros(10),
        np.zeros(10),
        w2=w2,
    ).satisfied()
