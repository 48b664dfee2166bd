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

from escmrac.controllers.law import error_matrix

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
