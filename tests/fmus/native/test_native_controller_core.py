"""The C core of the native EscMracController (fmus/native/src/escmrac_core.c) against the Python
controller (controllers/escmrac.py): same inputs at every tick of a 20 s closed loop with the
Python Plant and ContactEnvironment models -> the same u, J, a_hat, alarm to <= 1e-12."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from escmrac.controllers import presets
from escmrac.controllers.design import demodulation_phases
from escmrac.controllers.escmrac import EscMracController, EscMracSettings
from escmrac.fmus.models.environment import LinearContact
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.models.reference import EngravingDemonstration, ReferenceModel

from native_core_harness import Core, c_compiler, load, parameter_set, settings_from_parameters

pytestmark = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (cc) and no ziglang package")

TOL = 1e-12


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return load(tmp_path_factory.mktemp("core"))


def lockstep(lib, settings: EscMracSettings, stop=20.0, corrupt=None):
    """Closed loop driven by the C core's u; the Python controller gets the same inputs.

    Returns the largest |C - Python| of u (relative above 1 N), J (relative), a_hat and the alarm
    sequences.
    corrupt(k, state) may return a modified measurement (NaN, inf) fed to both.
    """
    h = settings.h
    py = EscMracController(settings)
    core = Core(lib, settings)
    plant, env = ImpedancePlant(), LinearContact()
    ref, signal = ReferenceModel(presets.A_STAR_PAPER, presets.B_STAR_PAPER, True), EngravingDemonstration()
    ref.r = np.asarray(signal(0.0), float)
    worst = {"u": 0.0, "J": 0.0, "a_hat": 0.0}
    alarms_py, alarms_c = [], []
    # Initialization Mode: output() without advancing
    x0 = (plant.state, ref.state, ref.acceleration())
    o_py, o_c = py.output(*x0), core.output(*x0)
    assert np.max(np.abs(o_py.u - o_c[0])) <= TOL and o_py.alarm == o_c[3]
    for k in range(int(round(stop / h)) + 1):
        r_k = np.asarray(signal(k * h), float)
        x = plant.state.copy()
        f_e = env.force(x[0::2], x[1::2])
        acc = ref.acceleration()
        meas = corrupt(k, x.copy()) if corrupt else x
        a = py.step(meas, ref.state, acc)
        u, cost, a_hat, alarm, _ = core.step(meas, ref.state, acc)
        worst["u"] = max(worst["u"], float(np.max(np.abs(u - a.u) / np.maximum(1.0, np.abs(a.u)))))
        worst["J"] = max(worst["J"], abs(cost - a.cost) / max(abs(a.cost), 1e-300))
        worst["a_hat"] = max(worst["a_hat"], float(np.max(np.abs(a_hat - a.a_hat))))
        alarms_py.append(a.alarm)
        alarms_c.append(alarm)
        assert np.all(np.isfinite(u))
        plant.step(u, f_e, h)
        ref.step(r_k, h)
    return worst, alarms_py, alarms_c, plant.state


def assert_equal_runs(lib, settings, **kw):
    worst, alarms_py, alarms_c, final = lockstep(lib, settings, **kw)
    assert worst["u"] <= TOL and worst["a_hat"] <= TOL * 1e3 and worst["J"] <= 1e-9, worst
    assert alarms_py == alarms_c
    return worst, alarms_c, final


def test_designed_phases_equal_python(lib):
    rng = np.random.default_rng(1)
    for beta, q, omega in [
        (presets.BETA_DEFAULT, presets.Q_DEFAULT, presets.OMEGA_SIMULATION),
        (presets.BETA_DEFAULT, presets.Q_EXPERIMENT, presets.OMEGA_EXPERIMENT),
        (
            np.array([25.0, 10.0, 3.0, 1.0, 16.0, 8.0, 2.0, 0.5]),
            presets.Q_DEFAULT,
            rng.uniform(1.0, 300.0, 10),
        ),
    ]:
        phi = (ctypes.c_double * 10)()
        assert (
            lib.esc_demodulation_phases(
                (ctypes.c_double * 8)(*beta), (ctypes.c_double * 4)(*q), (ctypes.c_double * 10)(*omega), phi
            )
            == 0
        )
        assert np.max(np.abs(np.array(phi[:]) - demodulation_phases(beta, q, omega))) <= 1e-13


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        "paper-simulation",
        "siso",
        "hil",
        "paper-fig3",
        "device-paper-experiment",
        "device-paper-experiment-siso",
    ],
)
def test_parameter_sets_closed_loop_equal(lib, name):
    settings = settings_from_parameters(parameter_set(name))
    _, _, final = assert_equal_runs(lib, settings)
    assert np.all(np.isfinite(final))


@pytest.mark.slow
def test_mimo_and_siso_differ(lib):
    """The MIMO/SISO switch reaches the C law: the two runs are not the same loop."""
    a = lockstep(lib, settings_from_parameters(parameter_set("paper-simulation")), stop=5.0)[3]
    b = lockstep(lib, settings_from_parameters(parameter_set("siso")), stop=5.0)[3]
    assert np.max(np.abs(a - b)) > 1e-6


@pytest.mark.slow
def test_fixed_law_pd_saturation_and_compensator_zero(lib):
    s = EscMracSettings(adapt=False, pd_kp=(30.0, 20.0), pd_kd=(2.0, 1.0), u_max=0.008)
    _, alarms, _ = assert_equal_runs(lib, s, stop=5.0)
    assert any(a & 8 for a in alarms)  # saturation seen
    s = EscMracSettings(
        d=np.full(10, 0.05),
        a_hat_max=2.0,
        j_max=1e-8,
        phi=demodulation_phases(presets.BETA_DEFAULT, presets.Q_DEFAULT, presets.OMEGA_SIMULATION) + 0.3,
    )
    _, alarms, _ = assert_equal_runs(lib, s, stop=5.0)
    assert any(a & 2 for a in alarms) and any(a & 1 for a in alarms)


@pytest.mark.slow
@pytest.mark.parametrize("mimo", [True, False])
def test_distinct_loops_and_designed_phases_with_the_pd(lib, mimo):
    """Quadrature dithers for the loops sharing ω (8 and 14 rad/s), and φ designed for β with the
    PD's share (escmrac.design_beta): the same numbers as the Python controller, and not those of
    the plain loops (the options reach the C code)."""
    s = EscMracSettings(mimo=mimo, distinct_loops=True, pd_kp=(4.0, 2.0), pd_kd=(0.5, 0.2))
    _, _, final = assert_equal_runs(lib, s, stop=5.0)
    plain = lockstep(lib, EscMracSettings(mimo=mimo, pd_kp=(4.0, 2.0), pd_kd=(0.5, 0.2)), stop=5.0)[3]
    assert np.max(np.abs(final - plain)) > 1e-9
    shared = presets.OMEGA_SIMULATION.copy()
    shared[3] = 8.0  # a third loop at 8 rad/s
    with pytest.raises(ValueError, match="distinct loops: omega = 8 rad/s is shared by more than two loops"):
        EscMracController(EscMracSettings(omega=shared, distinct_loops=True))
    with pytest.raises(ValueError, match="distinct loops: omega = 8 rad/s is shared by more than two loops"):
        Core(lib, EscMracSettings(omega=shared, distinct_loops=True))


@pytest.mark.parametrize("mimo", [True, False])
def test_bad_measurements_hold_last_u(lib, mimo):
    bad = {500: math.nan, 501: math.inf, 1500: -math.inf, 3000: 1e308}

    def corrupt(k, x):
        if k in bad:
            x[0] = bad[k]
            if k == 3000:
                x[2] = 1e308  # finite, but their sum overflows: treated as non-finite
        if 2000 <= k < 2010:
            x[1] = 1e200  # finite measurement whose cost J overflows: adaptation frozen
        return x

    _, alarms, _ = assert_equal_runs(lib, EscMracSettings(mimo=mimo, u_max=0.05), stop=4.0, corrupt=corrupt)
    assert all(alarms[k] & 4 for k in bad)


def test_init_refuses_non_finite_parameters(lib):
    with pytest.raises(ValueError, match="omega"):
        Core(lib, EscMracSettings(omega=np.full(10, math.nan)))
    with pytest.raises(ValueError, match="phi"):
        Core(lib, EscMracSettings(phi=np.full(10, math.inf)))
    c = presets.C_SIMULATION.copy()
    c[[3, 4, 8, 9]] = math.nan  # SISO ignores the coupling loops' c_j, as the Python controller does
    EscMracController(EscMracSettings(mimo=False, c=c))
    Core(lib, EscMracSettings(mimo=False, c=c))
    with pytest.raises(ValueError, match="c must"):
        Core(lib, EscMracSettings(mimo=True, c=c))
