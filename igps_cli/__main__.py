"""``python -m igps_cli``: the same as the ``igps`` console script."""

from igps_cli.cli import main

main()
