"""The device experiment of Sec. IV-B (ThrustTube engraving plasticine) and the documented gain search.

The paper gives q, c and ω of MIMO ESC-MRAC and says SISO ESC-MRAC was "tuned, according to
[10], to achieve optimal performance"; it gives no g. Both controllers here share the fixed-gain
PD, β, â(0) and the reference model (controllers.presets ``*_EXPERIMENT``); the compensator gains
g_j (one value for the loops of u1, one for u2) are chosen for each controller by the same grid
search on the pure device simulation (`escmrac.fmus.hil.emulator.simulate_device_loop`, the
device model of the FMU and the emulator), minimising the sum over both directions of the late
(last 5 s) RMS position error. ``python -m escmrac.masters.studies.experiment`` reruns it and prints the
table; the result is shipped as `escmrac.controllers.experiment.G_SEARCH_RESULT` and written into
the parameter sets.
"""

from __future__ import annotations

import itertools
import json
import sys

import numpy as np

from ...controllers import presets
from ...controllers.experiment import G_SEARCH_RESULT, gains, settings  # noqa: F401  (the shipped choice)

#: The search grid: g for the loops of u1 (j = 0..4) × g for the loops of u2 (j = 5..9).
G_GRID = (1e4, 3e4, 1e5, 3e5)
STOP_TIME = 20.0
LATE = 5.0  # s: the late window is the last LATE seconds


def run(mimo: bool, g=None, stop_time: float = STOP_TIME, seed: int = 0) -> dict:
    """One pure device-simulation run (1 ms) of the experiment."""
    from ...fmus.hil.emulator import simulate_device_loop  # start-up time (the emulator's device model)

    return simulate_device_loop(
        settings(mimo, g), stop_time, 1e-3, seed=seed, a_star=presets.A_STAR_EXPERIMENT
    )


def scores(out: dict, late: float = LATE) -> dict:
    """Peak |e_i| and late RMS e_i per direction [m] of one run (e = measured − reference position)."""
    e = out["state"][:, [0, 2]] - out["ref_state"][:, [0, 2]]
    sel = out["time"] >= out["time"][-1] - late
    return {
        "peak": np.max(np.abs(e), axis=0).tolist(),
        "late_rms": np.sqrt(np.mean(e[sel] ** 2, axis=0)).tolist(),
    }


def _row(mimo: bool, g1: float, g2: float) -> dict:
    """One grid point of :func:`search`: the run's scores and its objective."""
    row = {"mimo": mimo, "g_u1": g1, "g_u2": g2, **scores(run(mimo, gains(g1, g2)))}
    row["objective"] = float(sum(row["late_rms"]))
    return row


def search(mimo: bool, grid=G_GRID, log=None, map=map) -> tuple[tuple[float, float], list[dict]]:
    """Grid search over (g_u1, g_u2); returns the best pair and every row.

    ``map``: how the independent, seeded runs are mapped (e.g. a process pool's ``map``, which
    keeps their order); the rows are the same either way.
    """
    pairs = list(itertools.product(grid, grid))
    rows = []
    for row in map(_row, [mimo] * len(pairs), [g1 for g1, _ in pairs], [g2 for _, g2 in pairs]):
        rows.append(row)
        if log:
            print(json.dumps(row), file=log, flush=True)
    best = min(rows, key=lambda r: r["objective"])
    return (best["g_u1"], best["g_u2"]), rows


def main(argv=None) -> int:
    modes = argv or ["mimo", "siso"]
    for mode in modes:
        best, _ = search(mode == "mimo", log=sys.stdout)
        print(f"{mode}: best (g_u1, g_u2) = {best}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(sys.argv[1:]))
