"""Contact environment (Sec. II-A): f_e = K_e x + D_e ẋ with K_e = k_e I, D_e = d_e I."""

from __future__ import annotations

import numpy as np

from ...controllers import presets


class LinearContact:
    """The paper's isotropic linear plasticine model; feedthrough only, no state.

    k_e [N/m] stiffness, d_e [N s/m] damping.
    """

    def __init__(self, k_e: float = presets.K_E, d_e: float = presets.D_E):
        self.k_e, self.d_e = float(k_e), float(d_e)

    def force(self, x, v) -> np.ndarray:
        """f_e [N] for positions x [m] and velocities v [m/s] of both directions."""
        k, d = self.k_e, self.d_e
        return np.array([k * float(x[0]) + d * float(v[0]), k * float(x[1]) + d * float(v[1])])


class UnilateralContact:
    """A stiffer, nonlinear plasticine variant for the swap demonstration (not in the paper).

    Only the normal direction (1) is in contact, and only while x1 > 0 (below the surface):
        f_e1 = k_e x1 (1 + x1/depth_scale) + d_e ẋ1   for x1 > 0, else 0,
        f_e2 = (k_e x2 + d_e ẋ2)·σ(x1)  where σ = 1 in contact, 0 out of it (tool drags in material).
    Stiffness grows with depth (the material is compacted ahead of the tool).
    """

    def __init__(self, k_e: float = 4.0, d_e: float = presets.D_E, depth_scale: float = 2e-3):
        self.k_e, self.d_e, self.depth_scale = float(k_e), float(d_e), float(depth_scale)

    def force(self, x, v) -> np.ndarray:
        x = np.asarray(x, float)
        v = np.asarray(v, float)
        if x[0] <= 0.0:
            return np.zeros(2)
        f1 = self.k_e * x[0] * (1.0 + x[0] / self.depth_scale) + self.d_e * v[0]
        f2 = self.k_e * x[1] + self.d_e * v[1]
        return np.array([f1, f2])
