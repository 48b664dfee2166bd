"""The component models (fmus/models/) against references written out here: eq. (1) assembled by
hand and stepped with scipy's expm, the contact laws by hand, the reference model (5) with scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from escmrac.fmus.models.environment import LinearContact, UnilateralContact
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.models.reference import ReferenceModel

M_D = np.array([[2.0, 0.3], [0.1, 1.5]])
K_D = np.array([[1.0, 0.4], [0.25, 1.5]])
K_P = np.array([[1.6, 1.2], [2.25, 1.75]])


def exact_step(a, b, x, w, h):
    """x(t + h) of ẋ = a x + b w with w held: the augmented matrix exponential (scipy)."""
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = a, b
    e = scipy.linalg.expm(aug * h)
    return e[:n, :n] @ x + e[:n, n:] @ w


def eq1_matrices():
    """(4) from (1) in state [x1, ẋ1, x2, ẋ2]: ẍ = M_d⁻¹ (w − K_D ẋ − K_P x), w = u − f_e."""
    mi = np.linalg.inv(M_D)
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    for row, i in ((1, 0), (3, 1)):
        stiff, damp = mi @ K_P, mi @ K_D
        a[row, 0], a[row, 2] = -stiff[i, 0], -stiff[i, 1]
        a[row, 1], a[row, 3] = -damp[i, 0], -damp[i, 1]
    b = np.zeros((4, 2))
    b[1], b[3] = mi[0], mi[1]
    return a, b


def test_plant_steps_eq1_exactly_and_reports_its_acceleration():
    rng = np.random.default_rng(4)
    x0 = np.array([1e-3, -2e-3, 5e-4, 1e-3])
    plant = ImpedancePlant(M_D, K_D, K_P, x0)
    a, b = eq1_matrices()
    x = x0.copy()
    for k in range(50):
        u, fe = rng.normal(0, 0.1, 2), rng.normal(0, 0.1, 2)
        w = u - fe
        acc_before = np.linalg.solve(M_D, w - K_D @ x[[1, 3]] - K_P @ x[[0, 2]])
        assert plant.acceleration(w) == pytest.approx(acc_before, rel=1e-12, abs=1e-15)
        x = exact_step(a, b, x, w, 1e-3 * (1 + k % 3))
        plant.step(u, fe, 1e-3 * (1 + k % 3))
        assert plant.state == pytest.approx(x, rel=1e-10, abs=1e-15)
        held = np.linalg.solve(M_D, w - K_D @ x[[1, 3]] - K_P @ x[[0, 2]])
        assert plant.acceleration() == pytest.approx(held, rel=1e-10, abs=1e-15)  # with the held w


def test_linear_contact_is_ke_x_plus_de_v_per_direction():
    env = LinearContact(3.0, 0.5)
    assert env.force([1e-3, -2e-3], [4e-3, 1e-2]).tolist() == pytest.approx(
        [3e-3 + 2e-3, -6e-3 + 5e-3], rel=1e-14
    )


@pytest.mark.parametrize(
    "x, v, want",
    [
        ([-1e-3, 5e-3], [1.0, 1.0], [0.0, 0.0]),  # above the surface: no contact, no drag
        ([0.0, 5e-3], [1.0, 1.0], [0.0, 0.0]),  # at the surface
        ([1e-3, 5e-3], [2e-3, -1e-3], [4.0 * 1e-3 * (1 + 0.5) + 1.0 * 2e-3, 4.0 * 5e-3 + 1.0 * -1e-3]),
        ([4e-3, 0.0], [0.0, 0.0], [4.0 * 4e-3 * 3.0, 0.0]),  # twice the depth scale: stiffness x3
    ],
)
def test_unilateral_contact_by_hand(x, v, want):
    assert UnilateralContact(4.0, 1.0, 2e-3).force(x, v).tolist() == pytest.approx(want, rel=1e-14, abs=1e-18)


def test_reference_model_is_eq5_with_the_prefilter():
    a_star = np.array([[0, 1, 0, 0], [-15, -11.25, -1.2, -1.6], [0, 0, 0, 1], [-2, -3, -2, -3]], float)
    b_star = np.array([[0, 0], [1, 0], [0, 0], [0, 1]], float)
    m = np.array([[15.0, 1.2], [2.0, 2.0]])  # (−C A*⁻¹ B*)⁻¹, by hand from the rows of A*
    for prefilter, gain in ((True, m), (False, np.eye(2))):
        ref = ReferenceModel(a_star, b_star, prefilter)
        x = np.zeros(4)
        for k in range(30):
            r = np.array([1e-3 * k, 2e-3])
            x = exact_step(a_star, b_star @ gain, x, r, 1e-3)
            ref.step(r, 1e-3)
            assert ref.state == pytest.approx(x, rel=1e-10, abs=1e-16)
            want_acc = (a_star @ x + b_star @ gain @ r)[[1, 3]]
            assert ref.acceleration() == pytest.approx(want_acc, rel=1e-10, abs=1e-16)
            assert ref.derivative() == pytest.approx(a_star @ x + b_star @ gain @ r, rel=1e-10, abs=1e-16)
    # at rest with r_d held, x* settles on r_d (prefilter) -- the point of M
    ref = ReferenceModel(a_star, b_star, True)
    for _ in range(400):
        ref.step([2e-3, 5e-2], 0.05)
    assert ref.state[[0, 2]] == pytest.approx([2e-3, 5e-2], rel=1e-6)  # (slowest pole: 1e-8 left after 20 s)


def test_model_defaults_are_the_documented_ones():
    # docs/hil.md: the emulated plasticine is UnilateralContact with k_e = 4 N/m, d_e = 1 N s/m,
    # stiffness doubling at 2 mm depth; the paper's split: k_e = 2 N/m, d_e = 1 N s/m (docs/choices.md)
    u = UnilateralContact()
    assert (u.k_e, u.d_e, u.depth_scale) == (4.0, 1.0, 2e-3)
    lin = LinearContact()
    assert (lin.k_e, lin.d_e) == (2.0, 1.0)
    # the reference model applies the prefilter by default (fmus/models/reference.py) and holds r = 0
    ref = ReferenceModel()
    assert np.allclose(ref.m, [[15.0, 1.2], [2.0, 2.0]], rtol=1e-12, atol=0)
    assert np.array_equal(ref.acceleration(), [0.0, 0.0]) and np.array_equal(ref.r, [0.0, 0.0])
    # a new plant holds no force: its acceleration is the free response of (1) at x0
    x0 = np.array([1e-3, 2e-3, -3e-3, 4e-3])
    plant = ImpedancePlant(M_D, K_D, K_P, x0)
    assert plant.acceleration() == pytest.approx(
        np.linalg.solve(M_D, -K_D @ x0[[1, 3]] - K_P @ x0[[0, 2]]), rel=1e-12
    )
