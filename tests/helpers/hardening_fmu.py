"""One pythonfmu FMU instance driven through raw FMI 2.0 calls (statuses returned, never raised),
with its log messages kept: for the conformance tests of issue 13."""

from __future__ import annotations

import ctypes
import shutil
import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

OK, WARNING, DISCARD, ERROR, FATAL = range(5)


class RawFmu:
    def __init__(self, path, name="fmu"):
        from fmpy.fmi2 import calloc, free
        from fmpy.logging import addLoggerProxy

        self.md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(path, unzipdir=tempfile.mkdtemp(prefix="raw-fmu-"))
        self.messages: list[tuple[int, str]] = []

        def log(_env, _name, status, _category, message):
            self.messages.append((status, message.decode("utf-8", "replace")))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self._callbacks))
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate(loggingOn=True, callbacks=self._callbacks)
        self.c = self.slave.component

    def fn(self, name, *argtypes):
        f = self.slave.dll[name]
        f.argtypes, f.restype = [ctypes.c_void_p, *argtypes], ctypes.c_int
        return lambda *args: f(self.c, *args)

    # raw calls: each returns the fmi2Status
    def setup(self, t0=0.0):
        return self.fn(
            "fmi2SetupExperiment",
            ctypes.c_int,
            ctypes.c_double,
            ctypes.c_double,
            ctypes.c_int,
            ctypes.c_double,
        )(0, 0.0, t0, 0, 0.0)

    def enter(self):
        return self.fn("fmi2EnterInitializationMode")()

    def exit(self):
        return self.fn("fmi2ExitInitializationMode")()

    def do_step(self, t, h):
        return self.fn("fmi2DoStep", ctypes.c_double, ctypes.c_double, ctypes.c_int)(t, h, 1)

    def terminate(self):
        return self.fn("fmi2Terminate")()

    def set_real(self, name, value):
        vr = (ctypes.c_uint * 1)(self.vr[name])
        val = (ctypes.c_double * 1)(value)
        return self.fn("fmi2SetReal", ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)(vr, 1, val)

    def get_real(self, name):
        vr = (ctypes.c_uint * 1)(self.vr[name])
        val = (ctypes.c_double * 1)()
        status = self.fn("fmi2GetReal", ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)(vr, 1, val)
        return status, val[0]

    def get_state(self):
        state = ctypes.c_void_p()
        status = self.fn("fmi2GetFMUstate", ctypes.c_void_p)(ctypes.byref(state))
        return status, state

    def set_state(self, state):
        return self.fn("fmi2SetFMUstate", ctypes.c_void_p)(state)

    def free_state(self, state):
        return self.fn("fmi2FreeFMUstate", ctypes.c_void_p)(ctypes.byref(state))

    def logged(self, status=ERROR) -> list[str]:
        return [m for s, m in self.messages if s == status]

    def close(self):
        try:
            self.slave.freeInstance()
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)
