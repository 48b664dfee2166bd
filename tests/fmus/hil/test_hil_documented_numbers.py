"""The numbers of the HIL protocol as docs/hil.md gives them, typed in: the command flags, the
device's and the adapter's status bits, the message types, the sizes of each version, the tag and
key lengths, the default port. Both twins are held to them: `fmus/hil/protocol.py` and the C
header generated from it, `fmus/native/src/hil_constants.h` (read as text: no compiler needed).
The datagram layout itself is rebuilt byte by byte in test_hil_protocol.py and test_hardening_hil.py."""

from __future__ import annotations

import re
from pathlib import Path

from escmrac.fmus.hil import protocol as proto

DOCUMENTED = {
    # command flags: 1 ENABLE, 2 HELLO, 4 FAULT, 8 FINAL, 16 RETRY
    "FLAG_ENABLE": 1,
    "FLAG_HELLO": 2,
    "FLAG_FAULT": 4,
    "FLAG_FINAL": 8,
    "FLAG_RETRY": 16,
    # device status: 1/2 limit switch axis 1/2, 4 fault, 8 e-stop, 16 watchdog, 32 enabled, 64 clamped
    "STATUS_LIMIT_1": 1,
    "STATUS_LIMIT_2": 2,
    "STATUS_FAULT": 4,
    "STATUS_ESTOP": 8,
    "STATUS_WATCHDOG": 16,
    "STATUS_ENABLED": 32,
    "STATUS_DEVICE_CLAMPED": 64,
    # the adapter's bits ("Safety behaviour"): 256 lost link, 512 clamped, 1024/2048 faults, 4096 bad input
    "ADAPTER_LINK_LOST": 256,
    "ADAPTER_FORCE_CLAMPED": 512,
    "ADAPTER_POSITION_LIMIT": 1024,
    "ADAPTER_DEVICE_FAULT": 2048,
    "ADAPTER_BAD_INPUT": 4096,
    "TYPE_COMMAND": 1,
    "TYPE_STATE": 2,
    "VERSION": 1,
    "VERSION_AUTH": 2,
    "COMMAND_SIZE": 48,
    "STATE_SIZE": 84,
    "COMMAND_SIZE_V2": 60,
    "STATE_SIZE_V2": 96,
    "TAG_SIZE": 16,
    "MIN_KEY_BYTES": 32,
    "DEFAULT_PORT": 50210,
}


def test_the_python_protocol_has_the_documented_numbers():
    assert {name: getattr(proto, name, None) for name in DOCUMENTED} == DOCUMENTED
    assert proto.MAGIC == b"TTHL"


def test_the_c_protocol_has_the_documented_numbers():
    header = Path(__file__).resolve().parents[3] / "fmus" / "native" / "src" / "hil_constants.h"
    defines = {
        m.group(1): int(m.group(2))
        for m in re.finditer(r"^#define HIL_(\w+) (\d+)u?\s*$", header.read_text(), re.MULTILINE)
    }
    assert {name: defines.get(name) for name in DOCUMENTED} == DOCUMENTED
