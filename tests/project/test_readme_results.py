"""The README's results table (default scenario, h = 1 ms, 20 s) pinned to the code within 1 %.

The figures are read from README.md itself, so the test fails when either the code or the
document drifts. The metrics are written out here in plain numpy (|e| = Euclidean norm of
[e1, e2], RMS over t ≥ 15 s), not taken from escmrac.masters.results.metrics.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[2] / "README.md"
ROWS = {
    "MIMO ESC-MRAC": "mimo",
    "SISO ESC-MRAC": "siso",
    "fixed law (8)–(9), true parameters, no dither": "fixed",
}
NUMBER = r"([0-9.]+e-[0-9]+) m"


def readme_table() -> dict[str, tuple]:
    """{run: (peak, rms or None, ratio or None)} from the '## Results on the default scenario' table."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Results on the default scenario", 1)[1].split("\n## ", 1)[0]
    out = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] in ROWS:
            peak = float(re.fullmatch(NUMBER, cells[1]).group(1))
            rms = re.match(NUMBER, cells[2])
            ratio = re.search(r"\(([0-9.]+) × MIMO\)", cells[2])
            out[ROWS[cells[0]]] = (
                peak,
                float(rms.group(1)) if rms else None,
                float(ratio.group(1)) if ratio else None,
            )
    assert set(out) == set(ROWS.values()), f"README results table rows changed: {sorted(out)}"
    return out


def peak_and_rms(tr):
    e = tr.state[:, [0, 2]] - tr.ref_state[:, [0, 2]]
    norm2 = e[:, 0] ** 2 + e[:, 1] ** 2
    last = tr.time >= 20.0 - 5.0
    return float(np.sqrt(norm2.max())), float(np.sqrt(norm2[last].mean()))


@pytest.mark.slow
def test_readme_results_table_is_what_the_code_gives(monolithic_run):
    table = readme_table()
    measured = {name: peak_and_rms(monolithic_run(name)) for name in table}
    for name, (peak, rms, ratio) in table.items():
        assert measured[name][0] == pytest.approx(peak, rel=0.01), (name, "peak", measured[name][0])
        if rms is not None:
            assert measured[name][1] == pytest.approx(rms, rel=0.01), (name, "rms", measured[name][1])
        if ratio is not None:
            assert measured[name][1] / measured["mimo"][1] == pytest.approx(ratio, rel=0.01), (name, "ratio")
