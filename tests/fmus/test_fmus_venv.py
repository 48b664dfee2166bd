"""The FMUs run where only Python, numpy and fmpy are installed (not this project, not scipy).

A fresh virtual environment gets numpy and fmpy from PyPI; a driver script steps every FMU
there and here (where escmrac is installed), and both must agree to 1e-12 (relative).
"""

from __future__ import annotations

import sys

import pytest
from venv_driver import DRIVER, run_driver

from escmrac.fmus.toolchain.build import build_fmus


@pytest.mark.slow
def test_fmus_run_in_a_fresh_venv_with_only_numpy_and_fmpy(minimal_python, tmp_path):
    fmu_dir = tmp_path / "fmus"
    build_fmus(fmu_dir)
    python = minimal_python
    script = tmp_path / "drive.py"
    script.write_text(DRIVER)
    work = tmp_path / "work"
    work.mkdir()
    there = run_driver(python, script, fmu_dir, work)
    assert there["before"] == {"escmrac": False, "scipy": False, "pythonfmu": False}
    assert there["scipy_loaded"] is False
    assert there["escmrac_file"] is None  # the FMUs ran their bundles (escmrac_<hash>), not "escmrac"
    assert there["bundles"] and all("resources" in f for f in there["bundles"])
    assert sorted(there["outputs"]) == sorted(p.name for p in fmu_dir.glob("*.fmu"))
    here = run_driver(sys.executable, script, fmu_dir, work, "project")
    assert "resources" not in here["escmrac_file"]  # this project's code, as installed...
    assert here["bundles"] and all("resources" in f for f in here["bundles"])  # ...beside the bundles
    for name, values in here["outputs"].items():
        assert len(there["outputs"][name]) == len(values)
        for a, b in zip(there["outputs"][name], values):
            assert abs(a - b) <= 1e-12 * max(1.0, abs(b)), name
