"""Distinct loops (controllers/esc.py quadrature_offsets): with the Sec. IV-A frequencies
(ω1 = ω6, ω2 = ω7) the default scenario's loops 1 and 6 (2 and 7) move as one; with a quadrature
dither all ten estimates move independently. Its effect on tracking is measured, not assumed."""

import itertools
import math

import numpy as np
import pytest

from escmrac.controllers import presets
from escmrac.controllers.escmrac import EscMracSettings
from escmrac.controllers.esc import PerturbationEsc, quadrature_offsets
from escmrac.masters.monolithic import Scenario, simulate


def test_offsets_put_the_second_loop_of_a_frequency_in_quadrature():
    theta = quadrature_offsets(presets.OMEGA_SIMULATION)
    assert theta[6] == theta[7] == pytest.approx(math.pi / 2)
    assert np.count_nonzero(theta) == 2
    with pytest.raises(ValueError, match="more than two"):
        quadrature_offsets([1.0, 1.0, 1.0])
    esc = PerturbationEsc(
        [8.0, 8.0], [1.0, 1.0], [0, 0], [0, 0], [0, 0], [0, 0], 1e-3, theta=[0, math.pi / 2]
    )
    esc.k = 250  # t = 0.25 s
    dither, _ = esc.signals()
    assert dither == pytest.approx([math.sin(2.0), math.cos(2.0)])


@pytest.fixture(scope="module")
def runs():
    out = {}
    for distinct in (False, True):
        out[distinct] = simulate(Scenario(controller=EscMracSettings(distinct_loops=distinct)))
    return out


@pytest.mark.slow
def test_shared_frequencies_make_two_pairs_of_estimates_move_as_one(runs):
    a = runs[False].a_hat
    assert np.array_equal(a[:, 1], a[:, 6]) and np.array_equal(a[:, 2], a[:, 7])


def test_with_distinct_loops_all_ten_estimates_move_independently():
    # 4 s suffice: the pairs part by 0.7 of a_j's unit by then (0.03 at 2 s)
    a = simulate(Scenario(controller=EscMracSettings(distinct_loops=True), stop_time=4.0)).a_hat
    moved = a - a[0]
    for i, j in itertools.combinations(range(10), 2):
        gap = np.max(np.abs(moved[:, i] - moved[:, j]))
        assert gap > 1e-3 * max(np.max(np.abs(moved[:, i])), np.max(np.abs(moved[:, j]))), (i, j)
    assert np.max(np.abs(a[:, 1] - a[:, 6])) > 1e-2
    assert np.max(np.abs(a[:, 2] - a[:, 7])) > 1e-2


@pytest.mark.slow  # two 20 s runs
def test_effect_on_the_default_scenario_is_reported(runs, capsys):
    late = runs[False].time >= 15.0
    rms = {k: np.sqrt(np.mean(r.error[late][:, [0, 2]] ** 2, axis=0)) for k, r in runs.items()}
    peak = {k: np.max(np.abs(r.error[:, [0, 2]]), axis=0) for k, r in runs.items()}
    with capsys.disabled():
        print(
            f"\ndistinct loops: late RMS e {rms[True]} m (shared: {rms[False]} m), "
            f"peak |e| {peak[True]} m (shared: {peak[False]} m)"
        )
    assert all(np.all(np.isfinite(v)) for v in (*rms.values(), *peak.values()))
    # a sanity bound, not a target: both stay below 1 mm once the first transients are over
    for r in runs.values():
        assert np.max(np.abs(r.error[r.time >= 5.0][:, [0, 2]])) < 1e-3
