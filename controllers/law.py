"""The computed-torque control law (8)–(9) with the parameter layout of eq. (6).

Parameter index j (0..9) multiplies the regressor v_j:

    u1 = ǎ2 z1 + ǎ1 ẋ1 + ǎ0 x1 + ǎ3 x2 + ǎ4 ẋ2                              (8)
    u2 = ǎ7 z2 + ǎ6 ẋ2 + ǎ5 x2 + ǎ8 x1 + ǎ9 ẋ1
    z1 = ẍ1* − β0 e1 − β1 ė1 − β2 e2 − β3 ė2                                (9)
    z2 = ẍ2* − β4 e2 − β5 ė2 − β6 e1 − β7 ė1

so v = [x1, ẋ1, z1, x2, ẋ2 | x2, ẋ2, z2, x1, ẋ1]. With ǎ = a (the true parameters of (6)) the
closed loop has the error dynamics ė = E e of (17), E Hurwitz for a good choice of β.
"""

from __future__ import annotations

import numpy as np

#: Rows of the regressor vector feeding u1 (j = 0..4) and u2 (j = 5..9).
U1 = slice(0, 5)
U2 = slice(5, 10)
#: The unit of a_j: a force [N] per unit of its regressor v_j (x -> N/m, ẋ -> N s/m, z -> kg).
A_UNITS = ("N/m", "N.s/m", "kg", "N/m", "N.s/m") * 2


def tracking_error(state, ref_state) -> np.ndarray:
    """e = [e1, ė1, e2, ė2] = x_t − x*_t (Sec. III-B)."""
    return np.asarray(state, float) - np.asarray(ref_state, float)


def z_signals(beta, error, ref_acc) -> tuple[float, float]:
    """z1, z2 of eq. (9) from β0..β7, e = [e1, ė1, e2, ė2] and [ẍ1*, ẍ2*]."""
    b = beta
    e1, de1, e2, de2 = error
    return (
        ref_acc[0] - b[0] * e1 - b[1] * de1 - b[2] * e2 - b[3] * de2,
        ref_acc[1] - b[4] * e2 - b[5] * de2 - b[6] * e1 - b[7] * de1,
    )


def regressor(state, z) -> np.ndarray:
    """v_j of eq. (6)/(8) for j = 0..9 from x_t = [x1, ẋ1, x2, ẋ2] and [z1, z2]."""
    x1, v1, x2, v2 = state
    return np.array([x1, v1, z[0], x2, v2, x2, v2, z[1], x1, v1])


def control(a_check, v) -> np.ndarray:
    """u = [u1, u2] of eq. (8) for parameters ǎ and regressor v."""
    p = np.asarray(a_check) * v
    return np.array([p[U1].sum(), p[U2].sum()])


def error_matrix(beta) -> np.ndarray:
    """E of eq. (17): the tracking-error dynamics with exact parameters."""
    b = np.asarray(beta, float)
    return np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-b[0], -b[1], -b[2], -b[3]],
            [0.0, 0.0, 0.0, 1.0],
            [-b[6], -b[7], -b[4], -b[5]],
        ]
    )


class FixedComputedTorque:
    """Law (8)–(9) with fixed parameters ǎ = a (no adaptation, no dither)."""

    def __init__(self, a, beta):
        self.a = np.array(a, float)
        self.beta = np.array(beta, float)

    def __call__(self, state, ref_state, ref_acc) -> np.ndarray:
        e = tracking_error(state, ref_state)
        return control(self.a, regressor(state, z_signals(self.beta, e, ref_acc)))


class PositionalPD:
    """Fixed-gain PD positional controller superposed in the experiment (Sec. IV-B).

    u_pd = −K_p e_pos − K_d e_vel per direction (diagonal gains, N/m and N s/m), added to the
    ESC-MRAC output to compensate the device's friction.
    """

    def __init__(self, kp=(0.0, 0.0), kd=(0.0, 0.0)):
        self.kp = np.array(kp, float)
        self.kd = np.array(kd, float)

    def __call__(self, error) -> np.ndarray:
        e = np.asarray(error, float)
        return -self.kp * e[[0, 2]] - self.kd * e[[1, 3]]
