"""Divergence is a failed run: a guard that stops a run whose states leave a bound or stop being finite.

After every macro step the guard looks at every Real *output* the master fetched (connected or
recorded). A non-finite value, a position beyond ``POSITION_BOUND`` or a velocity beyond
``VELOCITY_BOUND`` (by the variable's declared unit, m or m/s) stops the run with a
`SimulationError` naming the variable, its value, the bound and the time; `run_system` keeps the
samples so far (``error.result``) and the CLI writes them and exits 1.

The bounds are far outside any engraving motion (millimetres, centimetres per second) and far inside
where arithmetic breaks down (|e| ≈ 1e307 m, as the Sec. IV-A plant reaches with the Sec. IV-B
gains), so a run that reaches them has diverged. docs/master.md ("Divergence") states them.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from .observers import Observer

POSITION_BOUND = 1.0  # m
VELOCITY_BOUND = 10.0  # m/s
BOUNDS = {"m": POSITION_BOUND, "m/s": VELOCITY_BOUND}


def _unit(variable) -> str | None:
    unit = getattr(variable, "unit", None)
    declared = getattr(variable, "declaredType", None)
    return unit or (getattr(declared, "unit", None) if declared is not None else None)


class DivergenceGuard(Observer):
    """Checks the fetched Real outputs after every step (vectorised: one comparison per step)."""

    every = 1

    def __init__(self, bounds: dict[str, float] | None = None):
        self.bounds = dict(BOUNDS if bounds is None else bounds)

    def start(self, execution, n_steps: int) -> None:
        names, limits, self._units, self._variables = [], [], {}, {}
        for key, i in execution.index.items():
            comp, var = execution.owner[key]  # an array element's variable: x of x[2]
            v = execution.slaves[comp].variables[var]
            if v.type != "Real" or v.causality != "output":
                continue
            names.append(key)
            limits.append(self.bounds.get(_unit(v), np.inf))
            self._units[key], self._variables[key] = _unit(v), key[len(comp) + 1 :]  # x or x[2]
        self._names = names
        self._idx = np.array([execution.index[n] for n in names], dtype=np.int64)
        self._limits = np.array(limits, float)
        self._vals = execution.values  # the initial values are checked at observe(0), after the recorder

    def observe(self, k: int, t: float) -> None:
        self.check(k, t)

    def kernel_bounds(self):
        """(indices, bounds): the compiled kernel tests ``|values[i]| <= bound`` after every step
        itself and calls `observe` only when that fails (masters/cosim/kernel.py `guard_with`)."""
        return self._idx, self._limits

    def check(self, k: int, t: float) -> None:
        if not len(self._idx):
            return
        v = self._vals[self._idx]
        with np.errstate(invalid="ignore"):
            bad = ~(np.abs(v) <= self._limits)  # nan compares False: caught too
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            name, value, unit = self._names[j], float(v[j]), self._units[self._names[j]] or ""
            if np.isfinite(value):
                why = f"left the bound |{self._variables[name]}| <= {self._limits[j]:g} {unit}".rstrip()
            else:
                why = "is not finite"
            raise SimulationError(
                f"divergence: {name} = {value:.6g} {unit} {why} at t = {t:.6g} s "
                f"(step {k}); the run is stopped".replace("  ", " ")
            )
