"""Shared pytest fixtures: the FMUs and SSP archives, built once per test session into a temp folder.

The helper modules the tests share are in tests/helpers/ (on sys.path: pyproject.toml's pytest
``pythonpath``); the fixtures shared by the tests of one folder are in that folder's conftest.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from realtime_helpers import REALTIME_TRIES
from serial_lock import hold

#: The quick tier (``python -m pytest -q``) leaves out the tests marked ``slow``: the long
#: end-to-end runs and the further cases of a test whose first case is quick. ``--full`` (CI,
#: the README's test command), a ``-m`` expression or a test named by its id selects them.
QUICK_DESELECTED = pytest.StashKey[int]()


def pytest_addoption(parser):
    parser.addoption(
        "--full",
        action="store_true",
        help="the whole suite: also the tests marked slow (CI and the README's test command run it)",
    )


class _WorkerCounts:
    """Under pytest-xdist the workers collect: the controller takes the quick tier's count from them."""

    def __init__(self, config):
        self.config = config

    def pytest_testnodedown(self, node, error):
        count = getattr(node, "workeroutput", {}).get("quick_deselected")
        if count is not None:
            self.config.stash[QUICK_DESELECTED] = count


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config):
    """pyproject's ``-n auto``: a worker per core for the whole suite (no paths given); a run of named
    files or tests (the edit loop, mutation testing) in this process, unless -n is on the command line."""
    asked = any(a.startswith(("-n", "--numprocesses")) for a in config.invocation_params.args)
    if not asked and config.args_source != pytest.Config.ArgsSource.TESTPATHS:
        return 0
    return None  # pytest-xdist's count: the cores


def pytest_configure(config):
    if config.pluginmanager.hasplugin("xdist") and not hasattr(config, "workerinput"):
        config.pluginmanager.register(_WorkerCounts(config), "escmrac-worker-counts")


def _quick_tier(config) -> bool:
    return not config.getoption("full") and not config.getoption("markexpr")


def _names(arg: str, nodeid: str) -> bool:
    """Whether a command-line test id (from the root or from tests/, with or without its case) names
    ``nodeid``."""
    return any(n == arg or n.endswith("/" + arg) for n in (nodeid, nodeid.split("[")[0]))


def pytest_terminal_summary(terminalreporter, config):
    if config.stash.get(QUICK_DESELECTED, 0):
        terminalreporter.write_line(
            f"quick tier: {config.stash[QUICK_DESELECTED]} tests marked slow were deselected; "
            "--full runs the whole suite (CI does)"
        )


def _mark_further_cases_slow(items) -> None:
    """A test marked ``one_case_quick`` keeps its first case in the quick tier; the others are slow."""
    seen = set()
    for item in items:
        if item.get_closest_marker("one_case_quick") is None:
            continue
        function = (item.nodeid.split("::")[0], getattr(item, "originalname", item.name))
        if function in seen:
            item.add_marker(pytest.mark.slow)
        seen.add(function)


def pytest_collection_modifyitems(config, items):
    _mark_further_cases_slow(items)
    if _quick_tier(config):
        named = [arg.replace("\\", "/") for arg in config.args if "::" in arg]
        slow = [
            item
            for item in items
            if item.get_closest_marker("slow") is not None
            and not any(_names(arg, item.nodeid) for arg in named)
        ]
        config.stash[QUICK_DESELECTED] = len(slow)
        if hasattr(config, "workeroutput"):  # a pytest-xdist worker: the controller prints the line
            config.workeroutput["quick_deselected"] = len(slow)
        if slow:
            config.hook.pytest_deselected(items=slow)
            dropped = set(map(id, slow))
            items[:] = [item for item in items if id(item) not in dropped]
    if hasattr(config, "workerinput"):  # pytest-xdist: the longest first, so none ends the run alone
        items.sort(key=lambda item: item.get_closest_marker("long") is None)
    if not config.pluginmanager.hasplugin("rerunfailures"):  # -p no:rerunfailures (.ci/mutation): one try
        return
    for item in items:
        if item.get_closest_marker("realtime") is not None and item.get_closest_marker("flaky") is None:
            item.add_marker(pytest.mark.flaky(reruns=REALTIME_TRIES - 1, reruns_delay=2))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Under pytest-xdist, a ``realtime`` test runs alone and a ``serial`` one beside no other serial
    one (tests/helpers/serial_lock.py); the lock covers the whole protocol, so a session fixture
    another test builds waits too."""
    kind = next((k for k in ("realtime", "serial") if item.get_closest_marker(k) is not None), "ordinary")
    with hold(kind, getattr(item.config, "workerinput", {}).get("testrunuid")):
        yield


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict[str, Path]:
    """{FMU name: path}: the five components (escmrac.fmus.toolchain.build.build_fmus) and the variant FMUs.

    Built once per source tree (tests/helpers/fmu_build_cache.py: a fresh copy for each session).
    """
    from escmrac.fmus.toolchain.build import build_fmus
    from escmrac.masters.structure.systems import VARIANT_FMUS
    from escmrac.masters.structure.packer import build_variant_fmus
    from fmu_build_cache import cached_build

    def build(out: Path) -> dict[str, Path]:
        return {**build_fmus(out), **build_variant_fmus(out)}

    # the variants' modules are in fmus/ (in the key); their list is the recipe
    return cached_build(
        f"conftest built_fmus: build_fmus + variants {VARIANT_FMUS!r}", build, tmp_path_factory.mktemp("fmus")
    )


@pytest.fixture(scope="session")
def fmu_dir(built_fmus) -> Path:
    """The folder holding :func:`built_fmus`."""
    return next(iter(built_fmus.values())).parent


@pytest.fixture(scope="session")
def built_ssp(fmu_dir, tmp_path_factory) -> Path:
    """``engraving.ssp`` packed from :func:`built_fmus` (escmrac.masters.structure.writer.build_ssp)."""
    from escmrac.masters.structure.packer import build_ssp

    return build_ssp(fmu_dir, tmp_path_factory.mktemp("ssp") / "engraving.ssp")


@pytest.fixture(scope="session")
def built_ssp_unilateral(fmu_dir, tmp_path_factory) -> Path:
    """``engraving_unilateral.ssp``: the same system with the unilateral contact environment."""
    from escmrac.masters.structure.shipped import SYSTEM_DIR
    from escmrac.masters.structure.packer import build_ssp

    out = tmp_path_factory.mktemp("ssp") / "engraving_unilateral.ssp"
    return build_ssp(fmu_dir, out, SYSTEM_DIR / "engraving_unilateral.ssd")


@pytest.fixture(scope="session")
def modelica_fmus(tmp_path_factory) -> dict[str, Path]:
    """{identifier: path}: PlantModelica and ContactEnvironmentModelica
    (escmrac.fmus.toolchain.modelica_build.build_modelica_fmus), built once per source tree (~4 s a build;
    tests/helpers/fmu_build_cache.py: a fresh copy for each session)."""
    pytest.importorskip("pymoca")
    pytest.importorskip("casadi")
    from escmrac.fmus.toolchain import modelica_build as mb
    from fmu_build_cache import cached_build

    return cached_build(
        "conftest modelica_fmus: build_modelica_fmus",
        mb.build_modelica_fmus,
        tmp_path_factory.mktemp("modelica_fmus"),
    )


@pytest.fixture
def make_system(fmu_dir, tmp_path):
    """Factory: a system folder made from a committed .ssd, optionally edited, with its FMUs and .ssv.

    ``make_system(edit=None, name="engraving", fmus=None)`` writes ``<tmp>/system/SystemStructure.ssd``
    (the text of ``ssp/<name>.ssd`` passed through ``edit(text) -> text``), ``resources/*.fmu``
    (copies of the FMUs in the folder ``fmus``, by default the built Python FMUs) and
    ``resources/*.ssv``; returns the .ssd path (open it with open_system).
    """
    import shutil

    from escmrac.masters.structure.shipped import SYSTEM_DIR

    def make(edit=None, name: str = "engraving", fmus: Path | None = None) -> Path:
        folder = tmp_path / "system"
        if folder.exists():
            shutil.rmtree(folder)
        shutil.copytree(SYSTEM_DIR / "resources", folder / "resources")
        for fmu in (fmus or fmu_dir).glob("*.fmu"):
            shutil.copy(fmu, folder / "resources" / fmu.name)
        text = (SYSTEM_DIR / f"{name}.ssd").read_text(encoding="utf-8")
        ssd = folder / "SystemStructure.ssd"
        ssd.write_text(edit(text) if edit else text, encoding="utf-8")
        return ssd

    return make


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> dict[tuple[str, int], Path]:
    """{(name, FMI version): path}: the native FMUs (fmus.toolchain.native_build), built once per session.

    The binaries come from the build's cache (keyed by the hash of their sources), so an
    unchanged tree only re-zips them.
    """
    from escmrac.fmus.toolchain.native_build import build_native_fmus

    return build_native_fmus(tmp_path_factory.mktemp("native"))


@pytest.fixture(scope="session")
def built_native_ssp(native_fmus, tmp_path_factory) -> dict[int, Path]:
    """{FMI version: archive}: ``engraving_native.ssp`` (2) and ``engraving_native_fmi3.ssp`` (3),
    packed from :func:`native_fmus` (escmrac.masters.structure.writer.build_native_ssp)."""
    from escmrac.masters.structure.systems import NATIVE_SYSTEMS
    from escmrac.masters.structure.packer import build_native_ssp

    root = next(iter(native_fmus.values())).parents[2]  # <root>/native/fmi<v>/<Name>.fmu
    built = build_native_ssp(root, tmp_path_factory.mktemp("native-ssp"))
    return {v: built[name] for v, name in NATIVE_SYSTEMS.items()}


def _pinned(package: str) -> str:
    """``package`` with the version specifier pyproject.toml gives it (e.g. ``fmpy==0.3.32``)."""
    import re
    import tomllib

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    extras = [spec for specs in project.get("optional-dependencies", {}).values() for spec in specs]
    for spec in [*project["dependencies"], *extras]:
        if re.match(rf"{package}\b(?![-\w])", spec):
            return spec.split(";")[0].strip()
    raise LookupError(f"pyproject.toml: no dependency {package}")


@pytest.fixture(scope="session")
def minimal_python(tmp_path_factory) -> Path:
    """The python of a fresh virtual environment with only numpy and fmpy (pyproject's versions):
    what an FMU user has. Shared by the tests that run FMUs in a child process of their own."""
    return _fresh_venv(tmp_path_factory.mktemp("minimal-venv"), "numpy", "fmpy")


@pytest.fixture(scope="session")
def engine_python(tmp_path_factory) -> Path:
    """The python of a fresh virtual environment with only numpy, libcosimpy and ecospy (pyproject's
    versions): a libcosim or ecos user's, with nothing of this project (the FMUs bring their code)."""
    return _fresh_venv(tmp_path_factory.mktemp("engine-venv"), "numpy", "libcosimpy", "ecospy")


def _fresh_venv(env_dir: Path, *packages: str) -> Path:
    import subprocess
    import venv

    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    pip = subprocess.run(
        [
            str(python),
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            *map(_pinned, packages),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert pip.returncode == 0, pip.stderr[-3000:]
    return python


_FMPY_PRINT_LOGGER = []  # fmpy's printLogMessage as a C callback, alive for the whole session


@pytest.fixture(autouse=True)
def _fmpy_default_logger_alive():
    """After each test, point fmpy's logger proxy back at fmpy's own printLogMessage.

    fmpy.logging.addLoggerProxy keeps one process-wide logger: every instance made with fmpy's
    default callbacks forwards its messages to the logger registered last (by fmpy.simulate_fmu,
    the master's slaves, a test's own callbacks). Once that one is freed, the next message of any
    default-callback instance jumps into freed memory: a segfault in some later test.
    """
    yield
    import ctypes

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage
    from fmpy.logging import addLoggerProxy

    if not _FMPY_PRINT_LOGGER:
        _FMPY_PRINT_LOGGER.append(fmi2CallbackLoggerTYPE(printLogMessage))
    callbacks = fmi2CallbackFunctions()  # addLoggerProxy takes its logger, then points it at the proxy
    callbacks.logger = _FMPY_PRINT_LOGGER[0]
    addLoggerProxy(ctypes.byref(callbacks))


@pytest.fixture(scope="session")
def monolithic_run():
    """``monolithic_run(name)``: a 20 s, 1 ms monolithic run of the default scenario, computed once.

    ``"mimo"`` (defaults), ``"siso"`` (``mimo=False``), ``"fixed"`` (law (8)-(9) with ǎ = a, no
    dither, no adaptation). Each costs ~4 s, and several test files compare against the same runs.
    Treat the returned Trajectory as read-only.
    """
    import functools

    import numpy as np

    from escmrac.controllers import presets
    from escmrac.controllers.escmrac import EscMracSettings
    from escmrac.masters.monolithic import Scenario, simulate

    settings = {
        "mimo": lambda: EscMracSettings(),
        "siso": lambda: EscMracSettings(mimo=False),
        "fixed": lambda: EscMracSettings(adapt=False, c=np.zeros(10), a_hat_start=presets.A_TRUE.copy()),
    }

    @functools.cache
    def run(name: str):
        return simulate(Scenario(stop_time=20.0, step_size=1e-3, controller=settings[name]()))

    return run


@pytest.fixture(scope="session")
def gauss_seidel_run(built_ssp):
    """``gauss_seidel_run(parameter_set)``: the master's 20 s Gauss-Seidel run of engraving.ssp, once.

    Records Plant.x1, Plant.x2, EscMracController.u1 and EscMracController.J.
    """
    import functools

    from escmrac.masters.cosim.execution import run_ssp

    @functools.cache
    def run(parameter_set: str):
        return run_ssp(
            built_ssp,
            parameter_set,
            stop_time=20.0,
            record=["Plant.x1", "Plant.x2", "EscMracController.u1", "EscMracController.J"],
        )

    return run


@pytest.fixture(scope="session")
def sweep_client():
    """A Dask client on one LocalCluster of 2 single-thread worker processes, shared by the sweep
    tests that call run_sweep(..., client=...) (a cluster costs seconds to start). Tests that kill
    workers or test the worker count start their own."""
    from escmrac.masters.sweep.runner import start_client

    client, cluster = start_client(None, 2)
    yield client
    client.close()
    cluster.close()
