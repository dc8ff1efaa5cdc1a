"""matplotlib imported beside a sweep's workers, so that the plot after the last run does not wait for it.

``compare``, ``compare --sensors``, ``budget`` and ``tune-kf`` draw one figure after their runs. matplotlib
takes about 0.4 s to import; after the sweep that is 0.4 s more of waiting, while during it the parent
process only waits for its workers.
"""

from __future__ import annotations

import contextlib
import importlib
import threading

#: what the figures of the sweeps import (each figure has its own Agg canvas, never pyplot)
PLOT_MODULES = ("matplotlib.figure", "matplotlib.backends.backend_agg")


def import_plotting_meanwhile(execute: object, n_jobs: int, workers: int) -> None:
    """Import :data:`PLOT_MODULES` in a daemon thread if ``execute`` runs these jobs in other processes.

    Not when the runs are in this process (one worker or one job, or an executor that cannot say): a
    run's first retiming puts a stand-in for matplotlib in ``sys.modules`` while toppra imports
    (``igps_cli.trajectory.import_toppra``), and no thread may import matplotlib beside it. A daemon, so a
    stop signal never waits for it.
    """
    in_process = getattr(execute, "in_process", None)
    if n_jobs and in_process is not None and not in_process(n_jobs, workers):
        threading.Thread(target=_import_plotting, name="igps-import-matplotlib", daemon=True).start()


def _import_plotting() -> None:
    # Only a head start: if it fails, the plot imports the modules itself and reports any real error.
    with contextlib.suppress(Exception):
        for name in PLOT_MODULES:
            importlib.import_module(name)
