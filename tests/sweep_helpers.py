"""Shared by the sweep tests: independent metric formulas (escmrac.masters.metrics + numpy) for a
trajectory run alone, and the comparison of a results row against them."""

from __future__ import annotations

import numpy as np
import pytest

from escmrac.masters import metrics as base_metrics

LAST = 0.25  # s: the "late" window of the test specs

WINDOWS = f"""
[metrics.windows]
all = {{ start = 0.0 }}
late = {{ last = {LAST} }}
"""


def independent_metrics(time, state, ref_state, u_steps, j_steps) -> dict:
    """Metrics of one run from the lead's metric functions; u, J of the steps k = 0..N-1."""
    e = base_metrics.position_errors(state, ref_state)
    start = time[-1] - LAST - 1e-9
    return {
        "rms_e_late": base_metrics.rms_error(time, e, start=start),
        "rms_e1_late": base_metrics.rms_error(time, e[:, [0]], start=start),
        "rms_e2_late": base_metrics.rms_error(time, e[:, [1]], start=start),
        "peak_e_all": base_metrics.peak_error(time, e),
        "rms_e_all": base_metrics.rms_error(time, e),
        "final_J": float(j_steps[-1]),
        "u_rms_1": float(np.sqrt(np.mean(np.asarray(u_steps)[:, 0] ** 2))),
        "u_rms_2": float(np.sqrt(np.mean(np.asarray(u_steps)[:, 1] ** 2))),
    }


def assert_row_matches(row: dict, expected: dict, rel: float = 1e-12):
    assert row["status"] == "ok", row.get("error")
    for key, value in expected.items():
        assert row[key] == pytest.approx(value, rel=rel, abs=1e-300), key
    assert expected["rms_e_late"] > 1e-7  # the runs really track a moving reference
