"""Summary plots of a results table: the aggregates they show, from a table written and read back
through the sweep's own CSV code."""

from __future__ import annotations

import math

import numpy as np
import pytest

from escmrac.masters.sweep.runner import ResultsTable, read_table
from escmrac.masters.sweep.plots import diverged_share, late_rms_grid, summary_plots

K, D, M, G = (
    "ContactEnvironment.k_e",
    "ContactEnvironment.d_e",
    "EscMracController.mimo",
    "EscMracController.g",
)


@pytest.fixture
def table(tmp_path):
    cols = ["run_id", "index", "status", "error", K, D, M, G, "rms_e_late"]
    t = ResultsTable(tmp_path / "results.csv", cols)
    i = 0
    for k in (1.0, 2.0):
        for d in (0.5, 1.5):
            for mimo in (True, False):
                for g in (1e8, 1e9, 1e10):
                    diverged = g == 1e10 and (not mimo or k == 2.0)
                    # rms = k + 10 d + (0 MIMO, 100 SISO) + log10 g
                    rms = math.inf if diverged else k + 10 * d + (0 if mimo else 100) + math.log10(g)
                    t.add(
                        {
                            "run_id": f"r{i}",
                            "index": i,
                            "status": "diverged" if diverged else "ok",
                            "error": "",
                            K: k,
                            D: d,
                            M: mimo,
                            G: g,
                            "rms_e_late": rms,
                        }
                    )
                    i += 1
    t.add(
        {
            "run_id": "bad",
            "index": i,
            "status": "error",
            "error": "ValueError: x",
            K: 1.0,
            D: 0.5,
            M: True,
            G: 1e8,
            "rms_e_late": None,
        }
    )
    t.flush(force=True)
    return t.path


def test_late_rms_grid_is_the_median_of_ok_runs(table):
    rows = read_table(table)
    assert rows[0][M] is True and rows[0][K] == 1.0 and rows[-1]["rms_e_late"] == ""
    ks, ds, grids = late_rms_grid(rows)
    assert ks == [1.0, 2.0] and ds == [0.5, 1.5]
    mimo, counts = grids[True]
    # (k=1, d=0.5): ok runs at g = 1e8, 1e9, 1e10 -> median of log10 g = 9
    assert mimo[0, 0] == pytest.approx(1 + 5 + 9) and counts[0, 0] == 3
    # (k=2, d=1.5): g = 1e10 diverged -> median of 8, 9 = 8.5
    assert mimo[1, 1] == pytest.approx(2 + 15 + 8.5) and counts[1, 1] == 2
    siso, counts = grids[False]
    assert siso[1, 0] == pytest.approx(1 + 15 + 100 + 8.5) and np.all(counts == 2)


def test_diverged_share_over_g(table):
    column, shares = diverged_share(read_table(table))
    assert column == G
    gs, mimo = shares[True]
    assert gs == [1e8, 1e9, 1e10] and mimo == [0.0, 0.0, 0.5]  # the error run is not "finished"
    assert shares[False][1] == [0.0, 0.0, 1.0]


@pytest.mark.slow
def test_summary_plots_write_both_pngs(table, tmp_path):
    paths = summary_plots(table, tmp_path)
    assert sorted(p.name for p in paths) == ["diverged_share_over_g.png", "late_rms_mimo_siso.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_plots_need_their_columns(tmp_path):
    t = ResultsTable(tmp_path / "results.csv", ["run_id", "index", "status", "rms_e_late"])
    t.add({"run_id": "a", "index": 0, "status": "ok", "rms_e_late": 1.0})
    t.flush(force=True)
    rows = read_table(t.path)
    with pytest.raises(ValueError, match="needs ContactEnvironment.k_e"):
        late_rms_grid(rows)
    with pytest.raises(ValueError, match="needs the gain g"):
        diverged_share(rows)
    assert summary_plots(t.path, tmp_path) == []


@pytest.mark.slow
def test_the_plots_module_writes_beside_the_table_by_default(table, capsys):
    """docs/sweep.md: `python -m escmrac.masters.sweep.plots DIR/results.csv` writes the plots into
    DIR, as `--plots` does."""
    from escmrac.masters.sweep.plots import main

    assert main([str(table)]) == 0
    names = {"diverged_share_over_g.png", "late_rms_mimo_siso.png"}
    assert {p.name for p in table.parent.iterdir() if p.suffix == ".png"} == names
    assert sorted(capsys.readouterr().out.split()) == sorted(str(table.parent / n) for n in names)


def test_the_plots_module_exits_1_with_one_line_on_a_missing_table(tmp_path, capsys):
    from escmrac.masters.sweep.plots import main

    assert main([str(tmp_path / "nowhere.csv")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("python -m escmrac.masters.sweep.plots: error:"), err
