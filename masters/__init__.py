"""The co-simulation master and everything around it, one subpackage per concern:

* `escmrac.masters.structure` — SSP files → systems: read, check, units, safety limits, write, swap;
* `escmrac.masters.cosim` — running a system: algorithm, slaves, execution loop, observers, real time;
* `escmrac.masters.results` — result files, metrics, figures, the demonstration job;
* `escmrac.masters.sweep` — batch runs on Dask;
* `escmrac.masters.monolithic` — the plain numpy loop the co-simulation is checked against;
* `escmrac.masters.studies` — studies of the method: the Sec. IV-B gain search, the paper's tuning check
  (Sec. III-B-3) of an SSP's parameter sets, the fair MIMO-vs-SISO comparison (``escmrac study``);
* `escmrac.masters.errors` — every error the master raises.

Imports go one way: studies → sweep → results → cosim → structure → errors (monolithic is a leaf); the
command line (`escmrac.cli`) sits on top, and `escmrac.fmus` never imports from here.

The names most users need are re-exported here, imported on first use so that `escmrac --help`
stays fast: ``open_system``, ``check_system``, ``run_ssp``, ``run_system``, ``RunResult``,
``SimulationError``.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "open_system": ".structure.reader",
    "check_system": ".structure.reader",
    "run_ssp": ".cosim.execution",
    "run_system": ".cosim.execution",
    "RunResult": ".cosim.execution",
    "SimulationError": ".errors",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = list(_EXPORTS)
