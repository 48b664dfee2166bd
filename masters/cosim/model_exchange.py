"""A Model Exchange FMU as a component of the master: the same face as a co-simulation `Slave`
(value getters/setters, ``raw("fmi2DoStep")``, FMU state, reset), integrated between
communication points by CVode (SUNDIALS, the build that fmpy ships: `fmpy.sundials.CVodeSolver`,
BDF with a dense linear solver and root finding on the event indicators).

One macro step ``doStep(t, h)`` of a :class:`ModelExchangeSlave`:

1. the inputs the master set before the step are held over it (zero-order hold); a changed
   continuous input restarts the solver at t (``CVodeReInit``), a changed discrete one (an Integer,
   Boolean, String, Binary, or a discrete Float input) is set in Event Mode, with an event
   iteration, as FMI requires;
2. CVode integrates towards t + h, stopping early at the next time event (nextEventTime of the
   last event iteration) or at a state event (an event indicator changes sign, located by
   CVode's root finding to its tolerance); after every solver step the FMU is told
   (fmi2CompletedIntegratorStep / fmi3CompletedIntegratorStep, unless it does not need it), and
   may ask for Event Mode (a step event);
3. at an event: Event Mode, then fmi2NewDiscreteStates / fmi3UpdateDiscreteStates until no new
   discrete states are needed, back to Continuous-Time Mode, CVode re-initialized from the new
   states; then on to t + h.

An FMU that asks to terminate (terminateSimulation), or a solver failure, fails the step (status
error) with the reason in the component's log, so the run fails naming the component and the time.
The tolerances are :class:`SolverSettings`. FMU state (get/set, algebraic loops) includes the
adapter's own: the time, the next time event and whether the solver must restart.
"""

from __future__ import annotations

import ctypes
import math
import os
from dataclasses import dataclass

from ..structure import fmi_types
from ..structure.reader import IMPLEMENTATIONS
from .fmu_cache import prepared_fmu
from .slave import Slave

#: the SSP ssd:Component/@implementation values (SSP 1.0 and 2.0) the master runs
ANY, CO_SIMULATION, MODEL_EXCHANGE = IMPLEMENTATIONS

#: CVode's relative tolerance by default (the absolute one is this times each state's nominal)
DEFAULT_RELATIVE_TOLERANCE = 1e-6
#: CVode's largest internal steps per communication interval (its ``mxstep``)
DEFAULT_MAX_SOLVER_STEPS = 100_000

#: events at one instant before the step fails (e.g. a time event the FMU never moves on)
MAX_EVENTS_AT_ONE_TIME = 1000

#: status values (fmi2Status = fmi3Status)
_OK, _ERROR = 0, 3


@dataclass(frozen=True)
class SolverSettings:
    """How CVode integrates a Model Exchange component.

    * ``relative_tolerance`` (dimensionless): CVode's rtol; the absolute tolerance of state i is
      ``relative_tolerance * |nominal_i|`` (its nominal from the FMU, 1 if it gives none), in the
      state's unit, as fmpy does;
    * ``max_step`` (s): the largest internal step (``inf``: CVode's own choice); the
      communication step bounds each call anyway;
    * ``max_solver_steps``: internal steps allowed per communication interval.
    """

    relative_tolerance: float = DEFAULT_RELATIVE_TOLERANCE
    max_step: float = math.inf
    max_solver_steps: int = DEFAULT_MAX_SOLVER_STEPS

    def __post_init__(self):
        rtol = self.relative_tolerance
        if not (math.isfinite(rtol) and 0 < rtol < 1):
            raise ValueError(f"solver relative tolerance must be in (0, 1), got {rtol}")
        if not self.max_step > 0:
            raise ValueError(f"solver max step must be positive, got {self.max_step}")
        if int(self.max_solver_steps) != self.max_solver_steps or self.max_solver_steps < 1:
            raise ValueError(f"solver steps must be a positive integer, got {self.max_solver_steps}")


def interface(name: str, fmu_path, implementation: str = ANY) -> str:
    """The interface component ``name`` runs with: ``"CoSimulation"`` or ``"ModelExchange"``.
    ``any`` (SSP's default) takes co-simulation where the FMU has it, else Model Exchange; an
    interface the FMU lacks is an error naming both."""
    if implementation not in IMPLEMENTATIONS:
        raise ValueError(
            f"component {name}: implementation {implementation!r} is not one of {', '.join(IMPLEMENTATIONS)}"
        )
    _, md = prepared_fmu(os.fspath(fmu_path), name)  # refuses an FMU with neither interface
    has = {CO_SIMULATION: md.coSimulation is not None, MODEL_EXCHANGE: md.modelExchange is not None}
    if implementation == ANY:
        return CO_SIMULATION if has[CO_SIMULATION] else MODEL_EXCHANGE
    if not has[implementation]:
        other = [k for k, v in has.items() if v]
        raise ValueError(
            f"component {name}: implementation {implementation!r} asked for, but "
            f"{os.path.basename(os.fspath(fmu_path))} has no {implementation} interface (it has "
            f"{' and '.join(other)})"
        )
    return implementation


def make_slave(
    name: str,
    fmu_path,
    step_multiple: int = 1,
    implementation: str = ANY,
    solver: SolverSettings | None = None,
) -> Slave:
    """A co-simulation `Slave` or a :class:`ModelExchangeSlave`, as `interface` decides."""
    if interface(name, fmu_path, implementation) == MODEL_EXCHANGE:
        return ModelExchangeSlave(name, fmu_path, step_multiple, solver)
    return Slave(name, fmu_path, step_multiple)


class Terminated(RuntimeError):
    """The FMU asked to terminate the simulation (terminateSimulation)."""


class _Held:
    """No inputs to interpolate (fmpy's solver asks an input object to apply itself): the
    master's inputs are held over the macro step."""

    def apply(self, *args, **kw) -> None:
        pass


class ModelExchangeSlave(Slave):
    """A Model Exchange FMU (FMI 2.0 or 3.0) behind the co-simulation `Slave` interface."""

    model_exchange = True

    def __init__(self, name: str, fmu_path, step_multiple: int = 1, solver: SolverSettings | None = None):
        self.solver_settings = solver or SolverSettings()
        super().__init__(name, fmu_path, step_multiple)
        md = self.model_description
        self.nx = int(md.numberOfContinuousStates)
        self.nz = int(md.numberOfEventIndicators)
        self.needs_completed_step = bool(md.modelExchange.needsCompletedIntegratorStep)
        self.discrete_inputs = {
            self.variables[v].valueReference
            for v in self.inputs
            if self.variables[v].variability == "discrete" or self.variables[v].type != "Real"
        }
        self.sink = None
        #: this instance's input setters (their memory of the values last set is cleared with
        #: every FMU state set or reset)
        self.setters: list[_InputSetter] = []
        self._clear()

    def _clear(self) -> None:
        self.mode = "instantiated"  # -> initialization -> continuous
        self.t = 0.0
        self.next_event: float | None = None
        self.t_event = -math.inf
        self.solver = None
        self.restart = True
        #: what this run counted (metadata): events by kind, solver restarts
        self.counts = {"state": 0, "time": 0, "step": 0, "input": 0, "restarts": 0}
        for setter in getattr(self, "setters", ()):
            setter.last.clear()

    def create_fmu(self):
        from fmpy.fmi2 import FMU2Model  # fmpy is imported lazily, as slave.py does
        from fmpy.fmi3 import FMU3Model  # (same reason)

        return self.fmpy_instance(FMU2Model, FMU3Model, self.model_description.modelExchange)

    def fmi_name(self, function: str) -> str:
        if function == "fmi2DoStep":
            return "the Model Exchange step (CVode and events)"
        if function == "fmi2Instantiate":
            return "fmi3InstantiateModelExchange" if self.fmi_version == 3 else function
        return super().fmi_name(function)

    @property
    def can_get_set_state(self) -> bool:
        return bool(getattr(self.model_description.modelExchange, "canGetAndSetFMUstate", False))

    # -- life cycle ----------------------------------------------------------------------------
    def instantiate(self, sink) -> None:
        super().instantiate(sink)
        self.sink = sink
        self._clear()

    def enter_initialization_mode(self, start_time: float, stop_time: float | None) -> None:
        super().enter_initialization_mode(start_time, stop_time)
        self.mode, self.t = "initialization", float(start_time)

    def exitInitializationMode(self) -> None:
        """Exit Initialization Mode into Event Mode, iterate the initial event, enter
        Continuous-Time Mode (where the master's doStep finds it)."""
        self.fmu.exitInitializationMode()
        self._update_discrete_states()
        self.mode = "continuous"
        self.restart = True

    def reset(self) -> None:
        super().reset()
        self._clear()

    # -- FMU state: the FMU's and the adapter's -----------------------------------------------
    def get_state(self):
        return (super().get_state(), self.t, self.next_event, self.mode)

    def set_state(self, state) -> None:
        fmu_state, self.t, self.next_event, self.mode = state
        super().set_state(fmu_state)
        self.restart = True
        for setter in self.setters:
            setter.last.clear()

    def free_state(self, state) -> None:
        super().free_state(state[0])

    # -- the functions the master's loops call -------------------------------------------------
    def raw(self, name):
        if name == "fmi2DoStep":
            return self.do_step
        fn = super().raw(name)
        if name == "fmi2SetReal":
            return _InputSetter(self, fn, name, remember=True)
        return fn

    def typed_fn(self, typ: str, get: bool):
        fn = super().typed_fn(typ, get)
        # a String's buffer holds pointers, which a new value may reuse: never taken as unchanged
        return fn if get else _InputSetter(self, fn, fn.__name__, not fmi_types.fmi_type(typ).text)

    def do_step(self, c, t, h, _no_set=None) -> int:
        """Integrate from t to t + h (``t``, ``h``: ctypes doubles or floats); a status."""
        from fmpy.fmi1 import FMICallException  # fmpy is imported lazily (slave.py)

        t0 = getattr(t, "value", t)
        t1 = t0 + getattr(h, "value", h)
        try:
            self.advance(t0, t1)
        except FMICallException as exc:
            return exc.status if exc.status > 1 else _ERROR
        except RuntimeError as exc:
            self.sink.take(self.name.encode(), _ERROR, str(exc).encode())
            return _ERROR
        return _OK

    # -- integration ---------------------------------------------------------------------------
    def advance(self, t0: float, t1: float) -> None:
        """From t0 to t1 in Continuous-Time Mode (module docstring), handling every event."""
        fmu = self.fmu
        eps = 1e-12 * max(1.0, abs(t1))
        if self.restart or abs(self.t - t0) > eps:
            self.t = t0
            fmu.setTime(t0)
            self._restart(t0)
        t = t0
        events_here = 0  # events without time passing: an FMU that never lets time go on
        while t < t1 - eps:
            t_before = t
            target = t1
            time_event = self.next_event is not None and self.next_event <= t1 + eps
            if time_event:
                target = max(min(self.next_event, t1), t)
            state_event = False
            if target - t <= eps:  # a time event now: no integration
                t = max(t, target)
            elif self.solver is not None:
                state_event, _, t = self.solver.step(t, target)
            else:  # no continuous states and no event indicators: time only
                t = target
            if abs(t - target) <= eps:
                t = target
            fmu.setTime(t)
            self.t = t
            step_event = False
            if self.needs_completed_step:
                step_event, terminate = fmu.completedIntegratorStep()
                if terminate:
                    raise Terminated(f"the FMU asked to terminate at t = {t:.9g} s")
            time_event = time_event and t >= self.next_event - eps
            if state_event or time_event or step_event:
                events_here = events_here + 1 if t <= self.t_event + eps else 1
                self.t_event = t
                if events_here > MAX_EVENTS_AT_ONE_TIME:
                    raise RuntimeError(
                        f"{events_here} events at t = {t:.9g} s without time advancing (a Zeno point?)"
                    )
                self.counts["state"] += bool(state_event)
                self.counts["time"] += bool(time_event)
                self.counts["step"] += bool(step_event)
                fmu.enterEventMode()
                self._update_discrete_states()
                self._restart(t)
            elif t <= t_before:  # neither time nor an event went on: never again
                raise RuntimeError(f"no progress at t = {t:.9g} s (a time event that is not taken?)")

    def _restart(self, t: float) -> None:
        """(Re)start CVode at t from the FMU's states (the solver made once per instance)."""
        self.restart = False
        if self.nx == 0 and self.nz == 0:
            return
        self.counts["restarts"] += 1
        if self.solver is None:
            from fmpy.sundials import CVodeSolver  # loads SUNDIALS only for ME components

            fmu, s = self.fmu, self.solver_settings
            self.solver = CVodeSolver(
                nx=self.nx,
                nz=self.nz,
                get_x=fmu.getContinuousStates,
                set_x=fmu.setContinuousStates,
                get_dx=fmu.getContinuousStateDerivatives if self.fmi_version == 3 else fmu.getDerivatives,
                get_z=fmu.getEventIndicators,
                get_nominals=fmu.getNominalsOfContinuousStates,
                set_time=fmu.setTime,
                input=_Held(),
                startTime=t,
                maxStep=s.max_step,
                relativeTolerance=s.relative_tolerance,
                maxNumSteps=int(s.max_solver_steps),
            )
        else:
            self.solver.reset(t)

    def _update_discrete_states(self) -> None:
        """Event iteration (in Event Mode) until no new discrete states; then Continuous-Time
        Mode. Keeps the next time event."""
        fmu = self.fmu
        update = fmu.updateDiscreteStates if self.fmi_version == 3 else fmu.newDiscreteStates
        for _ in range(10_000):
            needed, terminate, _, _, defined, next_time = update()
            if terminate:
                raise Terminated(f"the FMU asked to terminate at t = {self.t:.9g} s")
            if not needed:
                break
        else:
            raise RuntimeError(f"event iteration did not end after 10000 updates at t = {self.t:.9g} s")
        self.next_event = float(next_time) if defined else None
        fmu.enterContinuousTimeMode()

    def set_inputs_in_event_mode(self, fn, c, vr, n, buf) -> int:
        """Discrete inputs change only in Event Mode (FMI 2.0 and 3.0): an input event at the
        current time, with its event iteration."""
        self.counts["input"] += 1
        self.fmu.enterEventMode()
        st = fn(c, vr, n, buf)
        if st <= 1:
            self._update_discrete_states()
            self.restart = True
        return st


class _InputSetter:
    """An input setter of a Model Exchange component: in Continuous-Time Mode a changed value
    restarts the solver (continuous inputs) or makes an input event (discrete ones); before
    that (initialization) the plain call."""

    def __init__(self, slave: ModelExchangeSlave, fn, name: str, remember: bool):
        self.slave, self.fn, self.__name__, self.remember = slave, fn, name, remember
        #: the bytes last set, per value-reference array (None: unknown, e.g. a Binary's)
        self.last: dict[int, bytes | None] = {}
        self.discrete: dict[int, bool] = {}
        slave.setters.append(self)

    def __call__(self, c, vr, n, buf) -> int:
        slave = self.slave
        key = ctypes.addressof(vr)
        now = bytes(buf) if self.remember else None
        if slave.mode != "continuous":
            st = self.fn(c, vr, n, buf)
            self.last[key] = now if st <= 1 else None
            return st
        if now is not None and self.last.get(key) == now:
            return _OK  # held: nothing changed since the last step
        self.last[key] = now
        discrete = self.discrete.get(key)
        if discrete is None:
            discrete = self.discrete[key] = any(vr[i] in slave.discrete_inputs for i in range(len(vr)))
        if discrete:
            return slave.set_inputs_in_event_mode(self.fn, c, vr, n, buf)
        slave.restart = True
        return self.fn(c, vr, n, buf)


def metadata(slave) -> dict:
    """What the run metadata says of a component's interface (and a Model Exchange one's solver
    and events)."""
    if not is_model_exchange(slave):
        return {"interface": CO_SIMULATION}
    s = slave.solver_settings
    return {
        "interface": MODEL_EXCHANGE,
        "solver": {
            "name": "CVode (SUNDIALS, BDF, fmpy.sundials)",
            "relative_tolerance": s.relative_tolerance,
            "max_step_s": s.max_step if math.isfinite(s.max_step) else None,
            "max_solver_steps": s.max_solver_steps,
        },
        "events": {k: v for k, v in slave.counts.items() if k != "restarts"},
        "solver_restarts": slave.counts["restarts"],
    }


def is_model_exchange(slave) -> bool:
    """Whether the master's ``slave`` is a Model Exchange component (steps in Python)."""
    return bool(getattr(slave, "model_exchange", False))


__all__ = [
    "ANY",
    "CO_SIMULATION",
    "DEFAULT_RELATIVE_TOLERANCE",
    "IMPLEMENTATIONS",
    "MODEL_EXCHANGE",
    "ModelExchangeSlave",
    "SolverSettings",
    "interface",
    "is_model_exchange",
    "make_slave",
    "metadata",
]
