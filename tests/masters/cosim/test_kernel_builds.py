"""The compiled kernel is there wherever a C compiler is (docs/master.md: compiled on first use by
``cc`` or the ziglang package into ~/.cache/escmrac): test_master_kernel.py skips itself when the
kernel is unavailable, so this test is what fails when a working compiler yields no kernel."""

import shutil
import subprocess

import pytest

from escmrac.masters.cosim import kernel


@pytest.mark.skipif(not kernel.compilers(), reason="no C compiler (cc) and no ziglang package")
def test_with_a_compiler_the_kernel_compiles_loads_and_is_the_auto_loop(tmp_path):
    assert kernel.library() is not None, kernel.unavailable()
    assert kernel.choose("auto") is kernel.library() and kernel.choose("kernel") is kernel.library()
    assert kernel.choose("python") is None
    # a fresh cache: compiled from kernel.c into kernel-<key>.so there, found there the second time
    path, why = kernel.compile_kernel(folder=tmp_path)
    assert why == "" and path.parent == tmp_path and path.name.startswith("kernel-") and path.suffix == ".so"
    assert kernel.compile_kernel(folder=tmp_path) == (path, "")


@pytest.mark.skipif(shutil.which("cc") is None, reason="no system cc")
def test_a_failed_compile_names_each_compiler_and_its_last_error_line(monkeypatch, tmp_path):
    """docs/master.md ("Build and fallback"): when no compiler works the run says why, compiler by
    compiler; nothing is left in the cache."""
    bad = tmp_path / "bad.c"
    bad.write_text("int broken(void) { return ; }\nint also = ;\n")
    done = subprocess.run(["cc", *kernel.FLAGS, "-o", str(tmp_path / "x.so"), str(bad), "-lm"],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    cache = tmp_path / "cache"
    monkeypatch.setattr(kernel, "compilers", lambda: [["cc"], [str(tmp_path / "no-such-cc")]])
    path, why = kernel.compile_kernel(bad, cache)
    first, second = why.split("; ")
    assert path is None and first == f"cc: {[last]}"
    assert second.startswith(f"{tmp_path / 'no-such-cc'}: ") and "No such file" in second
    assert not list(cache.glob("kernel-*"))
    monkeypatch.setattr(kernel, "compilers", lambda: [])
    assert kernel.compile_kernel(bad, cache) == (None, "no C compiler found (cc, python -m ziglang cc)")


@pytest.mark.slow  # three compiler runs
def test_the_cache_key_is_the_source_flags_and_compiler(monkeypatch, tmp_path):
    """Another source, or the same with another compiler, is another kernel-<key>.so."""
    if not kernel.compilers():
        pytest.skip("no C compiler")
    cc = kernel.compilers()[0]
    monkeypatch.setattr(kernel, "compilers", lambda: [cc])
    one, _ = kernel.compile_kernel(folder=tmp_path)
    other = tmp_path / "kernel.c"
    other.write_bytes(kernel.SOURCE.read_bytes() + b"\n/* another source */\n")
    two, _ = kernel.compile_kernel(other, tmp_path)
    monkeypatch.setattr(kernel, "compilers", lambda: [[*cc, "-O1"]])
    three, _ = kernel.compile_kernel(folder=tmp_path)
    assert len({one, two, three}) == 3 and all(p.is_file() for p in (one, two, three))


def test_without_a_working_compiler_the_reason_is_kept_said_once_and_refused_for_kernel(
    monkeypatch, tmp_path, capsys
):
    """docs/master.md ("Build and fallback"): no compiler worked, so the master steps in Python and
    says so once per process, with the reason; ``loop="kernel"`` is refused with it. The compiler
    here really fails (``false``); the cache is an empty folder of this test."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(kernel, "compilers", lambda: [["false"]])
    monkeypatch.setattr(kernel, "_lib", None)
    monkeypatch.setattr(kernel, "_why_not", None)
    monkeypatch.setattr(kernel, "_told", False)
    tries = []
    compile_kernel = kernel.compile_kernel
    monkeypatch.setattr(kernel, "compile_kernel", lambda *a: tries.append(a) or compile_kernel(*a))
    assert kernel.choose("auto") is None and kernel.choose(None) is None
    why = kernel.unavailable()
    assert tries == [()] and why.startswith("false: ")  # tried once per process
    err = capsys.readouterr().err.splitlines()
    assert err == [f"escmrac: no C compiler worked, so the master steps in Python (slower): {why}"]
    with pytest.raises(RuntimeError, match="the compiled stepping kernel is not available: false: "):
        kernel.choose("kernel")
    assert kernel.choose("python") is None


def test_a_cached_kernel_that_does_not_load_is_the_reason(monkeypatch, tmp_path):
    """A kernel-<key>.so in the cache that is no shared library (e.g. cut short): the master steps
    in Python and names that file and the loader's error."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(kernel, "compilers", lambda: [["cc"]])
    key_path, _ = kernel.compile_kernel(folder=tmp_path / "probe") if shutil.which("cc") else (None, "")
    if key_path is None:
        pytest.skip("no system cc")
    broken = kernel.cache_dir() / key_path.name
    broken.parent.mkdir(parents=True)
    broken.write_bytes(b"not a shared library")
    monkeypatch.setattr(kernel, "_lib", None)
    monkeypatch.setattr(kernel, "_why_not", None)
    assert kernel.library() is None
    assert kernel.unavailable().startswith(f"{broken}: ")
