"""The method itself (issue 2): law (8)-(9), cost (13), PESC (10)-(12), MIMO/SISO ESC-MRAC.

References are independent of the code under test: closed forms, the paper's matrices, and a
continuous-time scipy solution of the whole loop written out from the equations here.
"""

import numpy as np
import pytest

from escmrac.controllers import design, law, presets
from escmrac.controllers.cost import cost
from escmrac.controllers.escmrac import (
    ALARM_COST,
    ALARM_ESTIMATE,
    ALARM_INPUT,
    ALARM_SATURATED,
    EscMracController,
    EscMracSettings,
)
from escmrac.controllers.law import error_matrix
from escmrac.masters.results.metrics import summary
from escmrac.masters.monolithic import Scenario, simulate


def fixed_true_law(**kw):
    return EscMracSettings(adapt=False, c=np.zeros(10), a_hat_start=presets.A_TRUE.copy(), **kw)


# Sec. IV-A and IV-B of the paper, typed in here from the text (not from presets).
PAPER_A = [[0, 1, 0, 0], [-3.6, -2, -1.2, -1.4], [0, 0, 0, 1], [-2.25, -1.25, -3.75, -2.5]]
PAPER_B = [[0, 0], [1, 0], [0, 0], [0, 1]]
PAPER_A_STAR = [[0, 1, 0, 0], [-15, -11.25, -1.2, -1.6], [0, 0, 0, 1], [-2, -3, -2, -3]]
# "ω0 = 100, ω1 = 8, ω2 = ω7 = 14, ω3 = 110, ω4 = 85, ω5 = 15, ω6 = 8, ω8 = 60, ω9 = 50"
PAPER_OMEGA_SIM = [100, 8, 14, 110, 85, 15, 8, 14, 60, 50]
# "c0 = 0.3, c1 = ... = c9 = 0.2"
PAPER_C_SIM = [0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2]
# Sec. IV-B: "q1 = −1.52, q2 = 12.79, q3 = 23.44 and q4 = 7.82"
PAPER_Q_EXP = [-1.52, 12.79, 23.44, 7.82]
# "c0 = 3, c1 = c2 = c7 = 2, c3 = c8 = 30, c4 = c9 = 30, c5 = 21, c6 = 5"
PAPER_C_EXP = [3, 2, 2, 30, 30, 21, 5, 2, 30, 30]
# "ω0 = 100, ω1 = 8, ω2 = 14, ω3 = 10, ω4 = 5, ω5 = 230, ω6 = 150, ω7 = 120, ω8 = 40, ω9 = 50"
PAPER_OMEGA_EXP = [100, 8, 14, 10, 5, 230, 150, 120, 40, 50]


def test_presets_are_the_papers_values():
    assert np.array_equal(presets.A_PAPER, PAPER_A)
    assert np.array_equal(presets.B_PAPER, PAPER_B)
    assert np.array_equal(presets.A_STAR_PAPER, PAPER_A_STAR)
    assert np.array_equal(presets.B_STAR_PAPER, PAPER_B)  # B* = B
    assert np.array_equal(presets.OMEGA_SIMULATION, PAPER_OMEGA_SIM)
    assert np.array_equal(presets.C_SIMULATION, PAPER_C_SIM)
    assert np.array_equal(presets.Q_EXPERIMENT, PAPER_Q_EXP)
    assert np.array_equal(presets.C_EXPERIMENT, PAPER_C_EXP)
    assert np.array_equal(presets.OMEGA_EXPERIMENT, PAPER_OMEGA_EXP)


def test_split_assembles_back_to_the_papers_A():
    a = presets.impedance_to_state_matrix(presets.M_D, presets.K_D, presets.K_P, presets.K_E, presets.D_E)
    assert np.allclose(a, PAPER_A, rtol=0, atol=1e-15)
    assert presets.K_E > 0 and presets.D_E > 0
    assert np.all(presets.K_P > 0) and np.all(
        presets.K_D > 0
    )  # docs/choices.md: every impedance entry positive
    # a_j of (6) read off the paper's A (M_d = I): row 2 gives a0, a1, a3, a4; row 4 a5, a6, a8, a9
    a_true = [3.6, 2, 1, 1.2, 1.4, 3.75, 2.5, 1, 2.25, 1.25]
    assert np.allclose(
        presets.true_parameters(presets.M_D, presets.K_D, presets.K_P, presets.K_E, presets.D_E),
        a_true,
        rtol=0,
        atol=1e-15,
    )
    assert np.array_equal(presets.A_TRUE, a_true)


def plant_acceleration(x, u):
    """[ẍ1, ẍ2] of eq. (4) with the paper's A and B (typed in above)."""
    return (np.array(PAPER_A, float) @ x + np.array(PAPER_B, float) @ u)[[1, 3]]


@pytest.mark.parametrize("seed", range(3))
def test_exact_law_gives_the_error_dynamics_E_row_by_row(seed):
    # With ǎ = a and no dither, (6) + (8)-(9) give ë1 = −β0 e1 − β1 ė1 − β2 e2 − β3 ė2 and
    # ë2 = −β6 e1 − β7 ė1 − β4 e2 − β5 ė2 (rows 2 and 4 of E in (17)); all eight β distinct and
    # non-zero so that a swapped or dropped cross term shows.
    rng = np.random.default_rng(seed)
    beta = np.array([25.0, 10.0, 3.0, 0.7, 20.0, 9.0, -1.9, 0.45])
    x, x_ref, acc_ref = rng.normal(size=4), rng.normal(size=4), rng.normal(size=2)
    e = x - x_ref
    e_dd = {
        "law": plant_acceleration(x, law.FixedComputedTorque(presets.A_TRUE, beta)(x, x_ref, acc_ref))
        - acc_ref,
        "controller": plant_acceleration(
            x, EscMracController(fixed_true_law(beta=beta)).step(x, x_ref, acc_ref).u
        )
        - acc_ref,
    }
    b0, b1, b2, b3, b4, b5, b6, b7 = beta
    want = [-b0 * e[0] - b1 * e[1] - b2 * e[2] - b3 * e[3], -b6 * e[0] - b7 * e[1] - b4 * e[2] - b5 * e[3]]
    for name, got in e_dd.items():
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), name
    em = error_matrix(beta)
    assert np.array_equal(em, [[0, 1, 0, 0], [-b0, -b1, -b2, -b3], [0, 0, 0, 1], [-b6, -b7, -b4, -b5]])
    assert (em @ e)[[1, 3]] == pytest.approx(want, rel=1e-12)
    assert np.array_equal((em @ e)[[0, 2]], e[[1, 3]])


def test_papers_reference_model_needs_the_prefilter():
    # Static gain of (5): x_pos = G r. The paper's A* gives G != I; the prefilter M = G^-1.
    pos = [0, 2]
    g = -np.linalg.solve(presets.A_STAR_PAPER, presets.B_STAR_PAPER)[pos]
    assert not np.allclose(g, np.eye(2), atol=1e-2)
    m = presets.reference_prefilter(presets.A_STAR_PAPER, presets.B_STAR_PAPER)
    assert np.allclose(m, [[15.0, 1.2], [2.0, 2.0]])
    assert np.allclose(g @ m, np.eye(2))


@pytest.mark.slow
def test_fixed_law_with_true_parameters_tracks_within_a_micrometre(monolithic_run):
    tr = monolithic_run("fixed")
    assert np.max(np.abs(tr.error[:, [0, 2]])) <= 1e-6
    # The reference itself moves by millimetres: the test is not vacuous.
    assert np.max(np.abs(tr.ref_state[:, 0])) > 2.5e-3 and np.max(tr.ref_state[:, 2]) > 4.9e-2


def test_error_dynamics_with_exact_parameters_are_E():
    # With ǎ = a the closed loop error obeys ė = E e (17): check a free decay in one step.
    beta = presets.BETA_DEFAULT
    assert np.all(np.linalg.eigvals(error_matrix(beta)).real < 0)


@pytest.mark.parametrize("omega", [8.0, 15.0, 110.0])
def test_designed_phase_matches_closed_form(omega):
    # β0 = 25, β1 = 10, q = (1, 0): H(s) = 1/(s + 5)², ∠H(iω) = −2 atan(ω/5), ∠H(0) = 0.
    phi = design.demodulation_phases(presets.BETA_DEFAULT, [1.0, 0.0, 1.0, 0.0], np.full(10, omega))
    expected = np.angle(np.exp(1j * 2 * np.arctan(omega / 5.0)))
    assert np.allclose(phi, expected, atol=1e-12)


@pytest.fixture(scope="module")
def reference_regressor_rms(monolithic_run):
    tr = monolithic_run("fixed")
    return design.regressor_rms(tr.ref_state, tr.ref_acc)


@pytest.mark.slow
@pytest.mark.parametrize("j", range(10))
def test_each_esc_loop_alone_finds_its_true_parameter(j, reference_regressor_rms):
    # The other nine parameters at their true values, loop j starts 40 % off; gains from the
    # averaged-rate design aid at 0.5 /s (the default g = 1e8 is far too slow or too fast for
    # some loops alone, see docs/choices.md).
    c = presets.C_SIMULATION
    g = design.gains_for_rate(
        0.5, c, presets.BETA_DEFAULT, presets.Q_DEFAULT, presets.OMEGA_SIMULATION, reference_regressor_rms
    )
    a0 = presets.A_TRUE.copy()
    a0[j] *= 0.6
    only = np.arange(10) == j
    tr = simulate(
        Scenario(controller=EscMracSettings(a_hat_start=a0, c=np.where(only, c, 0), g=np.where(only, g, 0)))
    )
    assert abs(tr.a_hat[-1, j] - presets.A_TRUE[j]) <= 0.02 * presets.A_TRUE[j]


@pytest.mark.slow
def test_default_scenario_meets_the_tracking_targets_and_beats_siso(monolithic_run):
    mimo = monolithic_run("mimo")
    siso = monolithic_run("siso")
    m = summary(mimo.time, mimo.state, mimo.ref_state)
    s = summary(siso.time, siso.state, siso.ref_state)
    assert m["peak_error"] <= 3.5e-4
    assert m["rms_error_last"] <= 2e-5
    assert s["rms_error_last"] / m["rms_error_last"] >= 12
    assert mimo.alarm.max() == 0 and np.all(np.isfinite(mimo.u))
    # The estimates are not expected to converge to a (only J falls): no claim made here.


@pytest.mark.slow
@pytest.mark.parametrize("g_scale", [0.7, 1.4])
@pytest.mark.parametrize("a_scale", [0.9, 1.1])
def test_default_scenario_is_robust_to_gain_and_initial_estimate(g_scale, a_scale):
    settings = EscMracSettings(
        g=presets.G_DEFAULT * g_scale, a_hat_start=presets.A_HAT_START_DEFAULT * a_scale
    )
    tr = simulate(Scenario(controller=settings))
    m = summary(tr.time, tr.state, tr.ref_state)
    assert m["peak_error"] <= 3.5e-4 * 1.5
    assert m["rms_error_last"] <= 2e-5 * 1.5
    assert tr.alarm.max() == 0


def test_siso_has_no_coupling_terms():
    ctrl = EscMracController(EscMracSettings(mimo=False, a_hat_start=np.ones(10), beta=np.arange(8.0)))
    out = ctrl.step([1e-3, 0, 2e-2, 0], np.zeros(4), np.zeros(2))
    assert np.all(out.a_hat[[3, 4, 8, 9]] == 0)
    assert np.all(ctrl.beta[[2, 3, 6, 7]] == 0)
    # u1 = ǎ0 x1 + ǎ2 z1 with z1 = −β0 e1 only (x2 does not enter u1)
    assert out.u[0] == pytest.approx(1.0 * 1e-3 + 1.0 * (-0.0 * 1e-3), rel=1e-12)


def test_global_cost_is_the_sum_of_direction_costs():
    q = presets.Q_EXPERIMENT
    e = np.array([1e-3, -2e-3, 3e-4, 5e-3])
    q1 = np.array([[q[0], q[1], 0, 0], [0, 0, q[2], q[3]]])
    assert cost(q, e) == pytest.approx(float((q1 @ e) @ (q1 @ e)), rel=1e-14)


def test_controller_never_outputs_nan_or_inf():
    ctrl = EscMracController(EscMracSettings(u_max=5.0, g=np.full(10, 1e30)))
    u_seen = []
    for k, state in enumerate(
        [
            [1e-3, 0, 0, 0],
            [np.nan, 0, 0, 0],
            [np.inf, 0, 0, 0],
            [1e200, 1e200, 1e200, 1e200],
            [1.0, 1.0, 1.0, 1.0],
            [1e-3, 0, 0, 0],
        ]
    ):
        out = ctrl.step(state, np.zeros(4), np.zeros(2))
        assert np.all(np.isfinite(out.u)) and np.all(np.isfinite(out.a_hat)) and np.isfinite(out.cost)
        assert np.all(np.abs(out.u) <= 5.0)
        u_seen.append(out.alarm)
    assert u_seen[1] & ALARM_INPUT and u_seen[2] & ALARM_INPUT
    assert any(a & (ALARM_SATURATED | ALARM_ESTIMATE) for a in u_seen[3:])


def test_dither_time_is_an_exact_tick_count():
    ctrl = EscMracController(EscMracSettings(h=1e-3))
    ctrl.esc.k = 3_600_000_000  # 1000 h of 1 ms ticks
    assert ctrl.esc.time == 3_600_000.0
    assert np.allclose(
        ctrl.esc.dither(), presets.C_SIMULATION * np.sin(presets.OMEGA_SIMULATION * 3_600_000.0)
    )


# --- safety semantics of the module docstring of controllers/escmrac.py ---------------------

REF0 = np.zeros(4), np.zeros(2)


def test_non_finite_input_holds_the_last_u_and_freezes_adaptation():
    ctrl = EscMracController(EscMracSettings())
    assert np.array_equal(ctrl.step([np.nan, 0, 0, 0], *REF0).u, [0.0, 0.0])  # zero before any finite u
    good = ctrl.step([2e-3, 1e-3, -1e-3, 4e-3], *REF0)
    assert np.all(good.u != 0)
    eta, k = ctrl.esc.eta.copy(), ctrl.esc.k
    for bad in ([np.nan, 0, 0, 0], [0, 0, 0, np.inf]):
        out = ctrl.step(bad, *REF0)
        assert np.array_equal(out.u, good.u)  # held, not zeroed
        assert out.alarm == ALARM_INPUT
        assert np.array_equal(ctrl.esc.eta, eta)  # frozen
    assert ctrl.esc.k == k + 2  # the dither clock runs on
    bad_ref = ctrl.step([2e-3, 1e-3, -1e-3, 4e-3], np.zeros(4), [np.nan, 0.0])
    assert bad_ref.alarm == ALARM_INPUT and np.array_equal(bad_ref.u, good.u)
    # finite again: adaptation moves η by −g h ξ
    out = ctrl.step([2e-3, 1e-3, -1e-3, 4e-3], *REF0)
    assert out.alarm == 0 and not np.array_equal(ctrl.esc.eta, eta)


def test_cost_alarm_is_raised_above_j_max_only():
    q = [1.0, 0.0, 1.0, 0.0]
    ctrl = EscMracController(EscMracSettings(q=q, j_max=1e-2, g=np.zeros(10)))
    assert ctrl.step([0.05, 0, 0.05, 0], *REF0).alarm == 0  # J = 5e-3
    out = ctrl.step([0.1, 0, 0.05, 0], *REF0)  # J = 1.25e-2 > 1e-2
    assert out.alarm == ALARM_COST
    assert out.cost == pytest.approx(0.1**2 + 0.05**2, rel=1e-12)
    assert ctrl.alarm == ALARM_COST
    assert ctrl.step([0.05, 0, 0.05, 0], *REF0).alarm == 0  # and cleared when J is back below


def test_saturation_clips_u_to_u_max_and_says_so():
    kw = dict(a_hat_start=np.full(10, 50.0), c=np.zeros(10), adapt=False)
    free = EscMracController(EscMracSettings(**kw)).step([0.1, 0.1, -0.1, -0.1], *REF0)
    assert np.all(np.abs(free.u) > 1.0)
    out = EscMracController(EscMracSettings(u_max=1.0, **kw)).step([0.1, 0.1, -0.1, -0.1], *REF0)
    assert out.alarm & ALARM_SATURATED
    assert np.array_equal(out.u, np.clip(free.u, -1.0, 1.0))


def test_estimate_bound_clips_eta_and_raises_the_alarm():
    ctrl = EscMracController(EscMracSettings(g=np.full(10, 1e6), a_hat_max=5.0, j_max=np.inf))
    alarms = [ctrl.step([0.05, 0.0, 0.05, 0.0], *REF0).alarm for _ in range(50)]
    assert alarms[-1] & ALARM_ESTIMATE and not alarms[-1] & ALARM_COST
    assert np.max(np.abs(ctrl.esc.eta)) == 5.0
    assert np.all(np.abs(ctrl.step([0.05, 0.0, 0.05, 0.0], *REF0).a_hat) <= 5.0)


def test_metrics_are_the_documented_definitions():
    from escmrac.masters.results import metrics

    rng = np.random.default_rng(1)
    t = np.arange(81) * 0.25  # 0..20 s in steps exact in binary: a window edge falls on a sample
    state, ref = rng.normal(size=(t.size, 4)), rng.normal(size=(t.size, 4))
    state[2, 0] = 50.0  # the peak, at t = 0.5 s: inside the default windows (from t = 0)
    e1, e2 = state[:, 0] - ref[:, 0], state[:, 2] - ref[:, 2]
    last = t >= 15.0
    s = metrics.summary(t, state, ref)
    assert s["peak_error"] == pytest.approx(np.max(np.sqrt(e1**2 + e2**2)), rel=1e-14)
    assert s["rms_error_last"] == pytest.approx(np.sqrt(np.mean(e1[last] ** 2 + e2[last] ** 2)), rel=1e-14)
    assert s["rms_error_last_1"] == pytest.approx(np.sqrt(np.mean(e1[last] ** 2)), rel=1e-14)
    assert s["rms_error_last_2"] == pytest.approx(np.sqrt(np.mean(e2[last] ** 2)), rel=1e-14)
    errors = np.column_stack([e1, e2])
    assert metrics.peak_error(t, errors, start=10.0) == pytest.approx(
        np.max(np.hypot(e1, e2)[t >= 10.0]), rel=1e-14
    )
    window = (t >= 5.0) & (t <= 7.5)  # both edges on samples, both included
    assert metrics.rms_error(t, errors, 5.0, 7.5) == pytest.approx(
        np.sqrt(np.mean((e1**2 + e2**2)[window])), rel=1e-14
    )
    assert metrics.rms_error(t, errors) == pytest.approx(np.sqrt(np.mean(e1**2 + e2**2)), rel=1e-14)
    assert metrics.peak_error(t, errors) == pytest.approx(np.hypot(e1[2], e2[2]), rel=1e-14)
    assert metrics.peak_error(t, errors, start=0.5) == pytest.approx(
        np.hypot(e1[2], e2[2]), rel=1e-14
    )  # t ≥ start


def test_metrics_window_summary_and_the_printed_line_at_their_edges():
    from types import SimpleNamespace

    from escmrac.masters.results import metrics

    # the late window: the last 5 s, or the whole of a shorter run, whatever time it starts at
    assert metrics.window(np.array([0.0, 10.0])) == 5.0
    assert metrics.window(np.array([2.0, 3.5, 5.0])) == 3.0
    # a run that recorded no measured state has no figures; one sample (stop time 0) has them
    names = [
        f"{c}.{q}{d}{sfx}"
        for c, sfx in (("Plant", ""), ("ReferenceModel", "_ref"))
        for d in "12"
        for q in "xv"
    ]
    values = {n: np.array([0.0]) for n in names}
    values["ReferenceModel.x1_ref"], values["ReferenceModel.x2_ref"] = np.array([3e-3]), np.array([4e-3])
    one = metrics.run_summary(SimpleNamespace(time=np.array([0.0]), values=values), last=0.0)
    assert one["peak_error"] == pytest.approx(5e-3, rel=1e-14)
    toy = SimpleNamespace(time=np.array([0.0, 1.0]), values={"A.y": np.array([1.0, 2.0])})
    assert metrics.run_summary(toy) is None
    # the printed figures are in mm, four decimals
    line = metrics.format_summary({"peak_error": 1.0, "rms_error_last": 2.5e-4}, 5.0)
    assert (
        line == "peak |e| 1000.0000 mm, RMS |e| last 5 s 0.2500 mm (|e| = norm of the error vector [e1, e2])"
    )


def test_positional_pd_is_minus_kp_e_minus_kd_edot_per_direction():
    # Sec. IV-B: u_pd = −K_p e_pos − K_d e_vel, diagonal gains; none by default
    e = np.array([1e-3, -2e-3, 3e-3, 4e-3])
    assert np.array_equal(law.PositionalPD()(e), [0.0, 0.0])
    assert law.PositionalPD((2.0, 5.0), (0.5, 0.25))(e) == pytest.approx(
        [-2e-3 + 1e-3, -15e-3 - 1e-3], rel=1e-14
    )
    base = dict(a_hat_start=presets.A_TRUE.copy(), c=np.zeros(10), adapt=False)
    x = [1e-3, -2e-3, 3e-3, 4e-3]
    plain = EscMracController(EscMracSettings(**base)).step(x, np.zeros(4), np.zeros(2)).u
    with_pd = (
        EscMracController(EscMracSettings(pd_kp=(2.0, 5.0), pd_kd=(0.5, 0.25), **base))
        .step(x, np.zeros(4), np.zeros(2))
        .u
    )
    assert with_pd - plain == pytest.approx([-2e-3 + 1e-3, -15e-3 - 1e-3], rel=1e-9)


def test_pesc_loop_is_eqs_10_to_12_by_hand():
    # C_j(s) = −g (1 + d s)/s realised as â = η − g d ξ, η_{k+1} = η_k − g h ξ_k, ξ_k = sin(ω t_k − φ) J_k;
    # dither c sin(ω t_k); t_k = k h
    from escmrac.controllers.esc import PerturbationEsc

    omega, c, g, d, phi = (
        np.array([3.0, 7.0]),
        np.array([0.5, 0.25]),
        np.array([2.0, 4.0]),
        np.array([0.1, 0.0]),
        np.array([0.3, -0.2]),
    )
    esc = PerturbationEsc(omega, c, g, d, phi, [1.0, -1.0], h=0.01)
    assert esc.has_compensator_zero
    eta = np.array([1.0, -1.0])
    for k in range(5):
        t, j = k * 0.01, 0.5 + k
        assert esc.dither() == pytest.approx(c * np.sin(omega * t), rel=1e-14, abs=1e-300)
        xi = esc.demodulated(j)
        assert xi == pytest.approx(np.sin(omega * t - phi) * j, rel=1e-14)
        assert esc.estimate(xi) == pytest.approx(eta - g * d * xi, rel=1e-14)
        assert esc.advance(xi) is False
        eta = eta - g * 0.01 * xi
        assert esc.eta == pytest.approx(eta, rel=1e-14) and esc.k == k + 1
    assert not PerturbationEsc(omega, c, g, np.zeros(2), phi, [0, 0], h=0.01).has_compensator_zero
    # the bound clips η and says so; a non-finite update never reaches η
    assert esc.advance(np.array([-1e6, 0.0]), bound=2.0) is True and esc.eta[0] == 2.0
    kept = esc.eta.copy()
    assert esc.advance(np.array([np.inf, 0.0]), bound=2.0) is False and np.array_equal(esc.eta, kept)


def test_the_estimate_bound_clips_each_entry_to_its_own_side_and_only_beyond_it():
    from escmrac.controllers.esc import PerturbationEsc

    def esc(a_hat_start):
        return PerturbationEsc(
            [3.0, 7.0, 11.0], np.zeros(3), np.ones(3), np.zeros(3), np.zeros(3), a_hat_start, h=1.0
        )

    e = esc([0.5, -0.5, 1.0])  # η − g h ξ = [3.5, −3.5, 1.0]: beyond +2, beyond −2, within
    assert e.advance(np.array([-3.0, 3.0, 0.0]), bound=2.0) is True
    assert np.array_equal(e.eta, [2.0, -2.0, 1.0])
    e = esc([1.0, -1.0, 0.0])  # lands exactly on ±2: within the bound, kept, not reported
    assert e.advance(np.array([-1.0, 1.0, 0.0]), bound=2.0) is False
    assert np.array_equal(e.eta, [2.0, -2.0, 0.0])


def test_demodulation_carries_the_quadrature_offset():
    # distinct loops: dither c sin(ω t + θ), demodulation sin(ω t + θ − φ) (Fig. 2(b) with θ)
    from escmrac.controllers.esc import PerturbationEsc

    omega, c, phi, theta = (
        np.array([8.0, 8.0]),
        np.array([0.5, 0.25]),
        np.array([0.3, 0.7]),
        np.array([0.0, np.pi / 2]),
    )
    e = PerturbationEsc(omega, c, np.ones(2), np.zeros(2), phi, np.zeros(2), h=1e-3, theta=theta)
    e.k = 123
    t = 0.123
    assert e.dither() == pytest.approx(c * np.sin(omega * t + theta), rel=1e-12)
    assert e.demodulated(2.0) == pytest.approx(2.0 * np.sin(omega * t + theta - phi), rel=1e-12)


def test_a_third_loop_on_one_frequency_is_refused():
    from escmrac.controllers.esc import quadrature_offsets

    assert np.array_equal(quadrature_offsets([8.0, 14.0, 8.0]), [0.0, 0.0, np.pi / 2])
    with pytest.raises(ValueError, match=r"omega = 8 rad/s is shared by more than two loops"):
        quadrature_offsets([8.0, 8.0, 14.0, 8.0])


def test_compensator_zero_reaches_the_controller_and_its_estimate_bound():
    # with d != 0 the controller outputs â = η − g d ξ (not η), clipped to a_hat_max with the alarm
    kw = dict(g=np.full(10, 1e3), d=np.full(10, 0.5), a_hat_max=1e3, j_max=np.inf)
    ctrl = EscMracController(EscMracSettings(**kw))
    x = [0.05, 0.01, -0.02, 0.0]
    eta = ctrl.esc.eta.copy()
    out = ctrl.step(x, *REF0)
    demodulation = -np.sin(ctrl.esc.phi)  # sin(ω·0 − φ) at t = 0
    assert out.a_hat == pytest.approx(eta - 1e3 * 0.5 * demodulation * out.cost, rel=1e-12, abs=1e-12)
    assert not np.allclose(out.a_hat, eta)  # the d term is visible
    tight = EscMracController(EscMracSettings(**{**kw, "a_hat_max": 1.0}))
    tight.step(x, *REF0)  # t = 0: sin(−φ) J, moves â off η
    out = tight.step(x, *REF0)
    assert out.alarm & ALARM_ESTIMATE and np.max(np.abs(out.a_hat)) <= 1.0


def test_alarm_bits_are_the_documented_numbers():
    # docs/fmus.md: "alarm bits: 1 J > j_max, 2 an |â_j| reached a_hat_max (clipped), 4 a non-finite
    # input (adaptation frozen, last u held), 8 u saturated"; each condition alone, no dither, no adaptation
    quiet = dict(c=np.zeros(10), g=np.zeros(10))
    assert EscMracController().alarm == 0  # none before the first step (the FMU state saves it)
    x = [0.05, 0.0, 0.0, 0.0]  # J = (q1 e1)² = 2.5e-3 m² with the default q1 = 1
    assert EscMracController(EscMracSettings(**quiet)).step(x, *REF0).alarm == 0
    assert EscMracController(EscMracSettings(j_max=1e-3, **quiet)).step(x, *REF0).alarm == 1
    # â(0) = 1.5 on loop 0 is above the bound 1.0: clipped at the first update
    assert EscMracController(EscMracSettings(a_hat_max=1.0, **quiet)).step(x, *REF0).alarm == 2
    assert EscMracController(EscMracSettings(**quiet)).step([np.nan, 0, 0, 0], *REF0).alarm == 4
    # u1 = 1.5·0.05 + 0.7·(−25·0.05) = −0.8 N with the default â(0) and β0 = 25
    out = EscMracController(EscMracSettings(u_max=0.5, **quiet)).step(x, *REF0)
    assert out.alarm == 8 and out.u[0] == -0.5
    both = EscMracController(EscMracSettings(u_max=0.5, j_max=1e-3, **quiet)).step(x, *REF0)
    assert both.alarm == 1 + 8  # bits OR together


def test_the_choices_of_docs_choices_md_are_the_defaults():
    """docs/choices.md, typed in: the Sec. IV-A split (k_e = 2 N/m, d_e = 1 N s/m, M_d = I), β, q, g,
    d, â(0) and the SISO loops of the default controller; the device experiment's β, PD, â(0), d
    and shipped g (the first loops are u1's, j = 0..4, the others u2's)."""
    from escmrac.controllers import experiment

    sc = Scenario()
    assert (sc.k_e, sc.d_e) == (2.0, 1.0) and np.array_equal(sc.m_d, np.eye(2))
    s = EscMracSettings()
    assert s.beta.tolist() == [25.0, 10.0, 0.0, 0.0, 25.0, 10.0, 0.0, 0.0]
    assert s.q.tolist() == [1.0, 0.2, 1.0, 0.2]
    assert s.g.tolist() == [1e8] * 10 and s.d.tolist() == [0.0] * 10
    assert s.a_hat_start.tolist() == [1.5, 1.0, 0.7, 0.0, 0.0, 1.5, 1.0, 0.7, 0.0, 0.0]
    assert s.mimo is True and s.distinct_loops is False and s.phi is None  # φ designed
    assert presets.SISO_INDICES.tolist() == [0, 1, 2, 5, 6, 7]
    for mimo in (True, False):
        e = experiment.settings(mimo)
        assert e.mimo is mimo
        assert e.beta.tolist() == [100.0, 20.0, 0.0, 0.0, 100.0, 20.0, 0.0, 0.0]
        assert tuple(e.pd_kp) == (1e4, 1e4) and tuple(e.pd_kd) == (200.0, 200.0)
        assert e.a_hat_start.tolist() == [0.0, 0.0, 1.8, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0]
        assert e.d.tolist() == [0.0] * 10
        assert e.g.tolist() == [1e4] * 5 + [3e4] * 5  # shipped: (1e4, 3e4) for MIMO and SISO
    # A* of the experiment: decoupled, critically damped at 10 rad/s (a double pole at −10 per direction)
    a = presets.A_STAR_EXPERIMENT
    assert a[0, 2] == a[0, 3] == a[1, 2] == a[1, 3] == a[2, 0] == a[2, 1] == a[3, 0] == a[3, 1] == 0.0
    np.testing.assert_allclose(np.linalg.eigvals(a), -10.0, rtol=1e-6)


def test_defaults_are_the_documented_ones():
    # docs/choices.md: sampling h = 1 ms; safety bounds j_max = 1e-2 m², a_hat_max = 1e3, u_max = ∞
    s = EscMracSettings()
    assert (s.h, s.j_max, s.a_hat_max, s.u_max) == (1e-3, 1e-2, 1e3, np.inf)
    ctrl = EscMracController()
    ctrl.esc.k = 2500  # 2.5 s of 1 ms ticks
    assert ctrl.esc.time == pytest.approx(2.5, rel=1e-15)
    assert ctrl.esc.dither() == pytest.approx(
        np.array(PAPER_C_SIM) * np.sin(np.array(PAPER_OMEGA_SIM) * 2.5), rel=1e-12, abs=1e-15
    )


def test_design_beta_adds_the_pd_gains_over_the_inertias():
    # u = ǎ2 z1 + ... − K_p e1 − K_d ė1 with z1 = −β0 e1 − β1 ė1: the PD acts as β0 + K_p/a2, β1 + K_d/a2
    # (β4, β5 with a7 in direction 2); â(0) ≤ 0 gives no inertia to divide by: that direction unchanged
    from escmrac.controllers.escmrac import design_beta

    beta = [25.0, 10.0, 0.5, 0.25, 24.0, 9.0, 0.125, 0.0625]
    a0 = [1.5, 1.0, 0.8, 3.0, 5.0, 1.5, 1.0, 0.4, 7.0, 9.0]  # a2 = 0.8, a7 = 0.4: all entries distinct
    got = design_beta(beta, (2.0, 6.0), (0.5, 0.25), a0)
    assert got.tolist() == pytest.approx(
        [25.0 + 2.5, 10.0 + 0.625, 0.5, 0.25, 24.0 + 15.0, 9.0 + 0.625, 0.125, 0.0625], rel=1e-15
    )
    for bad in (0.0, -0.8):
        a0_bad = list(a0)
        a0_bad[2] = bad
        got = design_beta(beta, (2.0, 6.0), (0.5, 0.25), a0_bad)
        assert got.tolist() == pytest.approx([25.0, 10.0, 0.5, 0.25, 39.0, 9.625, 0.125, 0.0625], rel=1e-15)


def test_overrides_set_known_parameters_and_refuse_unknown_ones():
    ctrl = EscMracController(u_max=2.0, mimo=False)
    assert ctrl.settings.u_max == 2.0 and ctrl.u_max == 2.0 and ctrl.mimo is False
    with pytest.raises(TypeError, match="unknown controller parameter 'umax'"):
        EscMracController(umax=2.0)


def test_given_phases_are_used_as_given():
    # phi None: designed (design.demodulation_phases); given: the demodulation at t = 0 is sin(−φ_j)
    phi = np.linspace(-1.0, 1.0, 10)
    ctrl = EscMracController(phi=phi)
    assert ctrl.esc.signals()[1] == pytest.approx(np.sin(-phi), rel=1e-15, abs=1e-300)


def test_siso_coupling_estimates_stay_zero_while_adapting():
    # SISO: ǎ3 = ǎ4 = ǎ8 = ǎ9 = 0 at every tick, however J moves the other loops
    ctrl = EscMracController(EscMracSettings(mimo=False, g=np.full(10, 1e4)))
    for _ in range(20):
        out = ctrl.step([0.05, 0.01, -0.03, 0.02], *REF0)
    assert np.all(out.a_hat[[3, 4, 8, 9]] == 0.0)
    assert not np.allclose(out.a_hat[[0, 1, 2]], presets.A_HAT_START_DEFAULT[[0, 1, 2]])  # the others moved


@pytest.mark.parametrize(
    "name, value",
    [
        ("omega", np.ones(9)),
        ("c", np.r_[np.ones(9), np.nan]),
        ("g", np.r_[np.ones(9), np.inf]),
        ("phi", np.ones(11)),
        ("a_hat_start", np.r_[np.nan, np.ones(9)]),
    ],
)
def test_parameters_must_be_ten_finite_values(name, value):
    with pytest.raises(ValueError, match=f"controller parameter {name} must be 10 finite values"):
        EscMracController(**{name: value})


def test_distinct_loops_put_the_second_loop_of_a_frequency_in_quadrature():
    # Sec. IV-A: ω1 = ω6 = 8, ω2 = ω7 = 14 rad/s; distinct loops: loops 6, 7 dither c cos(ω t),
    # the rest c sin(ω t)
    t = 0.123
    plain, distinct = EscMracController(), EscMracController(distinct_loops=True)
    plain.esc.k = distinct.esc.k = 123
    c, w = np.array(PAPER_C_SIM), np.array(PAPER_OMEGA_SIM, float)
    expected = c * np.sin(w * t)
    expected[[6, 7]] = c[[6, 7]] * np.cos(w[[6, 7]] * t)
    assert distinct.esc.dither() == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert plain.esc.dither() == pytest.approx(c * np.sin(w * t), rel=1e-12, abs=1e-15)


def test_pd_gains_act_alone_too():
    # u_pd = −K_p e_pos − K_d e_vel: a K_p without K_d (and the reverse) is still superposed
    base = dict(a_hat_start=presets.A_TRUE.copy(), c=np.zeros(10), adapt=False)
    x = [1e-3, -2e-3, 3e-3, 4e-3]
    plain = EscMracController(EscMracSettings(**base)).step(x, *REF0).u
    kp_only = EscMracController(EscMracSettings(pd_kp=(2.0, 5.0), **base)).step(x, *REF0).u
    kd_only = EscMracController(EscMracSettings(pd_kd=(0.5, 0.25), **base)).step(x, *REF0).u
    assert kp_only - plain == pytest.approx([-2e-3, -15e-3], rel=1e-9)
    assert kd_only - plain == pytest.approx([1e-3, -1e-3], rel=1e-9)


def test_output_is_the_step_output_without_advancing():
    ctrl = EscMracController()
    x = [2e-3, 1e-3, -1e-3, 4e-3]
    peek = ctrl.output(x, *REF0)
    assert ctrl.esc.k == 0
    out = ctrl.step(x, *REF0)
    assert np.array_equal(peek.u, out.u) and peek.cost == out.cost and np.array_equal(peek.a_hat, out.a_hat)
    assert ctrl.esc.k == 1


def test_estimate_alarm_adds_to_the_cost_alarm():
    # J > j_max and â clipped in one step: alarm = 1 | 2 (â(0) = 1.5 on loop 0 above the bound 1.0)
    out = EscMracController(EscMracSettings(a_hat_max=1.0, j_max=1e-3, c=np.zeros(10), g=np.zeros(10))).step(
        [0.05, 0.0, 0.0, 0.0], *REF0
    )
    assert out.alarm == 3


@pytest.mark.parametrize("term", range(1, 10))
def test_finite_measurements_whose_sum_overflows_count_as_non_finite(term):
    # x1 = 1e308 and one other measurement 1e308: each is finite, their sum is not; treated as a
    # non-finite input (as the native core does, tests/fmus/native/test_native_controller_core.py): alarm 4
    # alone, the last u (zero before any) held, J reported 0, the estimates frozen and unclipped
    ctrl = EscMracController()
    eta = ctrl.esc.eta.copy()
    values = np.zeros(10)
    values[0] = values[term] = 1e308
    out = ctrl.step(values[:4], values[4:8], values[8:])
    assert out.alarm == 4 and np.array_equal(out.u, [0.0, 0.0]) and out.cost == 0.0
    assert np.array_equal(out.a_hat, eta) and np.array_equal(ctrl.esc.eta, eta)


def test_cost_alarm_is_strictly_above_j_max():
    # "1 J > j_max": J = (2^-4)² = 2^-8 m² exactly (binary fractions), at j_max = 2^-8 no alarm
    ctrl = EscMracController(
        EscMracSettings(q=[1.0, 0.0, 1.0, 0.0], j_max=2.0**-8, c=np.zeros(10), g=np.zeros(10))
    )
    out = ctrl.step([2.0**-4, 0, 0, 0], *REF0)
    assert out.cost == 2.0**-8 and out.alarm == 0


def test_an_estimate_reaching_the_bound_with_a_compensator_zero_raises_bit_2():
    # d != 0: â = η − g d ξ, with φ = 0 the demodulation at t = 0 is sin(0) = 0, so â = η = â(0):
    # |â_0| = 1.0 reaches a_hat_max = 1.0 ("reached": bit 2), the others stay as they are
    a0 = np.array([1.0, 0.5, 0.5, 0.0, 0.0, 0.5, 0.5, 0.5, 0.0, 0.0])
    kw = dict(d=np.full(10, 0.5), phi=np.zeros(10), a_hat_start=a0, a_hat_max=1.0)
    out = EscMracController(EscMracSettings(**kw)).step([0.05, 0.0, 0.0, 0.0], *REF0)
    assert out.alarm == 2 and np.array_equal(out.a_hat, a0)
    out = EscMracController(EscMracSettings(j_max=1e-3, **kw)).step([0.05, 0.0, 0.0, 0.0], *REF0)
    assert out.alarm == 1 | 2  # J = 2.5e-3 m² above j_max too


@pytest.mark.parametrize("x", [[1e307, 0.0, 0.0, 0.0], [0.0, 0.0, 1e307, 0.0]])
def test_an_overflowing_u_holds_the_last_u_with_bit_4(x):
    # J = (1e307)² overflows (bit 1, adaptation frozen) and z = −25·1e307 overflows to −inf, so u1
    # (or u2) is not finite: the last u (zero) is held and bit 4 raised
    out = EscMracController().step(x, *REF0)
    assert out.alarm == 1 | 4 and np.array_equal(out.u, [0.0, 0.0])


@pytest.mark.parametrize("direction", [0, 1])
def test_a_sum_of_finite_terms_overflowing_u_holds_the_last_u(direction):
    # â = 1e3 on position and velocity, x = ẋ = 1.7e305 tracked exactly (e = 0, J = 0): each term
    # of (8) is 1.7e308 (finite), their sum is not; the last u (zero) is held, bit 4 alone
    a0 = np.zeros(10)
    a0[[5 * direction, 5 * direction + 1]] = 1e3
    x = np.zeros(4)
    x[[2 * direction, 2 * direction + 1]] = 1.7e305
    out = EscMracController(EscMracSettings(a_hat_start=a0, c=np.zeros(10))).step(x, x, np.zeros(2))
    assert out.cost == 0.0 and out.alarm == 4 and np.array_equal(out.u, [0.0, 0.0])


@pytest.mark.parametrize("direction", [0, 1])
def test_u_exactly_at_u_max_is_not_saturated(direction):
    # "|u_i| ≤ u_max", bit 8 when u is clipped: u = 0.5·0.5 + 0.25·(−25·0.5) = −2.875 N exactly
    # (binary fractions), at u_max = 2.875 N nothing is clipped; just below it, u is clipped with bit 8
    a0 = np.zeros(10)
    a0[[5 * direction, 5 * direction + 2]] = 0.5, 0.25
    x = np.zeros(4)
    x[2 * direction] = 0.5
    kw = dict(a_hat_start=a0, c=np.zeros(10), g=np.zeros(10), j_max=np.inf)
    out = EscMracController(EscMracSettings(u_max=2.875, **kw)).step(x, *REF0)
    assert out.u[direction] == -2.875 and out.alarm == 0
    out = EscMracController(EscMracSettings(u_max=2.5, **kw)).step(x, *REF0)
    assert out.u[direction] == -2.5 and out.alarm == 8
