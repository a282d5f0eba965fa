"""Warm-up of a GCS Studio server: ``panel serve app --setup app/serve_setup.py`` (``make serve``).

Panel runs this script in the server process before the server binds its port, so the first
visitor waits no longer than any later one: the numba kernels are compiled or loaded from
numba's cache (:func:`gcs_core.warmup.warm_up`, which also runs the sample project's design,
analysis and a short simulation once), the app's modules are imported, and one throwaway
session is built (the sample's tables and shared design are then read, and the first page costs
what a later one does: 0.05 s against 0.08 s without it, ``benchmarks/bench_startup.py``).  With
``--num-procs N`` Panel runs it in each worker process as the first callback of its event loop,
before that worker serves a request.  ``app/main.py`` then finds the warm-up done and starts no
background one (a server started without ``--setup`` still warms up in the background from its
first session).
"""

import sys
import time
from pathlib import Path

_REPO = Path(__file__).resolve().parent.parent
if str(_REPO) not in sys.path:  # `panel serve app` from the repository root
    sys.path.insert(0, str(_REPO))


def warm_up_server() -> None:
    from gcs_core.warmup import warm_up

    report = warm_up()
    t0 = time.perf_counter()
    from bokeh.document import Document

    from app.layout import build_app

    # one throwaway session, built and turned into Bokeh models: the first visitor then finds the
    # sample's tables and shared design read, and every view's code and model classes used once
    build_app().get_root(Document())

    print(f"GCS Studio: {report.summary()}; app modules imported and one session built in "
          f"{time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)


warm_up_server()
