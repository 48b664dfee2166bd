"""``python -m escmrac.cli``: the same as the ``escmrac`` command."""

import sys

from . import main

status = main()
# CPython (3.8+) marks the interpreter "ended by Ctrl-C" when a KeyboardInterrupt leaves code run
# from a string (dataclasses and namedtuple build their methods that way, e.g. while a subcommand
# imports its library), even if it is caught later; under ``python -m`` the process then kills
# itself with SIGINT at exit instead of returning our status (130 after a clean "interrupted").
# Each string exec resets that mark, so one here makes the status below the one the process ends with.
exec("", {})
sys.exit(status)
