"""Design aids for ESC-MRAC: demodulation phases φ_j and compensator gains g_j.

Phase. The dither on a_j reaches the cost through the error dynamics (17): a force
perturbation in direction i moves s_i = Q1[i]·e through H_j(s) = Q1[i] (sI − E)^-1 b_i.
Near the optimum J ≈ s0² + 2 s0 s_dither, so the dither component of J lags (or leads) the dither
by ∠H_j(iω_j), while the gradient ∂J/∂a_j is set by the static path H_j(0). Demodulating with
sin(ω_j t − φ_j) and

    φ_j = −(∠H_j(iω_j) − ∠H_j(0))

puts the demodulated average in phase with the gradient (cos(0) = 1): the ESC descends J at the
fastest rate. With no cross β this is H_j = (q1 + q2 s)/(s² + β1 s + β0) in u1 and
(q3 + q4 s)/(s² + β5 s + β4) in u2.

Gain. The average adaptation rate of loop j is ≈ g_j c_j |∂J/∂a_j| / 2 and J is quadratic in the
error, so g_j must scale with 1/J: ``gains_for_cost_scale`` returns g_j = rate / J_scale.
With errors of 0.03–1 mm (J ~ 1e-9..1e-6 m²), J_scale = 1e-8 m² gives the default g = 1e8.
"""

from __future__ import annotations

import numpy as np

from .law import error_matrix, regressor

DIRECTION_OF_LOOP = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 1])


def path_to_cost(beta, q, direction: int, s: complex) -> complex:
    """H(s) = Q1[i] (sI − E)^-1 b_i for a unit force perturbation in direction i (0 or 1)."""
    e = error_matrix(beta)
    q1 = np.array([[q[0], q[1], 0.0, 0.0], [0.0, 0.0, q[2], q[3]]])
    b = np.zeros(4)
    b[1 + 2 * direction] = 1.0
    resp = np.linalg.solve(s * np.eye(4) - e, b)
    return complex(q1[direction] @ resp)


def demodulation_phases(beta, q, omega) -> np.ndarray:
    """φ_j = −(∠H_j(iω_j) − ∠H_j(0)) for every loop j (radians, wrapped to (−π, π])."""
    phi = np.empty(len(omega))
    for j, w in enumerate(omega):
        i = DIRECTION_OF_LOOP[j]
        lag = np.angle(path_to_cost(beta, q, i, 1j * w)) - np.angle(path_to_cost(beta, q, i, 1e-12))
        phi[j] = -np.angle(np.exp(1j * lag))
    return phi


def gains_for_cost_scale(j_scale: float, rate: float = 1.0, n: int = 10) -> np.ndarray:
    """g_j = rate / J_scale (units: a_j per J per second); see the module docstring."""
    if not j_scale > 0:
        raise ValueError(f"J_scale must be positive, got {j_scale!r}")
    return np.full(n, rate / j_scale)


def averaged_rates(g, c, beta, q, omega, v_rms, a_dir=(1.0, 1.0)) -> np.ndarray:
    """Average convergence rate λ_j [1/s] of each loop alone near the optimum.

    From J ≈ s̄² + 2 s̄ s̃ with s̄ = −H_j(0) ã_j v_j / a and s̃ = |H_j(iω_j)| c_j v_j sin(ω_j t + ∠H):
    averaging (11) with the designed φ_j gives dã_j/dt = −λ_j ã_j,

        λ_j = g_j c_j |H_j(0)| |H_j(iω_j)| ⟨v_j²⟩ / a_i²,

    where a_i is the inertia parameter of the loop's direction (a2 or a7). Averaging holds only
    for λ_j well below ω_j; a loop with λ_j ≳ ω_j/10 may oscillate or diverge.
    """
    lam = np.empty(len(omega))
    for j, w in enumerate(omega):
        i = DIRECTION_OF_LOOP[j]
        h0 = abs(path_to_cost(beta, q, i, 1e-12))
        hw = abs(path_to_cost(beta, q, i, 1j * w))
        lam[j] = g[j] * c[j] * h0 * hw * v_rms[j] ** 2 / a_dir[i] ** 2
    return lam


def gains_for_rate(rate, c, beta, q, omega, v_rms, a_dir=(1.0, 1.0)) -> np.ndarray:
    """g_j that give each loop alone the average rate `rate` [1/s] (inverse of averaged_rates)."""
    unit = averaged_rates(np.ones(len(omega)), c, beta, q, omega, v_rms, a_dir)
    with np.errstate(divide="ignore"):
        return np.where(unit > 0, np.asarray(rate, float) / unit, 0.0)


def regressor_rms(ref_state, ref_acc) -> np.ndarray:
    """RMS of the regressors v_j of (8) along a reference trajectory (tracking error ≈ 0, z ≈ ẍ*)."""
    v = regressor(np.asarray(ref_state).T, np.asarray(ref_acc).T)  # (10, N)
    return np.sqrt(np.mean(v * v, axis=1))
