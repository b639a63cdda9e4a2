"""``python -m bikebot_drake.cli``: the ``bikebot`` command."""

from bikebot_drake.cli import entry

entry()
