"""An FMI 3.0 twin of fmpy_fmu.Fmu, so the native-FMU tests drive FMI 2 and FMI 3 alike."""

from __future__ import annotations

import shutil

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
from fmpy_fmu import Fmu


class _Fmi3Calls:
    """The FMI 2 calls the tests make, mapped onto an FMU3Slave."""

    def __init__(self, slave: FMU3Slave, start_time: float):
        self.s, self.start_time = slave, start_time

    def exitInitializationMode(self):
        self.s.exitInitializationMode()

    def doStep(self, t, h):
        self.s.doStep(t, h)

    def getFMUstate(self):
        return self.s.getFMUState()

    def setFMUstate(self, state):
        self.s.setFMUState(state)

    def freeFMUstate(self, state):
        self.s.freeFMUState(state)

    def serializeFMUstate(self, state):
        return self.s.serializeFMUState(state)

    def deSerializeFMUstate(self, data):
        return self.s.deserializeFMUState(data)

    def terminate(self):
        self.s.terminate()

    def freeInstance(self):
        self.s.freeInstance()


class Fmu3:
    """One fmpy FMU3Slave instance with the API of fmpy_fmu.Fmu (left in Initialization Mode)."""

    def __init__(self, path, instance="fmu", start_time=0.0, parameters=None, logging=False):
        self.md = read_model_description(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(path)
        self.messages: list[tuple[int, str]] = []

        def log(_env, status, _category, message):
            self.messages.append((status, message.decode()))

        self.fmu3 = FMU3Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance,
        )
        self.fmu3.instantiate(loggingOn=logging, logMessage=log)
        self.fmu3.enterInitializationMode(startTime=start_time)
        self.slave = _Fmi3Calls(self.fmu3, start_time)
        if parameters:
            self.set(parameters)

    def set(self, values: dict):
        for name, value in values.items():
            var = self.vars[name]
            setter = {
                "Float64": self.fmu3.setFloat64,
                "Boolean": self.fmu3.setBoolean,
                "Int32": self.fmu3.setInt32,
                "String": self.fmu3.setString,
            }[var.type]
            setter([var.valueReference], [value])

    def set_real(self, names, values):
        self.fmu3.setFloat64([self.vars[n].valueReference for n in names], [float(v) for v in values])

    def get(self, names):
        return np.array(self.fmu3.getFloat64([self.vars[n].valueReference for n in names]))

    def get_int(self, name):
        return self.fmu3.getInt32([self.vars[name].valueReference])[0]

    def close(self):
        self.fmu3.terminate()
        self.fmu3.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def open_any(path, version: int, **kwargs):
    """Fmu (FMI 2) or Fmu3 (FMI 3) for path."""
    return (Fmu if version == 2 else Fmu3)(str(path), **kwargs)
