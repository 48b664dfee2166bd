"""`escmrac swap` puts the native FMI 2.0 twins into engraving.ssp unchanged (same port contract),
and the master's engraving run with them equals the run with the Python FMUs."""

from __future__ import annotations

import numpy as np
import pytest

from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.structure.swap import swap

NATIVE_COMPONENTS = ("ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment")


@pytest.mark.slow
@pytest.mark.parametrize("parameter_set", ["paper-simulation", "siso"])
def test_engraving_with_native_components_equals_python(parameter_set, built_ssp, native_fmus, tmp_path):
    archive = built_ssp
    for i, name in enumerate(NATIVE_COMPONENTS):
        out = tmp_path / f"step{i}.ssp"
        swap(archive, name, native_fmus[(name, 2)], out)
        archive = out
    python = run_ssp(built_ssp, parameter_set, stop_time=5.0)
    native = run_ssp(archive, parameter_set, stop_time=5.0)
    assert python.complete and native.complete
    assert np.array_equal(python.time, native.time)
    dx = max(float(np.max(np.abs(native[k] - python[k]))) for k in ("Plant.x1", "Plant.x2"))
    assert np.max(np.abs(python["Plant.x1"])) > 1e-4  # the tool moved into the material
    assert dx <= 1e-12, f"max |dx| = {dx:.3g} m"
    for key in python.values:
        assert np.allclose(native[key], python[key], rtol=1e-9, atol=1e-12), key
