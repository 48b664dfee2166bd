"""ReferenceSignal FMU: the desired path r(t) = [r1, r2] of the engraving task [m].

Wraps `escmrac.fmus.models.reference.EngravingDemonstration` (built in) or `CsvDemonstration`
(parameter ``csv_file``: a CSV of time [s], r1 [m], r2 [m], linearly interpolated). No inputs.
Step semantics: in Initialization Mode r(t_start); after doStep(t_k, h) r(t_{k+1}), with
t_{k+1} = (k + 1) h (integer ticks, as the monolithic loop samples r(k h)).
"""

from __future__ import annotations

from escmrac.fmus.models.reference import CsvDemonstration, EngravingDemonstration
from escmrac.fmus.slaves.base import EscmracSlave, tick_time

OUTPUTS = ("r1", "r2")


class ReferenceSignal(EscmracSlave):
    model_identifier = "ReferenceSignal"
    description = (
        "Desired path r(t) of the engraving task: built-in demonstration (depth 0-2-3-1 mm, "
        "5 cm sweep, 20 s) or a CSV demonstration"
    )

    def declare(self):
        self.parameter(
            "csv_file",
            "",
            description="CSV demonstration (time [s], r1 [m], r2 [m]); "
            "empty: built-in EngravingDemonstration",
        )
        self.output(
            "r1", unit="m", description="desired position, direction 1 (normal, depth)", initial=("csv_file",)
        )
        self.output(
            "r2",
            unit="m",
            description="desired position, direction 2 (along the surface)",
            initial=("csv_file",),
        )

    def build(self):
        path = self["csv_file"]
        self.signal = CsvDemonstration(path) if path else EngravingDemonstration()

    def evaluate(self):
        self.set_outputs(OUTPUTS, self.signal(self.time))

    def advance(self, t, h):
        self.set_outputs(OUTPUTS, self.signal(tick_time(t, h)))
