"""``escmrac run`` (one SSP system through the master) and ``escmrac demo`` (the paper scenario).

``escmrac run SSP [--parameter-set NAME] [--start-value COMP.VAR=VALUE ...] [--stop-time T]
[--step-size H] [--algorithm gauss-seidel|jacobi] [--output DIR] [--plot]`` validates the system
(`escmrac.masters.structure.reader.check_system`: every problem printed, nothing instantiated if any), runs it
with `escmrac.masters.cosim.execution.run_system`, and writes ``DIR/results.npz`` (every recorded
column as a float64 array; ``--csv``: ``DIR/results.csv`` too) and ``DIR/results.json`` (metadata,
metrics, the unit of every column; see `escmrac.masters.results.files.write_results`), removing
an earlier run's stale files there, and with ``--plot`` ``DIR/fig3.png``.

``escmrac demo [--output results/demo]`` builds the FMUs, ``engraving.ssp`` and
``engraving_device.ssp`` and runs the paper's two scenarios (`escmrac.masters.results.demo`): Sec. IV-A
with MIMO ESC-MRAC and the SISO baseline (``mimo.*``, ``siso.*``, ``fig3.*``, ``fig3.png``,
``simulation_mimo_vs_siso.png``) and Sec. IV-B on the ThrustTube device model (``experiment_mimo.*``,
``experiment_siso.*``, ``fig5a.png``, ``fig5b.png``, ``fig5c.png``, ``estimates.png``).

Exit status: 0 success, 1 bad input or a failed run (one line on stderr each problem; a failed
run's samples so far are kept as ``results.partial.*``), 2 usage errors, 130 interrupted.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..masters.cosim.algorithm import ALGORITHMS, GAUSS_SEIDEL
from ..masters.cosim.loops import DEFAULT_LOOP_ITERATIONS, DEFAULT_LOOP_TOLERANCE
from ..masters.cosim.model_exchange import DEFAULT_RELATIVE_TOLERANCE, SolverSettings
from ..masters.results.demo import DEFAULT_BUILD, DEFAULT_DEMO_OUTPUT, run_demo

from . import add_system_argument

DEFAULT_RUN_OUTPUT = Path("results")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run an SSP system with the co-simulation master",
        description="Validate an .ssp archive or .ssd file, run it with the fmpy-based master "
        "(fixed step, Gauss-Seidel by default) and write the recorded variables as CSV, NPZ and "
        "run metadata JSON.",
    )
    add_system_argument(p)
    p.add_argument("--parameter-set", "-p", metavar="NAME", help="parameter set (.ssv) to apply, by name")
    p.add_argument(
        "--start-value",
        "-s",
        action="append",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="override a start value or parameter (repeatable)",
    )
    p.add_argument(
        "--stop-time", type=float, metavar="T", help="stop time [s] (default: the SSD's DefaultExperiment)"
    )
    p.add_argument("--step-size", type=float, metavar="H", help="communication step [s] (default: the SSD's)")
    p.add_argument(
        "--algorithm",
        choices=ALGORITHMS,
        default=GAUSS_SEIDEL,
        help="gauss-seidel (default: ordered by feedthrough, exact sampled-data loop) or "
        "jacobi (all read the previous step, like libcosim and ecos)",
    )
    p.add_argument(
        "--loop-tolerance",
        type=float,
        default=DEFAULT_LOOP_TOLERANCE,
        metavar="TOL",
        help="Gauss-Seidel solves an algebraic loop (a cycle of direct-feedthrough connections) at "
        "every step until each torn value changes by at most TOL * max(1, |x|) "
        f"(default {DEFAULT_LOOP_TOLERANCE:g})",
    )
    p.add_argument(
        "--loop-iterations",
        type=int,
        default=DEFAULT_LOOP_ITERATIONS,
        metavar="N",
        help=f"most sweeps of an algebraic loop per step (default {DEFAULT_LOOP_ITERATIONS}); "
        "more is a failed run",
    )
    p.add_argument(
        "--refuse-loops",
        action="store_true",
        help="refuse an algebraic loop under Gauss-Seidel instead of solving it",
    )
    p.add_argument(
        "--model-exchange",
        action="append",
        default=[],
        metavar="COMP",
        help="run component COMP through its FMU's Model Exchange interface, integrated by CVode "
        "(repeatable; default: as the SSD's implementation attribute says, co-simulation where "
        "the FMU has it)",
    )
    p.add_argument(
        "--solver-tolerance",
        type=float,
        default=DEFAULT_RELATIVE_TOLERANCE,
        metavar="RTOL",
        help="CVode's relative tolerance for Model Exchange components; the absolute one is RTOL "
        f"times each state's nominal (default {DEFAULT_RELATIVE_TOLERANCE:g})",
    )
    p.add_argument(
        "--record", nargs="+", metavar="COMP.VAR", help="variables to record (default: every output)"
    )
    p.add_argument(
        "--output-interval",
        type=float,
        metavar="S",
        help="seconds between recorded samples (default: every step)",
    )
    p.add_argument(
        "--output",
        "-o",
        type=Path,
        default=DEFAULT_RUN_OUTPUT,
        metavar="DIR",
        help=f"results folder (default: {DEFAULT_RUN_OUTPUT})",
    )
    p.add_argument(
        "--plot", action="store_true", help="also write DIR/fig3.png (paper Fig. 3: state tracking)"
    )
    p.add_argument(
        "--csv",
        action="store_true",
        help="also write DIR/results.csv (text, repr-exact; slow for long runs: minutes for millions "
        "of samples); the default DIR/results.npz is numpy.load's",
    )
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    add_realtime_arguments(p)
    p.set_defaults(func=_run)

    d = subparsers.add_parser(
        "demo",
        help="build the FMUs and two SSP archives, run MIMO and SISO ESC-MRAC on the paper's scenarios, plot",
        description="Build the FMUs (Python and native) and two SSP archives, engraving.ssp and "
        "engraving_device.ssp (`escmrac build` builds every archive); run the paper's Sec. IV-A "
        "scenario (MIMO ESC-MRAC and the SISO baseline; Fig. 3's run from a 1 mm initial error) and "
        "its Sec. IV-B experiment on the ThrustTube device model (Gauss-Seidel); write each run's "
        "samples and metrics as <run>.npz, <run>.csv and <run>.json (runs mimo, siso, fig3, "
        "experiment_mimo, experiment_siso) "
        "and the figures fig3.png, simulation_mimo_vs_siso.png, fig5a.png, fig5b.png, fig5c.png and "
        "estimates.png.",
    )
    d.add_argument(
        "--output",
        "-o",
        type=Path,
        default=DEFAULT_DEMO_OUTPUT,
        metavar="DIR",
        help=f"results folder (default: {DEFAULT_DEMO_OUTPUT})",
    )
    d.add_argument(
        "--build-dir",
        type=Path,
        default=DEFAULT_BUILD,
        metavar="DIR",
        help=f"where the FMUs and the two .ssp archives are built (default: {DEFAULT_BUILD})",
    )
    d.add_argument(
        "--stop-time", type=float, default=None, metavar="T", help="stop time [s] (default: 20 s, the SSD's)"
    )
    d.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    d.set_defaults(func=_demo)


def parse_start_values(items) -> dict[str, str]:
    """``["Comp.var=1.5", ...]`` -> {"Comp.var": "1.5"} (typed later by the variable's FMI type)."""
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or "." not in key or not key.split(".", 1)[0] or not key.split(".", 1)[1]:
            raise ValueError(f"--start-value {item!r}: expected COMPONENT.VARIABLE=VALUE")
        out[key] = value.strip()
    return out


def _err(cmd: str, msg: str) -> None:
    print(f"escmrac {cmd}: error: {msg}", file=sys.stderr)


def _observers(quiet: bool):
    from ..masters.cosim.observers import Progress

    return [] if quiet or not sys.stderr.isatty() else [Progress()]


def _stderr(line: str) -> None:
    print(f"escmrac run: {line}", file=sys.stderr)


def _units(system) -> dict[str, str]:
    """``Comp.var`` -> the unit its SSD connector declares (where it declares one)."""
    return {
        f"{name}.{c.name}": c.unit
        for name, comp in system.components.items()
        for c in comp.connectors.values()
        if c.unit
    }


def _device_links(system) -> list[str]:
    """The components whose FMU is a HIL adapter (a device in real time at its far end)."""
    from fmpy import read_model_description

    from ..masters.cosim.realtime import DEVICE_ADAPTERS

    return [
        name
        for name, comp in system.components.items()
        if read_model_description(str(comp.fmu_path), validate=False).modelName in DEVICE_ADAPTERS
    ]


def _run(args) -> int:
    from ..masters.structure import reader as ssp
    from ..masters.cosim.execution import SimulationError, run_system
    from ..masters.cosim.interrupts import DeferredInterrupt
    from ..masters.results.files import write_results
    from ..masters.results.metrics import format_summary, metrics_record, run_summary, window
    from ..masters.results.plots import PLOT_VARIABLES, figure3

    start_values = parse_start_values(args.start_value)
    timer = None
    if getattr(args, "realtime", False):
        timer = timer_from_args(args)
    record = args.record
    if args.plot and record is not None:
        record = list(dict.fromkeys([*record, *PLOT_VARIABLES]))
    out = args.output
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: output exists and is not a folder")
    extra = {"ssp": os.path.abspath(args.ssp), "parameter_set": args.parameter_set}
    with ssp.open_system(args.ssp, args.parameter_set) as system:
        formats = ("npz", "csv") if args.csv else ("npz",)
        units = _units(system)

        def save(res):
            return write_results(res, out, formats=formats, units=units, say=_stderr)

        problems = ssp.check_system(system)
        if problems:
            for p in problems:
                print(p, file=sys.stderr)
            _err("run", f"{args.ssp}: {len(problems)} problem(s); nothing was run")
            return 1
        check_writable(out)
        devices = _device_links(system) if timer is not None and timer.factor != 1.0 else []
        if devices:
            _err(
                "run",
                f"{', '.join(devices)} links to a device that runs in real time: --realtime-factor must "
                f"be 1 with it, got {timer.factor:g} (the device cannot slow down; a slower master samples "
                "it at the wrong rate); nothing was run",
            )
            return 1
        try:
            result = run_system(
                system,
                stop_time=args.stop_time,
                step_size=args.step_size,
                algorithm=args.algorithm,
                start_values=start_values,
                record=record,
                output_interval=args.output_interval,
                observers=_observers(args.quiet),
                timer=timer,
                metadata=extra,
                loop_tolerance=None if args.refuse_loops else args.loop_tolerance,
                loop_max_iterations=args.loop_iterations,
                model_exchange=args.model_exchange,
                solver=SolverSettings(relative_tolerance=args.solver_tolerance),
            )
        except (SimulationError, KeyboardInterrupt) as exc:
            partial = getattr(exc, "result", None)
            reported = False
            if timer is not None and not isinstance(exc, KeyboardInterrupt):
                # real time (HIL): say why at once (saving the samples takes a while), keep the figures
                _err("run", str(exc))
                sys.stderr.flush()
                reported = True
                if partial is not None and hasattr(timer, "statistics"):
                    partial.metadata["realtime"] = timer.statistics()
            where = ""
            if partial is not None and len(partial.time):
                where = f"; samples up to t = {partial.time[-1]:.6g} s kept in " + save(partial)["npz"]
                if args.plot:
                    where += _plot_partial(partial, out)
            if isinstance(exc, KeyboardInterrupt):
                print(f"escmrac run: interrupted{where}", file=sys.stderr)
                return 130
            if reported:
                if where:
                    print(f"escmrac run: {where[2:]}", file=sys.stderr)
            else:
                _err("run", f"{exc}{where}")
            return 1
        except Exception as exc:  # e.g. the real-time timer giving up
            partial = getattr(exc, "result", None)
            if partial is None or isinstance(exc, ValueError):
                raise
            where = save(partial)["npz"] if len(partial.time) else ""
            _err("run", f"{exc}" + (f"; samples so far kept in {where}" if where else ""))
            return 1
    with DeferredInterrupt() as intr:  # a finished run's files are written whole, Ctrl-C or not
        if timer is not None and hasattr(timer, "statistics"):
            from ..masters.cosim import realtime

            stats = timer.statistics()
            result.metadata["realtime"] = stats
            print(realtime.format_statistics(stats))
        summ = run_summary(result)
        if summ is not None:  # the engraving task's tracking figures, printed and in results.json
            late = window(result.time)  # 5 s, or the whole of a shorter run
            result.metadata["metrics"] = metrics_record(summ, late)
        paths = save(result)
        if summ is not None:
            print(format_summary(summ, late))
        print(
            f"{result.metadata['steps_completed']} steps to t = {result.metadata['time_reached']:.6g} s "
            f"in {result.metadata['wall_time_s']:.2f} s ({args.algorithm}); wrote {', '.join(paths.values())}"
        )
    if intr.pending:
        print(
            "escmrac run: interrupted (after the last step; the results above are complete)", file=sys.stderr
        )
        return 130
    if args.plot:
        print(f"wrote {figure3(result, out / 'fig3.png')}")
    return 0


def _plot_partial(partial, out) -> str:
    """Plot a failed run's samples (``fig3.partial.png``); a plotting problem is reported, never raised."""
    from ..masters.results.plots import figure3

    try:
        return (
            f", plotted in {figure3(partial, out / 'fig3.partial.png', title='failed run: state tracking')}"
        )
    except Exception as exc:  # the run's own error is what matters: never hide it behind a plot
        return f" (no plot of the failed run: {exc})"


def _demo(args) -> int:
    from ..masters.cosim.execution import SimulationError

    check_writable(args.output)
    try:
        run_demo(args.output, args.build_dir, args.stop_time, observers=_observers(args.quiet))
    except (SimulationError, KeyboardInterrupt) as exc:
        if isinstance(exc, KeyboardInterrupt):
            print(f"escmrac demo: interrupted{_kept(exc)}", file=sys.stderr)
            return 130
        _err("demo", f"{exc}{_kept(exc)}")
        return 1
    return 0


def _kept(exc) -> str:
    """Where run_demo kept the samples of the run that stopped (``exc.kept``), as a clause."""
    kept = getattr(exc, "kept", None)
    return f"; samples up to t = {exc.result.time[-1]:.6g} s kept in {kept}" if kept else ""


def check_writable(folder: Path) -> None:
    """Refuse (OSError) before running when results could not be written into ``folder``: it, or
    the nearest folder above it that exists (which would hold it), must be a writable folder."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{folder}: output exists and is not a folder")
    probe = folder
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise OSError(
            f"{folder}: cannot write results there ({probe} is not a writable folder); nothing was run"
        )


def add_realtime_arguments(parser) -> None:
    """The real-time options of `escmrac run` (call from its add_parser)."""
    g = parser.add_argument_group("real time (hardware in the loop)")
    g.add_argument(
        "--realtime",
        action="store_true",
        help="pace the macro steps to wall-clock time and report step latency statistics",
    )
    g.add_argument(
        "--realtime-factor",
        type=float,
        default=1.0,
        metavar="F",
        help="simulated seconds per wall-clock second (default 1)",
    )
    g.add_argument(
        "--max-misses",
        type=int,
        default=10,
        metavar="N",
        help="stop with an error after N consecutive deadline misses (default 10)",
    )
    g.add_argument(
        "--spin-us",
        type=float,
        default=200.0,
        metavar="US",
        help="busy-wait the last US microseconds of each sleep (default 200; 0 = sleep only)",
    )
    g.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="P",
        help="run the master with SCHED_FIFO priority P (needs CAP_SYS_NICE; default 0 = off)",
    )


def timer_from_args(args):
    """The timer `add_realtime_arguments` options ask for, or None without --realtime."""
    if not getattr(args, "realtime", False):
        return None
    from ..masters.cosim.realtime import RealTimeTimer, set_realtime_priority

    if getattr(args, "rt_priority", 0):
        set_realtime_priority(args.rt_priority)
    return RealTimeTimer(
        factor=args.realtime_factor,
        max_consecutive_misses=args.max_misses,
        spin=max(0.0, args.spin_us) * 1e-6,
    )


__all__ = ["add_parser", "check_writable", "parse_start_values"]
