"""A driver script that steps every FMU of a folder through fmpy and prints one JSON report, and
its run in a given python: shared by the fresh-venv tests of the Python and the Modelica FMUs."""

from __future__ import annotations

import json
import os
import subprocess
import textwrap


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
                                if n.startswith("escmrac_") and "." not in n
                                and getattr(m, "__file__", None)})
    report["scipy_loaded"] = "scipy" in sys.modules
    print(json.dumps(report))
""")


def run_driver(python, script, fmu_dir, cwd, *args):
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
