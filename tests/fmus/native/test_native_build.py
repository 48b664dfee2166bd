"""`escmrac build`'s library function writes the native FMUs beside the Python ones; the build's
binary cache and its fallback to the system cc."""

from __future__ import annotations

import shutil
import sys
import zipfile

import pytest

from escmrac.fmus.toolchain import native_build
from escmrac.fmus.toolchain.build import FMUS, build_fmus, native_fmu_paths
from escmrac.fmus.toolchain.native_codegen import MODELS


@pytest.mark.slow
def test_full_build_writes_the_native_fmus_beside_the_python_ones(tmp_path):
    python = build_fmus(tmp_path)
    assert set(python) == set(FMUS)  # the return value lists the Python FMUs only
    native = native_fmu_paths(tmp_path)
    assert set(native) == {f"native/fmi{v}/{n}" for n in MODELS for v in (2, 3)}
    for key, path in native.items():
        assert path == tmp_path / f"{key}.fmu"
        with zipfile.ZipFile(path) as zf:
            assert f'fmiVersion="{key[10]}.0"' in zf.read("modelDescription.xml").decode()


def test_partial_build_writes_native_twins_only_on_request(tmp_path):
    build_fmus(tmp_path / "a", ["Plant"])
    assert native_fmu_paths(tmp_path / "a") == {}
    build_fmus(tmp_path / "b", ["Plant", "EscMracController"], native=True)
    assert set(native_fmu_paths(tmp_path / "b")) == {
        f"native/fmi{v}/{n}" for n in ("Plant", "EscMracController") for v in (2, 3)
    }  # the requested ones, not the other five


@pytest.mark.slow
def test_unchanged_sources_reuse_the_cached_binaries(tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    monkeypatch.setattr(native_build, "_compiler_identity", lambda compiler: "fixed")
    first = native_build.build_native_fmus(tmp_path / "one", ["ContactEnvironment"], cache_dir=cache)
    stamps = {p: p.stat().st_mtime_ns for p in cache.rglob("ContactEnvironment.*")}
    assert len(stamps) == 7  # 3 FMI 2 + 4 FMI 3 platforms
    # a cold cache is said before the minutes it may take, with each binary as it is done; a warm
    # one says nothing
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith(
        f"escmrac: compiling 7 native FMU binaries (1 FMU, FMI 2.0 and 3.0, 4 platform(s)) into {cache}, "
    ), err
    done = [ln for ln in err if ln.startswith("escmrac: native binary ")]
    assert [ln.split()[3] for ln in done] == [f"{k}/7" for k in range(1, 8)], err
    targets = {(p.zig_target, v) for p in native_build.PLATFORMS for v in p.folder}
    said = {(ln.rsplit(", ", 1)[1].rstrip(")"), int(ln.split("FMI ")[1][0])) for ln in done}
    assert said == targets and all("(ContactEnvironment, FMI " in ln for ln in done), err

    def no_compiler(*args, **kwargs):
        raise AssertionError("compiled again although nothing changed")

    monkeypatch.setattr(native_build.subprocess, "run", no_compiler)
    second = native_build.build_native_fmus(tmp_path / "two", ["ContactEnvironment"], cache_dir=cache)
    assert {p: p.stat().st_mtime_ns for p in cache.rglob("ContactEnvironment.*")} == stamps
    assert "compiling" not in capsys.readouterr().err
    for key in first:
        with zipfile.ZipFile(first[key]) as a, zipfile.ZipFile(second[key]) as b:
            assert {n: a.read(n) for n in a.namelist()} == {n: b.read(n) for n in b.namelist()}


@pytest.mark.slow
@pytest.mark.skipif(
    not sys.platform.startswith("linux") or shutil.which("cc") is None,
    reason="the fallback is the system cc on Linux",
)
def test_without_zig_the_system_cc_builds_the_linux_binary(tmp_path, monkeypatch):
    monkeypatch.setattr(native_build, "zig_command", lambda: None)
    paths = native_build.build_native_fmus(tmp_path, ["ContactEnvironment"], cache_dir=tmp_path / "cache")
    for (name, version), path in paths.items():
        with zipfile.ZipFile(path) as zf:
            binaries = [n for n in zf.namelist() if n.startswith("binaries/")]
        assert binaries == [f"binaries/{'linux64' if version == 2 else 'x86_64-linux'}/{name}.so"]


def test_the_binary_cache_is_where_the_docs_say(monkeypatch, tmp_path):
    """docs/fmus.md: binaries are cached in $ESCMRAC_NATIVE_CACHE, default ~/.cache/escmrac/native
    ($XDG_CACHE_HOME for ~/.cache)."""
    from pathlib import Path

    monkeypatch.delenv("ESCMRAC_NATIVE_CACHE", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert native_build._cache_root() == tmp_path / "home" / ".cache" / "escmrac" / "native"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert native_build._cache_root() == tmp_path / "xdg" / "escmrac" / "native"
    monkeypatch.setenv("ESCMRAC_NATIVE_CACHE", str(tmp_path / "mine"))
    assert native_build._cache_root() == Path(tmp_path / "mine")


def test_the_per_target_flags_are_part_of_the_binary_cache_key(monkeypatch, tmp_path):
    """A changed target flag (e.g. the macOS install name, issue 21) rebuilds the binary: the flags
    the compile command carries are part of the key."""
    monkeypatch.setattr(native_build, "_compiler_identity", lambda compiler: "fixed")
    files = native_build.source_files("ReferenceSignal", 3)
    keys = {}
    for platform in native_build.PLATFORMS:
        before = native_build._cached_binary("ReferenceSignal", platform, ["zig"], files, tmp_path)
        with monkeypatch.context() as m:
            flags = native_build._target_flags
            m.setattr(native_build, "_target_flags", lambda n, p, flags=flags: [*flags(n, p), "-DX"])
            after = native_build._cached_binary("ReferenceSignal", platform, ["zig"], files, tmp_path)
        assert before != after, platform
        keys[platform.zig_target] = before
    assert len(set(keys.values())) == len(keys)  # and each target has its own
