"""ThrustTube device and plasticine models (fmus/hil/device.py, fmus/models/plasticine.py)
against closed forms: Coulomb deceleration, stiction, force limits, permanent indentation."""

import math

import pytest

from escmrac.fmus.hil.device import DeviceParameters, ThrustTubeDevice
from escmrac.fmus.models.plasticine import Plasticine, PlasticineParameters

FAR = PlasticineParameters(tilt=0.0)  # the tool never touches: x1 stays < 0 in these tests


def bare_axis(**kw):
    """Device with pure Coulomb friction (F_s = F_c, b = 0), out of contact, noise-free, the axes
    uncoupled (no cross stiffness or damping)."""
    base = dict(
        cross_stiffness=0.0,
        cross_damping=0.0,
        mass=(2.0, 3.0),
        viscous=(0.0, 0.0),
        coulomb=(1.0, 1.5),
        stiction=(1.0, 1.5),
        velocity_noise=0.0,
        force_noise=0.0,
        substep=1e-5,
        x0=(-0.01, 0.0, 0.0, 0.0),
        plasticine=FAR,
    )
    base.update(kw)
    return ThrustTubeDevice(DeviceParameters(**base))


def test_free_deceleration_under_coulomb_friction_matches_the_closed_form():
    # m v̇ = −F_c sign(v): v(t) = v0 − F_c t/m, stops at t* = m v0/F_c after m v0²/(2 F_c).
    v0 = -0.05  # moving away from the material (x1 more negative)
    dev = bare_axis(x0=(-0.005, v0, 0.0, 0.2))
    m1, fc1, m2, fc2 = 2.0, 1.0, 3.0, 1.5
    t_half = 0.5 * m1 * abs(v0) / fc1
    dev.advance(t_half)
    assert dev.v[0] == pytest.approx(v0 / 2, rel=1e-3)
    assert dev.v[1] == pytest.approx(0.2 - fc2 * t_half / m2, rel=1e-3)
    dev.advance(2.0)  # long after both stopped
    assert dev.v == [0.0, 0.0]
    assert dev.x[0] - (-0.005) == pytest.approx(-m1 * v0**2 / (2 * fc1), rel=1e-3)
    assert dev.x[1] == pytest.approx(m2 * 0.2**2 / (2 * fc2), rel=1e-3)


def test_stuck_axis_stays_put_below_breakaway_and_moves_above():
    p = dict(coulomb=(1.0, 1.5), stiction=(1.4, 2.1), viscous=(8.0, 12.0))
    dev = bare_axis(**p)
    dev.set_force(-1.39, 2.09)  # just below F_s on both axes
    dev.advance(1.0)
    assert dev.state == (-0.01, 0.0, 0.0, 0.0)
    dev.set_force(-1.45, 2.2)  # above: breaks away against F_s, then slides
    dev.advance(0.01)
    assert dev.v[0] < 0 and dev.v[1] > 0
    # right after breakaway the acceleration is (|u| − F_s)/m (Stribeck: friction still ≈ F_s)
    dev = bare_axis(**p)
    dev.set_force(-1.45, 0.0)
    dev.advance(1e-4)
    assert dev.v[0] == pytest.approx(-(1.45 - 1.4) / 2.0 * 1e-4, rel=2e-2)


def test_force_limits_clamp_the_command():
    dev = bare_axis(force_max=(5.0, 8.0))
    dev.set_force(-100.0, 100.0)
    assert dev.clamped and dev.force == [-5.0, 8.0]
    dev.advance(0.01)
    assert dev.v[0] == pytest.approx(-(5.0 - 1.0) / 2.0 * 0.01, rel=1e-3)
    assert dev.v[1] == pytest.approx((8.0 - 1.5) / 3.0 * 0.01, rel=1e-3)
    dev.set_force(4.0, -7.0)
    assert not dev.clamped


def test_travel_limits_are_hard_stops_with_switches():
    dev = bare_axis(travel=((-0.0101, 0.02), (-0.1, 0.1)))
    dev.set_force(-10.0, 0.0)
    dev.advance(0.1)
    assert dev.x[0] == -0.0101 and dev.v[0] == 0.0 and dev.limits == 1


def test_measurement_noise_is_seeded_and_encoder_quantised():
    p = DeviceParameters(x0=(-1.2345678e-3, 0.0, 0.0, 0.0))
    a, b = ThrustTubeDevice(p, seed=3), ThrustTubeDevice(p, seed=3)
    ya, yb = a.measure(), b.measure()
    assert ya == yb and ya != ThrustTubeDevice(p, seed=4).measure()
    assert ya[0] == pytest.approx(-1.235e-3, abs=1e-12)


def test_permanent_indentation_after_unloading_matches_the_closed_form():
    # Held at depth X the flow stops where k(X − p) = F_y0 + H p: p = (k X − F_y0)/(k + H);
    # unloading is elastic, so p stays (and the force is zero once the tool leaves the groove).
    par = PlasticineParameters(tilt=0.0)
    mat = Plasticine(par)
    depth = 3e-3
    for _ in range(5000):  # 5 s at 1 ms
        mat.flow(depth, 0.0, 1e-3)
    expected = (par.stiffness * depth - par.yield_force) / (par.stiffness + par.hardening)
    assert mat.plastic_depth == pytest.approx(expected, rel=1e-6)
    for x in (2e-3, 1e-3, 0.0, -1e-3):  # unload
        mat.flow(x, 0.0, 1e-3)
    assert mat.plastic_depth == pytest.approx(expected, rel=1e-6)
    assert mat.force(1e-3, 0.0, 0.0, 0.0) == (0.0, pytest.approx(1e-3 * 0.0))
    f1, _ = mat.force(expected + 1e-4, 0.0, 0.0, 0.0)  # reloading: elastic again from the groove floor
    assert f1 == pytest.approx(par.stiffness * 1e-4)


def test_flow_stress_rises_with_the_indentation_rate():
    # Steady flow at rate V (H = 0): the elastic force settles at F_y0 (1 + V/v0).
    for rate in (1e-3, 4e-3):
        par = PlasticineParameters(tilt=0.0, hardening=0.0)
        mat = Plasticine(par)
        h, x = 1e-4, 0.0
        for _ in range(20000):  # 2 s at constant indentation speed
            x += rate * h
            mat.flow(x, 0.0, h)
        elastic = par.stiffness * (x - mat.plastic_depth)
        assert elastic == pytest.approx(par.yield_force * (1 + rate / par.flow_velocity), rel=2e-2)


def test_contact_is_unilateral_and_drag_grows_with_depth():
    mat = Plasticine(PlasticineParameters(tilt=0.0))
    assert mat.force(-1e-3, -0.1, 0.0, 0.05) == (0.0, 0.0)  # out of contact: nothing, not even drag
    assert mat.force(1e-4, -10.0, 0.0, 0.0)[0] == 0.0  # a fast retraction never pulls
    _, d1 = mat.force(1e-3, 0.0, 0.0, 5e-3)
    _, d2 = mat.force(2e-3, 0.0, 0.0, 5e-3)
    assert d1 > 0 and d2 == pytest.approx(2 * d1)
    tilted = Plasticine(PlasticineParameters(tilt=0.01))
    assert tilted.depth(1e-3, 0.05) == pytest.approx(1.5e-3)


def test_device_engraves_a_groove_it_keeps():
    dev = ThrustTubeDevice(
        DeviceParameters(velocity_noise=0.0, force_noise=0.0, plasticine=PlasticineParameters(tilt=0.0))
    )
    dev.set_force(8.0, 0.0)  # push the tool into the material
    dev.advance(2.0)
    groove = dev.contact.plastic_depth
    assert groove > 1e-4
    dev.set_force(-5.0, 0.0)  # retract (the moving tool still flows the material a little)
    dev.advance(1.0)
    groove = dev.contact.plastic_depth
    dev.advance(1.0)
    assert dev.x[0] < 0 and dev.contact.plastic_depth == groove
    assert math.isfinite(dev.x[0]) and dev.contact_force() == (0.0, 0.0)


def test_gravity_accelerates_the_free_normal_axis_as_the_closed_form():
    # vertical normal axis, no drive force: m1 v̇ = m1 g − F_c (pure Coulomb, b = 0), from rest
    # (m1 g = 19.6 N > F_s = 1 N: it breaks away at once): v(t) = (g − F_c/m1) t
    dev = bare_axis(gravity=9.81, x0=(-0.015, 0.0, 0.0, 0.0))
    dev.advance(0.02)
    assert dev.v[0] == pytest.approx((9.81 - 1.0 / 2.0) * 0.02, rel=1e-3)
    assert dev.v[1] == 0.0  # gravity acts on the normal axis only
    still = bare_axis(gravity=0.0, x0=(-0.015, 0.0, 0.0, 0.0))
    still.advance(0.02)
    assert still.v == [0.0, 0.0]  # off by default: the axis stays put


def test_cross_stiffness_and_damping_load_the_other_axis():
    # axis 2 held by a huge breakaway force; its position x2 = 5 cm loads axis 1 with −k12 x2
    k12 = 100.0
    held = dict(coulomb=(1.0, 1e6), stiction=(1.1, 1e6), x0=(-0.01, 0.0, 0.05, 0.0), substep=1e-4)
    dev = bare_axis(cross_stiffness=k12, **held)
    dev.advance(1e-4)  # one substep from rest: Karnopp breakaway against F_s = 1.1 N
    assert dev.v[0] == pytest.approx(1e-4 * (-k12 * 0.05 + 1.1) / 2.0, rel=1e-12)
    assert dev.v[1] == 0.0
    weak = bare_axis(cross_stiffness=20.0, **held)  # 20 N/m × 5 cm = 1 N < F_s: stays stuck
    weak.advance(0.1)
    assert weak.v[0] == 0.0 and weak.x[0] == -0.01
    # cross damping: axis 2 moving at 0.2 m/s pushes axis 1 with −d12 v2
    dev = bare_axis(cross_damping=10.0, x0=(-0.01, 0.0, 0.0, 0.2), coulomb=(1.0, 1.5), stiction=(1.1, 1.5))
    dev.advance(1e-5)
    assert dev.v[0] == pytest.approx(1e-5 * (-10.0 * 0.2 + 1.1) / 2.0, rel=1e-9)


def test_groove_friction_adds_mu_times_the_normal_force_to_the_drag():
    base = dict(tilt=0.0, plough_velocity=1e-3)
    plain = Plasticine(PlasticineParameters(groove_friction=0.0, **base))
    rough = Plasticine(PlasticineParameters(groove_friction=0.4, **base))
    state = (2e-3, 0.0, 0.01, 3e-3)  # 2 mm deep, sliding at 3 mm/s
    f1, f2 = plain.force(*state)
    g1, g2 = rough.force(*state)
    assert g1 == f1 > 0
    assert g2 - f2 == pytest.approx(0.4 * f1 * math.tanh(3e-3 / 1e-3), rel=1e-12)
    assert rough.force(-1e-3, 0.0, 0.01, 3e-3) == (0.0, 0.0)  # out of contact: no friction either


def test_coupling_defaults_are_the_documented_ones():
    from pathlib import Path

    d = DeviceParameters()
    assert (d.cross_stiffness, d.cross_damping, d.gravity) == (20.0, 2.0, 0.0)
    assert d.plasticine.groove_friction == 0.3
    choices = (Path(__file__).resolve().parents[3] / "docs" / "choices.md").read_text()
    for row in ("| cross stiffness k12 | 20 |", "| cross damping d12 | 2 |", "| gravity along x1 | 0 |",
                "| groove friction μ | 0.3 |"):  # fmt: skip
        assert row in choices


def test_the_device_loops_delay_holds_the_measurement_back_d_steps():
    # simulate_device_loop(delay_steps=d): the controller reads y_{k-d}; 0 is the loop as before
    import numpy as np

    from escmrac.controllers import experiment, presets
    from escmrac.fmus.hil.emulator import simulate_device_loop

    def run(**kw):
        s = experiment.settings(True)
        return simulate_device_loop(s, 2.0, 1e-3, a_star=presets.A_STAR_EXPERIMENT, **kw)

    plain, zero, two = run(), run(delay_steps=0), run(delay_steps=2)
    np.testing.assert_array_equal(zero["u"], plain["u"])
    assert not np.array_equal(two["u"], plain["u"])  # the delay acts
    np.testing.assert_array_equal(two["u"][0], plain["u"][0])  # both read y_0 at t = 0
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match="delay_steps"):
            run(delay_steps=bad)


def _choices_table(heading):
    """{parameter: value text} of the table under `heading` in docs/choices.md."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[3] / "docs" / "choices.md").read_text()
    section = text.split(heading, 1)[1].split("\n## ", 1)[0]
    rows = [line.split("|")[1:-1] for line in section.splitlines() if line.startswith("| ")]
    return {cells[0].strip(): cells[1].strip() for cells in rows[1:]}


def _numbers(text, scale=1.0):
    import re

    return [float(x) * scale for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


def test_every_device_and_plasticine_default_is_the_value_docs_choices_md_gives():
    """docs/choices.md ("ThrustTube device", "Plasticine"): each row's value, in its unit, is the
    default of DeviceParameters / PlasticineParameters (and so of the FMU and the emulator)."""
    dev = _choices_table("## ThrustTube device")
    d = DeviceParameters()
    pair = {
        "moving mass m1, m2": ("mass", 1.0),
        "viscous b1, b2": ("viscous", 1.0),
        "Coulomb F_c1, F_c2": ("coulomb", 1.0),
        "breakaway F_s1, F_s2": ("stiction", 1.0),
    }
    for row, (name, scale) in pair.items():
        assert tuple(_numbers(dev[row], scale)) == getattr(d, name), row
    assert d.stribeck_velocity == tuple(_numbers(dev["Stribeck velocity v_s"]) * 2)
    assert d.force_max == tuple(_numbers(dev["drive limit F_max"]) * 2)  # ±40 N
    normal, parallel = _numbers(dev["travel"], 1e-3)  # "±20 mm normal, ±100 mm parallel"
    assert d.travel == ((-normal, normal), (-parallel, parallel))
    scalar = {
        "encoder resolution": ("encoder_resolution", 1e-6),  # µm
        "velocity noise σ": ("velocity_noise", 1.0),
        "force-sensor noise σ": ("force_noise", 1.0),
        "substep": ("substep", 1e-3),  # ms
        "cross stiffness k12": ("cross_stiffness", 1.0),
        "cross damping d12": ("cross_damping", 1.0),
        "gravity along x1": ("gravity", 1.0),
    }
    for row, (name, scale) in scalar.items():
        assert getattr(d, name) == pytest.approx(_numbers(dev[row], scale)[0], rel=1e-12), row
    mat = _choices_table("## Plasticine")
    p = PlasticineParameters()
    rows = {
        "elastic stiffness k": "stiffness",
        "contact damping d": "damping",
        "flow force F_y0": "yield_force",
        "hardening H": "hardening",
        "flow velocity v0": "flow_velocity",
        "ploughing force F_p": "plough_force",
        "ploughing damping b_p": "plough_damping",
        "ploughing smoothing v_p": "plough_velocity",
        "surface tilt": "tilt",
        "groove friction μ": "groove_friction",
    }
    for row, name in rows.items():
        assert getattr(p, name) == _numbers(mat[row])[0], row
