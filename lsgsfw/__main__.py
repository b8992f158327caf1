"""``python -m lsgsfw ...``: the ``lsgsfw`` command, e.g. where the console script is not on PATH."""

import sys

from .cli import main

sys.exit(main())
