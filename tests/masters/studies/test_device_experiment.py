"""The experiment of Sec. IV-B on the ThrustTube device model through the master
(engraving_device.ssp): the issue's acceptance figures, and the FMU run against the pure device loop
(masters/studies/experiment.py)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from escmrac.masters.studies import experiment
from escmrac.masters.cosim.execution import run_ssp
from escmrac.masters.structure.systems import EXPERIMENT_SETS, NATIVE_DEVICE_SYSTEM
from escmrac.masters.structure.shipped import SYSTEM_DIR
from escmrac.masters.structure.packer import build_native_ssp, build_ssp


@pytest.fixture(scope="module")
def device_ssp(fmu_dir, tmp_path_factory):
    return build_ssp(
        fmu_dir, tmp_path_factory.mktemp("ssp") / "engraving_device.ssp", SYSTEM_DIR / "engraving_device.ssd"
    )


README = Path(__file__).resolve().parents[3] / "README.md"
#: The windows of the README's experiment table [s]: in contact (the tool engraves), the last 5 s.
CONTACT, LATE = (3.0, 14.0), 15.0


def readme_experiment_table() -> dict[str, list[tuple[float, float]]]:
    """{parameter set: [(peak e1, e2), (contact RMS e1, e2), (late RMS e1, e2)]} in m, as printed
    in the README's "Results of the experiment" table."""
    text = README.read_text().split("## Results of the experiment", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| `([\w-]+)`", line)
        if m:
            pairs = re.findall(r"([\d.]+), ([\d.]+) µm", line)
            rows[m.group(1)] = [(float(a) * 1e-6, float(b) * 1e-6) for a, b in pairs]
    return rows


@pytest.fixture(scope="module")
def native_device_ssp(native_fmus, tmp_path_factory):
    root = next(iter(native_fmus.values())).parents[2]  # <root>/native/fmi<v>/<Name>.fmu
    return build_native_ssp(root, tmp_path_factory.mktemp("native"))[NATIVE_DEVICE_SYSTEM]


@pytest.mark.slow
def test_readme_experiment_table_is_what_the_master_measures(native_device_ssp):
    # the README's figures (every device set, both directions, three statistics, the transient's
    # peak included) rerun through the master on the native twins (the Python FMUs give the same:
    # tests/fmus/native/test_native_device.py)
    table = readme_experiment_table()
    assert set(table) == set(EXPERIMENT_SETS)
    for pset, documented in table.items():
        res = run_ssp(native_device_ssp, parameter_set=pset, stop_time=20.0, step_size=1e-3)
        t = res.time
        e = np.column_stack(
            [
                res["ThrustTubeDevice.x1"] - res["ReferenceModel.x1_ref"],
                res["ThrustTubeDevice.x2"] - res["ReferenceModel.x2_ref"],
            ]
        )
        assert np.all(np.isfinite(e)) and len(t) == 20001
        contact = (t >= CONTACT[0]) & (t <= CONTACT[1])
        measured = [
            np.max(np.abs(e), axis=0),
            np.sqrt(np.mean(e[contact] ** 2, axis=0)),
            np.sqrt(np.mean(e[t >= LATE] ** 2, axis=0)),
        ]
        print(f"\n{pset}: peak, contact RMS, late RMS [µm] {[np.round(m * 1e6, 1) for m in measured]}")
        assert len(documented) == 3
        for doc, got in zip(documented, measured):
            # the README rounds to 0.1 µm (peaks to 1 µm)
            np.testing.assert_allclose(got, doc, rtol=0.01, atol=0.6e-6)


@pytest.mark.slow
def test_device_fmu_run_is_the_pure_device_simulation(device_ssp):
    # the master with the three FMUs reproduces the one-process loop the gain search used
    res = run_ssp(device_ssp, parameter_set="paper-experiment", stop_time=2.0, step_size=1e-3)
    pure = experiment.run(True, stop_time=2.0)
    state = np.column_stack([res[f"ThrustTubeDevice.{n}"] for n in ("x1", "v1", "x2", "v2")])
    np.testing.assert_allclose(state, pure["state"], rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_paper_fig3_starts_at_1_mm_and_falls_below_0_1_mm(built_ssp):
    res = run_ssp(built_ssp, parameter_set="paper-fig3", stop_time=20.0, step_size=1e-3)
    e = np.abs(
        np.column_stack(
            [res["Plant.x1"] - res["ReferenceModel.x1_ref"], res["Plant.x2"] - res["ReferenceModel.x2_ref"]]
        )
    )
    np.testing.assert_allclose(e[0], 1e-3)
    late = res.time >= 15.0
    assert np.all(e[late] < 1e-4)
    assert all(f"EscMracController.a_hat[{j}]" in res.values for j in range(10))  # every run records â


@pytest.mark.long
@pytest.mark.slow
def test_shipped_siso_gains_are_the_documented_search_optimum():
    # the search of masters/studies/experiment.py rerun (seeded: deterministic): its best is what ships
    from escmrac.controllers.experiment import G_SEARCH_RESULT

    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # the 16 seeded runs are independent: two processes use both cores (spawned: no fork of this
    # process's threads); map keeps the order, so the rows are those of the serial search
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        best, rows = experiment.search(False, map=pool.map)
    assert best == G_SEARCH_RESULT["siso"] and len(rows) == len(experiment.G_GRID) ** 2


@pytest.mark.slow
def test_escmrac_run_of_the_device_system_prints_and_stores_the_tracking_figures(
    device_ssp, tmp_path, capsys
):
    # the measured side is ThrustTubeDevice here, not Plant: the figures are still the documented ones
    from escmrac.cli import main

    out = tmp_path / "run"
    assert (
        main(["run", str(device_ssp), "-p", "paper-experiment", "--stop-time", "6", "-q", "-o", str(out)])
        == 0
    )
    printed = capsys.readouterr().out
    assert "peak |e|" in printed and "RMS |e| last 5 s" in printed
    metrics = json.loads((out / "results.json").read_text())["metrics"]["values"]
    data = np.load(out / "results.npz")
    t = data["time"]
    e1 = data["ReferenceModel.x1_ref"] - data["ThrustTubeDevice.x1"]
    e2 = data["ReferenceModel.x2_ref"] - data["ThrustTubeDevice.x2"]
    late = t >= t[-1] - 5.0 - 1e-9
    assert metrics["peak_error"] == pytest.approx(np.max(np.hypot(e1, e2)), rel=1e-12)
    assert metrics["rms_error_last"] == pytest.approx(
        np.sqrt(np.mean(e1[late] ** 2 + e2[late] ** 2)), rel=1e-12
    )
    assert metrics["rms_error_last_1"] == pytest.approx(np.sqrt(np.mean(e1[late] ** 2)), rel=1e-12)
    assert np.max(np.abs(e1)) > 1e-5  # a run that moved
