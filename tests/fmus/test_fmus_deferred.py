"""Outputs computed when first read (EscmracSlave.defer): the Plant's accelerations.

After doStep(t_k, h) the Plant's a1, a2 are the left limit at t_{k+1} with the force held on
the step (ImpedancePlant.acceleration()); the slave computes them only when an output or the
FMU state is read. Inputs set after the doStep, a state saved while they are pending, and a
restore must all give exactly what an eager computation gives. The slave is driven in-process
with the calls pythonfmu makes (lists of value references and of Python floats).
"""

from __future__ import annotations

import numpy as np

from escmrac.controllers import presets
from escmrac.fmus.models.plant import ImpedancePlant
from escmrac.fmus.slaves.escmrac_plant import Plant

H = 1e-3
INPUTS = ("u1", "u2", "fe1", "fe2")
OUTPUTS = ("x1", "v1", "x2", "v2", "a1", "a2")


def _plant():
    s = Plant(instance_name="deferred")
    vr = {v.name: v.value_reference for v in s.variables}
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s, [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]


def test_acceleration_is_the_held_force_left_limit_whatever_is_set_after_the_step():
    rng = np.random.default_rng(5)
    s, ins, outs = _plant()
    ref = ImpedancePlant(presets.M_D, presets.K_D, presets.K_P)
    w = rng.normal(0, 0.05, (300, 4)).tolist()
    for k in range(300):
        s.set_real(ins, w[k])
        assert s.do_step(k * H, H)
        ref.step(w[k][:2], w[k][2:], H)
        # an importer may set the next inputs before reading (Jacobi); a1, a2 must not respond
        s.set_real(ins, rng.normal(0, 1.0, 4).tolist())
        expect = [*ref.state.tolist(), *ref.acceleration().tolist()]
        if k % 3 == 1:  # positions and velocities only (the engraving loop): a1, a2 stay pending
            assert s.get_real(outs[:4]) == expect[:4]
        elif k % 3 == 2:  # everything, accelerations first
            got = s.get_real(outs[::-1])[::-1]
            assert got == expect and all(type(v) is float for v in got)
            assert s.get_real(outs) == expect


def test_state_saved_with_pending_outputs_restores_them_exactly():
    rng = np.random.default_rng(6)
    s, ins, outs = _plant()
    w = rng.normal(0, 0.05, (60, 4)).tolist()
    for k in range(40):
        s.set_real(ins, w[k])
        s.do_step(k * H, H)
    state = s._fmu_state_from_bytes(s._fmu_state_to_bytes(s._get_fmu_state()))  # a1, a2 pending
    expect = s.get_real(outs)
    later = []
    for k in range(40, 60):
        s.set_real(ins, w[k])
        s.do_step(k * H, H)
        later.append(s.get_real(outs))
    s._set_fmu_state(state)
    assert s.get_real(outs) == expect
    other, _, _ = _plant()
    other._set_fmu_state(state)
    assert other.get_real(outs) == expect
    for k in range(40, 60):
        for slave in (s, other):
            slave.set_real(ins, w[k])
            slave.do_step(k * H, H)
        assert s.get_real(outs) == other.get_real(outs) == later[k - 40]
