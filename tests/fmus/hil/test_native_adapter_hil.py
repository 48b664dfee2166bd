"""HIL end to end with the native FMUs: the scenarios of tests/fmus/hil/test_hil_loop.py (`escmrac run
engraving_hil.ssp --realtime` against the emulator process, real UDP on loopback) with the
native ThrustTubeAdapter and EscMracController swapped in for the Python ones, speaking protocol
version 2 (the default) under the key in $ESCMRAC_HIL_KEY_FILE, as there."""

from __future__ import annotations

import shutil

import hil_loop_scenarios as scenarios
import pytest
from fmpy import read_model_description

from escmrac.masters.structure.reader import open_system
from escmrac.masters.structure.systems import HIL_SSD
from escmrac.masters.structure.shipped import SYSTEM_DIR
from escmrac.masters.structure.packer import build_ssp


NATIVE = ("EscMracController", "ThrustTubeAdapter")
#: Both ends read the v2 key from $ESCMRAC_HIL_KEY_FILE (conftest.py's hil_key), as in test_hil_loop.py.
# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = [pytest.mark.usefixtures("hil_key"), pytest.mark.serial]


@pytest.fixture(scope="module")
def native_hil_ssp(fmu_dir, native_fmus, tmp_path_factory):
    """engraving_hil.ssp with the native controller and adapter, the Python reference components."""
    out = tmp_path_factory.mktemp("native_hil")
    fmus = out / "fmus"
    fmus.mkdir()
    for name in ("ReferenceSignal", "ReferenceModel"):
        shutil.copy(fmu_dir / f"{name}.fmu", fmus)
    for name in NATIVE:
        shutil.copy(native_fmus[(name, 2)], fmus / f"{name}.fmu")
    return build_ssp(fmus, out / "engraving_hil_native.ssp", SYSTEM_DIR / HIL_SSD)


def test_hil_parameter_set_enables_the_pd_superposition(native_hil_ssp):
    scenarios.hil_parameter_set_enables_the_pd_superposition(native_hil_ssp)


def test_the_archive_holds_the_native_fmus(native_hil_ssp):
    with open_system(native_hil_ssp, "hil") as system:
        for name in NATIVE:
            md = read_model_description(str(system.components[name].fmu_path))
            assert "native C" in md.generationTool, md.generationTool


@pytest.mark.slow
def test_no_device_answering_is_one_clear_line(native_hil_ssp, tmp_path):
    scenarios.no_device_answering_is_one_clear_line(native_hil_ssp, tmp_path)


@pytest.mark.slow
def test_a_realtime_factor_other_than_1_is_refused_before_the_device_hears_anything(native_hil_ssp, tmp_path):
    scenarios.a_realtime_factor_other_than_1_is_refused_before_the_device_hears_anything(
        native_hil_ssp, tmp_path
    )


@pytest.mark.slow
@pytest.mark.realtime  # the scenarios of test_hil_loop.py: wall-clock bounds
@pytest.mark.parametrize("pset", ["paper-experiment", "paper-experiment-siso"])
def test_hil_run_at_1khz_tracks_like_the_pure_simulation(native_hil_ssp, tmp_path, pset):
    scenarios.hil_run_at_1khz_tracks_like_the_pure_simulation(native_hil_ssp, tmp_path, pset)


@pytest.mark.slow
@pytest.mark.realtime  # the scenarios of test_hil_loop.py: wall-clock bounds
def test_link_loss_stops_the_run_within_100_ms_with_a_clear_error(native_hil_ssp, tmp_path):
    scenarios.link_loss_stops_the_run_within_100_ms_with_a_clear_error(native_hil_ssp, tmp_path)


@pytest.mark.slow
@pytest.mark.realtime  # the scenarios of test_hil_loop.py: wall-clock bounds
def test_frozen_device_gets_the_zero_force_command(native_hil_ssp, tmp_path):
    scenarios.frozen_device_gets_the_zero_force_command(native_hil_ssp, tmp_path)


@pytest.mark.slow
@pytest.mark.realtime  # the scenarios of test_hil_loop.py: wall-clock bounds
def test_master_killed_mid_run_the_watchdog_zeroes_the_force_within_5_ms(native_hil_ssp, tmp_path):
    scenarios.master_killed_mid_run_the_watchdog_zeroes_the_force_within_5_ms(native_hil_ssp, tmp_path)


@pytest.mark.slow
@pytest.mark.realtime  # the scenarios of test_hil_loop.py: wall-clock bounds
def test_a_second_run_against_one_emulator_starts_at_home(native_hil_ssp, tmp_path):
    scenarios.second_run_against_one_emulator_starts_at_home(native_hil_ssp, tmp_path)
