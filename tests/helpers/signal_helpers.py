"""Children that a test interrupts with SIGINT (Ctrl-C) must start with its default action.

A shell's background job (``pytest ... &``, some CI runners) starts with SIGINT ignored, and a
child inherits that: Python then installs no KeyboardInterrupt handler and the child never sees
the Ctrl-C the test sends. Pass ``preexec_fn=default_sigint`` to such a Popen.
"""

import signal


def default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
