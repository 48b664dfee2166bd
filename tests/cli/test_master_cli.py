"""`escmrac run` and `escmrac demo` on the real engraving system: outputs, exit codes, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from escmrac.masters.results.files import read_csv, read_results

CLI_HELP_DEMO = [sys.executable, "-m", "escmrac.cli", "demo", "--help"]


def cli(*args) -> int:
    from escmrac.cli import main

    return main([str(a) for a in args])


@pytest.mark.parametrize("cmd", ["run", "demo"])
def test_help_exits_0(cmd):
    p = subprocess.run([sys.executable, "-m", "escmrac.cli", cmd, "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "usage: escmrac" in p.stdout and p.stderr == ""


def test_usage_error_exits_2():
    p = subprocess.run(
        [sys.executable, "-m", "escmrac.cli", "run", "x.ssp", "--algorithm", "newton"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "invalid choice" in p.stderr


@pytest.mark.slow
def test_run_writes_results_metadata_and_figure(built_ssp, tmp_path, capsys):
    out = tmp_path / "res"
    assert (
        cli(
            "run",
            built_ssp,
            "-p",
            "paper-simulation",
            "--stop-time",
            "0.5",
            "-o",
            out,
            "--plot",
            "-q",
            "--record",
            "Plant.x1",
            "Plant.x2",
            "--output-interval",
            "0.01",
            "--csv",
        )
        == 0
    )
    assert sorted(p.name for p in out.iterdir()) == ["fig3.png", "results.csv", "results.json", "results.npz"]
    t, cols = read_csv(out / "results.csv")
    assert np.allclose(t, np.arange(51) * 0.01, rtol=0, atol=1e-15)
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["time", "Plant.x1", "Plant.x2"]  # --plot adds the figure's variables after
    assert "ReferenceModel.x1_ref" in header
    meta = json.loads((out / "results.json").read_text())
    assert meta["status"] == "completed" and meta["parameter_set"] == "paper-simulation"
    assert meta["ssp"] == str(built_ssp.resolve()) and meta["steps_completed"] == 500
    assert meta["versions"]["fmpy"] == "0.3.32" and meta["wall_time_s"] > 0
    assert meta["units"]["time"] == "s" and meta["units"]["Plant.x1"] == "m"  # from the SSD's connectors
    assert (out / "fig3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "500 steps to t = 0.5 s" in capsys.readouterr().out


def test_unknown_parameter_set_is_one_line_exit_1_nothing_written(built_ssp, tmp_path, capsys):
    out = tmp_path / "res"
    assert cli("run", built_ssp, "-p", "no-such-set", "-o", out, "-q") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("escmrac run: error:") and "no-such-set" in err[0]
    assert not out.exists()


def test_bad_start_value_names_component_and_variable(built_ssp, tmp_path, capsys):
    out = tmp_path / "res"
    assert cli("run", built_ssp, "-s", "Plant.nope=1", "-o", out, "-q", "--stop-time", "0.01") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "component Plant: no variable 'nope'" in err[0]
    assert (
        cli("run", built_ssp, "-s", "EscMracController.mimo=maybe", "-o", out, "-q", "--stop-time", "0.01")
        == 1
    )
    assert "not a Boolean" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_start_value_changes_the_run(built_ssp, tmp_path):
    # a stiffer environment pushes the tool out of the surface: x1 ends smaller
    base, stiff = tmp_path / "base", tmp_path / "stiff"
    args = ["-p", "paper-simulation", "--stop-time", "3", "-q", "--record", "Plant.x1"]
    assert cli("run", built_ssp, *args, "-o", base) == 0
    assert cli("run", built_ssp, *args, "-o", stiff, "-s", "ContactEnvironment.k_e=200") == 0
    _, a = read_results(base / "results.npz")
    _, b = read_results(stiff / "results.npz")
    assert b["Plant.x1"][-1] < a["Plant.x1"][-1]
    assert json.loads((stiff / "results.json").read_text())["start_values"]["ContactEnvironment.k_e"] == "200"


def test_missing_file_is_one_line(tmp_path, capsys):
    assert cli("run", tmp_path / "nothing.ssp", "-o", tmp_path / "o", "-q") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing.ssp" in err[0] and "Traceback" not in err[0]


@pytest.mark.long
@pytest.mark.slow
def test_demo_writes_results_and_both_figures(tmp_path, capsys):
    out, build = tmp_path / "demo", tmp_path / "build"
    assert cli("demo", "-o", out, "--build-dir", build, "-q") == 0
    names = sorted(p.name for p in out.iterdir())
    runs = ["experiment_mimo", "experiment_siso", "fig3", "mimo", "siso"]
    figures = [
        "estimates.png",
        "fig3.png",
        "fig5a.png",
        "fig5b.png",
        "fig5c.png",
        "simulation_mimo_vs_siso.png",
    ]
    assert names == sorted(figures + [f"{r}.{x}" for r in runs for x in ("csv", "json", "npz")])
    # escmrac demo --help says what it builds and writes, every file of it
    help_text = " ".join(subprocess.run(CLI_HELP_DEMO, capture_output=True, text=True).stdout.split())
    assert "two SSP archives, engraving.ssp and engraving_device.ssp" in help_text, help_text
    assert "<run>.npz, <run>.csv and <run>.json" in help_text and all(r in help_text for r in runs + figures)
    for f in figures:
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (build / "ssp" / "engraving.ssp").is_file() and (build / "fmus" / "Plant.fmu").is_file()
    mimo = json.loads((out / "mimo.json").read_text())
    siso = json.loads((out / "siso.json").read_text())
    assert mimo["parameter_set"] == "paper-simulation" and siso["parameter_set"] == "siso"
    assert mimo["status"] == siso["status"] == "completed" and mimo["steps_completed"] == 20000
    # the paper's claim (Fig. 5(c)): MIMO tracks better than SISO, here at the end of the task
    t, m = read_csv(out / "mimo.csv")
    _, s = read_csv(out / "siso.csv")
    late = t >= 15.0
    e = {
        name: np.hypot(
            d["ReferenceModel.x1_ref"] - d["Plant.x1"], d["ReferenceModel.x2_ref"] - d["Plant.x2"]
        )[late]
        for name, d in (("mimo", m), ("siso", s))
    }
    assert np.sqrt(np.mean(e["mimo"] ** 2)) < np.sqrt(np.mean(e["siso"] ** 2))
    assert "fig5c.png" in capsys.readouterr().out
    # every run records the ten estimates; the Fig. 3 run starts 1 mm off and ends below 0.1 mm
    t3, f3 = read_csv(out / "fig3.csv")
    assert all(f"EscMracController.a_hat[{j}]" in f3 for j in range(10))
    e3 = np.abs(
        np.column_stack(
            [f3["ReferenceModel.x1_ref"] - f3["Plant.x1"], f3["ReferenceModel.x2_ref"] - f3["Plant.x2"]]
        )
    )
    assert np.allclose(e3[0], 1e-3) and np.all(e3[t3 >= 15.0] < 1e-4)
