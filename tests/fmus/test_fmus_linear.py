"""The numpy-only matrix exponential the FMUs use (fmus/models/linear.py) against scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from escmrac.controllers import presets
from escmrac.fmus.models.linear import expm, zoh


def _augmented(a, b, h):
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = a, b
    return aug * h


@pytest.mark.parametrize("h", [1e-5, 1e-4, 1e-3, 1e-2, 0.1, 1.0, 5.0])
def test_expm_equals_scipy_on_the_project_matrices(h):
    for a, b in ((presets.A_PAPER, presets.B_PAPER), (presets.A_STAR_PAPER, presets.B_STAR_PAPER)):
        for m in (a * h, _augmented(a, b, h)):
            assert np.abs(expm(m) - scipy.linalg.expm(m)).max() <= 1e-14


def test_expm_equals_scipy_on_random_matrices_across_pade_degrees():
    rng = np.random.default_rng(0)
    # 1-norms spanning Padé degrees 3, 5, 7, 9, 13 and, at 8, squaring (where both methods' rounding
    # grows with the norm: the agreement is then ~1e-14 of the largest entry, not better)
    for scale, tol in (
        (1e-3, 1e-14),
        (1e-2, 1e-14),
        (0.1, 1e-14),
        (0.3, 1e-14),
        (0.8, 1e-14),
        (1.5, 1e-14),
        (3.0, 1e-14),
        (8.0, 5e-14),
    ):
        for _ in range(20):
            m = rng.standard_normal((6, 6)) * scale / 6
            want = scipy.linalg.expm(m)
            assert np.abs(expm(m) - want).max() <= tol * max(1.0, np.abs(want).max())


def test_zoh_is_exact_for_a_scalar_system():
    # x' = -2 x + 3 w: Φ = e^{-2h}, Γ = 3 (1 - e^{-2h}) / 2
    phi, gamma = zoh(np.array([[-2.0]]), np.array([[3.0]]), 0.25)
    assert phi[0, 0] == pytest.approx(np.exp(-0.5), abs=1e-15)
    assert gamma[0, 0] == pytest.approx(1.5 * (1 - np.exp(-0.5)), abs=1e-15)


def test_zoh_and_expm_reject_bad_input():
    with pytest.raises(ValueError, match="step size"):
        zoh(np.eye(2), np.ones((2, 1)), 0.0)
    with pytest.raises(ValueError, match="square"):
        expm(np.ones((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        expm(np.array([[np.nan]]))
