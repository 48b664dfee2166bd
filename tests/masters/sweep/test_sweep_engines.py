"""The two sweep engines give the same row for the same run: the monolithic loop (through the
MONOLITHIC_TABLE mapping and the SSP's parameter set) and the co-simulation master on the FMUs.
Run in-process with `execute_run` (the Dask side is covered by test_sweep_local/cluster)."""

from __future__ import annotations

import textwrap

import pytest

from escmrac.masters.sweep.runner import execute_run
from escmrac.masters.sweep.spec import load_spec

METRIC_PREFIXES = ("rms_", "peak_", "settling", "final_J", "u_rms", "u_peak")


def rows(tmp_path, engine, ssp, parameter_set, grid):
    spec = tmp_path / f"{engine}.toml"
    spec.write_text(
        textwrap.dedent(f"""
        [sweep]
        engine = "{engine}"
        ssp = "{ssp}"
        parameter_set = "{parameter_set}"
        stop_time = 1.6
        [grid]
        """)
        + grid
    )
    s = load_spec(spec)
    return [execute_run(r, s.ssp_bytes) for r in s.runs()]


@pytest.mark.slow
@pytest.mark.parametrize(
    "system, parameter_set, grid, n_runs",
    [
        ("built_ssp", "siso", '"ContactEnvironment.k_e" = [1.0, 3.0]\n"EscMracController.q[2]" = [0.1]\n', 2),
        (
            "built_ssp",
            "paper-simulation",
            '"EscMracController.auto_phi" = [false]\n"EscMracController.phi[0]" = [0.3]\n',
            1,
        ),
        ("built_ssp_unilateral", "paper-simulation", '"ContactEnvironment.depth_scale" = [1e-3, 3e-3]\n', 2),
    ],
)
def test_monolithic_rows_equal_cosim_rows(tmp_path, request, system, parameter_set, grid, n_runs):
    ssp = request.getfixturevalue(system)
    mono = rows(tmp_path, "monolithic", ssp, parameter_set, grid)
    cosim = rows(tmp_path, "cosim", ssp, parameter_set, grid)
    assert len(mono) == len(cosim) == n_runs  # the grid's product
    for m, c in zip(mono, cosim):
        assert m["status"] == c["status"] == "ok", (m["error"], c["error"])
        keys = [k for k in m if k.startswith(METRIC_PREFIXES)]
        assert len(keys) >= 15
        for k in keys:
            assert m[k] == pytest.approx(c[k], rel=1e-9, abs=1e-15), k
        assert m["rms_e_all"] > 1e-7


def test_monolithic_on_an_ssp_refuses_names_it_cannot_map(tmp_path, built_ssp_unilateral):
    # the unilateral contact is ours; a parameter the loop cannot take is refused by name
    spec = tmp_path / "bad.toml"
    spec.write_text(
        textwrap.dedent(f"""
        [sweep]
        engine = "monolithic"
        ssp = "{built_ssp_unilateral}"
        stop_time = 1.0
        [grid]
        "Plant.x_start[1]" = [0.0, 1e-3]
        """)
    )
    with pytest.raises(
        ValueError, match=r"\[grid\] 'Plant.x_start\[1\]': the monolithic engine .* cannot set"
    ):
        load_spec(spec)
