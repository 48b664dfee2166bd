"""The ThrustTube device of the paper's experiment (Sec. IV-B, Fig. 4): two linear-motor axes
engraving plasticine. Pure numpy/math: the device FMU, the emulator and the pure simulation all
use this one model, so simulation and HIL are the same physics.

Per axis i (1 = normal/depth, 2 = parallel), with the commanded force clamped to the drive limit,

    m_i ẍ_i = sat(u_i, ±F_max,i) − f_fric,i(ẋ_i) − f_e,i(x, ẋ) − f_c,i + m_i g_i

    f_fric(v) = b v + sign(v) (F_c + (F_s − F_c) exp(−(v/v_s)²))     (viscous + Stribeck)
    f_c,1 = k_12 x2 + d_12 ẋ2,   f_c,2 = k_12 x1 + d_12 ẋ1            (mechanical cross-coupling)
    g_1 = ``gravity`` (the normal axis' weight, positive into the material), g_2 = 0

The cross-coupling is the off-diagonal part of the structure's stiffness and damping: the normal
axis rides on the parallel carriage through a bracket and a cable carrier, so moving one axis
loads the other (the diagonal part adds to each axis' own friction and the controller's PD). It
has the form of the coupling terms a3 x2 + a4 ẋ2, a8 x1 + a9 ẋ1 that MIMO ESC-MRAC adapts (eq. (6)).
Gravity is 0 by default (normal axis horizontal, or counterbalanced); 9.81 m/s² models a
vertical normal axis whose weight presses the tool into the material.

Stiction (Karnopp): an axis at rest stays at rest while |sat(u) − f_e| ≤ F_s (the breakaway
force); a moving axis whose friction would reverse its velocity within a substep stops there.
f_e is the plasticine of `escmrac.fmus.models.plasticine` (elasto-visco-plastic, unilateral,
depth-dependent drag, Coulomb friction of the tool in the groove). Travel ends are inelastic hard
stops with limit switches.

Integration: semi-implicit Euler with substeps ≤ ``substep`` (forces held over the call), the
plastic depth by implicit Euler (see the plasticine module). Sensors: encoder positions
quantised to ``encoder_resolution``, velocities and contact forces with seeded Gaussian noise.
Every parameter's unit and reason: docs/choices.md ("ThrustTube device").
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from ..models.plasticine import Plasticine, PlasticineParameters

#: Status bits of the travel-limit switches (the HIL protocol's bits 1 and 2).
LIMIT_1, LIMIT_2 = 1, 2


def _pair(value, name):
    v = tuple(float(x) for x in value)
    if len(v) != 2 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"device parameter {name} must be two finite numbers, got {value!r}")
    return v


@dataclass
class DeviceParameters:
    """Physical parameters per axis (normal, parallel), SI units (docs/choices.md)."""

    mass: tuple = (1.8, 3.0)  # kg, moving mass (axis 2 carries axis 1)
    viscous: tuple = (8.0, 12.0)  # N s/m
    coulomb: tuple = (1.0, 1.5)  # N, sliding (Coulomb) friction F_c
    stiction: tuple = (1.1, 1.65)  # N, breakaway force F_s >= F_c
    stribeck_velocity: tuple = (1e-3, 1e-3)  # m/s, v_s
    force_max: tuple = (40.0, 40.0)  # N, drive limit (continuous force of the forcer)
    travel: tuple = ((-0.02, 0.02), (-0.1, 0.1))  # m, hard stops with limit switches
    encoder_resolution: float = 1e-6  # m
    velocity_noise: float = 1e-4  # m/s (standard deviation)
    force_noise: float = 0.01  # N (standard deviation)
    substep: float = 2.5e-4  # s
    cross_stiffness: float = 20.0  # N/m, k_12: off-diagonal structural stiffness between the axes
    cross_damping: float = 2.0  # N s/m, d_12: off-diagonal structural damping between the axes
    gravity: float = 0.0  # m/s², acceleration of gravity along +x1 (0: horizontal normal axis)
    x0: tuple = (0.0, 0.0, 0.0, 0.0)  # x1, v1, x2, v2
    plasticine: PlasticineParameters = field(default_factory=PlasticineParameters)

    def __post_init__(self):
        for name in ("mass", "viscous", "coulomb", "stiction", "stribeck_velocity", "force_max"):
            setattr(self, name, _pair(getattr(self, name), name))
        if min(self.mass) <= 0 or min(self.force_max) <= 0 or min(self.stribeck_velocity) <= 0:
            raise ValueError("device masses, force limits and Stribeck velocities must be > 0")
        if min(self.viscous) < 0 or min(self.coulomb) < 0:
            raise ValueError("device friction must be >= 0")
        if any(s < c for s, c in zip(self.stiction, self.coulomb)):
            raise ValueError("breakaway (stiction) force must be >= the Coulomb force")
        self.travel = tuple(_pair(t, "travel") for t in self.travel)
        if len(self.travel) != 2 or any(lo >= hi for lo, hi in self.travel):
            raise ValueError("travel must be two (min, max) ranges with min < max")
        for name in ("substep", "encoder_resolution"):
            if not getattr(self, name) > 0:
                raise ValueError(f"device parameter {name} must be > 0, got {getattr(self, name)!r}")
        if self.velocity_noise < 0 or self.force_noise < 0:
            raise ValueError("noise levels must be >= 0")
        for name in ("cross_stiffness", "cross_damping", "gravity"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"device parameter {name} must be finite, got {value!r}")
            setattr(self, name, value)
        x0 = tuple(float(v) for v in self.x0)
        if len(x0) != 4 or not all(math.isfinite(v) for v in x0):
            raise ValueError(f"x0 must be four finite numbers, got {self.x0!r}")
        self.x0 = x0
        if isinstance(self.plasticine, dict):
            self.plasticine = PlasticineParameters(**self.plasticine)


def friction(v: float, b: float, fc: float, fs: float, vs: float) -> float:
    """Viscous + Stribeck friction force [N] at velocity v ≠ 0 (opposes v)."""
    return b * v + math.copysign(fc + (fs - fc) * math.exp(-((v / vs) ** 2)), v)


class ThrustTubeDevice:
    """Two axes + plasticine; time in s since construction (device time)."""

    def __init__(self, params: DeviceParameters | None = None, seed: int = 0):
        self.p = params or DeviceParameters()
        self.home()  # x, v at x0; force (the applied drive force, held between commands) zero
        self.time = 0.0
        self.rng = random.Random(seed)

    def home(self) -> None:
        """Back to the start: axes at rest at ``x0`` (the tool tip on the surface, x1 = 0 by default),
        drives off, a fresh plasticine block; the device clock runs on. What the device program does
        when a new session opens, as a real bench homes its axes before an experiment."""
        x0 = self.p.x0
        self.x = [x0[0], x0[2]]
        self.v = [x0[1], x0[3]]
        self.force = [0.0, 0.0]
        self.limits = 0
        self.clamped = False
        self.contact = Plasticine(self.p.plasticine)

    def set_force(self, u1: float, u2: float) -> None:
        """Command the drives; each force is clamped to ±force_max (``clamped`` says so)."""
        u = [float(u1), float(u2)]
        self.clamped = False
        for i in range(2):
            fmax = self.p.force_max[i]
            if abs(u[i]) > fmax:
                u[i] = math.copysign(fmax, u[i])
                self.clamped = True
        self.force = u

    def disable(self) -> None:
        self.force = [0.0, 0.0]

    def contact_force(self) -> tuple[float, float]:
        return self.contact.force(self.x[0], self.v[0], self.x[1], self.v[1])

    @property
    def state(self) -> tuple[float, float, float, float]:
        """True (unmeasured) state x1, v1, x2, v2."""
        return self.x[0], self.v[0], self.x[1], self.v[1]

    def advance(self, dt: float) -> None:
        """Integrate dt [s] with the held drive force."""
        if dt <= 0:
            return
        p = self.p
        n = max(1, math.ceil(dt / p.substep - 1e-9))
        h = dt / n
        x, v, u = self.x, self.v, self.force
        contact = self.contact
        k12, d12, weight = p.cross_stiffness, p.cross_damping, p.mass[0] * p.gravity
        for _ in range(n):
            fe = contact.force(x[0], v[0], x[1], v[1])
            net = (
                u[0] - fe[0] - k12 * x[1] - d12 * v[1] + weight,
                u[1] - fe[1] - k12 * x[0] - d12 * v[0],
            )
            for i in range(2):
                x[i], v[i] = self._axis_step(i, x[i], v[i], net[i], h)
            contact.flow(x[0], x[1], h)
        self.limits = 0
        for i in range(2):
            lo, hi = p.travel[i]
            if x[i] <= lo or x[i] >= hi:  # hard stop: inelastic, switch closed
                x[i] = min(max(x[i], lo), hi)
                if (x[i] == lo and v[i] < 0) or (x[i] == hi and v[i] > 0):
                    v[i] = 0.0
                self.limits |= LIMIT_1 if i == 0 else LIMIT_2
        self.time += dt

    def _axis_step(self, i: int, x: float, v: float, force: float, h: float) -> tuple[float, float]:
        """One semi-implicit Euler substep of axis i under the net non-friction force [N]."""
        p = self.p
        m, b, fc, fs, vs = p.mass[i], p.viscous[i], p.coulomb[i], p.stiction[i], p.stribeck_velocity[i]
        if v == 0.0:
            if abs(force) <= fs:
                return x, 0.0  # stuck below breakaway
            v_new = h * (force - math.copysign(fs, force)) / m  # breaks away against F_s
        else:
            v_new = v + h * (force - friction(v, b, fc, fs, vs)) / m
            if v_new * v < 0.0:
                v_new = 0.0  # friction stops the axis within the substep: it sticks
        return x + h * v_new, v_new

    def measure(self) -> tuple[float, float, float, float, float, float]:
        """Sensors (x1, v1, x2, v2, f1, f2): encoder-quantised x, noisy v, noisy contact force."""
        p, g = self.p, self.rng.gauss
        q = p.encoder_resolution
        f1, f2 = self.contact_force()
        return (
            round(self.x[0] / q) * q,
            self.v[0] + p.velocity_noise * g(0.0, 1.0),
            round(self.x[1] / q) * q,
            self.v[1] + p.velocity_noise * g(0.0, 1.0),
            f1 + p.force_noise * g(0.0, 1.0),
            f2 + p.force_noise * g(0.0, 1.0),
        )
