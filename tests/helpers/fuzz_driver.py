"""One fuzz case on one FMU, in its own process (tests/fmus/test_fuzz_fmus.py):
``python fuzz_driver.py FMU VERSION CASE``. Calls the FMI functions through ctypes (fmpy's
declarations), every status taken as returned. Prints one JSON line: the violations found (a
non-finite output returned with OK, a refused call that returned OK, an instance where NULL was
due); a crash is the process dying by a signal, which the test sees in its return code."""

from __future__ import annotations

import ctypes
import json
import math
import sys
import tempfile
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2CoSimulation,
)
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

from fmpy import calloc, free  # noqa: I001 (fmpy's own allocator callbacks)

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
H = 1e-3
BAD = [math.nan, math.inf, -math.inf, 1e308, -1e308]
WRONG_GUID = "{00000000-0000-0000-0000-000000000000}"

violations: list[str] = []
messages: list[str] = []


def status(function, *args) -> int:
    try:
        return int(function(*args))
    except FMICallException as exc:
        return int(exc.status)


class Host:
    """One FMU's library, loaded once for the whole case (instances come and go)."""

    def __init__(self, path: str, version: int):
        self.version = version
        self.dir = tempfile.mkdtemp(prefix="escmrac-fuzz-")
        zipfile.ZipFile(path).extractall(self.dir)
        self.md = read_model_description(path)
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="fuzz",
        )
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.reals = {
            c: [v for v in self.md.modelVariables if v.causality == c and v.type in ("Real", "Float64")]
            for c in ("input", "output", "parameter")
        }
        if version == 2:
            self.callbacks = fmi2CallbackFunctions()
            self.callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, st, cat, msg: log(msg))
            self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        else:
            self.callback = fmi3LogMessageCallback(lambda env, st, cat, msg: log(msg))

    @property
    def resources(self) -> bytes:
        folder = Path(self.dir, "resources")
        return (folder.as_uri() if self.version == 2 else str(folder) + "/").encode()

    def instantiate(self, name=b"fuzz", token=None, resources=None):
        token = (token if token is not None else self.md.guid).encode() if token is not False else None
        resources = self.resources if resources is None else None if resources is False else resources
        f = self.fmu
        if self.version == 2:
            return f.fmi2Instantiate(
                name, fmi2CoSimulation, token, resources, ctypes.byref(self.callbacks), 0, 0
            )
        return f.fmi3InstantiateCoSimulation(
            name,
            token,
            resources,
            False,
            False,
            False,
            False,
            None,
            0,
            None,
            self.callback,
            fmi3IntermediateUpdateCallback(),
        )

    # -- the calls, each returning its status --------------------------------------------------
    def free(self, c):
        (self.fmu.fmi2FreeInstance if self.version == 2 else self.fmu.fmi3FreeInstance)(c)

    def init(self, c, start=0.0) -> int:
        f = self.fmu
        if self.version == 2:
            s = status(f.fmi2SetupExperiment, c, 0, 0.0, start, 0, 0.0)
            s = max(s, status(f.fmi2EnterInitializationMode, c))
            return max(s, status(f.fmi2ExitInitializationMode, c))
        s = status(f.fmi3EnterInitializationMode, c, 0, 0.0, start, 0, 0.0)
        return max(s, status(f.fmi3ExitInitializationMode, c))

    def enter(self, c) -> int:
        f = self.fmu
        if self.version == 2:
            return status(f.fmi2EnterInitializationMode, c)
        return status(f.fmi3EnterInitializationMode, c, 0, 0.0, 0.0, 0, 0.0)

    def exit(self, c) -> int:
        return status(
            self.fmu.fmi2ExitInitializationMode if self.version == 2 else self.fmu.fmi3ExitInitializationMode,
            c,
        )

    def terminate(self, c) -> int:
        return status(self.fmu.fmi2Terminate if self.version == 2 else self.fmu.fmi3Terminate, c)

    def step(self, c, t, h=H) -> int:
        f = self.fmu
        if self.version == 2:
            return status(f.fmi2DoStep, c, t, h, 1)
        flags = [ctypes.c_bool(False) for _ in range(3)]
        last = ctypes.c_double(0.0)
        return status(f.fmi3DoStep, c, t, h, True, *(ctypes.byref(x) for x in flags), ctypes.byref(last))

    def set_real(self, c, var, value) -> int:
        vr = (ctypes.c_uint32 * 1)(var.valueReference)
        val = (ctypes.c_double * 1)(value)
        if self.version == 2:
            return status(self.fmu.fmi2SetReal, c, vr, 1, val)
        return status(self.fmu.fmi3SetFloat64, c, vr, 1, val, 1)

    def outputs(self, c) -> tuple[int, list[tuple[str, float]]]:
        outs = self.reals["output"]
        if not outs:
            return OK, []
        vr = (ctypes.c_uint32 * len(outs))(*[v.valueReference for v in outs])
        val = (ctypes.c_double * len(outs))()
        if self.version == 2:
            s = status(self.fmu.fmi2GetReal, c, vr, len(outs), val)
        else:
            s = status(self.fmu.fmi3GetFloat64, c, vr, len(outs), val, len(outs))
        return s, [(v.name, val[i]) for i, v in enumerate(outs)]

    def check_outputs(self, c, what: str) -> None:
        """Outputs returned with OK (or Warning) must be finite."""
        s, values = self.outputs(c)
        bad = [(n, x) for n, x in values if not math.isfinite(x)]
        if s <= WARNING and bad:
            violations.append(f"{what}: non-finite outputs returned with status {s}: {bad}")


def log(message) -> None:
    messages.append(message.decode(errors="replace") if isinstance(message, bytes) else str(message))


def expect_refused(what: str, got: int) -> None:
    if got != ERROR:  # not OK, and not Fatal either: the instance is still there to free
        violations.append(f"{what}: status {got}, expected an error ({ERROR})")


def expect_null(what: str, host: Host, c) -> None:
    if c:
        violations.append(f"{what}: an instance, expected NULL")
        host.free(c)


# -- the cases ------------------------------------------------------------------------------------
def case_call_order(host: Host) -> None:
    c = host.instantiate()
    expect_refused("doStep before initialization", host.step(c, 0.0))
    host.free(c)
    c = host.instantiate()
    expect_refused("exitInitializationMode before enter", host.exit(c))
    host.free(c)
    c = host.instantiate()
    host.init(c)
    expect_refused("enterInitializationMode in Step Mode", host.enter(c))
    host.free(c)
    after_terminate = {
        "a second terminate": host.terminate,
        "doStep after terminate": lambda c: host.step(c, H),
    }
    for what, call in after_terminate.items():
        c = host.instantiate()
        host.init(c)
        host.step(c, 0.0)
        host.terminate(c)
        expect_refused(what, call(c))
        host.check_outputs(c, "after terminate")
        host.free(c)


def case_null_arguments(host: Host) -> None:
    expect_null("NULL instance name", host, host.instantiate(name=None))
    expect_null("empty instance name", host, host.instantiate(name=b""))
    if host.version == 2:  # FMI 3.0 allows a NULL resource path (the importer has none)
        expect_null("NULL resource location", host, host.instantiate(resources=False))
    expect_null("empty resource location", host, host.instantiate(resources=b""))
    expect_null("NULL token", host, host.instantiate(token=False))


def case_wrong_guid(host: Host) -> None:
    before = len(messages)
    expect_null("wrong GUID", host, host.instantiate(token=WRONG_GUID))
    said = " ".join(messages[before:])
    if WRONG_GUID not in said or host.md.guid not in said:
        violations.append(f"wrong GUID: the log does not give both values: {said!r}")
    expect_null("empty GUID", host, host.instantiate(token=""))


def case_time_backwards(host: Host) -> None:
    c = host.instantiate()
    host.init(c)
    reached = max(host.step(c, k * H) for k in range(3)) <= WARNING  # not a faulted adapter's discards
    if reached:
        expect_refused("doStep at 0 after reaching 3 ms", host.step(c, 0.0))
    host.free(c)
    c = host.instantiate()
    host.init(c)
    if host.step(c, 0.0) <= WARNING:
        expect_refused("doStep jumping ahead to 10 ms", host.step(c, 10 * H))
    host.free(c)
    c = host.instantiate()
    host.init(c)
    expect_refused("doStep with a NaN step size", host.step(c, 0.0, math.nan))
    host.free(c)


def case_bad_inputs(host: Host) -> None:
    for var in host.reals["input"]:
        for value in BAD:
            c = host.instantiate()
            host.init(c)
            host.step(c, 0.0)
            s = host.set_real(c, var, value)
            if s <= WARNING:
                host.step(c, H)
            host.check_outputs(c, f"input {var.name} = {value!r}")
            host.free(c)


def case_bad_parameters(host: Host) -> None:
    for var in host.reals["parameter"]:
        for value in BAD:
            c = host.instantiate()
            host.set_real(c, var, value)
            s = host.init(c)
            host.check_outputs(c, f"parameter {var.name} = {value!r} (initialization, status {s})")
            if s <= WARNING:
                host.step(c, 0.0)
                host.check_outputs(c, f"parameter {var.name} = {value!r} (a step)")
            host.free(c)


def case_instantiate_again(host: Host) -> None:
    for round_ in range(3):
        c = host.instantiate()
        if not c:
            violations.append(f"instantiate round {round_}: NULL")
            return
        host.init(c)
        for k in range(3):
            host.step(c, k * H)
        host.check_outputs(c, f"round {round_}")
        host.free(c)


CASES = {name[5:]: fn for name, fn in globals().items() if name.startswith("case_")}


def main() -> int:
    path, version, case = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    host = Host(path, version)
    CASES[case](host)
    print(json.dumps({"violations": violations, "messages": len(messages)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
