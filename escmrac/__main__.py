"""``python -m escmrac``: the same as the ``escmrac`` command."""

import sys

from .cli import main

sys.exit(main())
