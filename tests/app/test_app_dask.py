"""The served app's Monte Carlo on a Dask cluster (issue 16 item 6): with ``GCS_DASK_SCHEDULER``
set, a session's Monte Carlo runs as tasks of a ``distributed.LocalCluster`` on loopback (a worker
process of its own), on the session's own design (a gain edit included, which the project file
does not hold), and its columns equal the in-process run's; progress follows the chunks.

No Panel import here (as in ``test_montecarlo_state.py``)."""

from __future__ import annotations

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from app.cluster import dask_scheduler  # noqa: E402
from app.state import ProjectState  # noqa: E402
from test_montecarlo_state import SCENARIOS, SECTION, assert_same_columns  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as c:
        yield c


def _state(project_file):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file({"scenarios": SCENARIOS, "montecarlo": SECTION}, folder="proj"))
    g = s.design_result.gains
    i = int(np.argmin(np.abs(g.t_s - 20.0)))  # the instant of the section's scenario, "step at 20 s"
    s.set_gain_edit("KP", float(g.t_s[i]), float(g.KP[i]) * 1.3)  # an edit the project file does not hold
    return s


def test_a_sessions_monte_carlo_runs_on_the_cluster_with_its_own_design(cluster, project_file, monkeypatch):
    local = _state(project_file)
    monkeypatch.delenv("GCS_DASK_SCHEDULER", raising=False)
    local.run_montecarlo()
    want = local.mc_run.result.columns

    s = _state(project_file)
    monkeypatch.setenv("GCS_DASK_SCHEDULER", cluster.scheduler_address)
    assert dask_scheduler(argv=[]) == cluster.scheduler_address
    seen = []
    s.param.watch(lambda e: seen.append(e.new), "mc_progress")
    with distributed.Client(cluster) as client, distributed.get_task_stream(client) as ts:
        s.run_montecarlo()
    keys = [t["key"] for t in ts.data]
    assert any("gcs-montecarlo" in str(k) for k in keys), keys  # the chunks ran as cluster tasks
    res = s.mc_run.result
    assert res.n_done == SECTION["runs"] and not res.cancelled
    assert seen[-1] == 1.0 and len(seen) >= 2  # progress per chunk
    assert_same_columns(res.columns, want)
    # the gain edit travelled with the design: without it the runs differ
    plain = ProjectState(doc=None, strict_paths=True)
    plain.load_project_file(project_file({"scenarios": SCENARIOS, "montecarlo": SECTION}, folder="proj"))
    monkeypatch.delenv("GCS_DASK_SCHEDULER")
    plain.run_montecarlo()
    assert not np.allclose(plain.mc_run.result.columns["max_nozzle_deg"], res.columns["max_nozzle_deg"])


@pytest.mark.parametrize("argv, env, expected", [
    ([], {}, None),
    ([], {"GCS_DASK_SCHEDULER": "tcp://10.0.0.1:8786"}, "tcp://10.0.0.1:8786"),
    (["app", "--dask-scheduler", "tcp://h:1"], {"GCS_DASK_SCHEDULER": "tcp://e:2"}, "tcp://h:1"),
    (["app", "--dask-scheduler=tcp://h:3"], {}, "tcp://h:3"),
    ([], {"GCS_DASK_SCHEDULER": "  "}, None),
])
def test_scheduler_from_the_app_arguments_or_the_environment(argv, env, expected):
    assert dask_scheduler(argv=argv, environ=env) == expected
