"""``python -m mmnav``: the same command line as the ``mmnav`` script."""

import sys

from .cli import main

sys.exit(main())
