"""``python -m igps_cli`` and the ``igps`` console script: stop signals are handled from the first line.

The command line module imports typer, and a command imports numpy, pydantic or the simulation, for most
of a second before any command's own guard exists. A SIGTERM or SIGHUP in that time used to kill the
process silently (exit -15, -1) and a Ctrl-C printed a KeyboardInterrupt traceback. Here the handlers are
installed before any of that is imported (``igps_cli.signals`` is the standard library only), so a signal
at any moment is one line and exit 128 + its number.
"""

from __future__ import annotations

import sys


def main() -> None:
    """Install the stop handlers, then run the command line (``igps_cli.cli.main``)."""
    from igps_cli.signals import Interrupted, ignore_stop_signals, install, raise_interrupted

    install(raise_interrupted)
    try:
        from igps_cli.cli import main as cli_main

        cli_main()
    except Interrupted as e:  # still importing (rich not loaded either), or a signal as the command ended
        sys.stderr.write(f"error: interrupted ({e})\n")
        sys.exit(128 + e.signum)
    finally:
        # The command has ended and said how: a stop signal has nothing left to stop. Python puts back each
        # signal's default action while it exits, and a SIGTERM in that time was an exit -15 instead.
        ignore_stop_signals()


if __name__ == "__main__":
    main()
