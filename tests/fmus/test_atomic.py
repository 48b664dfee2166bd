"""escmrac.fmus.atomic: the one atomic-write helper (issue 24): the whole file or the old one, the
ordinary file mode, no temporary file left behind, the pid in the temporary name."""

from __future__ import annotations

import os
import stat

import pytest

from escmrac.fmus import atomic


def ordinary() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def test_text_is_written_with_the_ordinary_mode(tmp_path):
    dest = tmp_path / "sub" / "a.txt"  # the folder is created
    atomic.atomic_write_text(dest, "é\nb\r\n")
    assert dest.read_bytes() == "é\nb\r\n".encode()  # UTF-8, newlines as given
    assert stat.S_IMODE(dest.stat().st_mode) == ordinary()  # not mkstemp's 0600
    assert os.listdir(dest.parent) == ["a.txt"]


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_the_mode_follows_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        assert atomic.ordinary_mode() == 0o666 & ~mask
        atomic.atomic_write_bytes(tmp_path / "b", b"x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "b").stat().st_mode) == 0o666 & ~mask


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    dest = tmp_path / "c.fmu"
    dest.write_bytes(b"old")
    seen = []

    def write(tmp):
        seen.append(tmp.name)
        tmp.write_bytes(b"half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic.write_atomic(dest, write, suffix=".fmu")
    assert dest.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["c.fmu"]
    name = seen[0]  # beside the target, hidden, with this process's id, ending in the suffix
    assert name.startswith(f".c.fmu.{os.getpid()}.") and name.endswith(".fmu")


def test_temporary_is_left_for_the_caller_to_rename(tmp_path):
    tmp = atomic.temporary(tmp_path / "d.csv", lambda p: p.write_text("1"))
    assert tmp.parent == tmp_path and tmp.read_text() == "1"
    assert stat.S_IMODE(tmp.stat().st_mode) == ordinary()
    assert not (tmp_path / "d.csv").exists()
