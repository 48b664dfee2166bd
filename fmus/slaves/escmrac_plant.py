"""Plant FMU: the end-effector impedance (1)/(4), M_d ẍ + K_D ẋ + K_P x = u − f_e.

Wraps `escmrac.fmus.models.plant.ImpedancePlant`, integrated exactly over each step with u
and f_e held (zero-order hold, matrix exponential). Step semantics: after doStep(t_k, h) the
outputs are x_{k+1}, ẋ_{k+1} and ẍ(t_{k+1}⁻) = M_d⁻¹(u − f_e − K_D ẋ − K_P x) with the held
force (left limit): end-of-step values, no direct feedthrough (Outputs dependencies "").
In Initialization Mode x = x_start and ẍ responds to u and f_e.
"""

from __future__ import annotations

import math

import numpy as np

from escmrac.controllers import presets
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.slaves.base import EscmracSlave, Fmi2Status

OUTPUTS = ("x1", "v1", "x2", "v2", "a1", "a2")
MATRICES = {  # symbol: (preset, unit, what)
    "M_d": (presets.M_D, "kg", "inertia"),
    "K_D": (presets.K_D, "N.s/m", "damping"),
    "K_P": (presets.K_P, "N/m", "stiffness"),
}
STATE = (
    ("1", "x1", "m", "position"),
    ("2", "v1", "m/s", "velocity"),
    ("3", "x2", "m", "position"),
    ("4", "v2", "m/s", "velocity"),
)


def matrix_names(symbol):
    return [[f"{symbol}[{i + 1},{j + 1}]" for j in range(2)] for i in range(2)]


class Plant(EscmracSlave):
    model_identifier = "Plant"
    description = "End-effector impedance (1): M_d x'' + K_D x' + K_P x = u - f_e, exact zero-order hold"

    def declare(self):
        params = []
        for symbol, (value, unit, what) in MATRICES.items():
            for i, row in enumerate(matrix_names(symbol)):
                for j, name in enumerate(row):
                    self.parameter(
                        name,
                        float(value[i, j]),
                        unit=unit,
                        description=f"{what} {symbol} of eq. (1), row {i + 1}, column {j + 1}",
                    )
                    params.append(name)
        for k, var, unit, what in STATE:
            self.parameter(
                f"x_start[{k}]",
                0.0,
                unit=unit,
                description=f"initial {what} {var} (state [x1, v1, x2, v2] at the start time)",
            )
        starts = [f"x_start[{k}]" for k, *_ in STATE]
        forces = ("u1", "u2", "fe1", "fe2")
        for d, what in (("1", "direction 1 (normal)"), ("2", "direction 2 (parallel)")):
            self.input(f"u{d}", 0.0, unit="N", description=f"control force, {what}")
        for d, what in (("1", "direction 1 (normal)"), ("2", "direction 2 (parallel)")):
            self.input(f"fe{d}", 0.0, unit="N", description=f"environment contact force, {what}")
        for k, var, unit, what in STATE:
            self.output(
                var,
                unit=unit,
                initial=(f"x_start[{k}]",),
                description=f"end-effector {what}, direction {var[1]}",
            )
        for d in ("1", "2"):
            self.output(
                f"a{d}",
                unit="m/s2",
                initial=(*forces, *params, *starts),
                description=f"end-effector acceleration, direction {d} (left limit at the "
                "communication point, with the force held on the last step)",
            )

    def _matrix(self, symbol):
        return [[self[n] for n in row] for row in matrix_names(symbol)]

    def build(self):
        x0 = [self[f"x_start[{k}]"] for k, *_ in STATE]
        self.model = ImpedancePlant(self._matrix("M_d"), self._matrix("K_D"), self._matrix("K_P"), x0)

    def _publish_state(self):
        v = self.values  # tolist(): Python floats in one call (same values as float() of each)
        v["x1"], v["v1"], v["x2"], v["v2"] = self.model.state.tolist()

    def _publish_acceleration(self, force=None):
        self.values["a1"], self.values["a2"] = self.model.acceleration(force).tolist()

    def evaluate(self):
        v = self.values
        self._publish_state()
        self._publish_acceleration([v["u1"] - v["fe1"], v["u2"] - v["fe2"]])

    def advance(self, t, h):
        v = self.values
        forces = (v["u1"], v["u2"], v["fe1"], v["fe2"])
        if not all(map(math.isfinite, forces)):  # an infinite force has no meaning: refuse the step
            bad = ", ".join(
                f"{n} = {f!r}" for n, f in zip(("u1", "u2", "fe1", "fe2"), forces) if not math.isfinite(f)
            )
            self.log(f"doStep at t = {t:.9g} s refused: force {bad} is not finite", Fmi2Status.error)
            return False
        self.model.step((v["u1"], v["u2"]), (v["fe1"], v["fe2"]), h)
        self._publish_state()
        # ẍ(t_{k+1}⁻) depends only on the state and the held force: computed when first read
        # (about 40 % of this doStep; the engraving loop never reads a1, a2).
        self.defer(self._publish_acceleration, ("a1", "a2"))

    def model_state(self):
        return {"state": self.model.state.tolist(), "force": np.asarray(self.model.force, float).tolist()}

    def restore_model_state(self, state):
        self.model.state = np.array(state["state"], float)
        self.model.force = np.array(state["force"], float)
