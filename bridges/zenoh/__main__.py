"""``python -m wmr_hil.bridges.zenoh node ...`` (and ``python -m bridges.zenoh`` from the repository root)."""

import sys

from .cli import main

sys.exit(main())
