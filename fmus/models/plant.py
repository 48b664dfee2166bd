"""End-effector impedance plant, eq. (1) in state-space form (4), without the environment.

    M_d ẍ + K_D ẋ + K_P x = u − f_e                                        (1)

State s = [x1, ẋ1, x2, ẋ2] (m, m/s); inputs u and f_e (N) are held over each step
(zero-order hold), and the step is integrated exactly by the matrix exponential.
"""

from __future__ import annotations

import numpy as np

from ...controllers import presets
from .linear import ZohCache

POSITIONS = [0, 2]
VELOCITIES = [1, 3]


class ImpedancePlant:
    """Eq. (1)/(4): two coupled directions (1 = normal, 2 = parallel).

    Parameters
    ----------
    m_d, k_d, k_p : (2, 2) arrays
        Inertia [kg], damping [N s/m] and stiffness [N/m] of the impedance law (1).
    x0 : (4,) array
        Initial state [x1, ẋ1, x2, ẋ2] in m and m/s.
    """

    def __init__(self, m_d=presets.M_D, k_d=presets.K_D, k_p=presets.K_P, x0=(0.0, 0.0, 0.0, 0.0)):
        self.m_d = np.array(m_d, float)
        self.k_d = np.array(k_d, float)
        self.k_p = np.array(k_p, float)
        self.m_inv = np.linalg.inv(self.m_d)
        a = presets.impedance_to_state_matrix(self.m_d, self.k_d, self.k_p)
        b = np.zeros((4, 2))
        b[VELOCITIES] = self.m_inv
        self._zoh = ZohCache(a, b)
        self.state = np.array(x0, float)
        self.force = np.zeros(2)  # u − f_e held on the current step

    def acceleration(self, force=None) -> np.ndarray:
        """ẍ = M_d^-1 (u − f_e − K_D ẋ − K_P x) at the current state, eq. (1)."""
        w = self.force if force is None else np.asarray(force, float)
        x, v = self.state[POSITIONS], self.state[VELOCITIES]
        return self.m_inv @ (w - self.k_d @ v - self.k_p @ x)

    def step(self, u, f_e, h: float) -> np.ndarray:
        """Advance one step of length h [s] with u and f_e [N] held; returns the new state."""
        phi, gamma = self._zoh(h)
        self.force = np.subtract(u, f_e, dtype=float)
        self.state = phi @ self.state + gamma @ self.force
        return self.state
