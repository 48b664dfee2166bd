"""Every misuse a careful importer could make returns fmi2Error/fmi3Error with a log line (never a
crash, never fmi2Fatal), and the instance can be reset and used again. Driven through fmpy's
FMU2Slave/FMU3Slave (real binaries, the C logger callbacks)."""

from __future__ import annotations

import math
import zipfile
from ctypes import byref, c_void_p

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.fmi3 import FMU3Slave

ERROR = 3


class Host:
    """One native FMU instance with a logger that records (status, message)."""

    def __init__(self, path, version, folder, name="misuse", guid=None, log=None):
        md = read_model_description(str(path), validate=False)
        folder.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path) as zf:
            zf.extractall(folder)
        self.version, self.log = version, [] if log is None else log
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(
            guid=guid or md.guid,
            unzipDirectory=str(folder),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        if version == 2:
            from fmpy.logging import addLoggerProxy

            def logger(env, instance, status, category, message):
                self.log.append((status, message.decode()))

            self.callbacks = fmi2CallbackFunctions()
            self.callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(byref(self.callbacks))
            self.fmu.instantiate(callbacks=self.callbacks)
        else:

            def logger(env, status, category, message):
                self.log.append((status, message.decode()))

            self.fmu.instantiate(logMessage=logger)

    def initialize(self):
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set_real(self, names, values):
        (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)([self.vr[n] for n in names], values)

    def get_real(self, names):
        return (self.fmu.getReal if self.version == 2 else self.fmu.getFloat64)([self.vr[n] for n in names])

    def state_call(self, what, *args):
        names = {
            "get": ("getFMUstate", "getFMUState"),
            "set": ("setFMUstate", "setFMUState"),
            "free": ("freeFMUstate", "freeFMUState"),
            "serialize": ("serializeFMUstate", "serializeFMUState"),
            "deserialize": ("deSerializeFMUstate", "deserializeFMUState"),
        }[what]
        return getattr(self.fmu, names[self.version - 2])(*args)

    def refused(self, call, *args, expect: str, log=None):
        """Call; assert it returned Error (not Fatal, not OK) and logged an error containing `expect`.

        ``log``: the list the messages arrive in (fmpy's FMI 2 logger proxy calls the logger of
        the instance instantiated last in the process).
        """
        log = self.log if log is None else log
        before = len(log)
        with pytest.raises(FMICallException) as info:
            call(*args)
        assert info.value.status == ERROR, info.value
        errors = [m for s, m in log[before:] if s == ERROR]
        assert errors and any(expect in m for m in errors), f"no error log with {expect!r}: {log[before:]}"
        return errors

    def recovers(self):
        """After an error the instance terminates (as hosts end a failed run), resets and steps normally."""
        self.fmu.terminate()
        self.fmu.reset()
        self.initialize()
        self.fmu.doStep(0.0, 1e-3)

    def close(self):
        self.fmu.freeInstance()


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def plant(request, native_fmus, tmp_path):
    host = Host(native_fmus[("Plant", request.param)], request.param, tmp_path / "plant")
    yield host
    host.close()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_input_is_refused(plant, value):
    plant.initialize()
    plant.refused(plant.set_real, ["u1"], [value], expect="u1")
    plant.recovers()


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan], ids=["zero", "negative", "nan"])
def test_bad_step_size_is_refused(plant, h):
    plant.initialize()
    plant.refused(plant.fmu.doStep, 0.0, h, expect="step size")
    plant.recovers()


def test_step_size_other_than_the_first_is_refused(plant):
    plant.initialize()
    plant.fmu.doStep(0.0, 1e-3)
    plant.fmu.doStep(1e-3, 1e-3 * (1 + 1e-12))  # host jitter: the same step
    plant.refused(plant.fmu.doStep, 2e-3, 2e-3, expect="differs from the first")
    plant.recovers()


def test_a_step_size_within_1e_6_of_the_first_is_accepted_and_one_beyond_is_refused(plant):
    """docs/fmus.md ("Fixed step"): a later h that differs by more than 1e-6 h is refused."""
    h = 1e-3
    plant.initialize()
    plant.fmu.doStep(0.0, h)
    plant.fmu.doStep(h, h * (1 + 0.5e-6))  # within the tolerance: accepted
    t = h + h * (1 + 0.5e-6)
    plant.refused(plant.fmu.doStep, t, h * (1 + 2e-6), expect="differs from the first")
    plant.recovers()


def test_do_step_before_initialization_is_refused(plant):
    plant.refused(plant.fmu.doStep, 0.0, 1e-3, expect="not allowed")
    plant.recovers()


def test_do_step_in_initialization_mode_is_refused(plant):
    if plant.version == 2:
        plant.fmu.setupExperiment(startTime=0.0)
    plant.fmu.enterInitializationMode()
    plant.refused(plant.fmu.doStep, 0.0, 1e-3, expect="Initialization Mode")
    plant.recovers()


def test_do_step_after_terminate_is_refused(plant):
    plant.initialize()
    plant.fmu.doStep(0.0, 1e-3)
    plant.fmu.terminate()
    plant.refused(plant.fmu.doStep, 1e-3, 1e-3, expect="terminated")
    plant.recovers()


def test_set_on_an_output_is_refused(plant):
    plant.initialize()
    plant.refused(plant.set_real, ["x1"], [1.0], expect="x1 is an output")
    plant.recovers()


def test_parameter_after_initialization_and_wrong_references_are_refused(plant):
    plant.initialize()
    plant.refused(plant.set_real, ["K_P[1,1]"], [3.0], expect="fixed after initialization")
    plant.fmu.reset()
    plant.initialize()
    get = plant.fmu.getReal if plant.version == 2 else plant.fmu.getFloat64
    plant.refused(get, [10_000], expect="does not exist")


def test_freed_state_is_refused(plant):
    plant.initialize()
    state = plant.state_call("get")
    saved = c_void_p(state.value)
    plant.state_call("free", state)
    plant.refused(plant.state_call, "set", saved, expect="not a live FMU state")
    plant.recovers()


def test_foreign_state_is_refused(plant, native_fmus, tmp_path):
    other = Host(native_fmus[("Plant", plant.version)], plant.version, tmp_path / "other", name="other")
    try:
        other.initialize()
        foreign = other.state_call("get")
        plant.initialize()
        plant.refused(
            plant.state_call,
            "set",
            foreign,
            expect="another instance",
            log=other.log if plant.version == 2 else plant.log,
        )
        plant.recovers()
        other.state_call("free", foreign)
    finally:
        other.close()


def test_garbage_serialized_state_is_refused(plant, native_fmus):
    plant.initialize()
    good = plant.state_call("serialize", plant.state_call("get"))
    plant.refused(plant.state_call, "deserialize", b"\0" * len(good), expect="not a serialized state")
    plant.fmu.reset()
    plant.refused(plant.state_call, "deserialize", good[:-1], expect="not a serialized state")
    plant.recovers()


def test_wrong_token_is_refused_with_a_log_line(native_fmus, tmp_path):
    for version in (2, 3):
        log = []
        with pytest.raises(Exception, match="instantiate|Failed"):
            Host(
                native_fmus[("Plant", version)],
                version,
                tmp_path / f"token{version}",
                guid="{00000000-0000-0000-0000-000000000000}",
                log=log,
            )
        assert any(s == ERROR and "is not this FMU's" in m for s, m in log), log


def test_bad_parameters_are_refused_at_initialization(native_fmus, tmp_path):
    for version in (2, 3):
        host = Host(native_fmus[("Plant", version)], version, tmp_path / f"singular{version}")
        host.set_real(["M_d[1,1]", "M_d[1,2]", "M_d[2,1]", "M_d[2,2]"], [1.0, 2.0, 2.0, 4.0])
        if version == 2:
            host.fmu.setupExperiment(startTime=0.0)
        host.fmu.enterInitializationMode()
        host.refused(host.fmu.exitInitializationMode, expect="M_d is singular")
        host.close()


def test_missing_demonstration_file_is_refused(native_fmus, tmp_path):
    for version in (2, 3):
        host = Host(native_fmus[("ReferenceSignal", version)], version, tmp_path / f"csv{version}")
        missing = str(tmp_path / "missing.csv")
        (host.fmu.setString if version == 2 else host.fmu.setString)([host.vr["csv_file"]], [missing])
        if version == 2:
            host.fmu.setupExperiment(startTime=0.0)
        host.fmu.enterInitializationMode()
        host.refused(host.fmu.exitInitializationMode, expect="demonstration file not found")
        host.close()
