"""ReferenceModel FMU: the reference model (5), ẋ* = A* x* + B* M r, integrated exactly.

Wraps `escmrac.fmus.models.reference.ReferenceModel` (prefilter M = (−C A*⁻¹ B*)⁻¹ by default,
since the paper's A* has static gain ≠ I). Step semantics: the input r is held over the step;
after doStep(t_k, h) the outputs are x*_{k+1}, ẋ*_{k+1} and the left limit
ẍ*(t_{k+1}⁻) = rows 2, 4 of A* x*_{k+1} + B* M r_held — end-of-step values, so no output has
direct feedthrough (Outputs dependencies ""). In Initialization Mode ẍ* responds to r.
"""

from __future__ import annotations

import numpy as np

from escmrac.controllers import presets
from escmrac.fmus.models.reference import ReferenceModel as ReferenceModelEq5
from escmrac.fmus.slaves.base import EscmracSlave

INPUTS = ("r1", "r2")
OUTPUTS = ("x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref")
# Units of A*[i,j] (state x* = [x1, ẋ1, x2, ẋ2]) and B*[i,j] (input r in m), from (5).
_A_UNITS = {True: {True: "1/s", False: "1"}, False: {True: "1/s2", False: "1/s"}}


def _matrix_names(symbol, rows, cols):
    return [[f"{symbol}[{i + 1},{j + 1}]" for j in range(cols)] for i in range(rows)]


A_NAMES = _matrix_names("A_star", 4, 4)
B_NAMES = _matrix_names("B_star", 4, 2)


class ReferenceModel(EscmracSlave):
    model_identifier = "ReferenceModel"
    description = "Reference model (5) x*' = A* x* + B* M r with prefilter M (exact zero-order hold)"

    def declare(self):
        for i in range(4):
            position_row = i % 2 == 0  # rows 1, 3: d/dt of a position
            for j in range(4):
                self.parameter(
                    A_NAMES[i][j],
                    float(presets.A_STAR_PAPER[i, j]),
                    unit=_A_UNITS[position_row][j % 2 == 0],
                    description=f"A* of eq. (5), row {i + 1}, column {j + 1} (Sec. IV-A)",
                )
        for i in range(4):
            for j in range(2):
                self.parameter(
                    B_NAMES[i][j],
                    float(presets.B_STAR_PAPER[i, j]),
                    unit="1/s" if i % 2 == 0 else "1/s2",
                    description=f"B* of eq. (5), row {i + 1}, column {j + 1} (Sec. IV-A: B* = B)",
                )
        self.parameter(
            "prefilter",
            True,
            description="apply r := M r with M = (-C A*^-1 B*)^-1 so x* "
            "settles on r (the paper's A* has static gain != I); false: eq. (5) verbatim",
        )
        self.input("r1", 0.0, unit="m", description="desired position r_d, direction 1 (normal)")
        self.input("r2", 0.0, unit="m", description="desired position r_d, direction 2 (parallel)")
        params = [n for row in A_NAMES + B_NAMES for n in row] + ["prefilter"]
        for d in ("1", "2"):
            self.output(f"x{d}_ref", unit="m", description=f"reference position x*_{d}")
            self.output(f"v{d}_ref", unit="m/s", description=f"reference velocity dx*_{d}/dt")
            self.output(
                f"a{d}_ref",
                unit="m/s2",
                initial=(*INPUTS, *params),
                description=f"reference acceleration d2x*_{d}/dt2 (left limit at the "
                "communication point, with the r held on the last step)",
            )

    def _matrix(self, names):
        return [[self[n] for n in row] for row in names]

    def build(self):
        self.model = ReferenceModelEq5(self._matrix(A_NAMES), self._matrix(B_NAMES), bool(self["prefilter"]))

    def _publish(self, r=None):
        v = self.values  # tolist(): Python floats in one call (same values as float() of each)
        v["x1_ref"], v["v1_ref"], v["x2_ref"], v["v2_ref"] = self.model.state.tolist()
        _, v["a1_ref"], _, v["a2_ref"] = self.model.derivative(r).tolist()

    def evaluate(self):
        # The monolithic loop's initialization: ẍ*_0 uses r_0 (ReferenceModel.r = r).
        self.model.r = np.array([self["r1"], self["r2"]])
        self._publish()

    def advance(self, t, h):
        self.model.step([self["r1"], self["r2"]], h)
        self._publish()

    def model_state(self):
        return {"state": self.model.state.tolist(), "r": [float(v) for v in self.model.r]}

    def restore_model_state(self, state):
        self.model.state = np.array(state["state"], float)
        self.model.r = np.array(state["r"], float)
