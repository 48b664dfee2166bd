"""Child-process driver of tests/fmus/test_fmus_isolation.py: runs FMUs and SSPs in the way a user of
another FMI tool would, one after the other in this one process, and prints one JSON report.

Needs only numpy and fmpy (libcosimpy / ecospy for those engines); never imports escmrac.

    python isolation_driver.py fmus FMU...          fmpy.simulate_fmu of each, in order
    python isolation_driver.py ssp SSP...           fmpy.ssp.simulate_ssp of each, in order
    python isolation_driver.py libcosim SSP...      one libcosim execution per SSP, in order
    python isolation_driver.py ecos SSP...          one ecos execution per SSP, in order
    python isolation_driver.py state-save FMU FILE  step, serialize the FMU state to FILE, step on
    python isolation_driver.py state-load FMU FILE  deserialize FILE into a new instance, step on

Each run reports ``results`` (one list per FMU/SSP: the recorded values, floats as repr) and
``bundles`` (the FMU bundle packages imported). ``IMPOSTOR`` in the environment: first import
the module ``escmrac`` found on ``PYTHONPATH`` (an unrelated package of that name).
"""

from __future__ import annotations

import faulthandler
import json
import os
import re
import sys

faulthandler.enable()

H = 1e-3
STOP = 0.05
STEPS = 50


def _plain(values):
    return [float(v) if not isinstance(v, (bool, str)) else v for v in values]


def simulate_fmus(paths):
    import fmpy

    out = []
    for path in paths:
        md = fmpy.read_model_description(path)
        inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        start = {name: 0.01 * (i + 1) for i, name in enumerate(inputs)}  # outputs that move
        result = fmpy.simulate_fmu(path, stop_time=STOP, step_size=H, output_interval=H, start_values=start)
        out.append([_plain(row) for row in result.tolist()])
    return out


def simulate_ssps(paths):
    from fmpy.ssp.simulation import simulate_ssp

    out = []
    for path in paths:
        result = simulate_ssp(path, stop_time=STOP, step_size=H)
        out.append([_plain(row) for row in result.tolist()])
    return out


def libcosim(paths):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    out = []
    for path in paths:
        ex = CosimExecution.from_ssp_file(str(path), step_size=int(H * 1e9))
        observer = CosimObserver.create_last_value()
        ex.add_observer(observer)
        assert ex.step(STEPS)
        plant = ex.slave_index_from_instance_name("Plant")
        vrs = {
            (v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
            for v in ex.slave_variables(plant)
        }
        out.append(_plain(observer.last_real_values(plant, [vrs["x1"], vrs["x2"], vrs["v1"], vrs["v2"]])))
        del ex  # ends the execution: libcosim unloads the FMUs and deletes their folders
    return out


def ecos(paths):
    from ecospy import EcosSimulation

    out = []
    for path in paths:
        with EcosSimulation(ssp_path=str(path), step_size=H) as sim:
            sim.init()
            sim.step(STEPS)
            out.append(_plain(sim.get_real(f"Plant::{v}") for v in ("x1", "x2", "v1", "v2")))
    return out


def _slave(path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(path)
    folder = extract(path)
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=folder,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="state",
    )
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave, outputs, folder


def _steps(slave, outputs, first, count):
    rows = []
    for k in range(first, first + count):
        slave.doStep(k * H, H)
        rows.append(_plain(slave.getReal(outputs)))
    return rows


def state_save(path, file):
    import shutil

    slave, outputs, folder = _slave(path)
    _steps(slave, outputs, 0, STEPS)
    state = slave.getFMUstate()
    with open(file, "wb") as f:
        f.write(bytes(slave.serializeFMUstate(state)))
    slave.freeFMUstate(state)
    rows = _steps(slave, outputs, STEPS, STEPS)
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(folder, ignore_errors=True)
    return [rows]


def state_load(path, file):
    import shutil

    slave, outputs, folder = _slave(path)
    with open(file, "rb") as f:
        state = slave.deSerializeFMUstate(f.read())
    slave.setFMUstate(state)
    slave.freeFMUstate(state)
    rows = _steps(slave, outputs, STEPS, STEPS)
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(folder, ignore_errors=True)
    return [rows]


def main(argv):
    command, args = argv[0], argv[1:]
    if os.environ.get("IMPOSTOR"):
        import escmrac  # an unrelated package of that name
    results = {
        "fmus": simulate_fmus,
        "ssp": simulate_ssps,
        "libcosim": libcosim,
        "ecos": ecos,
        "state-save": state_save,
        "state-load": state_load,
    }[command](*([args] if command in ("fmus", "ssp", "libcosim", "ecos") else args))
    bundles = sorted(n for n in sys.modules if re.fullmatch(r"escmrac_[0-9a-f]{12}", n))
    escmrac = sys.modules.get("escmrac")
    print(json.dumps({"results": results, "bundles": bundles, "escmrac": getattr(escmrac, "__file__", None)}))


if __name__ == "__main__":
    main(sys.argv[1:])
