"""Divergence is a failed run (masters/cosim/divergence.py): clear message (quantity, time), samples
kept, non-zero exit, and plotting a failed run never crashes."""

import math

import numpy as np
import pytest

from escmrac.cli import main
from escmrac.masters.cosim.divergence import DivergenceGuard
from escmrac.masters.cosim.execution import RunResult, run_ssp
from escmrac.masters.errors import SimulationError
from escmrac.masters.results.plots import figure3, figure5c


@pytest.mark.slow
def test_sec_iv_b_gains_on_the_sec_iv_a_plant_stop_with_the_quantity_and_time(built_ssp, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["run", str(built_ssp), "-p", "paper-experiment", "-o", str(out), "--plot", "-q"])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    line = next(ln for ln in err.splitlines() if ln.startswith("escmrac run: error: divergence: "))
    assert "Plant." in line and "left the bound" in line and " at t = " in line
    assert (out / "results.partial.json").is_file() and (out / "fig3.partial.png").is_file()
    data = np.load(out / "results.partial.npz")
    t_fail = float(line.split(" at t = ")[1].split(" s")[0])
    assert data["time"][-1] == pytest.approx(t_fail) and 0 < t_fail < 20  # every sample up to the failure


def test_a_state_beyond_its_bound_at_the_start_fails_at_t0(built_ssp):
    with pytest.raises(
        SimulationError, match=r"divergence: Plant\.x1 = 2 m left the bound \|x1\| <= 1 m at t = 0 s"
    ) as info:
        run_ssp(built_ssp, "paper-simulation", stop_time=0.01, start_values={"Plant.x_start[1]": 2.0})
    assert len(info.value.result.time) == 1  # the offending sample is kept


def test_a_velocity_beyond_10_m_per_s_fails_and_one_within_it_runs(built_native_ssp):
    """docs/master.md ("Divergence"): a quantity in m/s beyond ±10 m/s stops the run (on the native
    FMUs: the guard is the master's, whatever the FMUs)."""
    ssp = built_native_ssp[2]
    with pytest.raises(
        SimulationError, match=r"divergence: Plant\.v1 = 10\.5 m/s left the bound \|v1\| <= 10 m/s at t = 0 s"
    ):
        run_ssp(ssp, "paper-simulation", stop_time=0.01, start_values={"Plant.x_start[2]": 10.5})
    # within the bound at t = 0: no refusal (one step: the controller then drives it far beyond)
    run = run_ssp(ssp, "paper-simulation", stop_time=1e-3, start_values={"Plant.x_start[2]": -9.5})
    assert run.complete and run["Plant.v1"][0] == -9.5


def test_non_finite_value_is_named():
    guard = DivergenceGuard()
    guard._names, guard._units = ["Plant.v2"], {"Plant.v2": "m/s"}
    guard._idx, guard._limits, guard._vals = np.array([0]), np.array([10.0]), np.array([math.nan])
    with pytest.raises(SimulationError, match=r"divergence: Plant\.v2 = nan m/s is not finite at t = 0\.5 s"):
        guard.check(500, 0.5)


@pytest.mark.slow
def test_plotting_a_diverged_run_never_crashes(tmp_path):
    t = np.linspace(0, 1, 101)
    values = {}
    for d in "12":
        for q in ("x", "v"):
            v = np.sin(t)
            v[-3:] = (1e307, np.inf, np.nan)
            values[f"Plant.{q}{d}"] = v
            values[f"ReferenceModel.{q}{d}_ref"] = np.zeros_like(t)
    run = RunResult(time=t, values=values, metadata={"status": "failed"})
    assert figure3(run, tmp_path / "f3.png") and (tmp_path / "f3.png").stat().st_size > 0
    assert figure5c(run, run, tmp_path / "f5c.png") and (tmp_path / "f5c.png").stat().st_size > 0


def _execution(variables: dict, values: list[float]):
    """The parts of an execution the guard reads: one component ``C`` with these variables."""
    from types import SimpleNamespace

    keys = [f"C.{name}" for name in variables]
    return SimpleNamespace(
        index={key: i for i, key in enumerate(keys)},
        owner={key: ("C", name) for key, name in zip(keys, variables)},
        slaves={"C": SimpleNamespace(variables=variables)},
        values=np.array(values, float),
    )


def test_the_guard_bounds_real_outputs_only_by_their_own_or_their_types_unit():
    """docs/master.md ("Divergence"): every Real output, bounded by its unit (m, m/s), the unit
    declared on the variable or on its type; inputs, parameters and non-Real outputs are not checked."""
    from types import SimpleNamespace as V

    metre = V(unit="m")
    variables = {
        "x": V(type="Real", causality="output", unit=None, declaredType=metre),  # unit on its type
        "v": V(type="Real", causality="output", unit="m/s", declaredType=None),
        "u": V(type="Real", causality="input", unit="m", declaredType=None),
        "p": V(type="Real", causality="parameter", unit="m", declaredType=None),
        "n": V(type="Integer", causality="output", unit=None, declaredType=None),
        "e": V(type="Real", causality="output", unit=None, declaredType=None),  # no unit: finite only
    }
    guard = DivergenceGuard()
    ex = _execution(variables, [0.5, 9.0, 5.0, 5.0, 10**6, 1e300])
    guard.start(ex, 10)
    idx, bounds = guard.kernel_bounds()
    assert list(idx) == [0, 1, 5] and list(bounds) == [1.0, 10.0, np.inf]
    guard.check(1, 1e-3)  # u and p beyond 1 m, n beyond anything: not checked
    ex.values[0] = -1.5
    with pytest.raises(
        SimulationError, match=r"divergence: C\.x = -1\.5 m left the bound \|x\| <= 1 m at t = 0\.002 s"
    ):
        guard.check(2, 2e-3)
