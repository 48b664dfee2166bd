"""Perturbation-based extremum seeking, eqs. (10)–(12), one loop per parameter (vectorised).

For loop j with dither c_j sin(ω_j t), demodulation sin(ω_j t − φ_j) and compensator

    C_j(s) = −g_j (1 + d_j s)/s                                              (10)

the estimate follows â_j = C_j(s)[sin(ω_j t − φ_j) J(t)], i.e. (11)–(12)

    dã_j/dt = −dâ_j/dt = g_j (1 + d_j s)[sin(ω_j t − φ_j) J(t)].

Realisation without J̇ (hence without measured acceleration): with ξ_j = sin(ω_j t − φ_j) J,

    â_j = η_j − g_j d_j ξ_j,    dη_j/dt = −g_j ξ_j,

η integrated exactly for ξ held over each sampling step (η_{k+1} = η_k − g h ξ_k). Time is the
integer tick k (t = k h), so dithers never drift however long the run.
"""

from __future__ import annotations

import numpy as np


class PerturbationEsc:
    """Ten (or any number of) PESC loops sharing one clock.

    Parameters (arrays of one value per loop): omega [rad/s], c (dither amplitude, units of a_j),
    g (compensator gain, units of a_j per J per s), d (compensator zero [s]), phi (demodulation
    phase [rad]), a_hat_start (η at t = 0). ``h`` is the sampling step [s].
    """

    def __init__(self, omega, c, g, d, phi, a_hat_start, h: float):
        self.omega = np.array(omega, float)
        self.c = np.array(c, float)
        self.g = np.array(g, float)
        self.d = np.array(d, float)
        self.phi = np.array(phi, float)
        self.eta = np.array(a_hat_start, float)
        self.h = float(h)
        self.k = 0  # tick: t = k h

    @property
    def time(self) -> float:
        return self.k * self.h

    def dither(self) -> np.ndarray:
        """c_j sin(ω_j t_k): the perturbation added to â_j (Fig. 2(b))."""
        return self.c * np.sin(self.omega * self.time)

    def estimate(self, cost) -> np.ndarray:
        """â_k for the cost J_k (per loop; scalar broadcasts) at the current tick."""
        return self.eta - self.g * self.d * self._demodulated(cost)

    def _demodulated(self, cost) -> np.ndarray:
        return np.sin(self.omega * self.time - self.phi) * cost

    def advance(self, cost) -> None:
        """η_{k+1} = η_k − g h ξ_k and k → k + 1."""
        with np.errstate(over="ignore", invalid="ignore"):
            eta = self.eta - self.g * self.h * self._demodulated(cost)
        # A non-finite update (overflowing J) must never reach the estimates: keep the old η.
        self.eta = np.where(np.isfinite(eta), eta, self.eta)
        self.k += 1
