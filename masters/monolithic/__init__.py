"""The monolithic closed loop: every component in one Python loop, no FMI.

It has exactly the sampled-data semantics of the Gauss-Seidel co-simulation of the FMUs (the
master steps the controller before the plant and the reference model, the environment before
the plant, and the reference model before the reference signal): at tick k

    r_k = r(t_k),  fe_k = f_e(x_k, ẋ_k),  u_k = controller(x_k, x*_k, ẍ*_k)
    plant and reference model advance over [t_k, t_k + h) with u_k − fe_k and r_k held,

where ẍ*_k is the reference model's acceleration at t_k with the r it held on the step before
(r_0 at k = 0). It is the reference for the co-simulation (≤ 1e-9 m) and the fast engine of
sweeps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...controllers import presets
from ...controllers.escmrac import EscMracController, EscMracSettings
from ...fmus.models.environment import LinearContact
from ...fmus.models.plant import ImpedancePlant
from ...fmus.models.reference import EngravingDemonstration, ReferenceModel


@dataclass
class Scenario:
    """One closed-loop run. Times in s; models default to the paper's Sec. IV-A presets."""

    stop_time: float = 20.0
    step_size: float = 1e-3
    controller: EscMracSettings = field(default_factory=EscMracSettings)
    m_d: np.ndarray = field(default_factory=lambda: presets.M_D.copy())
    k_d: np.ndarray = field(default_factory=lambda: presets.K_D.copy())
    k_p: np.ndarray = field(default_factory=lambda: presets.K_P.copy())
    k_e: float = presets.K_E
    d_e: float = presets.D_E
    a_star: np.ndarray = field(default_factory=lambda: presets.A_STAR_PAPER.copy())
    b_star: np.ndarray = field(default_factory=lambda: presets.B_STAR_PAPER.copy())
    prefilter: bool = True
    signal: object = field(default_factory=EngravingDemonstration)
    environment: object = None  # any object with .force(x, v); default LinearContact(k_e, d_e)

    @property
    def steps(self) -> int:
        return int(round(self.stop_time / self.step_size))


@dataclass
class Trajectory:
    """Samples at t_k = k h, k = 0..N (controller outputs at k = N are those it would emit)."""

    time: np.ndarray
    state: np.ndarray  # (N+1, 4) x1, ẋ1, x2, ẋ2
    ref_state: np.ndarray  # (N+1, 4) x*
    ref_acc: np.ndarray  # (N+1, 2)
    r: np.ndarray  # (N+1, 2)
    u: np.ndarray  # (N+1, 2)
    f_e: np.ndarray  # (N+1, 2)
    cost: np.ndarray  # (N+1,)
    a_hat: np.ndarray  # (N+1, 10)
    alarm: np.ndarray  # (N+1,)

    @property
    def error(self) -> np.ndarray:
        return self.state - self.ref_state


def simulate(scenario: Scenario | None = None) -> Trajectory:
    sc = scenario or Scenario()
    h, n = sc.step_size, sc.steps
    settings = sc.controller
    settings.h = h
    ctrl = EscMracController(settings)
    plant = ImpedancePlant(sc.m_d, sc.k_d, sc.k_p)
    env = sc.environment or LinearContact(sc.k_e, sc.d_e)
    ref = ReferenceModel(sc.a_star, sc.b_star, sc.prefilter)
    names = ("state", "ref_state", "ref_acc", "r", "u", "f_e", "cost", "a_hat", "alarm")
    rows = {name: [] for name in names}  # lists of per-step arrays: cheaper than row writes
    ref.r = np.asarray(sc.signal(0.0), float)  # initialization: ẍ*_0 uses r_0
    for k in range(n + 1):
        r_k = np.asarray(sc.signal(k * h), float)
        x = plant.state
        f_e = env.force(x[0::2], x[1::2])  # positions and velocities of [x1, ẋ1, x2, ẋ2]
        acc = ref.acceleration()
        c = ctrl.step(x, ref.state, acc)
        for name, value in zip(names, (x, ref.state, acc, r_k, c.u, f_e, c.cost, c.a_hat, c.alarm)):
            rows[name].append(value)
        if k < n:
            plant.step(c.u, f_e, h)
            ref.step(r_k, h)
    return Trajectory(time=np.arange(n + 1) * h, **{name: np.array(v) for name, v in rows.items()})
