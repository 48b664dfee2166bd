"""The native FMUs in two independent FMI engines (libcosim, ecos): a Plant + ContactEnvironment
loop gives the Python FMUs' results in the same engine (FMI 2.0; ecos also FMI 3.0)."""

from __future__ import annotations

import numpy as np
import pytest
from fmi_engines import run_ecos, run_libcosim

INSTANCES = ("Plant", "ContactEnvironment")
CONNECTIONS = [
    *((f"Plant::{n}", f"ContactEnvironment::{n}") for n in ("x1", "v1", "x2", "v2")),
    *((f"ContactEnvironment::{n}", f"Plant::{n}") for n in ("fe1", "fe2")),
]
INITIAL = {"Plant::u1": 1.0, "Plant::u2": -0.5, "ContactEnvironment::k_e": 3.0}
READ = [f"Plant::{n}" for n in ("x1", "v1", "x2", "v2")] + [
    "ContactEnvironment::fe1",
    "ContactEnvironment::fe2",
]


@pytest.mark.slow
@pytest.mark.parametrize("engine,version", [("libcosim", 2), ("ecos", 2), ("ecos", 3)])
def test_native_loop_equals_python_loop_in_the_engine(engine, version, built_fmus, native_fmus):
    run = {"libcosim": run_libcosim, "ecos": run_ecos}[engine]
    python = run(built_fmus, INSTANCES, CONNECTIONS, INITIAL, 2.0, READ)
    native = run(
        {n: native_fmus[(n, version)] for n in INSTANCES}, INSTANCES, CONNECTIONS, INITIAL, 2.0, READ
    )
    assert abs(python["Plant::x1"]) > 1e-3  # the loop moved
    diff = max(abs(native[k] - python[k]) for k in READ)
    assert diff <= 1e-12, (diff, native, python)
    assert np.isfinite(list(native.values())).all()
