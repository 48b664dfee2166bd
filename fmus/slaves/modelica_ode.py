"""Generic FMU slave for a Modelica model compiled by ``escmrac.fmus.toolchain.modelica_build``.

A generated slave script (unique module name, e.g. ``escmrac_modelica_plantmodelica``)
subclasses :class:`ModelicaOdeSlave` and supplies, as plain Python (``math`` only):

* ``spec``: states, inputs, outputs (with their structural input dependencies) and parameters
  (FMI structured names such as ``M_d[1,2]``) with start values, units and descriptions;
* ``rk4_step(x, u, p, dt)``: one classical Runge–Kutta step of the model's ẋ = f(x, u, p);
* ``output_function(x, u, p)``: the outputs y = g(x, u, p);
* ``start_function(p)``: the initial state (the Modelica ``start`` values, fixed = true).

Step semantics (the escmrac co-simulation contract):

* Initialization Mode: outputs are g(x(0), u) for the inputs currently set.
* ``doStep(t, h)``: the inputs set before it are held over the step (zero-order hold); the state
  is advanced by n = ceil(h / solver_step) RK4 steps of h/n; the outputs are then
  g(x(t+h), u_held): states at the end of the step, algebraic outputs as left limits (the
  Plant's a1, a2). Those outputs do not respond to inputs set after the step, so they declare
  no dependencies in ModelStructure/Outputs.
* A model without states is a sampled feedthrough block: after ``doStep(t_k, h)`` its outputs
  are g(u_k) from the inputs set before the step (the ContactEnvironment's f_e = f(x_k, v_k)),
  and they declare their input dependencies so Gauss-Seidel masters step it first.
* A non-finite result, a zero determinant or a math domain error refuses the step
  (``fmi2Discard``) with a logged reason; the state is left at the start of the step.
"""

from __future__ import annotations

import math

from .base import EscmracSlave, Fmi2Status

#: Name of the extra parameter: maximum internal RK4 step [s].
SOLVER_STEP = "solver_step"


class ModelicaOdeSlave(EscmracSlave):
    """Base of the generated Modelica slaves (see the module docstring)."""

    spec: dict = {}
    variable_step = True

    @staticmethod
    def rk4_step(x, u, p, dt):  # pragma: no cover - replaced by the generated function
        raise NotImplementedError

    @staticmethod
    def output_function(x, u, p):  # pragma: no cover - replaced by the generated function
        raise NotImplementedError

    @staticmethod
    def start_function(p):  # pragma: no cover - replaced by the generated function
        raise NotImplementedError

    def declare(self):
        spec = self.spec
        self._param_names = [name for name, *_ in spec["parameters"]]
        self._input_names = [name for name, *_ in spec["inputs"]]
        self._output_names = [name for name, *_ in spec["outputs"]]
        self._sampled = bool(spec["sampled_feedthrough"])
        for name, start, unit, description in spec["parameters"]:
            self.parameter(name, float(start), unit=unit, description=description or name)
        self.parameter(
            SOLVER_STEP,
            float(spec["solver_step"]),
            unit="s",
            description="Maximum internal step of the fixed-step classical RK4 integrator; "
            "each communication step h is split into ceil(h/solver_step) equal steps",
        )
        for name, start, unit, description in spec["inputs"]:
            self.input(name, float(start), unit=unit, description=description or name)
        for name, unit, description, depends_on, initial in spec["outputs"]:
            # Sampled feedthrough (no states): declared dependencies. Otherwise end-of-step
            # values: none in stepping, the physical ones in Initialization Mode.
            self.output(
                name,
                unit=unit,
                description=description or name,
                feedthrough=tuple(depends_on) if self._sampled else (),
                initial=tuple(initial),
            )
        self.x = []

    # -- hooks of EscmracSlave ------------------------------------------------------------
    def build(self):
        self.p = [float(self[name]) for name in self._param_names]
        step = float(self[SOLVER_STEP])
        if not step > 0.0 or not math.isfinite(step):
            raise ValueError(f"{self.modelName}: {SOLVER_STEP} must be a positive number, got {step!r}")
        self.solver_step = step
        self.x = [float(v) for v in self.start_function(self.p)]

    def _inputs(self):
        values = self.values
        return [float(values[name]) for name in self._input_names]

    def evaluate(self):
        self.set_outputs(self._output_names, self.output_function(self.x, self._inputs(), self.p))

    def advance(self, t, h):
        u = self._inputs()  # held over the step
        x = self.x
        try:
            if x:
                n = max(1, math.ceil(h / self.solver_step - 1e-9))
                dt = h / n
                rk4, p = self.rk4_step, self.p
                for _ in range(n):
                    x = rk4(x, u, p, dt)
            y = self.output_function(x, u, self.p)
        except (ZeroDivisionError, OverflowError, ValueError) as exc:
            self.log(
                f"{self.modelName}: step at t={t!r} refused: {type(exc).__name__}: {exc}", Fmi2Status.error
            )
            return False
        if not all(math.isfinite(v) for v in x) or not all(math.isfinite(v) for v in y):
            self.log(
                f"{self.modelName}: step at t={t!r} refused: non-finite state or output", Fmi2Status.error
            )
            return False
        self.x = x
        self.set_outputs(self._output_names, y)
        return True

    def model_state(self):
        return {"x": list(self.x)}

    def restore_model_state(self, state):
        self.x = [float(v) for v in state["x"]]
