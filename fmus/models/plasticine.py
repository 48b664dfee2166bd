"""Plasticine contact of the engraving experiment (Sec. IV-B): elasto-visco-plastic, unilateral.

The paper models the environment as f_e = K_e x + D_e ẋ (Sec. II-A) and keeps it for the
analysis (`environment.LinearContact` stays the paper's model). A tool engraving plasticine
(Fig. 4) leaves a groove, which no linear spring does. This model adds what engraving needs;
every parameter is listed with unit and reason in docs/choices.md ("Plasticine").

Geometry. Direction 1 is the depth, positive into the material; the initially planar surface
is x1 = 0, tilted by ``tilt`` [rad] against direction 2, so the tool's depth below the original
surface is δ = x1 + tilt·x2. The material under the tool has been displaced to the plastic
depth p ≥ 0 (one state: the groove under the tool; a tool moving along its groove sees the
depth it carved).

Normal force (Kelvin-Voigt spring on the elastic part, unilateral: it only pushes):

    f1 = max(0, k (δ − p) + d δ̇)   if δ > p,   else 0.

Plastic flow (Bingham/Perzyna overstress with linear rate dependence and hardening H from the
growing contact area of the tip):

    ṗ = v0 ⟨k (δ − p) / F_y(p) − 1⟩,   F_y(p) = F_y0 + H p,

so steady flow at rate ṗ needs the elastic force F_y(p) (1 + ṗ/v0) (rate-dependent flow stress)
and unloading is elastic: p never decreases (permanent indentation). With the tool held at depth
δ the flow stops at p = (k δ − F_y0)/(k + H).

Drag along the surface (ploughing: the groove's cross-section grows with depth; Coulomb
friction μ of the tool's flanks on the groove, proportional to the normal contact force):

    f2 = max(δ, 0) (F_p tanh(ẋ2 / v_p) + b_p ẋ2) + μ f1 tanh(ẋ2 / v_p)   while δ > 0, else 0.

Both the tilt and the groove friction couple the directions: f1 depends on x2 through δ, and f2
on x1 through δ and f1.

Integration: p by implicit Euler (the flow time constant F_y/(k v0) is ~ 1 ms, as short as the
step), exact for the linear overstress law over a step with δ held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass
class PlasticineParameters:
    """Material and geometry; SI units (docs/choices.md gives each value's source)."""

    stiffness: float = 5000.0  # k [N/m], elastic contact stiffness of the tip
    damping: float = 5.0  # d [N s/m], contact damping (material viscosity)
    yield_force: float = 1.0  # F_y0 [N], flow force at the surface
    hardening: float = 500.0  # H [N/m], flow force growth with depth (contact area)
    flow_velocity: float = 2e-3  # v0 [m/s], overstress doubling rate (rate sensitivity)
    plough_force: float = 800.0  # F_p [N/m], ploughing force per depth
    plough_damping: float = 300.0  # b_p [N s/m²], velocity-dependent drag per depth
    plough_velocity: float = 1e-3  # v_p [m/s], tanh smoothing of the ploughing force sign
    tilt: float = 5e-3  # [rad], surface tilt against direction 2 (levelling error)
    groove_friction: float = 0.3  # μ [-], Coulomb friction of the tool in the groove (f2 += μ f1)

    def __post_init__(self):
        for f in fields(self):
            value = float(getattr(self, f.name))
            if not math.isfinite(value):
                raise ValueError(f"plasticine parameter {f.name} must be finite, got {value!r}")
            if f.name != "tilt" and value < 0:
                raise ValueError(f"plasticine parameter {f.name} must be >= 0, got {value!r}")
            setattr(self, f.name, value)
        for name in ("stiffness", "yield_force", "flow_velocity", "plough_velocity"):
            if getattr(self, name) <= 0:
                raise ValueError(f"plasticine parameter {name} must be > 0")


class Plasticine:
    """Elasto-visco-plastic unilateral contact with state p (plastic depth) [m]."""

    def __init__(self, params: PlasticineParameters | None = None, plastic_depth: float = 0.0):
        self.p = params or PlasticineParameters()
        self.plastic_depth = float(plastic_depth)

    def depth(self, x1: float, x2: float) -> float:
        """δ = x1 + tilt·x2: the tool's depth below the original surface [m]."""
        return x1 + self.p.tilt * x2

    def force(self, x1: float, v1: float, x2: float, v2: float) -> tuple[float, float]:
        """(f1, f2) [N] on the tool at this state (no state change)."""
        p = self.p
        delta = x1 + p.tilt * x2
        if delta <= 0.0:
            return 0.0, 0.0
        f1 = 0.0
        if delta > self.plastic_depth:
            f1 = max(0.0, p.stiffness * (delta - self.plastic_depth) + p.damping * (v1 + p.tilt * v2))
        sliding = math.tanh(v2 / p.plough_velocity)
        f2 = delta * (p.plough_force * sliding + p.plough_damping * v2) + p.groove_friction * f1 * sliding
        return f1, f2

    def flow_force(self, rate: float = 0.0) -> float:
        """Elastic force needed for steady flow at rate ṗ [m/s]: F_y(p) (1 + ṗ/v0) [N]."""
        p = self.p
        return (p.yield_force + p.hardening * self.plastic_depth) * (1.0 + rate / p.flow_velocity)

    def flow(self, x1: float, x2: float, h: float) -> float:
        """Advance p over h [s] with the tool held at (x1, x2); returns the new p (implicit Euler)."""
        p = self.p
        delta = x1 + p.tilt * x2
        pd = self.plastic_depth
        fy = p.yield_force + p.hardening * pd
        if p.stiffness * (delta - pd) <= fy:
            return pd  # elastic (or out of contact): no flow, p never decreases
        a = h * p.flow_velocity / fy
        new = (pd + a * (p.stiffness * delta - fy)) / (1.0 + a * p.stiffness)
        self.plastic_depth = max(pd, new)
        return self.plastic_depth
