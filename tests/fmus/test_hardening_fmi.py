"""FMI 2.0 conformance of the pythonfmu FMUs (issue 13), through raw FMI calls on the built FMUs:
calls outside the state machine and negative or zero step sizes are fmi2Error with a log line;
freed, twice-freed and foreign FMU states are fmi2Error without harm; refusals that leave the
instance usable (a set on an output or a fixed parameter) are fmi2Error, not fmi2Fatal, and the
instance steps on afterwards. The guard library doing it sits between the FMU's loader and pythonfmu."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from hardening_fmu import ERROR, OK, RawFmu

from escmrac.fmus.toolchain import guard, python_loader


@pytest.fixture
def fmu(built_fmus):
    opened = []

    def make(name="ContactEnvironment", instance=None):
        f = RawFmu(built_fmus[name], instance or f"{name}{len(opened)}")
        opened.append(f)
        return f

    yield make
    for f in opened:
        f.close()


def initialized(f):
    assert (f.setup(), f.enter(), f.exit()) == (OK, OK, OK)
    return f


def refused_with_log(f, status, *needles):
    assert status == ERROR, (status, f.messages)
    text = " | ".join(f.logged(ERROR))
    for needle in needles:
        assert needle in text, f.messages
    f.messages.clear()


def still_steps(f, t=0.0, h=1e-3):
    assert f.do_step(t, h) == OK, f.messages


def test_do_step_before_exit_initialization_mode(fmu):
    f = fmu()
    assert f.setup() == OK
    refused_with_log(f, f.do_step(0.0, 1e-3), "fmi2DoStep refused in Instantiated")
    assert f.enter() == OK
    refused_with_log(f, f.do_step(0.0, 1e-3), "fmi2DoStep refused in Initialization Mode")
    assert f.exit() == OK
    still_steps(f)


def test_do_step_after_terminate_and_terminate_twice(fmu):
    f = initialized(fmu())
    still_steps(f)
    assert f.terminate() == OK
    refused_with_log(f, f.do_step(1e-3, 1e-3), "fmi2DoStep refused in Terminated")
    refused_with_log(f, f.terminate(), "fmi2Terminate refused in Terminated")
    assert f.get_real("fe1")[0] == OK  # final values may still be read


@pytest.mark.parametrize("h", [-1e-3, 0.0])
def test_negative_or_zero_step_on_the_controller(fmu, h):
    f = initialized(fmu("EscMracController"))
    refused_with_log(f, f.do_step(0.0, h), "communication step size", "must be > 0")
    still_steps(f)


def test_set_on_an_output_is_an_error_and_the_instance_stays_usable(fmu):
    f = initialized(fmu())
    refused_with_log(f, f.set_real("fe1", 1.0), "output 'fe1' cannot be set")
    assert f.set_real("x1", 0.01) == OK
    still_steps(f)
    status, fe1 = f.get_real("fe1")
    assert status == OK and fe1 == pytest.approx(2.0 * 0.01)  # k_e = 2 N/m: it computes on


def test_set_on_a_fixed_parameter_after_initialization_is_an_error(fmu):
    f = initialized(fmu())
    refused_with_log(f, f.set_real("k_e", 5.0), "parameter 'k_e' is fixed after initialization")
    assert f.set_real("x1", 0.01) == OK
    still_steps(f)
    assert f.get_real("fe1")[1] == pytest.approx(2.0 * 0.01)  # k_e unchanged


def test_set_after_terminate_is_an_error(fmu):
    f = initialized(fmu())
    assert f.terminate() == OK
    refused_with_log(f, f.set_real("x1", 0.01), "fmi2SetReal refused in Terminated")


def test_state_round_trip_still_works(fmu):
    f = initialized(fmu("Plant"))
    assert f.set_real("u1", 1.0) == OK
    status, state = f.get_state()
    assert status == OK and state.value
    still_steps(f)
    x_after = f.get_real("x1")[1]
    assert f.set_state(state) == OK
    still_steps(f)
    assert f.get_real("x1")[1] == x_after  # the same step again from the saved state
    assert f.free_state(state) == OK and state.value is None


def test_freed_state_and_double_free_are_errors(fmu):
    f = initialized(fmu("Plant"))
    status, state = f.get_state()
    token = state.value
    assert f.free_state(state) == OK
    stale = type(state)(token)
    refused_with_log(f, f.set_state(stale), "fmi2SetFMUstate refused", "not a live state")
    refused_with_log(f, f.free_state(stale), "fmi2FreeFMUstate refused", "freed twice")
    still_steps(f)


def test_state_of_another_instance_is_an_error(fmu):
    a, b = initialized(fmu("Plant")), initialized(fmu("Plant"))
    status, state = a.get_state()
    assert status == OK
    refused_with_log(b, b.set_state(state), "not a live state of this instance")
    assert a.set_state(state) == OK
    still_steps(b)


def test_set_fmu_state_with_a_freed_state_does_not_crash_the_host(built_fmus, tmp_path):
    # in a child process: before the guard this segfaulted the importer
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).resolve().parents[1] / "helpers")!r})
        from hardening_fmu import RawFmu
        f = RawFmu({str(built_fmus["Plant"])!r}, "plant")
        f.setup(); f.enter(); f.exit()
        for k in range(50):
            status, state = f.get_state()
            token = state.value
            f.free_state(state)
            state.value = token
            assert f.set_state(state) == 3, "expected fmi2Error"
            assert f.do_step(k * 1e-3, 1e-3) == 0  # from the last point reached
        f.close()
        print("survived")
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "survived" in p.stdout, p.stderr[-2000:]


def test_every_linux_fmu_ships_the_guard_between_loader_and_pythonfmu(built_fmus):
    from escmrac.fmus.toolchain.python_loader import REAL_LIBRARY

    for name, path in built_fmus.items():
        with zipfile.ZipFile(path) as zf:
            assert (
                zf.read(f"binaries/linux64/{REAL_LIBRARY}") == guard.guard_binary()
            )  # what the loader loads
            assert guard.real_name(REAL_LIBRARY) in [n.rsplit("/", 1)[-1] for n in zf.namelist()]


def test_the_guard_and_the_loader_take_every_fmi_type_from_the_vendored_headers():
    """One set of FMI 2.0 definitions (issue 21): the guard and the loader include the native FMUs'
    fmi2Functions.h and declare no fmi2 type or FMI function-pointer type of their own (their hand-made
    copies had drifted: fmi2StatusKind an int in one, an enum in the other)."""
    for source in (guard.SOURCE, python_loader.SOURCE):
        text = source.read_text()
        assert '#include "fmi2Functions.h"' in text, source
        assert (python_loader.FMI_INCLUDE / "fmi2Functions.h").is_file()
        flat = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        while (inner := re.sub(r"\{[^{}]*\}", "", flat)) != flat:  # struct/enum bodies, function bodies
            flat = inner
        names = []
        for decl in re.findall(r"\btypedef\b([^;]*);", flat):  # the declared name of each typedef
            found = re.search(r"\(\s*\*\s*(\w+)\s*\)", decl) or re.search(r"(\w+)\s*(?:\(|\[|$)", decl)
            names.append(found.group(1))
        assert names and not [n for n in names if n.startswith("fmi2")], (source, names)
