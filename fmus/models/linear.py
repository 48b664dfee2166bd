"""Exact zero-order-hold discretisation of ẋ = A x + B w over one step h."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm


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
