"""ContactEnvironment FMU: the paper's plasticine, f_e = K_e x + D_e ẋ, K_e = k_e I, D_e = d_e I.

Wraps `escmrac.fmus.models.environment.LinearContact`. No state; sampled: doStep(t_k, h)
computes f_e(x_k, ẋ_k) from the inputs set before it and holds it over the step, so fe1, fe2
have direct feedthrough (fe_i on x_i, v_i). In Initialization Mode they follow the inputs.
"""

from __future__ import annotations

from escmrac.controllers import presets
from escmrac.fmus.models.environment import LinearContact
from escmrac.fmus.slaves.base import EscmracSlave


class ContactEnvironment(EscmracSlave):
    model_identifier = "ContactEnvironment"
    description = "Isotropic linear contact environment f_e = k_e x + d_e x' (Sec. II-A)"

    def declare(self):
        self.parameter("k_e", float(presets.K_E), unit="N/m", description="environment stiffness k_e")
        self.parameter("d_e", float(presets.D_E), unit="N.s/m", description="environment damping d_e")
        for d, what in (("1", "direction 1 (normal)"), ("2", "direction 2 (parallel)")):
            self.input(f"x{d}", 0.0, unit="m", description=f"end-effector position, {what}")
            self.input(f"v{d}", 0.0, unit="m/s", description=f"end-effector velocity, {what}")
        for d, what in (("1", "direction 1 (normal)"), ("2", "direction 2 (parallel)")):
            self.output(
                f"fe{d}",
                unit="N",
                feedthrough=(f"x{d}", f"v{d}"),
                initial=(f"x{d}", f"v{d}", "k_e", "d_e"),
                description=f"contact force on the end effector, {what}",
            )

    def build(self):
        self.model = LinearContact(self["k_e"], self["d_e"])

    def evaluate(self):
        v = self.values
        self.set_outputs(("fe1", "fe2"), self.model.force((v["x1"], v["x2"]), (v["v1"], v["v2"])))

    def advance(self, t, h):
        self.evaluate()
