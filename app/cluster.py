"""The Dask cluster the served app sends its Monte Carlo runs, its tuner and its report builds
to, if any (``docs/app.md`` § "The app on a Dask cluster").

``GCS_DASK_SCHEDULER`` (the variable ``gcs montecarlo`` reads too) or ``--dask-scheduler ADDRESS``
after ``panel serve app --args`` names the scheduler (``tcp://host:8786``).  Without either these
jobs stay in the server's own job pool.  With one, a session's Monte Carlo chunks, its tuner
(one task for the whole search) and its report (one task) run on the cluster, on that session's
own design: its inputs travel as plain data (``gcs_core.transport``: the project JSON, the
database's arrays, the gain edits) and the workers re-validate them, so the results are those of
an in-process run; progress and Cancel work as in-process (``gcs_core.cluster.run_task``,
``gcs_core.montecarlo.engine``).
"""

from __future__ import annotations

import os
import sys

from gcs_core.cluster import ENV_SCHEDULER

__all__ = ["dask_scheduler", "ARG"]

#: The app's command-line option (``panel serve app --args --dask-scheduler tcp://host:8786``).
ARG = "--dask-scheduler"


def dask_scheduler(argv=None, environ=None) -> str | None:
    """The scheduler address: ``--dask-scheduler ADDRESS`` (or ``--dask-scheduler=ADDRESS``) in
    the app's arguments, else ``$GCS_DASK_SCHEDULER``, else None (in-process)."""
    argv = sys.argv if argv is None else argv
    environ = os.environ if environ is None else environ
    for i, a in enumerate(argv):
        if a == ARG and i + 1 < len(argv):
            return argv[i + 1].strip() or None
        if a.startswith(ARG + "="):
            return a.split("=", 1)[1].strip() or None
    return (environ.get(ENV_SCHEDULER) or "").strip() or None
