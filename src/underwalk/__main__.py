"""``python -m underwalk``: the same as the ``underwalk`` command."""

from .cli.main import entry

entry()
