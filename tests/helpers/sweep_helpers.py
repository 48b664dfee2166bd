"""Shared by the sweep tests: independent metric formulas (plain numpy, not escmrac's metrics module) for a
trajectory run alone, and the comparison of a results row against them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from escmrac import cli
from escmrac.masters.monolithic import Scenario, simulate
from escmrac.masters.sweep.runner import RECORD

LAST = 0.25  # s: the "late" window of the test specs

WINDOWS = f"""
[metrics.windows]
all = {{ start = 0.0 }}
late = {{ last = {LAST} }}
"""


def fault_spec(folder, stop_time, k_values=(1.0, 2.0, 3.0, 4.0), invalid=True):
    """A monolithic spec: one ok run per k_e, [one invalid parameter], one run killing its worker."""
    cases = "".join(f'[[case]]\n"ContactEnvironment.k_e" = {k}\n' for k in k_values)
    if invalid:  # the controller refuses a NaN frequency
        cases += '[[case]]\n"EscMracController.omega[0]" = nan\n'
    cases += '[[case]]  # test-only hook: os._exit in the worker process\nfault_injection = "exit"\n'
    spec = folder / "faults.toml"
    spec.write_text(f'[sweep]\nengine = "monolithic"\nstop_time = {stop_time}\n' + cases + WINDOWS)
    return spec


def independent_metrics(time, state, ref_state, u_steps, j_steps) -> dict:
    """Metrics of one run written out in numpy (not escmrac's metrics module); u, J of steps k = 0..N-1.

    |e| = sqrt(e1² + e2²) with e_i = x_i − x_i*; "late" = the last LAST seconds; RMS over samples.
    """
    time, state, ref_state = np.asarray(time), np.asarray(state), np.asarray(ref_state)
    e1, e2 = state[:, 0] - ref_state[:, 0], state[:, 2] - ref_state[:, 2]
    late = time >= time[-1] - LAST - 1e-9
    u = np.asarray(u_steps)
    return {
        "rms_e_late": float(np.sqrt(np.mean((e1**2 + e2**2)[late]))),
        "rms_e1_late": float(np.sqrt(np.mean(e1[late] ** 2))),
        "rms_e2_late": float(np.sqrt(np.mean(e2[late] ** 2))),
        "peak_e_all": float(np.sqrt(np.max(e1**2 + e2**2))),
        "rms_e_all": float(np.sqrt(np.mean(e1**2 + e2**2))),
        "final_J": float(j_steps[-1]),
        "u_rms_1": float(np.sqrt(np.mean(u[:, 0] ** 2))),
        "u_rms_2": float(np.sqrt(np.mean(u[:, 1] ** 2))),
    }


def assert_row_matches(row: dict, expected: dict, rel: float = 1e-12):
    assert row["status"] == "ok", row.get("error")
    for key, value in expected.items():
        assert row[key] == pytest.approx(value, rel=rel, abs=1e-300), key
    assert expected["rms_e_late"] > 1e-7  # the runs really track a moving reference


def escmrac_run_alone(ssp, out, stop_time, start_values: dict, parameter_set=None) -> dict:
    """`escmrac run` of one system alone, and the independent metrics of what it recorded."""
    args = ["run", str(ssp), "--stop-time", str(stop_time), "--record", *RECORD, "-o", str(out), "-q"]
    if parameter_set:
        args += ["-p", parameter_set]
    for name, value in start_values.items():
        text = ("true" if value else "false") if isinstance(value, bool) else repr(value)
        args += ["-s", f"{name}={text}"]
    assert cli.main(args) == 0
    d = np.load(out / "results.npz")
    col = lambda names: np.column_stack([d[n] for n in names])  # noqa: E731
    # recorded after each macro step: the controller still holds u_k (and J_k) at t_k+1
    return independent_metrics(
        d["time"], col(RECORD[:4]), col(RECORD[4:8]), col(RECORD[8:10])[1:], d[RECORD[10]][1:]
    )


def simulate_alone(stop_time, mimo=True, **scenario) -> dict:
    """The monolithic loop of one run alone, and its independent metrics."""
    sc = Scenario(stop_time=stop_time, **scenario)
    sc.controller.mimo = mimo
    tr = simulate(sc)
    return independent_metrics(tr.time, tr.state, tr.ref_state, tr.u[:-1], tr.cost[:-1])


def example_spec(folder, native_ssp) -> Path:
    """examples/sweep.toml copied into ``folder/examples/`` beside ``folder/build/ssp/
    engraving_native.ssp`` (a copy of ``native_ssp``): the example as written, its archive where
    `escmrac build` puts it relative to the example."""
    import shutil

    repo = Path(__file__).resolve().parents[2]
    (folder / "examples").mkdir(parents=True, exist_ok=True)
    (folder / "build" / "ssp").mkdir(parents=True, exist_ok=True)
    shutil.copy(native_ssp, folder / "build" / "ssp" / "engraving_native.ssp")
    return Path(shutil.copy(repo / "examples" / "sweep.toml", folder / "examples" / "sweep.toml"))
