"""The paper's tuning check (Sec. III-B-3, `escmrac.controllers.tuning`) for the parameter sets of an SSP system.

For each set the EscMracController's parameters are mapped to controller settings by the
controller FMU's own code, the controller is built (so φ_j are the phases it really uses: designed
with the PD when ``auto_phi``, quadrature offsets when ``distinct_loops``), and steps (i), (ii) and
(28) are evaluated with w2 = 1_10, P2 = I and B_e from the inertias â2(0), â7(0) (1 where ≤ 0).
`escmrac design SSP [-p SET]` prints the report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...controllers.escmrac import EscMracController
from ...controllers.tuning import Condition28, condition_28

CONTROLLER = "EscMracController"


@dataclass
class SetReport:
    parameter_set: str
    mimo: bool
    check: Condition28
    inertias: tuple[float, float]

    def lines(self) -> list[str]:
        head = (
            f"parameter set {self.parameter_set!r} ({'MIMO' if self.mimo else 'SISO'}; B_e with a2 = "
            f"{self.inertias[0]:g}, a7 = {self.inertias[1]:g}; w2 = 1, P2 = I):"
        )
        return [head, *("  " + line for line in self.check.lines())]


def controller_settings(parameters: dict):
    """EscMracSettings from the controller FMU's parameter values (its own mapping)."""
    from ...fmus.slaves.escmrac_controller import EscMracController as ControllerSlave

    slave = ControllerSlave(instance_name="design", resources=None)
    for name, value in parameters.items():
        if name not in slave.values:
            raise ValueError(f"{CONTROLLER}: unknown parameter {name!r}")
        slave.values[name] = value
    slave.build()
    return slave.model.settings


def set_report(parameter_set: str, parameters: dict) -> SetReport:
    settings = controller_settings(parameters)
    ctrl = EscMracController(settings)
    esc = ctrl.esc
    a0 = np.asarray(settings.a_hat_start, float)
    inertias = tuple(float(a0[j]) if a0[j] > 0 else 1.0 for j in (2, 7))
    check = condition_28(
        ctrl.beta, ctrl.q, esc.omega, esc.c, esc.g, esc.d, esc.phi, *inertias, theta=esc.theta
    )
    return SetReport(parameter_set, ctrl.mimo, check, inertias)


def design_reports(path, parameter_set: str | None = None) -> list[SetReport]:
    """One report per parameter set of the system at ``path`` (or only ``parameter_set``)."""
    from ..structure.reader import open_system

    with open_system(path) as system:
        names = [parameter_set] if parameter_set else list(system.parameter_sets)
    reports = []
    for name in names:
        with open_system(path, name) as system:
            if CONTROLLER not in system.components:
                raise ValueError(f"{path}: no component {CONTROLLER!r} to check")
            reports.append(set_report(name, dict(system.components[CONTROLLER].parameters)))
    return reports


def summary_line(reports: list[SetReport]) -> str:
    ok = [r.parameter_set for r in reports if r.check.satisfied()]
    line = f"condition (28) satisfied by: {', '.join(ok) if ok else 'none'} (of {len(reports)} set(s))"
    if len(ok) < len(reports):  # what a reader of the check needs next
        line += (
            "\n(28) is a condition of the paper's analysis (Sec. III-B-3), checked here as the set gives it; "
            "whether a set tracks is what `escmrac run` measures (the README's results are of sets that "
            "do not meet it: their d_j = 0 makes its right side zero, docs/choices.md)"
        )
    return line
