"""Perturbation-based extremum seeking, eqs. (10)–(12), one loop per parameter (vectorised).

For loop j with dither c_j sin(ω_j t), demodulation sin(ω_j t − φ_j) and compensator

    C_j(s) = −g_j (1 + d_j s)/s                                              (10)

the estimate follows â_j = C_j(s)[sin(ω_j t − φ_j) J(t)], i.e. (11)–(12)

    dã_j/dt = −dâ_j/dt = g_j (1 + d_j s)[sin(ω_j t − φ_j) J(t)].

Realisation without J̇ (hence without measured acceleration): with ξ_j = sin(ω_j t − φ_j) J,

    â_j = η_j − g_j d_j ξ_j,    dη_j/dt = −g_j ξ_j,

η integrated exactly for ξ held over each sampling step (η_{k+1} = η_k − g h ξ_k). Time is the
integer tick k (t = k h), so dithers never drift however long the run.

Distinct loops (an option, not in the paper): loops sharing a frequency (Sec. IV-A lists
ω1 = ω6 = 8 and ω2 = ω7 = 14) demodulate the same J with the same sinusoid and, with equal
β, q, g and start values, move as one. A quadrature offset θ_j (dither c_j sin(ω_j t + θ_j),
demodulation sin(ω_j t + θ_j − φ_j)) with θ = 0 for the first loop of a frequency and π/2 for
the second makes the two dithers orthogonal over a period: each loop then averages only its own
perturbation's effect (`quadrature_offsets`). φ_j is unchanged (θ cancels in the product).
"""

from __future__ import annotations

import math

import numpy as np


def quadrature_offsets(omega) -> np.ndarray:
    """θ_j: 0 for the first loop of each frequency, π/2 for the second (sin vs cos).

    Quadrature separates two loops per frequency only; a third one sharing it is refused.
    """
    omega = np.asarray(omega, float)
    theta = np.zeros(len(omega))
    for j, w in enumerate(omega):
        earlier = int(np.sum(omega[:j] == w))
        if earlier > 1:
            raise ValueError(
                f"distinct loops: omega = {w:g} rad/s is shared by more than two loops; "
                "quadrature separates two per frequency"
            )
        theta[j] = 0.5 * math.pi * earlier
    return theta


class PerturbationEsc:
    """Ten (or any number of) PESC loops sharing one clock.

    Parameters (arrays of one value per loop): omega [rad/s], c (dither amplitude, units of a_j),
    g (compensator gain, units of a_j per J per s), d (compensator zero [s]), phi (demodulation
    phase [rad]), a_hat_start (η at t = 0), optional theta (quadrature offset [rad], default 0).
    ``h`` is the sampling step [s].
    """

    def __init__(self, omega, c, g, d, phi, a_hat_start, h: float, theta=None):
        self.omega = np.array(omega, float)
        self.c = np.array(c, float)
        self.g = np.array(g, float)
        self.d = np.array(d, float)
        self.phi = np.array(phi, float)
        self.eta = np.array(a_hat_start, float)
        self.h = float(h)
        self.k = 0  # tick: t = k h
        self._omega2 = np.concatenate([self.omega, self.omega])
        self.theta = np.zeros_like(self.omega) if theta is None else np.array(theta, float)
        self._phase2 = np.concatenate([-self.theta, self.phi - self.theta])
        self._gh = self.g * self.h
        self._gd = self.g * self.d
        self.has_compensator_zero = bool(np.any(self._gd != 0))
        self._signals_tick = None
        self._n = len(self.omega)

    @property
    def time(self) -> float:
        return self.k * self.h

    def signals(self) -> tuple[np.ndarray, np.ndarray]:
        """(c_j sin(ω_j t_k + θ_j), sin(ω_j t_k + θ_j − φ_j)): dither added to â_j and demodulation
        (Fig. 2(b); θ = 0 unless the loops are made distinct).

        Both come from one vectorised sine per tick, cached until the tick changes.
        """
        if self._signals_tick != self.k:
            sines = np.sin(self._omega2 * (self.k * self.h) - self._phase2)
            self._signals = (self.c * sines[: self._n], sines[self._n :])
            self._signals_tick = self.k
        return self._signals

    def dither(self) -> np.ndarray:
        return self.signals()[0]

    def demodulated(self, cost) -> np.ndarray:
        """ξ_k = sin(ω_j t_k − φ_j) J_k (J per loop; a scalar broadcasts)."""
        return self.signals()[1] * cost

    def estimate(self, xi) -> np.ndarray:
        """â_k = η_k − g d ξ_k, the output of the compensator (10)."""
        return self.eta - self._gd * xi if self.has_compensator_zero else self.eta

    def advance(self, xi, bound: float = np.inf) -> bool:
        """η_{k+1} = η_k − g h ξ_k, clipped to ±bound, and k → k + 1.

        Returns True when an entry went beyond ±bound and was clipped (one landing exactly on
        the bound is within it: strict, as the cost alarm's J > j_max). A non-finite update
        (overflowing J) never reaches the estimates: η is kept.
        """
        with np.errstate(over="ignore", invalid="ignore"):
            eta = self.eta - self._gh * xi
        self.k += 1
        peak = float(np.abs(eta).max())  # nan or inf if any entry is
        if not math.isfinite(peak):
            return False
        if peak > bound:
            eta = np.clip(eta, -bound, bound)  # replaced, never mutated: outputs may alias η
        self.eta = eta
        return peak > bound
