"""``python -m wmr_hil.cli``: the ``wmr-hil`` command."""
import sys

from wmr_hil.cli.main import main

sys.exit(main())
