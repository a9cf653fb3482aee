"""``python -m chutecli``: the ``chute`` command."""

from .cli import main

main()
