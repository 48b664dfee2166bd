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
