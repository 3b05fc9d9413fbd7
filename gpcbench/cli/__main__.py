"""``python -m gpcbench.cli``: the same as the ``gpcbench`` command."""

from gpcbench.cli.app import main

main()
