"""``python -m bikebot_drake.cli``: the ``bikebot`` command."""

import sys

from bikebot_drake.cli import main

sys.exit(main())
