"""The engraving system with every component native (the controller too) against the Python FMUs:
`escmrac swap` of all five FMI 2.0 twins into engraving.ssp, 20 s at 1 ms, Gauss-Seidel
(issue 9's figure: max |Δx| <= 1e-12 m goal, > 1e-10 m fails)."""

from __future__ import annotations

import numpy as np
import pytest

from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.structure.swap import swap

ALL = ("ReferenceSignal", "ReferenceModel", "EscMracController", "Plant", "ContactEnvironment")


@pytest.mark.slow
@pytest.mark.parametrize("parameter_set", ["paper-simulation", "siso"])
def test_all_native_engraving_equals_python(parameter_set, built_ssp, native_fmus, tmp_path):
    version = 2  # swap keeps the system's FMI version (the FMI 3.0 archive is built by escmrac build)
    archive = built_ssp
    for i, name in enumerate(ALL):
        out = tmp_path / f"step{i}.ssp"
        swap(archive, name, native_fmus[(name, version)], out)
        archive = out
    python = run_ssp(built_ssp, parameter_set, stop_time=20.0)
    native = run_ssp(archive, parameter_set, stop_time=20.0)
    assert python.complete and native.complete and np.array_equal(python.time, native.time)
    dx = max(float(np.max(np.abs(native[k] - python[k]))) for k in ("Plant.x1", "Plant.x2"))
    du = max(
        float(np.max(np.abs(native[k] - python[k]))) for k in ("EscMracController.u1", "EscMracController.u2")
    )
    print(f"{parameter_set}, FMI {version}: max |dx| = {dx:.3g} m, max |du| = {du:.3g} N")
    assert np.max(np.abs(python["Plant.x1"])) > 1e-4  # the tool moved into the material
    assert dx <= 1e-12, f"max |dx| = {dx:.3g} m"  # the goal (the issue fails above 1e-10 m)
    assert np.array_equal(native["EscMracController.alarm"], python["EscMracController.alarm"])
