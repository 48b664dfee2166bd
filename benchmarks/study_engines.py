"""`escmrac study`'s two engines on the same runs: how far the native FMUs through the master are
from the pure numpy loop `simulate_device_loop`, and what each run costs.

    python benchmarks/study_engines.py [--scenarios 12] [--stop-time 20]

For the shipped paper-mimo set, the shipped PD and the three shipped study sets
(`controllers/experiment.py` STUDY_SETS), each on the nominal scenario and the first
``scenarios − 1`` held-out scenarios of examples/study_device.toml (material, friction, noise and
0–2 steps of delay), one run per engine (`comparison.run_case`, in this process, no Dask):
the largest |Δe1|, |Δe2| at any sample [m], the largest difference of any metric of
`comparison.metrics` [m], how many runs both engines call diverged or not alike, and the mean wall
time per run of each engine. The native FMUs are built (or taken from the cache of `escmrac
build`) into a temporary folder. The last line is JSON.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from escmrac.controllers.experiment import STUDY_SETS
from escmrac.masters.studies import comparison
from escmrac.masters.studies.study import native_archive
from escmrac.masters.studies.study_spec import load_study_spec

SPEC = Path(__file__).resolve().parents[1] / "examples" / "study_device.toml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", type=int, default=12, help="nominal + held-out scenarios per set")
    ap.add_argument("--stop-time", type=float, default=20.0, help="s")
    args = ap.parse_args(argv)
    spec = load_study_spec(SPEC)
    scenarios = [comparison.nominal_scenario(spec.seed)]
    scenarios += comparison.draw_scenarios(spec.spreads, spec.held_out, spec.seed)[: args.scenarios - 1]
    sets = {"paper-mimo": ("mimo", {}, {}), "pd-shipped": ("pd", {}, {}), **STUDY_SETS}
    with tempfile.TemporaryDirectory() as tmp:
        archive = native_archive(Path(tmp))
        system = {"sha256": hashlib.sha256(archive.read_bytes()).hexdigest(), "path": str(archive)}
        base = {
            "device": spec.device,
            "stop_time": args.stop_time,
            "step_size": spec.step_size,
            "contact": spec.contact,
            "late": min(spec.late, args.stop_time),
            "diverged": spec.diverged,
            "system": system,
            "series": True,
        }
        worst_e = worst_metric = 0.0
        runs = unlike = 0
        wall = {"native": 0.0, "loop": 0.0}
        print(f"{'set':>12} {'delay':>5} {'diverged':>8} {'max |Δe| [m]':>12} {'max |Δmetric| [m]':>17}")
        for name, (kind, values, fixed) in sets.items():
            for scenario in scenarios:
                case = {**base, "kind": kind, "values": values, "fixed": fixed, "scenario": scenario}
                out = {}
                for engine in wall:
                    t0 = time.perf_counter()
                    out[engine] = comparison.run_case({**case, "engine": engine})
                    wall[engine] += time.perf_counter() - t0
                a, b = out["native"], out["loop"]
                runs += 1
                unlike += a["diverged"] != b["diverged"]
                de = max(float(np.max(np.abs(a["series"][k] - b["series"][k]))) for k in ("e1", "e2"))
                dm = max(abs(a[k] - b[k]) for k in [*comparison.METRICS, "objective"])
                worst_e, worst_metric = max(worst_e, de), max(worst_metric, dm)
                delay = scenario.get("delay_steps", 0)
                print(f"{name:>12} {delay:>5} {str(b['diverged']):>8} {de:>12.3g} {dm:>17.3g}", flush=True)
    print(
        json.dumps(
            {
                "runs": runs,
                "max_abs_error_difference_m": worst_e,
                "max_metric_difference_m": worst_metric,
                "diverged_unlike": unlike,
                "native_s_per_run": wall["native"] / runs,
                "loop_s_per_run": wall["loop"] / runs,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
