"""`escmrac sweep SPEC [--scheduler ADDRESS [--connect-timeout S]] [--workers N] [--output DIR]
[--resume] [--plots]`.

Exit status: 0 when every run finished (ok or diverged), 3 when some runs failed (error or
killed; they are in the table with their error, and `--resume` retries only them), 1 for a bad
spec or an unreachable scheduler (one line on stderr).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from . import add_cluster_arguments, check_cluster_arguments


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sweep",
        help="batch runs of a sweep spec (TOML) on Dask: local processes or a cluster",
        description="Run every run of a sweep spec in parallel on Dask distributed and write one results "
        "table (CSV, one row per run). See docs/sweep.md for the spec format.",
    )
    p.add_argument("spec", type=Path, help="sweep spec (TOML), e.g. examples/sweep.toml")
    add_cluster_arguments(p)
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=None,
        metavar="S",
        help="with --scheduler: how long to wait for it before giving up [s] (default 20)",
    )
    p.add_argument(
        "--output", type=Path, metavar="DIR", help="directory for results.csv (default: ./sweep-<spec name>)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs already done in DIR/results.csv and run only the others",
    )
    p.add_argument("--plots", action="store_true", help="write the summary plots (PNG) into DIR afterwards")
    p.add_argument(
        "--max-runs",
        type=int,
        default=None,
        metavar="N",
        help="refuse a sweep of more than N runs (default 10000: a larger grid must be asked for)",
    )
    p.set_defaults(func=_run)
    return p


def _run(args) -> int:
    from ..masters.sweep.runner import DEFAULT_CONNECT_TIMEOUT, run_sweep
    from ..masters.sweep.spec import DEFAULT_MAX_RUNS, load_spec

    check_cluster_arguments(args)
    max_runs = args.max_runs or DEFAULT_MAX_RUNS
    timeout = DEFAULT_CONNECT_TIMEOUT if args.connect_timeout is None else args.connect_timeout
    if not timeout > 0 or timeout == float("inf"):
        raise ValueError(
            f"--connect-timeout must be a finite number of seconds > 0, got {args.connect_timeout!r}"
        )
    spec = load_spec(args.spec, max_runs=max_runs)
    try:
        result = run_sweep(
            spec,
            scheduler=args.scheduler,
            workers=args.workers,
            output=args.output,
            resume=args.resume,
            max_runs=max_runs,
            connect_timeout=timeout,
        )
    except KeyboardInterrupt as exc:
        print(
            f"escmrac sweep: interrupted{_resume_hint(args, getattr(exc, 'result', None))}", file=sys.stderr
        )
        return 130
    counts = ", ".join(f"{v} {k}" for k, v in sorted(result.counts.items())) or "nothing to run"
    print(f"sweep {spec.name}: {counts} in {result.wall_time:.1f} s; table {result.table}", file=sys.stderr)
    if args.plots:
        from ..masters.sweep.plots import summary_plots

        for path in summary_plots(result.table, result.table.parent):
            print(f"plot: {path}", file=sys.stderr)
    return 3 if result.failed else 0


def _resume_hint(args, result) -> str:
    """Where the recorded runs are and the command that runs the others (``--resume``)."""
    if result is None or not Path(result.table).exists():
        return " before any run was recorded"
    command = ["escmrac", "sweep", str(args.spec), "--output", str(Path(result.table).parent), "--resume"]
    if args.scheduler:
        command += ["--scheduler", args.scheduler]
    elif args.workers:
        command += ["--workers", str(args.workers)]
    done = len(result.executed) + len(result.skipped)
    return f"; {done} runs recorded in {result.table}; to run the others: {shlex.join(command)}"
