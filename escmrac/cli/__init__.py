"""The `escmrac` command line, all in this package: one module per subcommand.

Every subcommand module exposes ``add_parser(subparsers)``, which registers its parser and sets
``func`` to its handler ``_run(args)`` (returns the exit status). A handler turns the parsed
arguments into plain values, calls one library function of `escmrac.fmus` or `escmrac.masters`
that does the work, and prints; no argument object is passed into the library. Library modules
are imported inside the handlers so that `escmrac --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
from pathlib import Path

from .. import __version__

#: (module, ...) providing subcommands, in the order shown by --help.
SUBCOMMAND_MODULES = [
    "escmrac.cli.build",
    "escmrac.cli.run",
    "escmrac.cli.sweep",
    "escmrac.cli.swap",
    "escmrac.cli.emulator",
    "escmrac.cli.validate",
    "escmrac.cli.design",
    "escmrac.cli.study",
]


def add_system_argument(p: argparse.ArgumentParser) -> None:
    """The SSP positional of the commands that read one system."""
    p.add_argument(
        "ssp", type=Path, metavar="SSP", help=".ssp archive, .ssd file or folder with SystemStructure.ssd"
    )


def add_cluster_arguments(p: argparse.ArgumentParser) -> None:
    """Where the batch commands (sweep, study) run: a running Dask scheduler, or a local cluster."""
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="address of a running `dask scheduler` (e.g. tcp://10.0.0.5:8786); "
        "default: start a local cluster",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes of the local cluster (default: the number of cores)",
    )


def check_cluster_arguments(args) -> None:
    """ValueError for a --workers that cannot be met (not ≥ 1, or beside --scheduler)."""
    if args.workers is not None and args.workers < 1:
        raise ValueError("--workers must be ≥ 1")
    if args.workers is not None and args.scheduler:
        raise ValueError(
            "--workers sizes the local cluster; with --scheduler the cluster has its own workers"
        )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="escmrac",
        description="MIMO ESC-MRAC for constrained robotic motion, as FMI 2.0 co-simulation components.",
    )
    parser.add_argument("--version", action="version", version=f"escmrac {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from ..masters.cosim.interrupts import DeferredInterrupt

    # Loading the subcommands imports numpy & co.: a Ctrl-C inside a C extension's import turns
    # into an ImportError there, so it waits until the imports are done.
    with DeferredInterrupt() as intr:
        parser = build_parser()
    if intr.pending:
        print("escmrac: interrupted", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("escmrac: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:  # user-facing problems: one clear line, no traceback
        print(f"escmrac {args.command}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if argv is None:  # the process ends: a late Ctrl-C must not cut its cleanup (FMU cache)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
