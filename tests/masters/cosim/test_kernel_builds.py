"""The compiled kernel is there wherever a C compiler is (docs/master.md: compiled on first use by
``cc`` or the ziglang package into ~/.cache/escmrac): test_master_kernel.py skips itself when the
kernel is unavailable, so this test is what fails when a working compiler yields no kernel."""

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
