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


#: The regressor v_j each loop j multiplies (eq. (6)/(8)), and the direction (u1 or u2) it acts in.
REGRESSOR_NAMES = ("x1", "ẋ1", "z1", "x2", "ẋ2", "x2", "ẋ2", "z2", "x1", "ẋ1")


def loop_label(j: int) -> str:
    """'loop 3 (u1, v = x2)': the loop index, its direction and the regressor it multiplies."""
    return f"loop {j} (u{DIRECTION_OF_LOOP[j] + 1}, v = {REGRESSOR_NAMES[j]})"


def cost_paths(beta, q, s: complex) -> np.ndarray:
    """H[i, d] = Q1[i] (sI − E)^-1 b_d: force in direction d to s_i = Q1[i] e (2×2)."""
    e = error_matrix(beta)
    q1 = np.array([[q[0], q[1], 0.0, 0.0], [0.0, 0.0, q[2], q[3]]])
    b = np.zeros((4, 2))
    b[1, 0] = b[3, 1] = 1.0
    return q1 @ np.linalg.solve(s * np.eye(4) - e, b)


def regressor_gram(ref_state, ref_acc) -> np.ndarray:
    """⟨v vᵀ⟩ (10×10) of the regressors of (8) along a reference trajectory (as `regressor_rms`)."""
    v = regressor(np.asarray(ref_state).T, np.asarray(ref_acc).T)  # (10, N)
    return v @ v.T / v.shape[1]


def averaged_matrix(g, c, beta, q, omega, phi, gram, a_dir=(1.0, 1.0), mimo=True, theta=None) -> np.ndarray:
    """M of the averaged parameter-error dynamics dã/dt = −M ã of all loops together.

    The multi-loop form of `averaged_rates` (same approximations: frozen regressors, e ≈ 0 on the
    reference, H at the static path for the slow ã, d_j ignored). Loop j demodulates J (MIMO) or
    J_i of its direction (SISO); its demodulated average is 2 s̄ s̃ summed over the cost terms i:

        M_jk = g_j Σ_{j': ω_j' = ω_j} c_j' ⟨v_j' v_k⟩ / (a_dj' a_dk)
                   Σ_i H[i, d_k](0) Re(H[i, d_j'](iω_j) e^{i(φ_j + θ_j' − θ_j)})

    (d_j: direction of loop j). With no cross β and distinct ω, M_jj = averaged_rates()_j with
    ⟨v_j²⟩ = v_rms_j². Second-order dither products (intermodulation, `intermodulation_triads`)
    bias the equilibrium and do not enter M.
    """
    omega, c, g, phi = (np.asarray(v, float) for v in (omega, c, g, phi))
    theta = np.zeros(len(omega)) if theta is None else np.asarray(theta, float)
    gram = np.asarray(gram, float)
    a = np.asarray(a_dir, float)
    h0 = cost_paths(beta, q, 1e-12).real
    n = len(omega)
    m = np.zeros((n, n))
    for j in range(n):
        terms = (0, 1) if mimo else (DIRECTION_OF_LOOP[j],)
        hw = cost_paths(beta, q, 1j * omega[j])
        for jp in np.flatnonzero(omega == omega[j]):
            dj = DIRECTION_OF_LOOP[jp]
            rot = np.exp(1j * (phi[j] + theta[jp] - theta[j]))
            for k in range(n):
                dk = DIRECTION_OF_LOOP[k]
                gain = sum(h0[i, dk] * (hw[i, dj] * rot).real for i in terms)
                m[j, k] += g[j] * c[jp] * gram[jp, k] / (a[dj] * a[dk]) * gain
    return m


def repeated_frequencies(omega, rtol: float = 5e-3) -> list[tuple[int, ...]]:
    """Groups (index tuples, ascending) of loops whose ω agree within rtol (relative to the larger)."""
    omega = np.asarray(omega, float)
    groups, seen = [], set()
    for i in range(len(omega)):
        if i in seen:
            continue
        same = [j for j in range(i, len(omega)) if abs(omega[j] - omega[i]) <= rtol * max(omega[i], omega[j])]
        if len(same) > 1:
            groups.append(tuple(same))
            seen.update(same)
    return groups


def intermodulation_triads(omega, rtol: float = 5e-3) -> list[tuple[int, int, int]]:
    """Every (a, b, k), a ≤ b, with |ω_a + ω_b − ω_k| ≤ rtol min(ω_a, ω_b, ω_k) (a = b: 2ω_a = ω_k).

    The tolerance is relative to the smallest of the three so that a very slow ω_a next to a fast
    ω_b ≈ ω_k is not a triad (ω_a + ω_b ≈ ω_b within rtol ω_b): the detuning must be small against
    every frequency involved.

    The sum form covers the difference relations too (ω_i − ω_j = ω_k is ω_j + ω_k = ω_i). The
    quadratic cost J contains products of two dithers at ω_a ± ω_b; a loop k demodulating at
    ω_k = ω_a + ω_b (or a harmonic 2ω_a) sees their product as a constant, not as an average of zero:
    a bias of â_k proportional to c_a c_b. rtol = 0.5 % (default): a detuning δ within it beats at
    δ ≤ 0.005 min ω, 200 times slower than the slowest dither of the three (a period ≥ 250 s for
    ω = 5 rad/s), so over a 20 s run it acts as a bias too; exact relations are found with any
    rtol ≥ 1e-12. The paper's sets: IV-A (4, 5, 0), (8, 9, 3), (9, 9, 0);
    IV-B (0, 9, 6), (3, 8, 9), (4, 4, 3), (9, 9, 0); none of them moves within 2 %.
    """
    omega = np.asarray(omega, float)
    n = len(omega)
    return [
        (a, b, k)
        for a in range(n)
        for b in range(a, n)
        for k in range(n)
        if abs(omega[a] + omega[b] - omega[k]) <= rtol * min(abs(omega[a]), abs(omega[b]), abs(omega[k]))
    ]
