"""The FMUs in two independent FMI engines: libcosim (libcosimpy) and ecos (ecospy).

Each FMU alone, with constant inputs set as initial values, must reproduce its model; the
five connected must reproduce a Jacobi-stepped loop of the model classes (both engines step
Jacobi: every component reads the others' outputs of the previous communication point).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmi_engines import ENGINES, H, LOOP, TOL, jacobi_reference, steps

from escmrac.controllers.escmrac import EscMracController, EscMracSettings
from escmrac.fmus.models.environment import LinearContact
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.models.reference import EngravingDemonstration, ReferenceModel


@pytest.fixture(scope="module")
def fmus(built_fmus):
    """The session's build (read only here; was a second build of the same five FMUs)."""
    return built_fmus


def expected_single(name, stop):
    """{"inst::var": value} after stepping the wrapped model with the inputs held constant."""
    n = steps(stop)
    if name == "ReferenceSignal":
        r = EngravingDemonstration()(n * H)
        return {}, {"ReferenceSignal::r1": r[0], "ReferenceSignal::r2": r[1]}
    if name == "ReferenceModel":
        r = np.array([2e-3, -1e-3])
        m = ReferenceModel()
        for _ in range(n):
            m.step(r, H)
        dx = m.derivative()
        return (
            {"ReferenceModel::r1": r[0], "ReferenceModel::r2": r[1]},
            {
                "ReferenceModel::x1_ref": m.state[0],
                "ReferenceModel::v2_ref": m.state[3],
                "ReferenceModel::a1_ref": dx[1],
            },
        )
    if name == "Plant":
        u, fe = np.array([0.01, -0.005]), np.array([0.002, 0.0])
        p = ImpedancePlant()
        for _ in range(n):
            p.step(u, fe, H)
        return (
            {"Plant::u1": u[0], "Plant::u2": u[1], "Plant::fe1": fe[0]},
            {"Plant::x1": p.state[0], "Plant::v2": p.state[3], "Plant::a1": p.acceleration()[0]},
        )
    if name == "ContactEnvironment":
        x = np.array([1e-3, 2e-3, -1e-3, 0.5e-3])
        f = LinearContact().force(x[[0, 2]], x[[1, 3]])
        names = ("x1", "v1", "x2", "v2")
        return (
            {f"ContactEnvironment::{k}": v for k, v in zip(names, x)},
            {"ContactEnvironment::fe1": f[0], "ContactEnvironment::fe2": f[1]},
        )
    # EscMracController with constant measurements: u at the last tick, after n − 1 updates
    state, ref, acc = [1e-3, 0.0, -5e-4, 0.0], [1.2e-3, 0.0, 0.0, 1e-4], [0.01, 0.0]
    c = EscMracController(EscMracSettings(h=H))
    for _ in range(n):
        out = c.step(state, ref, acc)
    inputs = dict(zip(("x1", "v1", "x2", "v2"), state)) | dict(
        zip(("x1_ref", "v1_ref", "x2_ref", "v2_ref"), ref)
    )
    inputs |= {"a1_ref": acc[0], "a2_ref": acc[1]}
    return (
        {f"EscMracController::{k}": v for k, v in inputs.items()},
        {
            "EscMracController::u1": out.u[0],
            "EscMracController::u2": out.u[1],
            "EscMracController::J": out.cost,
            "EscMracController::a_hat[2]": out.a_hat[2],
        },
    )


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    "name", ["ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment", "EscMracController"]
)
def test_each_fmu_steps_in_engine(fmus, engine, name):
    stop = 2.5 if name == "ReferenceSignal" else 0.3
    initial, expect = expected_single(name, stop)
    got = ENGINES[engine](fmus, [name], [], initial, stop, list(expect))
    for key, value in expect.items():
        assert abs(got[key] - value) <= TOL * max(1.0, abs(value)), (key, got[key], value)


@pytest.mark.slow
@pytest.mark.parametrize("engine", ENGINES)
def test_closed_loop_in_engine_matches_jacobi_reference(fmus, engine):
    stop = 3.0  # through the first depth change and into the sweep
    expect = jacobi_reference(stop)
    assert abs(expect["Plant::x1"]) > 1e-3
    names = ["ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment", "EscMracController"]
    got = ENGINES[engine](fmus, names, LOOP, {}, stop, list(expect))
    for key, value in expect.items():
        assert abs(got[key] - value) <= TOL * max(1.0, abs(value)), (key, got[key], value)
