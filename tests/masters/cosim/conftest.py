"""Fixtures of the master's tests: two small real FMUs built with the project's pythonfmu base."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest


CLOCK = '''
"""Test FMU: integrates u (end-of-step output), counts steps, reports doStep's arguments; can fail."""
from escmrac.fmus.slaves.base import EscmracSlave, Fmi2Status


class ToyClock(EscmracSlave):
    model_identifier = "ToyClock"
    description = "test clock/integrator"

    def declare(self):
        self.parameter("y_start", 0.0, description="initial y")
        self.parameter("fail_at", -1.0, unit="s", description="refuse doStep(t) for t >= fail_at (if >= 0)")
        self.parameter("n_start", 0, description="initial step count")
        self.input("u", 0.0, description="rate")
        self.output("y", description="integral of u, end of step", initial=("y_start",))
        self.output("t_last", unit="s", description="current time of the last doStep")
        self.output("h_last", unit="s", description="step size of the last doStep")
        self.output("n", type="Integer", description="doStep calls", initial=("n_start",))

    def evaluate(self):
        self.values["y"] = float(self["y_start"])
        self.values["t_last"] = -1.0
        self.values["h_last"] = 0.0
        self.values["n"] = int(self["n_start"])

    def advance(self, t, h):
        if self["fail_at"] >= 0 and t >= self["fail_at"] - 1e-12:
            self.log(f"refusing the step at t = {t:.6g} s (fail_at)", Fmi2Status.error)
            return False
        v = self.values
        v["y"] = v["y"] + h * v["u"]
        v["t_last"], v["h_last"], v["n"] = float(t), float(h), v["n"] + 1
'''


GAIN = '''
"""Test FMU: sampled gain y = k u + b (direct feedthrough), integer doubling i_out = 2 i_in."""
from escmrac.fmus.slaves.base import EscmracSlave


class ToyGain(EscmracSlave):
    model_identifier = "ToyGain"
    description = "test gain"

    def declare(self):
        self.parameter("k", 1.0, description="gain")
        self.parameter("b", 0.0, description="bias")
        self.input("u", 0.0, description="input")
        self.input("i_in", 0, description="integer input")
        self.output("y", description="k u + b", feedthrough=("u",), initial=("u", "k", "b"))
        self.output("i_out", type="Integer", description="2 i_in", feedthrough=("i_in",), initial=("i_in",))

    def evaluate(self):
        v = self.values
        v["y"] = v["k"] * v["u"] + v["b"]
        v["i_out"] = 2 * int(v["i_in"])

    def advance(self, t, h):
        self.evaluate()
'''


@pytest.fixture(scope="session")
def toy_fmus(tmp_path_factory) -> dict[str, Path]:
    from escmrac.fmus.toolchain.build import build_fmu

    src = tmp_path_factory.mktemp("toy_src")
    for name, text in (("escmrac_toy_clock", CLOCK), ("escmrac_toy_gain", GAIN)):
        (src / f"{name}.py").write_text(textwrap.dedent(text))
    sys.path.insert(0, str(src))
    out = tmp_path_factory.mktemp("toy_fmus")
    return {"ToyClock": build_fmu("escmrac_toy_clock", out), "ToyGain": build_fmu("escmrac_toy_gain", out)}
