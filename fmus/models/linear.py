"""Exact zero-order-hold discretisation of ẋ = A x + B w over one step h.

numpy only: the FMUs that bundle this module must run where scipy is not installed, so the
matrix exponential is computed here by scaling and squaring with a Padé approximant
(Higham, SIAM J. Matrix Anal. Appl. 26(4), 2005), which agrees with scipy.linalg.expm to
rounding error.
"""

from __future__ import annotations

import numpy as np

# Padé coefficients b_k and the 1-norm bounds θ_m below which degree m is accurate to the unit
# roundoff (Higham 2005, Table 2.3).
_PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (
        17643225600.0,
        8821612800.0,
        2075673600.0,
        302702400.0,
        30270240.0,
        2162160.0,
        110880.0,
        3960.0,
        90.0,
        1.0,
    ),
    13: (
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ),
}
_THETA = (
    (3, 1.495585217958292e-2),
    (5, 2.539398330063230e-1),
    (7, 9.504178996162932e-1),
    (9, 2.097847961257068e0),
)
_THETA13 = 5.371920351148152e0


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential e^A (scaling and squaring, Padé degree 3..13, Higham 2005)."""
    a = np.asarray(a, float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"expm needs a square matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("expm needs a finite matrix")
    n = a.shape[0]
    ident = np.eye(n)
    norm = np.linalg.norm(a, 1)
    a2 = a @ a
    for m, theta in _THETA:
        if norm <= theta:
            b = _PADE[m]
            u = b[1] * ident
            v = b[0] * ident
            power = ident
            for k in range(2, m + 1, 2):
                power = power @ a2
                u = u + b[k + 1] * power
                v = v + b[k] * power
            u = a @ u
            return np.linalg.solve(v - u, v + u)
    s = max(0, int(np.ceil(np.log2(norm / _THETA13))))
    if s:
        a = a / 2.0**s
        a2 = a2 / 4.0**s
    b = _PADE[13]
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * ident)
    v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * ident
    r = np.linalg.solve(v - u, v + u)
    for _ in range(s):
        r = r @ r
    return r


def zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (Φ, Γ) with x(t+h) = Φ x(t) + Γ w for w held constant on [t, t+h).

    Uses the augmented matrix exponential expm([[A, B], [0, 0]] h) (Van Loan), exact for any A,
    singular or not.
    """
    if not h > 0:
        raise ValueError(f"step size must be positive, got {h!r}")
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    e = expm(aug * h)
    return e[:n, :n].copy(), e[:n, n:].copy()


class ZohCache:
    """(Φ, Γ) for the last step size used; co-simulation steps repeat the same h."""

    def __init__(self, a: np.ndarray, b: np.ndarray):
        self.a, self.b = a, b
        self._h = None
        self._phi_gamma = None

    def __call__(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        if h != self._h:
            self._phi_gamma = zoh(self.a, self.b, h)
            self._h = h
        return self._phi_gamma
