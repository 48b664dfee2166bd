"""A fuzz test over every FMU the build writes (the Python FMUs, the native FMI 2.0 and 3.0 twins),
each case in its own process (tests/helpers/fuzz_driver.py): call order, NULL and empty
arguments, a wrong GUID / instantiationToken, time going backwards or jumping ahead, a NaN step
size, NaN/Inf/1e308 inputs and parameters, instantiating again after freeInstance with the
library kept loaded. Wanted: 0 crashes, 0 non-finite outputs returned with OK, every misuse
refused. The quick tier runs the call-order case on every FMU; the full tier every case."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from escmrac.fmus.hil import protocol as proto

DRIVER = Path(__file__).resolve().parents[1] / "helpers" / "fuzz_driver.py"
QUICK_CASE = "call_order"
CASES = [
    "null_arguments",
    "wrong_guid",
    "time_backwards",
    "bad_inputs",
    "bad_parameters",
    "instantiate_again",
]


@pytest.fixture(scope="module")
def python_fmus(built_fmus, tmp_path_factory) -> dict[str, Path]:
    """The build's Python FMUs and the Python ThrustTubeAdapter (built on its own, as its tests do)."""
    from escmrac.fmus.toolchain.build import build_fmu

    adapter = build_fmu("escmrac.fmus.slaves.escmrac_thrusttube_adapter", tmp_path_factory.mktemp("adapter"))
    return {**built_fmus, "ThrustTubeAdapter": adapter}


def _fmus(built_fmus, native_fmus) -> dict[str, tuple[Path, int]]:
    fmus = {f"python/{name}": (path, 2) for name, path in built_fmus.items()}
    fmus.update({f"native/fmi{v}/{name}": (path, v) for (name, v), path in native_fmus.items()})
    return fmus


LABELS = [f"python/{n}" for n in ("ReferenceSignal", "ReferenceModel", "Plant", "ContactEnvironment")] + [
    f"python/{n}"
    for n in ("EscMracController", "UnilateralContactEnvironment", "ThrustTubeDevice", "ThrustTubeAdapter")
]
NATIVE = [
    "ReferenceSignal",
    "ReferenceModel",
    "Plant",
    "ContactEnvironment",
    "EscMracController",
    "UnilateralContactEnvironment",
    "ThrustTubeDevice",
    "ThrustTubeAdapter",
]
LABELS += [f"native/fmi{v}/{n}" for v in (2, 3) for n in NATIVE]


def run_case(built_fmus, native_fmus, label: str, case: str) -> None:
    fmus = _fmus(built_fmus, native_fmus)
    if label not in fmus:
        pytest.skip(f"{label} is not built here")
    path, version = fmus[label]
    env = {k: v for k, v in os.environ.items() if k != proto.KEY_ENV}  # the adapter faults without its key
    result = subprocess.run(
        [sys.executable, str(DRIVER), str(path), str(version), case],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert result.returncode == 0, (
        f"{label} {case}: crashed (return code {result.returncode}): {result.stderr[-3000:]}"
    )
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert not report["violations"], f"{label} {case}: " + "\n".join(report["violations"])


@pytest.mark.parametrize("label", LABELS)
def test_fuzz_call_order_on_every_fmu(label, python_fmus, native_fmus):
    run_case(python_fmus, native_fmus, label, QUICK_CASE)


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("label", LABELS)
def test_fuzz_every_case_on_every_fmu(label, case, python_fmus, native_fmus):
    run_case(python_fmus, native_fmus, label, case)
