"""Paper presets (Sec. IV) and the documented choices where the paper gives no value.

All values in SI units; frequencies in rad/s. Index j of the ten controller parameters follows
eq. (6): regressors x1, ẋ1, z1, x2, ẋ2 for j = 0..4 (in u1) and x2, ẋ2, z2, x1, ẋ1 for
j = 5..9 (in u2). See docs/choices.md for why each unstated value was chosen.
"""

from __future__ import annotations

import numpy as np

#: Sec. IV-A: plant and environment together, eq. (4), state [x1, ẋ1, x2, ẋ2].
A_PAPER = np.array(
    [
        [0.0, 1.0, 0.0, 0.0],
        [-3.6, -2.0, -1.2, -1.4],
        [0.0, 0.0, 0.0, 1.0],
        [-2.25, -1.25, -3.75, -2.5],
    ]
)
#: Sec. IV-A: B = diag(b1, b2), b_i = [0, 1]^T; hence M_d = I.
B_PAPER = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])

#: Sec. IV-A: reference model (5), B* = B.
A_STAR_PAPER = np.array(
    [
        [0.0, 1.0, 0.0, 0.0],
        [-15.0, -11.25, -1.2, -1.6],
        [0.0, 0.0, 0.0, 1.0],
        [-2.0, -3.0, -2.0, -3.0],
    ]
)
B_STAR_PAPER = B_PAPER.copy()

#: Choice (paper silent): split of the paper's A into end-effector impedance (1) and an
#: isotropic contact environment f_e = k_e x + d_e ẋ.  Any k_e < 3.6, d_e < 2 assembles back to
#: A; these keep every impedance entry positive.
K_E = 2.0  # N/m
D_E = 1.0  # N s/m
M_D = np.eye(2)  # kg
K_P = -A_PAPER[[1, 3]][:, [0, 2]] - K_E * np.eye(2)  # N/m
K_D = -A_PAPER[[1, 3]][:, [1, 3]] - D_E * np.eye(2)  # N s/m

#: True parameters a_j of eq. (6) for the Sec. IV-A system (from A and M_d).
A_TRUE = np.array([3.6, 2.0, 1.0, 1.2, 1.4, 3.75, 2.5, 1.0, 2.25, 1.25])

#: Sec. IV-A dither frequencies ω_j [rad/s] and amplitudes c_j. The paper lists ω2 = ω7 = 14
#: and ω1 = ω6 = 8 (repeated frequencies, kept as published; their loops act on different
#: directions' regressors, see docs/choices.md).
OMEGA_SIMULATION = np.array([100.0, 8.0, 14.0, 110.0, 85.0, 15.0, 8.0, 14.0, 60.0, 50.0])
C_SIMULATION = np.array([0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2])

#: Sec. IV-B experiment (MIMO): cost weights, dither amplitudes and frequencies.
Q_EXPERIMENT = np.array([-1.52, 12.79, 23.44, 7.82])
C_EXPERIMENT = np.array([3.0, 2.0, 2.0, 30.0, 30.0, 21.0, 5.0, 2.0, 30.0, 30.0])
OMEGA_EXPERIMENT = np.array([100.0, 8.0, 14.0, 10.0, 5.0, 230.0, 150.0, 120.0, 40.0, 50.0])

#: Choices (paper silent): error-dynamics gains β0..β7 of (9), E Hurwitz with no cross terms.
BETA_DEFAULT = np.array([25.0, 10.0, 0.0, 0.0, 25.0, 10.0, 0.0, 0.0])
#: Choice: cost weights q1..q4 of (13) for the simulation.
Q_DEFAULT = np.array([1.0, 0.2, 1.0, 0.2])
#: Choice: compensator gain g_j of (10), scaled to J ~ 1e-9..1e-6 m² (see design.gains_for_cost_scale).
G_DEFAULT = np.full(10, 1e8)
#: Choice: compensator zero d_j of (10); 0 = pure integrator (no J̇ term in (12)).
D_DEFAULT = np.zeros(10)
#: Choice: initial estimates â(0), deliberately off the true a (a3, a4, a8, a9 unknown = 0).
A_HAT_START_DEFAULT = np.array([1.5, 1.0, 0.7, 0.0, 0.0, 1.5, 1.0, 0.7, 0.0, 0.0])

#: Indices of the parameters SISO ESC-MRAC adapts (no coupling terms): a0-a2 and a5-a7.
SISO_INDICES = np.array([0, 1, 2, 5, 6, 7])


def impedance_to_state_matrix(m_d, k_d, k_p, k_e=0.0, d_e=0.0) -> np.ndarray:
    """Assemble A of eq. (4) from the impedance law (1) and f_e = k_e x + d_e ẋ (B = [0 1]^T M_d^-1)."""
    m_inv = np.linalg.inv(np.asarray(m_d, float))
    stiffness = m_inv @ (np.asarray(k_p, float) + k_e * np.eye(2))
    damping = m_inv @ (np.asarray(k_d, float) + d_e * np.eye(2))
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    a[np.ix_([1, 3], [0, 2])] = -stiffness
    a[np.ix_([1, 3], [1, 3])] = -damping
    return a


def true_parameters(m_d, k_d, k_p, k_e, d_e) -> np.ndarray:
    """The a_j of eq. (6) for a plant (1) + environment, assuming M_d diagonal."""
    m_d = np.asarray(m_d, float)
    if abs(m_d[0, 1]) > 0 or abs(m_d[1, 0]) > 0:
        raise ValueError("eq. (6) has one inertia per direction: M_d must be diagonal")
    kp = np.asarray(k_p, float) + k_e * np.eye(2)
    kd = np.asarray(k_d, float) + d_e * np.eye(2)
    return np.array(
        [kp[0, 0], kd[0, 0], m_d[0, 0], kp[0, 1], kd[0, 1], kp[1, 1], kd[1, 1], m_d[1, 1], kp[1, 0], kd[1, 0]]
    )


def reference_prefilter(a_star, b_star) -> np.ndarray:
    """M with x* → r_d at rest for r = M r_d: M = (−C A*^-1 B*)^-1, C picking positions.

    The paper's A* has static gain ≠ I (Sec. IV-A claims x* tracks r, which it does only up to
    this gain), so the reference model applies M to its input by default.
    """
    positions = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    static_gain = -positions @ np.linalg.solve(np.asarray(a_star, float), np.asarray(b_star, float))
    return np.linalg.inv(static_gain)


# ---------------------------------------------------------------------------------------------
# The device experiment (Sec. IV-B) on the ThrustTube model (escmrac.fmus.hil.device); choices
# where the paper gives no value are in docs/choices.md ("Device experiment").

#: Reference model of the experiment: "set such that the reference position states track the
#: reference signals" (Sec. IV-B): decoupled, critically damped at 10 rad/s (static gain 1/100,
#: removed by the reference model's prefilter).
_WN_EXPERIMENT = 10.0
A_STAR_EXPERIMENT = np.array(
    [
        [0.0, 1.0, 0.0, 0.0],
        [-(_WN_EXPERIMENT**2), -2 * _WN_EXPERIMENT, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, -(_WN_EXPERIMENT**2), -2 * _WN_EXPERIMENT],
    ]
)
#: β of (9) for the experiment: a double pole at −10 rad/s per direction (with ǎ2 ≈ m).
BETA_EXPERIMENT = np.array([100.0, 20.0, 0.0, 0.0, 100.0, 20.0, 0.0, 0.0])
#: The fixed-gain positional controller superposed on ESC-MRAC (Sec. IV-B), both directions.
PD_KP_EXPERIMENT = (1.0e4, 1.0e4)  # N/m
PD_KD_EXPERIMENT = (200.0, 200.0)  # N s/m
#: â(0): the moving masses from the device data (a2, a7), nothing known about the rest.
A_HAT_START_EXPERIMENT = np.array([0.0, 0.0, 1.8, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0])
