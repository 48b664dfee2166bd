"""``escmrac run`` (one SSP system through the master) and ``escmrac demo`` (the paper scenario).

``escmrac run SSP [--parameter-set NAME] [--start-value COMP.VAR=VALUE ...] [--stop-time T]
[--step-size H] [--algorithm gauss-seidel|jacobi] [--output DIR] [--plot]`` validates the system
(`escmrac.masters.ssp.check_system`: every problem printed, nothing instantiated if any), runs it
with `escmrac.masters.execution.run_system`, and writes ``DIR/results.csv|.npz|.json`` (see
`escmrac.masters.observers.write_results`) and with ``--plot`` ``DIR/fig3.png``.

``escmrac demo [--output results/demo]`` builds the five FMUs and ``engraving.ssp``, runs the
paper's Sec. IV-A scenario with MIMO ESC-MRAC (parameter set ``paper-simulation``) and the SISO
baseline (``siso``), and writes ``mimo.*``, ``siso.*``, ``fig3.png`` (MIMO state tracking) and
``fig5c.png`` (MIMO vs SISO position error).

Exit status: 0 success, 1 bad input or a failed run (one line on stderr each problem; a failed
run's samples so far are kept as ``results.partial.*``), 2 usage errors, 130 interrupted.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from escmrac.masters.algorithm import ALGORITHMS, GAUSS_SEIDEL

DEFAULT_RUN_OUTPUT = Path("results")
DEFAULT_DEMO_OUTPUT = Path("results") / "demo"
DEFAULT_BUILD = Path("build")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run an SSP system with the co-simulation master",
        description="Validate an .ssp archive or .ssd file, run it with the fmpy-based master "
        "(fixed step, Gauss-Seidel by default) and write the recorded variables as CSV, NPZ and "
        "run metadata JSON.")
    p.add_argument("ssp", type=Path, metavar="SSP", help=".ssp archive, .ssd file or folder with SystemStructure.ssd")
    p.add_argument("--parameter-set", "-p", metavar="NAME", help="parameter set (.ssv) to apply, by name")
    p.add_argument("--start-value", "-s", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="override a start value or parameter (repeatable)")
    p.add_argument("--stop-time", type=float, metavar="T", help="stop time [s] (default: the SSD's DefaultExperiment)")
    p.add_argument("--step-size", type=float, metavar="H", help="communication step [s] (default: the SSD's)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default=GAUSS_SEIDEL,
                   help="gauss-seidel (default: ordered by feedthrough, exact sampled-data loop) or "
                   "jacobi (all read the previous step, like libcosim and ecos)")
    p.add_argument("--record", nargs="+", metavar="COMP.VAR", help="variables to record (default: every output)")
    p.add_argument("--output-interval", type=float, metavar="S", help="seconds between recorded samples (default: every step)")
    p.add_argument("--output", "-o", type=Path, default=DEFAULT_RUN_OUTPUT, metavar="DIR",
                   help=f"results folder (default: {DEFAULT_RUN_OUTPUT})")
    p.add_argument("--plot", action="store_true", help="also write DIR/fig3.png (paper Fig. 3: state tracking)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    try:
        from escmrac.masters import realtime
    except ImportError:  # pragma: no cover - the HIL module is part of the package
        realtime = None
    if realtime is not None:
        realtime.add_arguments(p)
    p.set_defaults(func=_run)

    d = subparsers.add_parser(
        "demo", help="build everything, run MIMO and SISO ESC-MRAC on the paper scenario, plot",
        description="Build the FMUs and engraving.ssp, run the Sec. IV-A scenario with MIMO ESC-MRAC "
        "and the SISO baseline (Gauss-Seidel), and write results and the figures "
        "fig3.png and fig5c.png.")
    d.add_argument("--output", "-o", type=Path, default=DEFAULT_DEMO_OUTPUT, metavar="DIR",
                   help=f"results folder (default: {DEFAULT_DEMO_OUTPUT})")
    d.add_argument("--build-dir", type=Path, default=DEFAULT_BUILD, metavar="DIR",
                   help=f"where the FMUs and the .ssp are built (default: {DEFAULT_BUILD})")
    d.add_argument("--stop-time", type=float, default=None, metavar="T", help="stop time [s] (default: 20 s, the SSD's)")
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
    from escmrac.masters.observers import Progress

    return [] if quiet or not sys.stderr.isatty() else [Progress()]


def _run(args) -> int:
    from escmrac.masters import ssp
    from escmrac.masters.execution import SimulationError, run_system
    from escmrac.masters.observers import write_results
    from escmrac.masters.plots import PLOT_VARIABLES, figure3

    start_values = parse_start_values(args.start_value)
    timer = None
    if getattr(args, "realtime", False):
        from escmrac.masters import realtime

        timer = realtime.timer_from_args(args)
    record = args.record
    if args.plot and record is not None:
        record = list(dict.fromkeys([*record, *PLOT_VARIABLES]))
    out = args.output
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: output exists and is not a folder")
    extra = {"ssp": os.path.abspath(args.ssp), "parameter_set": args.parameter_set}
    with ssp.open_system(args.ssp, args.parameter_set) as system:
        problems = ssp.check_system(system)
        if problems:
            for p in problems:
                print(p, file=sys.stderr)
            _err("run", f"{args.ssp}: {len(problems)} problem(s); nothing was run")
            return 1
        try:
            result = run_system(system, stop_time=args.stop_time, step_size=args.step_size,
                                algorithm=args.algorithm, start_values=start_values, record=record,
                                output_interval=args.output_interval, observers=_observers(args.quiet),
                                timer=timer, metadata=extra)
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
                where = f"; samples up to t = {partial.time[-1]:.6g} s kept in " + \
                        write_results(partial, out)["csv"]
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
            where = write_results(partial, out)["csv"] if len(partial.time) else ""
            _err("run", f"{exc}" + (f"; samples so far kept in {where}" if where else ""))
            return 1
    if timer is not None and hasattr(timer, "statistics"):
        from escmrac.masters import realtime

        stats = timer.statistics()
        result.metadata["realtime"] = stats
        print(realtime.format_statistics(stats))
    paths = write_results(result, out)
    print(f"{result.metadata['steps_completed']} steps to t = {result.metadata['time_reached']:.6g} s "
          f"in {result.metadata['wall_time_s']:.2f} s ({args.algorithm}); wrote {paths['csv']}, "
          f"{paths['npz']}, {paths['json']}")
    if args.plot:
        print(f"wrote {figure3(result, out / 'fig3.png')}")
    return 0


def run_demo(output=DEFAULT_DEMO_OUTPUT, build_dir=DEFAULT_BUILD, stop_time=None, observers=(), log=print) -> dict:
    """Build, run MIMO and SISO ESC-MRAC (Gauss-Seidel), write results and both figures.

    Returns {"mimo": RunResult, "siso": RunResult, "files": [paths], "summary": {...}}.
    """
    import numpy as np

    from escmrac.fmus.build import build_fmus
    from escmrac.masters.execution import run_ssp
    from escmrac.masters.metrics import summary
    from escmrac.masters.observers import write_results
    from escmrac.masters.plots import PLOT_VARIABLES, figure3, figure5c
    from escmrac.masters.ssp_write import build_ssp

    output, build_dir = Path(output), Path(build_dir)
    fmus = build_fmus(build_dir / "fmus")
    ssp_path = build_ssp(build_dir / "fmus", build_dir / "ssp" / "engraving.ssp")
    log(f"built {len(fmus)} FMUs and {ssp_path}")
    record = list(PLOT_VARIABLES) + ["ReferenceSignal.r1", "ReferenceSignal.r2", "EscMracController.u1",
                                     "EscMracController.u2", "EscMracController.J"]
    results, files, summ = {}, [], {}
    for label, pset in (("mimo", "paper-simulation"), ("siso", "siso")):
        r = run_ssp(ssp_path, pset, stop_time=stop_time, record=record, observers=list(observers))
        results[label] = r
        paths = write_results(r, output, label)
        files += list(paths.values())
        state = [r[f"Plant.{q}{d}"] for d in "12" for q in ("x", "v")]
        ref = [r[f"ReferenceModel.{q}{d}_ref"] for d in "12" for q in ("x", "v")]
        summ[label] = summary(r.time, np.column_stack(state), np.column_stack(ref))
        log(f"{label} ({pset}): {r.metadata['steps_completed']} steps in {r.metadata['wall_time_s']:.2f} s; "
            + ", ".join(f"{k} {v * 1e3:.4f} mm" for k, v in summ[label].items()))
    files.append(figure3(results["mimo"], output / "fig3.png"))
    files.append(figure5c(results["mimo"], results["siso"], output / "fig5c.png"))
    log(f"wrote {output / 'fig3.png'} and {output / 'fig5c.png'}")
    return {**results, "files": files, "summary": summ}


def _demo(args) -> int:
    from escmrac.masters.execution import SimulationError

    try:
        run_demo(args.output, args.build_dir, args.stop_time, observers=_observers(args.quiet))
    except SimulationError as exc:
        _err("demo", str(exc))
        return 1
    return 0


__all__ = ["add_parser", "parse_start_values", "run_demo"]
