"""The demonstration job (`escmrac demo`): build the FMUs, ``engraving.ssp`` and ``engraving_device.ssp``.

Sec. IV-A (simulation): MIMO ESC-MRAC (``paper-simulation``) and the SISO baseline (``siso``) →
``mimo.*``, ``siso.*``, ``simulation_mimo_vs_siso.png`` (position error); ``paper-fig3`` (the same
system started with a 1 mm error) → ``fig3.*``, ``fig3.png`` (state tracking, as Fig. 3).

Sec. IV-B (experiment, on the ThrustTube device model): ``paper-experiment`` and
``paper-experiment-siso`` → ``experiment_mimo.*``, ``experiment_siso.*``, ``fig5a.png`` (MIMO:
reference signal, reference and measured position), ``fig5b.png`` (SISO), ``fig5c.png`` (position
error MIMO vs SISO per direction) and ``estimates.png`` (the ten â_j(t) of the MIMO run)."""

from __future__ import annotations

from pathlib import Path

DEFAULT_DEMO_OUTPUT = Path("results") / "demo"
DEFAULT_BUILD = Path("build")


#: The demo's runs are short (tens of thousands of samples): CSV beside NPZ, for a spreadsheet.
DEMO_FORMATS = ("npz", "csv")


def run_demo(
    output=DEFAULT_DEMO_OUTPUT, build_dir=DEFAULT_BUILD, stop_time=None, observers=(), log=print
) -> dict:
    """Build, run MIMO and SISO ESC-MRAC (Gauss-Seidel), write results and both figures.

    Returns {"mimo": RunResult, "siso": RunResult, "files": [paths], "summary": {...}}.
    """
    # Imported here for start-up time: escmrac/cli/run.py imports this module for its defaults.
    from ...fmus.toolchain.build import build_fmus, native_fmu_paths  # start-up time (pythonfmu)
    from ..cosim.execution import run_ssp  # start-up time (fmpy)
    from ..cosim.interrupts import DeferredInterrupt  # start-up time, with execution
    from ..structure.shipped import SYSTEM_DIR  # start-up time, with the packer
    from ..structure.packer import build_ssp, build_variant_fmus  # start-up time (lxml)
    from .files import write_results  # start-up time (numpy)
    from .metrics import format_summary, metrics_record, run_summary, window  # start-up time (numpy)
    from .plots import figure3, figure5ab, figure5c, figure_estimates, measured_component  # start-up time

    output, build_dir = Path(output), Path(build_dir)
    fmu_dir = build_dir / "fmus"
    fmus = {**build_fmus(fmu_dir), **build_variant_fmus(fmu_dir)}
    ssp_path = build_ssp(fmu_dir, build_dir / "ssp" / "engraving.ssp")
    device_ssp = build_ssp(
        fmu_dir, build_dir / "ssp" / "engraving_device.ssp", SYSTEM_DIR / "engraving_device.ssd"
    )
    log(
        f"built {len(fmus)} Python FMUs, {len(native_fmu_paths(fmu_dir))} native ones, "
        f"{ssp_path} and {device_ssp}"
    )
    results, files, summ = {}, [], {}
    runs = (
        ("mimo", ssp_path, "paper-simulation"),
        ("siso", ssp_path, "siso"),
        ("fig3", ssp_path, "paper-fig3"),
        ("experiment_mimo", device_ssp, "paper-experiment"),
        ("experiment_siso", device_ssp, "paper-experiment-siso"),
    )
    for label, path, pset in runs:  # every output recorded: â_j included
        try:
            r = run_ssp(path, pset, stop_time=stop_time, observers=list(observers))
        except BaseException as exc:  # failed or interrupted (Ctrl-C): keep what was recorded
            keep_partial(exc, output, label)
            raise
        results[label] = r
        summ[label] = run_summary(r, plant=measured_component(r))
        late = window(r.time)
        r.metadata["metrics"] = metrics_record(summ[label], late)  # the printed figures, in results.json too
        with DeferredInterrupt() as intr:  # a finished run's files are written whole, Ctrl-C or not
            files += list(write_results(r, output, label, formats=DEMO_FORMATS).values())
        intr.check()
        log(
            f"{label} ({pset}): {r.metadata['steps_completed']} steps in {r.metadata['wall_time_s']:.2f} s; "
            + format_summary(summ[label], late)
        )
    figures = {
        "fig3.png": lambda p: figure3(
            results["fig3"], p, "MIMO ESC-MRAC, Sec. IV-A, 1 mm initial error: state tracking"
        ),
        "simulation_mimo_vs_siso.png": lambda p: figure5c(
            results["mimo"], results["siso"], p, "Sec. IV-A simulation: position error, MIMO vs SISO"
        ),
        "fig5a.png": lambda p: figure5ab(
            results["experiment_mimo"], p, "Fig. 5(a): MIMO ESC-MRAC on the ThrustTube model"
        ),
        "fig5b.png": lambda p: figure5ab(
            results["experiment_siso"], p, "Fig. 5(b): SISO ESC-MRAC on the ThrustTube model"
        ),
        "fig5c.png": lambda p: figure5c(
            results["experiment_mimo"],
            results["experiment_siso"],
            p,
            "Fig. 5(c): position error on the ThrustTube model, MIMO vs SISO",
        ),
        "estimates.png": lambda p: figure_estimates(
            results["experiment_mimo"], p, "MIMO ESC-MRAC on the ThrustTube model: the ten estimates"
        ),
    }
    for name, draw in figures.items():
        files.append(draw(output / name))
    log(f"wrote {', '.join(str(output / n) for n in figures)}")
    return {**results, "files": files, "summary": summ}


def keep_partial(exc: BaseException, output, stem: str) -> None:
    """Write the samples a failed or interrupted run carries (``exc.result``) as
    ``<stem>.partial.*``; ``exc.kept`` is then the CSV path."""
    from .files import write_results  # start-up time (numpy), as run_demo

    partial = getattr(exc, "result", None)
    if partial is not None and len(partial.time):
        try:
            exc.kept = write_results(partial, output, stem, formats=DEMO_FORMATS)["csv"]
        except AttributeError:  # pragma: no cover - exceptions without a __dict__
            pass
