"""How long writing a run's result set takes, per format: 2 M samples × 31 columns by default.

The result set `escmrac run` writes by default (``results.npz`` + ``results.json``, one
`escmrac.masters.results.files.write_results` call with ``DEFAULT_FORMATS``), then each format
alone (NPZ; CSV, which ``--csv`` adds), into a temporary folder on the same file system as
``--dir``; random float64 columns named like the engraving system's (``time`` + 30 outputs).
Each figure is the best of ``--repeats`` writes [s], all printed side by side:

    python benchmarks/result_files.py [--samples 2000000] [--columns 31] [--repeats 3] [--dir /tmp]

CSV at 2 M samples takes minutes; ``--csv-samples`` (default 200 000) writes it on fewer samples
and scales the time linearly (said so in the output). The last line is JSON: default_format_s,
npz_s, csv_s (csv_s_measured and csv_samples for the figure behind it), samples, columns, mb.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time

import numpy as np


class _Result:
    def __init__(self, time_, values):
        self.time, self.values = time_, values
        self.metadata = {"status": "completed"}


def _result(samples: int, columns: int) -> _Result:
    rng = np.random.default_rng(0)
    t = np.arange(samples) * 1e-3
    values = {f"Component{i % 6}.y{i}": rng.standard_normal(samples) for i in range(columns - 1)}
    return _Result(t, values)


def _best(write, repeats: int, parent: str) -> float:
    best = float("inf")
    for _ in range(repeats):
        folder = tempfile.mkdtemp(prefix="escmrac-result-bench-", dir=parent)
        try:
            t0 = time.perf_counter()
            write(folder)
            best = min(best, time.perf_counter() - t0)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=2_000_000)
    ap.add_argument("--columns", type=int, default=31, help="time included (default 31)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--csv-samples", type=int, default=200_000, help="samples of the CSV write (scaled)")
    ap.add_argument("--dir", default=tempfile.gettempdir(), help="where to write (default: the temp dir)")
    args = ap.parse_args(argv)

    from escmrac.masters.results.files import DEFAULT_FORMATS, write_results

    res = _result(args.samples, args.columns)
    units = {k: "m" for k in res.values}
    default = _best(lambda d: write_results(res, d, units=units), args.repeats, args.dir)
    npz = _best(lambda d: write_results(res, d, formats=("npz",)), args.repeats, args.dir)
    n_csv = min(args.csv_samples, args.samples)
    small = _result(n_csv, args.columns)
    csv_measured = _best(lambda d: write_results(small, d, formats=("csv",)), 1, args.dir)
    csv = csv_measured * args.samples / n_csv
    mb = args.samples * args.columns * 8 / 1e6
    print(
        f"writing {args.samples} samples × {args.columns} columns ({mb:.0f} MB of float64), best of "
        f"{args.repeats} [s]; load {os.getloadavg()[0]:.2f}:"
    )
    print(f"{'default set (' + '+'.join(DEFAULT_FORMATS) + ' + json)':28s}{'npz':>10s}{'csv':>10s}")
    scaled = "" if n_csv == args.samples else f"   (csv: {csv_measured:.2f} s for {n_csv} samples, scaled)"
    print(f"{default:28.2f}{npz:10.2f}{csv:10.1f}{scaled}")
    print(
        json.dumps(
            {
                "default_format_s": default,
                "npz_s": npz,
                "csv_s": csv,
                "csv_s_measured": csv_measured,
                "csv_samples": n_csv,
                "samples": args.samples,
                "columns": args.columns,
                "mb": mb,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
