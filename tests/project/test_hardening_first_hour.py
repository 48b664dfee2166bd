"""What a new user trips over in the first hour (issue 13): every FMU `escmrac build` writes is
listed, the tracking metrics say what |e| is and land in results.json, Fig. 3 names the controller
and uses one unit per quantity, the emulator's --help default, the local Dask cluster on loopback,
the README outputs ignored by git, and the example sweep showing its trade-off without divergence."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from escmrac.masters.results.files import read_results

REPO = Path(__file__).resolve().parents[2]


def escmrac(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "escmrac.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


@pytest.mark.slow
def test_build_lists_every_fmu_and_ssp_it_writes(tmp_path):
    out = tmp_path / "fmus"
    p = escmrac("build", "--output", out)
    assert p.returncode == 0, p.stderr
    listed_paths = {line.split(": ", 1)[1] for line in p.stdout.splitlines() if ": /" in line}
    written = {str(f) for f in out.rglob("*.fmu")} | {str(f) for f in (out / "ssp").glob("*.ssp")}
    assert (
        str(out / "ThrustTubeAdapter.fmu") in written
        and str(out / "UnilateralContactEnvironment.fmu") in written
    )
    assert written <= listed_paths, f"written but not listed: {sorted(written - listed_paths)}"


@pytest.mark.slow
def test_run_prints_metrics_with_their_meaning_and_stores_them(built_ssp, tmp_path):
    out = tmp_path / "res"
    p = escmrac("run", built_ssp, "-p", "paper-simulation", "--stop-time", "1.5", "-o", out, "-q")
    assert p.returncode == 0, p.stderr
    assert "norm of the error vector [e1, e2]" in p.stdout and "peak |e|" in p.stdout
    meta = json.loads((out / "results.json").read_text())
    # the stored figures, recomputed from the CSV: |e| is the norm over both directions
    t, cols = read_results(out / "results.npz")
    e = np.column_stack([cols[f"Plant.x{d}"] - cols[f"ReferenceModel.x{d}_ref"] for d in "12"])
    norm = np.sqrt(e[:, 0] ** 2 + e[:, 1] ** 2)
    values = meta["metrics"]["values"]
    assert values["peak_error"] == pytest.approx(norm.max(), rel=1e-12)
    assert values["peak_error"] > np.abs(e).max(axis=0).min()  # not the smaller of the two peaks
    late = t >= t[-1] - 5.0
    assert values["rms_error_last"] == pytest.approx(np.sqrt(np.mean(norm[late] ** 2)), rel=1e-12)
    assert "norm of the error vector" in meta["metrics"]["definitions"]["peak_error"]
    assert f"{values['peak_error'] * 1e3:.4f} mm" in p.stdout
    # a 1.5 s run has no last 5 s: the late window is the whole run, and the labels say so
    assert "RMS |e| last 1.5 s" in p.stdout and "last 5 s" not in p.stdout
    assert "over the last 1.5 s" in meta["metrics"]["definitions"]["rms_error_last"]


def test_fig3_title_names_siso_for_a_siso_run(built_ssp):
    from escmrac.masters.cosim.execution import run_ssp
    from escmrac.masters.results.plots import PLOT_VARIABLES, controller_label

    siso = run_ssp(built_ssp, "siso", stop_time=0.01, record=list(PLOT_VARIABLES))
    mimo = run_ssp(built_ssp, "paper-simulation", stop_time=0.01, record=list(PLOT_VARIABLES))
    assert controller_label(siso) == "SISO ESC-MRAC" and controller_label(mimo) == "MIMO ESC-MRAC"


@pytest.mark.slow
def test_fig3_panels_one_unit_per_quantity_and_a_labelled_initial_marker(built_ssp, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from escmrac.masters.cosim.execution import run_ssp
    from escmrac.masters.results import plots

    r = run_ssp(built_ssp, "siso", stop_time=0.05, record=list(plots.PLOT_VARIABLES))
    figures = []
    monkeypatch.setattr(plt, "close", lambda fig: figures.append(fig))  # keep the figure to inspect it
    plots.figure3(r, tmp_path / "fig3.png")
    fig = figures[0]
    assert fig._suptitle.get_text() == "SISO ESC-MRAC: state tracking"
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert not any("[cm" in lab for lab in labels)
    assert all(lab.endswith("[m]") or lab.endswith("[m/s]") for lab in labels)
    for ax in fig.axes[4:]:  # the error rows: the marker sits at t = 0 and the legend says so
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "initial error (t = 0)" in legend
        marker = [line for line in ax.get_lines() if line.get_label() == "initial error (t = 0)"][0]
        assert list(marker.get_xdata()) == [0.0]


def test_emulator_help_shows_the_default_address_once():
    from escmrac.fmus.hil import protocol

    p = escmrac("thrusttube-emulator", "--help")
    text = " ".join(p.stdout.split())
    assert p.returncode == 0
    assert f"(default 127.0.0.1:{protocol.DEFAULT_PORT};" in text and "127.0.0.1:127.0.0.1" not in text


@pytest.mark.slow
def test_local_sweep_cluster_listens_on_loopback_only():
    from escmrac.masters.sweep.runner import start_client

    client, cluster = start_client(None, 1)
    try:
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        assert "127.0.0.1" in client.dashboard_link
    finally:
        client.close()
        cluster.close()


def test_readme_outputs_are_ignored_and_code_is_not():
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout: .gitignore cannot be asked")
    names = ["sweep-example/results.csv", "my.ssp", "results/demo/mimo.csv", "build/fmus/Plant.fmu"]
    code = ["masters/results/files.py", "masters/results/demo.py", "masters/results/__init__.py"]
    ignored = subprocess.run(
        ["git", "check-ignore", "--no-index", *names, *code], cwd=REPO, capture_output=True, text=True
    ).stdout.split()
    assert sorted(ignored) == sorted(names)


@pytest.mark.slow
def test_example_sweep_shows_the_trade_off_without_divergence_or_warnings(tmp_path, built_native_ssp):
    from sweep_helpers import example_spec

    out = tmp_path / "sweep-example"
    p = escmrac("sweep", example_spec(tmp_path, built_native_ssp[2]), "--output", out, "--workers", "2")
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Warning" not in p.stderr  # numpy overflow warnings would show through the progress bar
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert len(rows) == 36 and {r["status"] for r in rows} == {"ok"}

    def worst_late(mimo, g):
        return max(
            float(r["rms_e_late"])
            for r in rows
            if r["EscMracController.mimo"] == mimo and float(r["EscMracController.g"]) == g
        )

    gs = sorted({float(r["EscMracController.g"]) for r in rows})
    assert worst_late("true", gs[-1]) < worst_late("true", gs[0])  # a larger gain helps MIMO
    assert worst_late("false", gs[-1]) > worst_late("false", gs[1])  # SISO gets worse again
    assert all(worst_late("true", g) < worst_late("false", g) for g in gs)  # MIMO beats SISO
