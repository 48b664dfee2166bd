"""The results table's format (docs/sweep.md, "The results table"): columns `run_id, index, status,
error, wall_time, worker`, then the parameters as the spec writes them (fixed, case, grid, sample,
`stop_time`, `step_size`), then the metrics; rows sorted by run index; Booleans `true`/`false`,
arrays JSON lists, floats that round-trip exactly; `run_id` 16 hex digits."""

from __future__ import annotations

import csv
import json
import re
import textwrap

from escmrac.masters.sweep.runner import ResultsTable, table_columns
from escmrac.masters.sweep.spec import load_spec


def test_columns_rows_and_cells_are_as_documented(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        textwrap.dedent("""
        [sweep]
        engine = "monolithic"
        stop_time = 0.5
        [parameters]
        "EscMracController.c[0]" = 0.25
        [grid]
        "ContactEnvironment.k_e" = [1.0, 2.0]
        [sample]
        method = "random"
        count = 2
        seed = 0
        [sample.ranges]
        "ContactEnvironment.d_e" = { low = 0.2, high = 0.4 }
        [[case]]
        "EscMracController.mimo" = true
        [[case]]
        "EscMracController.mimo" = false
        [metrics]
        compute = ["rms"]
        windows = { all = { start = 0.0 } }
        """)
    )
    spec = load_spec(path)
    cols = table_columns(spec)
    assert cols == [
        *("run_id", "index", "status", "error", "wall_time", "worker"),
        *("EscMracController.c[0]", "EscMracController.mimo", "ContactEnvironment.k_e"),
        *("ContactEnvironment.d_e", "stop_time", "step_size"),
        *("rms_e1_all", "rms_e2_all", "rms_e_all", "diverged"),
    ]
    runs = spec.runs()
    assert all(re.fullmatch(r"[0-9a-f]{16}", r.run_id) for r in runs)
    table = ResultsTable(tmp_path / "results.csv", cols)
    exact = [0.1 + 0.2, 1 / 3, 1e-300, 2.0**-1074]  # floats whose shortest text is long or tiny
    for run in reversed(runs):  # rows arrive in any order
        table.add(
            {
                "run_id": run.run_id,
                "index": run.index,
                **run.display,
                "status": "ok",
                "error": "",
                "wall_time": exact[run.index % 4],
                "worker": "w",
                "rms_e1_all": [0.5, exact[1]],  # an array cell
                "diverged": False,
            }
        )
    table.flush(force=True)
    with table.path.open(newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == cols
    body = [dict(zip(cols, r)) for r in rows[1:]]
    assert [int(r["index"]) for r in body] == list(range(len(runs)))  # sorted by run index
    assert [r["EscMracController.mimo"] for r in body] == ["true"] * 4 + ["false"] * 4
    assert {r["diverged"] for r in body} == {"false"}
    assert all(float(r["wall_time"]) == exact[i % 4] for i, r in enumerate(body))  # round-trips exactly
    assert all(json.loads(r["rms_e1_all"]) == [0.5, exact[1]] for r in body)
