"""``python -m bridges.can node ...`` (repository root) / ``python -m wmr_hil.bridges.can node ...``."""

import sys

from .cli import main

sys.exit(main())
