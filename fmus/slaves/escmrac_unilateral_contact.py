"""UnilateralContactEnvironment FMU: a stiffer, nonlinear plasticine with unilateral contact (not in
the paper).

Wraps `escmrac.fmus.models.environment.UnilateralContact`: in contact only while x1 > 0 (below
the surface), f_e1 = k_e x1 (1 + x1/depth_scale) + d_e ẋ1 and f_e2 = k_e x2 + d_e ẋ2; no force
out of contact. Same ports as ContactEnvironment (x1, v1, x2, v2 in; fe1, fe2 out), so it
replaces it by editing the SSD's component ``source`` only (``ssp/engraving_unilateral.ssd``).

No state; sampled like ContactEnvironment: doStep(t_k, h) computes f_e(x_k, ẋ_k) from the inputs
set before it and holds it over the step. Direct feedthrough: fe1 on x1, v1; fe2 on x1 (contact),
x2, v2.
"""

from __future__ import annotations

from escmrac.controllers import presets
from escmrac.fmus.models.environment import UnilateralContact
from escmrac.fmus.slaves.base import EscmracSlave

_DEFAULTS = UnilateralContact()
_FE1_DEPS = ("x1", "v1")
_FE2_DEPS = ("x1", "x2", "v2")
_PARAMS = ("k_e", "d_e", "depth_scale")


class UnilateralContactEnvironment(EscmracSlave):
    model_identifier = "UnilateralContactEnvironment"
    description = (
        "Unilateral nonlinear contact: f_e1 = k_e x1 (1 + x1/depth_scale) + d_e x1' for x1 > 0, else 0"
    )

    def declare(self):
        self.parameter("k_e", _DEFAULTS.k_e, unit="N/m", description="stiffness at the surface k_e")
        self.parameter("d_e", float(presets.D_E), unit="N.s/m", description="damping d_e")
        self.parameter(
            "depth_scale",
            _DEFAULTS.depth_scale,
            unit="m",
            description="depth at which the normal stiffness has doubled (compaction)",
        )
        for d, what in (
            ("1", "direction 1 (normal, > 0 below the surface)"),
            ("2", "direction 2 (parallel)"),
        ):
            self.input(f"x{d}", 0.0, unit="m", description=f"end-effector position, {what}")
            self.input(f"v{d}", 0.0, unit="m/s", description=f"end-effector velocity, {what}")
        self.output(
            "fe1",
            unit="N",
            feedthrough=_FE1_DEPS,
            initial=(*_FE1_DEPS, *_PARAMS),
            description="contact force on the end effector, direction 1 (normal)",
        )
        self.output(
            "fe2",
            unit="N",
            feedthrough=_FE2_DEPS,
            initial=(*_FE2_DEPS, *_PARAMS),
            description="contact force on the end effector, direction 2 (parallel; 0 out of contact)",
        )

    def build(self):
        self.model = UnilateralContact(self["k_e"], self["d_e"], self["depth_scale"])

    def evaluate(self):
        v = self.values
        self.set_outputs(("fe1", "fe2"), self.model.force((v["x1"], v["x2"]), (v["v1"], v["v2"])))

    def advance(self, t, h):
        self.evaluate()
