"""MIMO and SISO ESC-MRAC (Sec. III-B): law (8)–(9) with PESC-tuned parameters (10)–(13).

MIMO (the paper's method): all ten loops demodulate the one global J = J1 + J2 of (13), and the
law includes the coupling terms a3, a4, a8, a9 and cross gains β2, β3, β6, β7.

SISO (the baseline of [10], after Haghi & Ariyur): each direction alone. Loops j = 0..2 use J1,
j = 5..7 use J2; the coupling terms are absent from the law (ǎ3 = ǎ4 = ǎ8 = ǎ9 = 0) and the cross
β are zero.

Sampled-data semantics: `step` reads the measurements at tick k, returns u_k (held by the plant
over [t_k, t_k + h)) and then advances the ESC to tick k + 1.

Safety: no output is ever NaN or inf. A non-finite input freezes adaptation and outputs the last
finite u (zero before any). |u_i| ≤ u_max (optional, default ∞). When J > j_max or any |â_j| >
a_hat_max, â is clipped to ±a_hat_max and the `alarm` bits say why (see ALARM_*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import presets
from .cost import cost_terms
from .design import demodulation_phases
from .esc import PerturbationEsc, quadrature_offsets
from .law import PositionalPD, regressor, z_signals

ALARM_COST = 1  # J above j_max
ALARM_ESTIMATE = 2  # some |â_j| reached a_hat_max (clipped)
ALARM_INPUT = 4  # non-finite measurement: adaptation frozen, last u held
ALARM_SATURATED = 8  # |u_i| clipped at u_max

COUPLING_INDICES = np.array([3, 4, 8, 9])


def _floats(values) -> list[float]:
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


CROSS_BETA = np.array([2, 3, 6, 7])


@dataclass
class ControllerOutput:
    u: np.ndarray  # [u1, u2] in N
    cost: float  # J = J1 + J2 of (13) in m² (with the q weights)
    a_hat: np.ndarray  # â_0..â_9
    alarm: int  # bitwise OR of ALARM_*
    error: tuple  # e = (e1, ė1, e2, ė2)


def _preset(value):
    return field(default_factory=lambda: np.array(value, float))


@dataclass
class EscMracSettings:
    """All parameters of the controller, with the paper's indices (defaults: docs/choices.md)."""

    h: float = 1e-3  # sampling step [s]
    mimo: bool = True
    omega: np.ndarray = _preset(presets.OMEGA_SIMULATION)  # ω_j [rad/s]
    c: np.ndarray = _preset(presets.C_SIMULATION)  # c_j (units of a_j)
    g: np.ndarray = _preset(presets.G_DEFAULT)  # g_j
    d: np.ndarray = _preset(presets.D_DEFAULT)  # d_j [s]
    phi: np.ndarray | None = None  # φ_j [rad]; None: design.demodulation_phases
    a_hat_start: np.ndarray = _preset(presets.A_HAT_START_DEFAULT)
    beta: np.ndarray = _preset(presets.BETA_DEFAULT)  # β0..β7
    q: np.ndarray = _preset(presets.Q_DEFAULT)  # q1..q4
    u_max: float = np.inf  # N
    j_max: float = 1e-2  # m²
    a_hat_max: float = 1e3
    adapt: bool = True  # False: fixed law with ǎ = â(0) + dither
    pd_kp: tuple = (0.0, 0.0)  # PD superposition of Sec. IV-B [N/m]
    pd_kd: tuple = (0.0, 0.0)  # [N s/m]
    distinct_loops: bool = False  # quadrature dither for loops sharing a frequency (esc.quadrature_offsets)


def design_beta(beta, pd_kp, pd_kd, a_hat_start) -> np.ndarray:
    """β of the error dynamics the loop really has: the superposed PD adds K_p/a2, K_d/a2 to β0, β1
    (K_p/a7, K_d/a7 to β4, β5), with the inertias taken from â(0) (ignored where â(0) ≤ 0)."""
    b = np.array(beta, float)
    for i, (kp_i, kd_i, j, (bp, bd)) in enumerate(zip(pd_kp, pd_kd, (2, 7), ((0, 1), (4, 5)))):
        inertia = float(a_hat_start[j])
        if inertia > 0:
            b[bp] += kp_i / inertia
            b[bd] += kd_i / inertia
    return b


class EscMracController:
    def __init__(self, settings: EscMracSettings | None = None, **overrides):
        s = settings or EscMracSettings()
        for key, value in overrides.items():
            if not hasattr(s, key):
                raise TypeError(f"unknown controller parameter {key!r}")
            setattr(s, key, value)
        self.settings = s
        self.mimo = bool(s.mimo)
        self.beta = np.array(s.beta, float)
        self.q = np.array(s.q, float)
        omega = np.array(s.omega, float)
        if s.phi is None:  # designed for the error dynamics with the PD (none: β alone)
            phi = demodulation_phases(design_beta(self.beta, s.pd_kp, s.pd_kd, s.a_hat_start), self.q, omega)
        else:
            phi = np.array(s.phi, float)
        c = np.array(s.c, float)
        a0 = np.array(s.a_hat_start, float)
        g = np.array(s.g, float) if s.adapt else np.zeros(10)
        self.active = np.ones(10, bool)
        if not self.mimo:
            self.active[COUPLING_INDICES] = False
            self.beta[CROSS_BETA] = 0.0
            c = np.where(self.active, c, 0.0)
            a0 = np.where(self.active, a0, 0.0)
            g = np.where(self.active, g, 0.0)
        for name, arr in (("omega", omega), ("c", c), ("g", g), ("phi", phi), ("a_hat_start", a0)):
            if arr.shape != (10,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"controller parameter {name} must be 10 finite values, got {arr!r}")
        theta = quadrature_offsets(omega) if s.distinct_loops else None
        self.esc = PerturbationEsc(omega, c, g, s.d, phi, a0, s.h, theta)
        self.pd = PositionalPD(s.pd_kp, s.pd_kd)
        self.u_max = float(s.u_max)
        self.j_max = float(s.j_max)
        self.a_hat_max = float(s.a_hat_max)
        self._last_u = np.zeros(2)
        self.alarm = 0
        # u = S (ǎ ∘ v): S sums j = 0..4 into u1 and 5..9 into u2, dropping inactive loops.
        self._select = np.zeros((2, 10))
        self._select[0, :5] = self.active[:5]
        self._select[1, 5:] = self.active[5:]
        self._siso_u1 = (np.arange(10) < 5).astype(float)
        self._siso_u2 = 1.0 - self._siso_u1
        self._has_pd = bool(np.any(self.pd.kp) or np.any(self.pd.kd))
        self._beta_f = tuple(self.beta.tolist())  # Python floats: cheaper scalar arithmetic
        self._q_f = tuple(self.q.tolist())

    def output(self, state, ref_state, ref_acc) -> ControllerOutput:
        """Outputs at the current tick for these measurements, without advancing."""
        return self._evaluate(state, ref_state, ref_acc)[0]

    def step(self, state, ref_state, ref_acc) -> ControllerOutput:
        """u_k etc. at tick k, then advance the ESC loops to k + 1."""
        out, xi = self._evaluate(state, ref_state, ref_acc)
        if xi is None:
            self.esc.k += 1  # frozen adaptation, clock runs on
        elif self.esc.advance(xi, self.a_hat_max):
            out.alarm |= ALARM_ESTIMATE
        self._last_u = out.u
        self.alarm = out.alarm
        return out

    def _evaluate(self, state, ref_state, ref_acc):
        """(outputs, ξ) at the current tick; ξ is None when adaptation must not move.

        Written with Python floats for the 2- and 4-vectors: it runs once per 1 ms step.
        """
        x1, v1, x2, v2 = _floats(state)
        r1, rv1, r2, rv2 = _floats(ref_state)
        acc1, acc2 = _floats(ref_acc)
        if not math.isfinite(x1 + v1 + x2 + v2 + r1 + rv1 + r2 + rv2 + acc1 + acc2):
            a_hat = np.clip(self.esc.eta, -self.a_hat_max, self.a_hat_max)
            return ControllerOutput(self._last_u.copy(), 0.0, a_hat, ALARM_INPUT, (0.0, 0.0, 0.0, 0.0)), None
        alarm = 0
        e = (x1 - r1, v1 - rv1, x2 - r2, v2 - rv2)
        j1, j2 = cost_terms(self._q_f, e)  # (13)
        j_total = j1 + j2
        if j_total > self.j_max:
            alarm |= ALARM_COST
        dither, _ = self.esc.signals()
        if not math.isfinite(j_total):  # error so large that J overflows: freeze adaptation
            j_total, xi = np.finfo(float).max, None
            a_hat = self.esc.eta.copy()
        else:
            # MIMO: every loop sees the global J; SISO: loop j sees its direction's J_i.
            xi = self.esc.demodulated(j_total if self.mimo else self._siso_u1 * j1 + self._siso_u2 * j2)
            a_hat = self.esc.estimate(xi)
        if self.esc.has_compensator_zero and float(np.abs(a_hat).max()) >= self.a_hat_max:
            # with d = 0, â = η, which advance() already keeps within the bound
            alarm |= ALARM_ESTIMATE
            a_hat = np.clip(a_hat, -self.a_hat_max, self.a_hat_max)
        z1, z2 = z_signals(self._beta_f, e, (acc1, acc2))  # (9)
        v = regressor((x1, v1, x2, v2), (z1, z2))  # regressors of (6)
        with np.errstate(over="ignore", invalid="ignore"):  # a non-finite u is held below (bit 4)
            u = self._select @ ((a_hat + dither) * v)  # (8); SISO: coupling rows are zero
        if self._has_pd:
            u = u + self.pd(e)
        if not math.isfinite(u[0] + u[1]):
            return ControllerOutput(self._last_u.copy(), j_total, a_hat, alarm | ALARM_INPUT, e), None
        if abs(u[0]) > self.u_max or abs(u[1]) > self.u_max:
            alarm |= ALARM_SATURATED
            u = np.clip(u, -self.u_max, self.u_max)
        return ControllerOutput(u, j_total, a_hat, alarm, e), xi
