"""The FMUs run where only Python, numpy and fmpy are installed (not this project, not scipy).

A fresh virtual environment gets numpy and fmpy from PyPI; a driver script steps every FMU
there and here (where escmrac is installed), and both must agree to 1e-12 (relative).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from escmrac.fmus.build import build_fmus

DRIVER = textwrap.dedent("""
    import faulthandler, json, math, os, sys
    faulthandler.enable()  # a crash in native code prints the Python stack
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    def importable(name):
        try:
            __import__(name)
            return True
        except ImportError:
            return False

    fmu_dir = sys.argv[1]
    report = {"before": {m: importable(m) for m in ("escmrac", "scipy", "pythonfmu")}, "outputs": {}}
    if sys.argv[2:] == ["project"]:
        import escmrac.controllers.escmrac, escmrac.fmus.slaves.base  # the installed project code
    H = 1e-3
    for name in sorted(os.listdir(fmu_dir)):
        if not name.endswith(".fmu"):
            continue
        path = os.path.join(fmu_dir, name)
        md = read_model_description(path)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        ins = [v.name for v in md.modelVariables if v.causality == "input"]
        outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        d = extract(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        for k in range(1500):
            s.setReal([vr[n] for n in ins], [1e-3 * math.sin(0.01 * k + i) for i in range(len(ins))])
            s.doStep(k * H, H)
        report["outputs"][name] = s.getReal([vr[n] for n in outs])
        s.terminate()
        s.freeInstance()
    mod = sys.modules.get("escmrac")
    report["escmrac_file"] = getattr(mod, "__file__", None)
    report["bundles"] = sorted({m.__file__ for n, m in sys.modules.items()
                                if n.startswith("escmrac_") and "." not in n and getattr(m, "__file__", None)})
    report["scipy_loaded"] = "scipy" in sys.modules
    print(json.dumps(report))
""")


def _run(python, script, fmu_dir, cwd, *args):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    proc = subprocess.run(
        [str(python), str(script), str(fmu_dir), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_fmus_run_in_a_fresh_venv_with_only_numpy_and_fmpy(minimal_python, tmp_path):
    fmu_dir = tmp_path / "fmus"
    build_fmus(fmu_dir)
    python = minimal_python
    script = tmp_path / "drive.py"
    script.write_text(DRIVER)
    work = tmp_path / "work"
    work.mkdir()
    there = _run(python, script, fmu_dir, work)
    assert there["before"] == {"escmrac": False, "scipy": False, "pythonfmu": False}
    assert there["scipy_loaded"] is False
    assert there["escmrac_file"] is None  # the FMUs ran their bundles (escmrac_<hash>), not "escmrac"
    assert there["bundles"] and all("resources" in f for f in there["bundles"])
    assert sorted(there["outputs"]) == sorted(p.name for p in fmu_dir.glob("*.fmu"))
    here = _run(sys.executable, script, fmu_dir, work, "project")
    assert "resources" not in here["escmrac_file"]  # this project's code, as installed...
    assert here["bundles"] and all("resources" in f for f in here["bundles"])  # ...beside the bundles
    for name, values in here["outputs"].items():
        assert len(there["outputs"][name]) == len(values)
        for a, b in zip(there["outputs"][name], values):
            assert abs(a - b) <= 1e-12 * max(1.0, abs(b)), name
