"""The `escmrac` command line: one subcommand per job, each defined next to the code it runs.

Every subcommand module exposes ``add_parser(subparsers)``, which registers its parser and sets
``func`` (a callable taking the parsed args and returning the exit status). Modules are imported
lazily so that `escmrac --help` stays fast and one broken extra never hides the others.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from escmrac import __version__

#: (module, ...) providing subcommands, in the order shown by --help.
SUBCOMMAND_MODULES = [
    "escmrac.fmus.build",
    "escmrac.masters.run_cli",
    "escmrac.masters.sweep_cli",
    "escmrac.masters.swap",
    "escmrac.masters.thrusttube_emulator",
    "escmrac.masters.validate_cli",
]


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
    parser = build_parser()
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


if __name__ == "__main__":
    sys.exit(main())
