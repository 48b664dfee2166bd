"""The closed loop with every component native (the controller included) in two independent FMI
engines, libcosim (integer-nanosecond clock) and ecos (FMI 2.0 and 3.0), against the Jacobi-stepped
Python models (the reference of tests/fmus/test_fmus_engines.py)."""

from __future__ import annotations

import pytest
from fmi_engines import ENGINES, LOOP, TOL, jacobi_reference

NAMES = ["ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment", "EscMracController"]


@pytest.mark.parametrize("engine,version", [("libcosim", 2), ("ecos", 2), ("ecos", 3)])
def test_native_closed_loop_in_engine_matches_jacobi_reference(engine, version, native_fmus):
    stop = 3.0
    expect = jacobi_reference(stop)
    got = ENGINES[engine]({n: native_fmus[(n, version)] for n in NAMES}, NAMES, LOOP, {}, stop, list(expect))
    for key, value in expect.items():
        assert abs(got[key] - value) <= TOL * max(1.0, abs(value)), (key, got[key], value)
