"""Hardware in the loop end to end: `escmrac run engraving_hil.ssp --realtime` against the emulator.

Both are real processes talking UDP on loopback. The HIL SSP is engraving.ssd with Plant +
ContactEnvironment replaced by the ThrustTubeAdapter (an SSP edit only, checked here too). The
master and the emulator run with SCHED_FIFO where the machine allows it (`--rt-priority`), as a
HIL set-up on a shared 2-core machine should; the measured figures are printed (pytest -s).
The scenarios are in tests/helpers/hil_loop_scenarios.py (test_native_adapter_hil.py runs them too).
"""

from __future__ import annotations

import hil_loop_scenarios as scenarios
import pytest
from lxml import etree

from escmrac.masters.structure.reader import NS
from escmrac.masters.structure.shipped import SYSTEM_DIR
from escmrac.masters.structure.packer import build_hil_ssp

#: Both ends read the key of protocol version 2 from $ESCMRAC_HIL_KEY_FILE (conftest.py's hil_key).
# real UDP links with timeouts: one at a time under pytest-xdist (tests/helpers/serial_lock.py)
pytestmark = [pytest.mark.usefixtures("hil_key"), pytest.mark.serial]


@pytest.fixture(scope="module")
def hil_ssp(fmu_dir, tmp_path_factory):
    return build_hil_ssp(fmu_dir, tmp_path_factory.mktemp("hil") / "engraving_hil.ssp")


def test_hil_ssd_is_the_simulation_with_plant_and_environment_swapped():
    read = lambda name: etree.parse(str(SYSTEM_DIR / name)).getroot()  # noqa: E731
    sim, hil = read("engraving.ssd"), read("engraving_hil.ssd")
    comps = lambda root: {c.get("name"): c for c in root.iterfind(".//ssd:Component", NS)}  # noqa: E731
    conns = lambda root: {  # noqa: E731
        tuple(c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
        for c in root.iterfind(".//ssd:Connection", NS)
    }
    swapped = {"Plant", "ContactEnvironment"}
    assert set(comps(hil)) == set(comps(sim)) - swapped | {"ThrustTubeAdapter"}
    for name in set(comps(sim)) - swapped:  # the other components are untouched
        a, b = comps(sim)[name], comps(hil)[name]
        assert a.get("source") == b.get("source")
        assert [(k.get("name"), k.get("kind")) for k in a.iterfind(".//ssd:Connector", NS)] == [
            (k.get("name"), k.get("kind")) for k in b.iterfind(".//ssd:Connector", NS)
        ]
    rename = lambda c: "ThrustTubeAdapter" if c in swapped else c  # noqa: E731
    outer = {(rename(a), y, rename(b), u) for a, y, b, u in conns(sim) if not {a, b} <= swapped}
    assert conns(hil) == outer  # the same outer ports: u in, x and v out


def test_hil_parameter_set_enables_the_pd_superposition(hil_ssp):
    scenarios.hil_parameter_set_enables_the_pd_superposition(hil_ssp)


@pytest.mark.slow
def test_no_device_answering_is_one_clear_line(hil_ssp, tmp_path):
    scenarios.no_device_answering_is_one_clear_line(hil_ssp, tmp_path)


@pytest.mark.slow
def test_a_realtime_factor_other_than_1_is_refused_before_the_device_hears_anything(hil_ssp, tmp_path):
    scenarios.a_realtime_factor_other_than_1_is_refused_before_the_device_hears_anything(hil_ssp, tmp_path)


@pytest.mark.slow
@pytest.mark.realtime
@pytest.mark.parametrize("pset", ["paper-experiment", "paper-experiment-siso"])
def test_hil_run_at_1khz_tracks_like_the_pure_simulation(hil_ssp, tmp_path, pset):
    scenarios.hil_run_at_1khz_tracks_like_the_pure_simulation(hil_ssp, tmp_path, pset)


@pytest.mark.slow
@pytest.mark.realtime
def test_link_loss_stops_the_run_within_100_ms_with_a_clear_error(hil_ssp, tmp_path):
    scenarios.link_loss_stops_the_run_within_100_ms_with_a_clear_error(hil_ssp, tmp_path)


@pytest.mark.slow
@pytest.mark.realtime
def test_frozen_device_gets_the_zero_force_command(hil_ssp, tmp_path):
    scenarios.frozen_device_gets_the_zero_force_command(hil_ssp, tmp_path)


@pytest.mark.slow
@pytest.mark.realtime
def test_master_killed_mid_run_the_watchdog_zeroes_the_force_within_5_ms(hil_ssp, tmp_path):
    scenarios.master_killed_mid_run_the_watchdog_zeroes_the_force_within_5_ms(hil_ssp, tmp_path)


@pytest.mark.slow
@pytest.mark.realtime
def test_a_second_run_against_one_emulator_starts_at_home(hil_ssp, tmp_path):
    scenarios.second_run_against_one_emulator_starts_at_home(hil_ssp, tmp_path)
