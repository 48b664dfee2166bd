"""pythonfmu 0.7.0 heap-corruption defects, neutralised in escmrac.fmus.slaves.base (see its docstring).

Each FMI operation runs in a loop in a child process that must exit cleanly; the child also
reports the reference count of every slave module's namespace after each instantiation and
the slave instances still alive after the last ``fmi2FreeInstance``. Without the base class's
countermeasures the child dies (measured: segfault on every run, at the 2nd to 5th
instantiation or after the first exception):

* every ``fmi2Instantiate`` took one reference from the slave module's namespace (freed after as
  many instantiations as it had references: the thin test slave below and the Modelica slaves);
* every exception raised into pythonfmu (``fmi2Fatal``) freed the instance, its class and its log
  queue once too often at ``fmi2FreeInstance``;
* at process exit the library's static ``shared_ptr`` was released after being destroyed
  (a use-after-free only valgrind sees reliably: the last, slow test).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

#: The slave module: a class without methods, so its namespace holds almost no references
#: (like the generated Modelica slaves, whose class body only assigns attributes).
THIN_SLAVE = '''
"""Test FMU whose slave module namespace holds (almost) no references."""
from escmrac_memtoy_impl import MemToyBase


class MemToy(MemToyBase):
    model_identifier = "MemToy"
    description = "memory test slave"
'''

THIN_IMPL = '''
"""Hooks of the MemToy test FMU (bundled as an extra resource)."""
from escmrac.fmus.slaves.base import EscmracSlave, Fmi2Status


class MemToyBase(EscmracSlave):
    def declare(self):
        self.parameter("k", 2.0, description="gain")
        self.parameter("label", "toy", description="a String parameter")
        self.parameter("on", True, description="a Boolean parameter")
        self.input("u", 0.0, description="input; u < 0 makes doStep log, then raise")
        self.output("y", description="k u", feedthrough=("u",), initial=("u", "k"))
        self.output("n", type="Integer", description="steps taken")

    def evaluate(self):
        self.values["y"] = self["k"] * self["u"]

    def advance(self, t, h):
        if self["u"] < 0:
            self.log("about to fail", Fmi2Status.warning)
            raise RuntimeError("negative input")
        self.evaluate()
        self.values["n"] = int(self.values["n"]) + 1

    def model_state(self):
        return {}
'''

#: The child: every FMI operation on each FMU, `rounds` instantiations each, three fmi2Fatal
#: exceptions per instance (a bad value reference, undecodable FMU state, a raising doStep).
DRIVER = r"""
import ctypes, gc, json, sys
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

rounds, paths = int(sys.argv[1]), sys.argv[2:]
log = []
def logger(env, instance, status, category, message):
    log.append((status, message.decode("utf-8", "replace") if message else ""))
callbacks = fmi2CallbackFunctions()
keep = fmi2CallbackLoggerTYPE(logger)
callbacks.logger = keep
callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(ctypes.byref(callbacks))

def fatal(call, *args):
    try:
        call(*args)
    except FMICallException as exc:
        assert exc.status in (3, 4), exc  # a harmless refusal is fmi2Error (the FMI guard), else fatal
        return 1
    raise AssertionError(f"{call.__name__}: no fmi2Fatal")

out = {}
for path in paths:
    md = read_model_description(path)
    d = extract(path)
    module = open(f"{d}/resources/slavemodule.txt").read().strip()
    var = {}
    for v in md.modelVariables:
        var.setdefault((v.type, v.causality), []).append(v)
    vrs = lambda t, c: [v.valueReference for v in var.get((t, c), [])]
    ins, outs, ints = vrs("Real", "input"), vrs("Real", "output"), vrs("Integer", "output")
    ident = md.coSimulation.modelIdentifier
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=ident, instanceName="m")
    counts, fatals = [], 0
    for i in range(rounds):
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
        fmu.setupExperiment(startTime=0.0)
        for v in var.get(("String", "parameter"), []):
            fmu.setString([v.valueReference], [v.start or ""])
            assert fmu.getString([v.valueReference]) == [(v.start or "").encode()]
        for v in var.get(("Boolean", "parameter"), []):
            fmu.setBoolean([v.valueReference], [v.start == "true"])
            fmu.getBoolean([v.valueReference])
        fmu.enterInitializationMode()
        if ins:
            fmu.setReal(ins, [1e-3 * (j + 1) for j in range(len(ins))])
        fmu.getReal(outs)
        fmu.exitInitializationMode()
        for k in range(5):
            if ins:
                fmu.setReal(ins, [1e-3 * (k + j + 1) for j in range(len(ins))])
            fmu.doStep(k * 1e-3, 1e-3)
            fmu.getReal(outs)
            if ints:
                fmu.getInteger(ints)
        if md.coSimulation.canGetAndSetFMUstate:
            s = fmu.getFMUstate()
            s2 = fmu.deSerializeFMUstate(fmu.serializeFMUstate(s))
            fmu.setFMUstate(s2)
            fmu.setFMUstate(s)
            fmu.freeFMUstate(s)
            fmu.freeFMUstate(s2)
        fatals += fatal(fmu.getReal, [len(md.modelVariables) + 7])
        if md.coSimulation.canGetAndSetFMUstate:
            junk = fmu.deSerializeFMUstate(b"not a state")
            fatals += fatal(fmu.setFMUstate, junk)
            fmu.freeFMUstate(junk)
        if ident == "MemToy":
            fmu.setReal(ins, [-1.0])
            fatals += fatal(fmu.doStep, 0.005, 1e-3)
        fmu.fmi2FreeInstance(fmu.component)
        gc.collect()
        counts.append(sys.getrefcount(sys.modules[module].__dict__))
    live = sum(1 for o in gc.get_objects() if type(o).__module__ == module and hasattr(o, "instance_name"))
    out[ident] = {"namespace_refcounts": counts, "live_instances": live, "fatals": fatals}
out["fatal_messages"] = [m for s, m in log if s in (3, 4)]
print(json.dumps(out))
"""


def _run_driver(tmp_path: Path, fmus: list[Path], rounds: int) -> dict:
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    proc = subprocess.run(
        [sys.executable, "-X", "faulthandler", str(script), str(rounds), *map(str, fmus)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, f"child exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _check(result: dict, names: list[str], rounds: int, constant: set[str]) -> None:
    for name in names:
        r = result[name]
        counts = r["namespace_refcounts"]
        assert len(counts) == rounds
        # never decreasing: no instantiation takes a reference the namespace does not own
        assert counts == sorted(counts), (name, counts)
        if name in constant:  # and none left behind by the countermeasure itself
            assert len(set(counts)) == 1, (name, counts)
        assert r["live_instances"] == 0, (name, r)  # exceptions did not leak (or double-free) instances
        assert r["fatals"] >= rounds


@pytest.fixture(scope="module")
def thin_fmu(tmp_path_factory) -> Path:
    from escmrac.fmus.toolchain.build import build_fmu

    src = tmp_path_factory.mktemp("memtoy_src")
    (src / "escmrac_memtoy.py").write_text(textwrap.dedent(THIN_SLAVE))
    (src / "escmrac_memtoy_impl.py").write_text(textwrap.dedent(THIN_IMPL))
    sys.path.insert(0, str(src))
    try:
        return build_fmu(
            "escmrac_memtoy",
            tmp_path_factory.mktemp("memtoy_fmu"),
            extra_resources={"escmrac_memtoy_impl.py": src / "escmrac_memtoy_impl.py"},
        )
    finally:
        sys.path.remove(str(src))


@pytest.mark.slow
def test_every_fmi_operation_in_a_loop_leaves_the_heap_intact(thin_fmu, built_fmus, tmp_path):
    names = ["ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment", "EscMracController"]
    rounds = 8
    result = _run_driver(tmp_path, [thin_fmu] + [built_fmus[n] for n in names], rounds)
    _check(result, ["MemToy", *names], rounds, constant={"MemToy"})
    messages = result["fatal_messages"]
    # the importer gets the reason (fmi2Error for a refusal, fmi2Fatal for a raising doStep) and
    # what the slave logged before raising
    assert any("are not all Real variables" in m for m in messages)
    assert any("serialized FMU state does not decode" in m for m in messages)
    assert any("RuntimeError: negative input" in m and "logged before: about to fail" in m for m in messages)


def test_modelica_slaves_survive_many_instantiations(modelica_fmus, tmp_path):
    fmus = modelica_fmus
    rounds = 10  # their namespaces held 5 references: freed at the 5th instantiation before the fix
    result = _run_driver(tmp_path, list(fmus.values()), rounds)
    _check(result, list(fmus), rounds, constant=set(fmus))


def test_instances_made_in_python_raise_the_original_exceptions(built_fmus):
    from escmrac.fmus.toolchain.build import slave_class

    _, cls = slave_class("escmrac.fmus.slaves.escmrac_plant")
    slave = cls(instance_name="py")
    out = next(v.value_reference for v in slave.variables if v.causality == "output")
    with pytest.raises(ValueError, match="cannot be set"):
        slave.set_real([out], [1.0])
    state = cls._fmu_state_from_bytes(b"\xffjunk")  # never raises (pythonfmu calls it on the class)
    with pytest.raises(ValueError, match="does not decode"):
        slave._set_fmu_state(state)
    assert cls._fmu_state_from_bytes(cls._fmu_state_to_bytes(slave._get_fmu_state())) == json.loads(
        json.dumps(slave._get_fmu_state())
    )


def _valgrind_errors(stderr: str) -> list[str]:
    """valgrind's error reports (blocks of lines between its empty lines), prefixes removed."""
    blocks, current = [], []
    for line in stderr.splitlines():
        m = re.match(r"==\d+== ?(.*)", line)
        if not m:
            continue
        if m.group(1).strip():
            current.append(m.group(1))
        elif current:
            blocks.append("\n".join(current))
            current = []
    return [b for b in blocks if b.startswith("Invalid")]


@pytest.mark.long
@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_the_loop_and_the_process_exit_are_free_of_invalid_accesses(thin_fmu, built_fmus, tmp_path):
    """Under valgrind (exact, where the crashes above are only likely): no invalid read or write
    outside the dynamic loader's own reports. Before the fix, among others: "Invalid read of size
    4 at finalizePythonInterpreter ... _dl_fini ... inside a block of size 128 free'd"."""
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    # sys.executable as it is: in a venv it is a link whose location tells Python the venv (its
    # resolved target would run without the venv's packages)
    proc = subprocess.run(
        [
            "valgrind",
            "--tool=memcheck",
            "--error-limit=no",
            "--num-callers=30",
            sys.executable,
            str(script),
            "2",
            str(thin_fmu),
            str(built_fmus["ContactEnvironment"]),
        ],
        capture_output=True,
        text=True,
        timeout=1200,
        env={**os.environ, "PYTHONMALLOC": "malloc"},
    )
    own_lines = [line for line in proc.stderr.splitlines() if not re.match(r"==\d+==", line)]
    assert proc.returncode == 0, "\n".join(own_lines[-30:])  # the driver's own error, not valgrind's noise
    _check(json.loads(proc.stdout.strip().splitlines()[-1]), ["MemToy", "ContactEnvironment"], 2, {"MemToy"})
    ours = [b for b in _valgrind_errors(proc.stderr) if "dl-load.c" not in b]
    assert not ours, ours[:2]
