"""``python -m wmr_hil.bridges.ros2 robot ...``: the simulated robot (see :mod:`.cli`)."""

import sys

from .cli import main

sys.exit(main())
