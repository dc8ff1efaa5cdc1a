"""What a process pool's fork server imports once, so that every worker forked from it starts with it.

The runner and toppra (which the runner imports only on its first retiming): each worker would otherwise
import toppra and scipy.interpolate for itself, on the cores the runs are waiting for.

Its first lines make the fork server ignore Ctrl-C, as the server does for itself once its preload is done
(and its workers do too: the igps process stops them). A Ctrl-C to the terminal's process group during
these imports (a second or more) otherwise ended the server with a KeyboardInterrupt traceback on the
terminal. ``pool_server.start_worker_server`` starts the server with SIGINT blocked, so that not even
the interpreter's own start-up sees one; it is unblocked here, once ignored.
"""

import signal

signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

import igps_cli.runner  # noqa: E402, F401
from igps_cli.trajectory import import_toppra  # noqa: E402

import_toppra()
