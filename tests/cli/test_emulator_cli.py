"""`escmrac thrusttube-emulator`'s documented defaults and its key maker (docs/hil.md, "Quick start"
and "The emulator"): `--make-key FILE` writes 64 random hex digits with mode 600, which the key
loader takes; without options the emulator binds 127.0.0.1:50210 with a 5 ms watchdog armed 1 ms
early, catches up 0.25 ms before a command is due and does not spin. The Emulator is replaced by a
stub that records its arguments, so no socket is opened."""

from __future__ import annotations

import re
import stat

import pytest

from escmrac import cli
from escmrac.cli import emulator as emulator_cli
from escmrac.fmus.hil import protocol as proto


def test_make_key_writes_64_hex_digits_only_the_owner_can_read(tmp_path, capsys):
    path = tmp_path / "hil.key"
    assert cli.main(["thrusttube-emulator", "--make-key", str(path)]) == 0
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    text = path.read_text()
    assert re.fullmatch(r"[0-9a-f]{64}\s*", text), text
    assert proto.load_key(path) == text.strip().encode()  # what both ends read
    other = tmp_path / "other.key"
    assert cli.main(["thrusttube-emulator", "--make-key", str(other)]) == 0
    assert other.read_text() != text  # random, not a fixed key
    assert text[:32] != text[32:64]  # 32 random bytes, not 16 written twice
    assert f"wrote {path}" in capsys.readouterr().out


class Stop(Exception):
    pass


def test_the_emulator_defaults_are_the_documented_ones(monkeypatch):
    seen = {}

    def emulator(bind, params, seed, watchdog_ms, watchdog_lead_ms, faults, log, key, **kw):
        seen.update(bind=bind, seed=seed, watchdog_ms=watchdog_ms, lead=watchdog_lead_ms, key=key, **kw)
        raise Stop

    monkeypatch.setattr(emulator_cli, "Emulator", emulator)
    with pytest.raises(Stop):
        cli.main(["thrusttube-emulator", "--insecure-v1"])
    assert seen["bind"] == ("127.0.0.1", 50210)  # loopback, port 50210
    assert (seen["watchdog_ms"], seen["lead"]) == (5.0, 1.0)
    assert (seen["catch_up_ms"], seen["spin_ms"]) == (0.25, 0.0)
    assert seen["key"] is None and seen["verbose"] is False  # version 1 only when asked for
