"""One FMU through fmpy, addressed by variable name (helpers/native_fmus.py has its FMI 3.0 twin),
and the EscMracController's port lists."""

from __future__ import annotations

import shutil

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)


CTRL_IN = ["x1", "v1", "x2", "v2", "x1_ref", "v1_ref", "a1_ref", "x2_ref", "v2_ref", "a2_ref"]


CTRL_OUT = ["u1", "u2", "J"] + [f"a_hat[{j}]" for j in range(10)]


class Fmu:
    """One fmpy FMU2Slave instance, addressed by variable name, left in Initialization Mode."""

    def __init__(self, path, instance="fmu", start_time=0.0, parameters=None, logging=False):
        self.md = read_model_description(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(path)
        self.messages: list[tuple[int, str]] = []
        callbacks = None
        if logging:
            from fmpy.fmi2 import calloc, free

            # Not fmpy's logger proxy (fmpy.logging.addLoggerProxy): it has one process-wide slot,
            # which every default-callback instance forwards to; once the logger registered there
            # is freed, the next message of any such instance jumps into freed memory (a segfault
            # in a later test). The message is a format without arguments here ('%%' is '%').
            def log(_env, _name, status, _category, message):
                self.messages.append((status, message.decode().replace("%%", "%")))

            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(log)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._callbacks = callbacks  # keep alive
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance,
        )
        self.slave.instantiate(loggingOn=logging, callbacks=callbacks)
        self.slave.setupExperiment(startTime=start_time)
        self.slave.enterInitializationMode()
        if parameters:
            self.set(parameters)

    def set(self, values: dict):
        for name, value in values.items():
            var = self.vars[name]
            setter = {
                "Real": self.slave.setReal,
                "Boolean": self.slave.setBoolean,
                "Integer": self.slave.setInteger,
                "String": self.slave.setString,
            }[var.type]
            setter([var.valueReference], [value])

    def set_real(self, names, values):
        self.slave.setReal([self.vars[n].valueReference for n in names], [float(v) for v in values])

    def get(self, names):
        return np.array(self.slave.getReal([self.vars[n].valueReference for n in names]))

    def get_int(self, name):
        return self.slave.getInteger([self.vars[name].valueReference])[0]

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)
