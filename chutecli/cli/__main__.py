"""``python -m chutecli.cli``: the ``chute`` command."""

from . import main

main()
