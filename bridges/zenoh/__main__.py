"""``python -m wmr_hil.bridges.zenoh node ...`` (and ``python -m wmr_hil.bridges.zenoh`` from the repository root)."""

import sys

from wmr_hil.run.procs import die_with_parent

die_with_parent()  # started by a link: end with it, in every kill order

from .cli import main  # noqa: E402

sys.exit(main())
