"""The served app on a Dask cluster (issue 16 item 6): with ``GCS_DASK_SCHEDULER`` set, a
session's Monte Carlo, its tuner and its report builds run as tasks of a
``distributed.LocalCluster`` on loopback (a worker process of its own).

* Monte Carlo: on the session's own design (a gain edit included, which the project file does not
  hold, and the database sent as data: the file is deleted once the session opened it); its
  columns equal the in-process run's; progress follows the chunks.
* Tuner: the same history, best design and progress reports as in the server's pool, with the
  database sent as data (the worker cannot read the file, deleted after the session opened it);
  Cancel stops the task at its next design with the best so far kept; a closed session stops it.
* Report: the same HTML and PDF content as in-process (the generation time, the CSP nonce and
  Bokeh's element ids apart), with a gain edit and performance runs of an earlier design;
  progress reported per stage.
* Bad data reaching a worker is refused there in one line (it re-validates what it receives); a
  scheduler that does not answer is one notification and the session's work stays.

The oracle of every cluster result is the same job run in the server process.  No Panel import
here (as in ``test_montecarlo_state.py``)."""

from __future__ import annotations

import copy
import io
import re
import socket

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from gcs_core.cluster import run_task  # noqa: E402
from gcs_core.errors import InputError  # noqa: E402
from gcs_core.report.job import report_task  # noqa: E402
from gcs_core.transport import design_inputs  # noqa: E402
from gcs_core.tuning.job import tune_task  # noqa: E402

from app.cluster import dask_scheduler  # noqa: E402
from app.state import ProjectState  # noqa: E402
from loop_doc import run_loop, until  # noqa: E402
from test_montecarlo_state import SCENARIOS, SECTION, assert_same_columns  # noqa: E402
from tuning_session import OVER, UNREACHABLE, cancelled_tuning, tuning  # noqa: E402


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
    (s.project.path.parent / "coefficients.csv").unlink()  # the database reaches the workers as data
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


# ------------------------------------------------------------------------------ tuner
def _opened(path) -> ProjectState:
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(path)
    return s


def _cluster_keys(client, action) -> list:
    with distributed.get_task_stream(client) as ts:
        action()
    return [str(t["key"]) for t in ts.data]


def _history(result) -> list:
    """The tune history without the wall time of each design."""
    return [{k: v for k, v in row.items() if k != "seconds"} for row in result.history]


def test_the_tuner_runs_on_the_cluster_and_gives_the_in_process_result(cluster, project_file, monkeypatch):
    path = project_file(OVER)
    monkeypatch.delenv("GCS_DASK_SCHEDULER", raising=False)
    local = _opened(path)
    want_progress = []
    local.param.watch(lambda e: want_progress.append(e.new), "tune_progress")
    local.tune(max_evals=6)
    want = local.tune_done

    s = _opened(path)
    (path.parent / "coefficients.csv").unlink()  # the database reaches the worker as data, not as a file
    monkeypatch.setenv("GCS_DASK_SCHEDULER", cluster.scheduler_address)
    seen = []
    s.param.watch(lambda e: seen.append(e.new), "tune_progress")
    with distributed.Client(cluster) as client:
        keys = _cluster_keys(client, lambda: s.tune(max_evals=6))
    assert any(k.startswith("gcs-tuner-") for k in keys), keys  # the search ran as a cluster task
    got = s.tune_done
    assert got is not None and not s.tune_running and not got.result.cancelled
    assert _history(got.result) == _history(want.result) and len(want.result.history) >= 6
    assert got.result.values == want.result.values and got.result.met == want.result.met
    assert got.result.violation == want.result.violation
    assert got.result.project.data == want.result.project.data
    assert seen == want_progress and seen[-1].evaluations == len(got.result.history)  # every design reported
    for col in ("KP", "KI", "KD"):
        np.testing.assert_array_equal(getattr(got.design_result.gains, col), getattr(want.design_result.gains, col))
    np.testing.assert_array_equal(got.stability.gm_low_db, want.stability.gm_low_db)
    np.testing.assert_array_equal(got.stability.pm_deg, want.stability.pm_deg)
    untimed = [re.sub(r"\d+ designs in .*$", "", m[1]) for m in (s.messages[-1], local.messages[-1])]
    assert untimed[0] == untimed[1] and s.messages[-1][0] == local.messages[-1][0]  # the same one-line outcome
    s.pin_tuned()  # the cluster's result is offered like the pool's
    assert s.pinned.design_result is got.design_result


def _idle(client) -> bool:
    return not any(client.processing().values())


def test_cancel_stops_the_tuner_on_the_cluster_and_keeps_the_best(cluster, project_file, monkeypatch):
    monkeypatch.setenv("GCS_DASK_SCHEDULER", cluster.scheduler_address)

    with distributed.Client(cluster) as client:
        cancelled_tuning(project_file(UNREACHABLE))
        assert _idle(client), client.processing()  # the task returned: nothing left on the cluster


def test_a_closed_session_stops_its_tuner_on_the_cluster(cluster, project_file, monkeypatch):
    from app.executor import SLOTS

    monkeypatch.setenv("GCS_DASK_SCHEDULER", cluster.scheduler_address)
    with distributed.Client(cluster) as client:
        async def close(s):
            s.close()
            await until(lambda: SLOTS.running == 0, timeout_s=120)  # the job waiting on the cluster left
            await until(lambda: _idle(client), timeout_s=120)  # and the task saw the stop at its next design

        s, seen = run_loop(lambda: tuning(project_file(UNREACHABLE), 400, close))
    assert s.tune_done is None and seen[-1].evaluations < 400


# ------------------------------------------------------------------------------ report
_VARYING = [(re.compile(rb"nonce[-=]\"?[A-Za-z0-9_\-]+"), b"nonce"),
            (re.compile(rb"generated \d{4}-\d\d-\d\dT[\d:]+\+00:00"), b"generated DATE"),
            (re.compile(rb"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}"), b"UUID"),
            (re.compile(rb"(?<=[\"'])p\d+(?=[\"'])"), b"pID"),  # Bokeh's model ids count the process's models
            (re.compile(rb"\n(\s*\n)+"), b"\n")]  # where a server with Panel loaded drops an external <script>


def _without_defs(data: bytes) -> bytes:
    """Bokeh's document JSON without its ``"defs"`` (the custom models registered in the process:
    Panel's, in a server that imported Panel, none on a worker that did not)."""
    out, start = [], 0
    while (i := data.find(b',"defs":[', start)) >= 0:
        out.append(data[start:i])
        depth, j = 0, i + len(b',"defs":')
        while True:
            depth += {ord("["): 1, ord("]"): -1}.get(data[j], 0)
            j += 1
            if depth == 0:
                break
        start = j
    return b"".join(out) + data[start:]


_SCRIPT = re.compile(rb"<script\b[^>]*>.*?</script>", re.S)
_DOCS = re.compile(rb"const docs_json = '(.*?)';", re.S)


def _html(data: bytes) -> list:
    """The content of a report's HTML: the page outside its scripts, and the plot documents (Bokeh's
    JSON: the data and the figures).  Without what differs between two builds of the same report
    in two processes: the date, the CSP nonce, Bokeh's element and model ids, blank lines, and
    what a process that imported Panel (the server) adds to Bokeh's output: its custom model
    definitions, a patched loader script."""
    parts = [_SCRIPT.sub(b"<script/>", data)] + [_without_defs(d) for d in _DOCS.findall(data)]
    for pattern, repl in _VARYING:
        parts = [pattern.sub(repl, p) for p in parts]
    return parts


def _pdf_text(data: bytes) -> list:
    from pypdf import PdfReader

    return [re.sub(r"\d{4}-\d\d-\d\dT[\d:]+\+00:00", "DATE", p.extract_text()) for p in PdfReader(io.BytesIO(data)).pages]


def _report_session(path):
    """A session with a performance run of one design, then a gain edit (the runs are now of an
    earlier design: the report still includes them, as in-process)."""
    s = _opened(path)
    s.run_performance(instants=(20.0,), scenarios=("step at 55 s",))
    g = s.design_result.gains
    s.set_gain_edit("KP", float(g.t_s[3]), float(g.KP[3]) * 1.2)
    assert s.perf_stale
    return s


def test_the_report_builds_on_the_cluster_with_the_in_process_content(cluster, project_file, monkeypatch):
    path = project_file({"scenarios": SCENARIOS})
    monkeypatch.delenv("GCS_DASK_SCHEDULER", raising=False)
    local = _report_session(path)
    local.build_report()
    want = local.report_files

    s = _report_session(path)
    monkeypatch.setenv("GCS_DASK_SCHEDULER", cluster.scheduler_address)
    seen = []
    s.param.watch(lambda e: seen.append(e.new), "report_progress")
    with distributed.Client(cluster) as client:
        keys = _cluster_keys(client, s.build_report)
    assert any(k.startswith("gcs-report-") for k in keys), keys
    got = s.report_files
    assert set(got) == set(want) == {"html", "pdf"} and not s.report_running
    assert s.report_design_result is s.design_result
    assert _html(got["html"]) == _html(want["html"])
    assert len(_html(got["html"])) > 1 and b"generated DATE" in _html(got["html"])[0]  # the plots and the date
    assert _pdf_text(got["pdf"]) == _pdf_text(want["pdf"])
    assert any("step at 55 s" in page for page in _pdf_text(got["pdf"]))  # the performance runs are in it
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) >= 3  # progress per stage


# ------------------------------------------------------------------------------ bad inputs, failures
def _inputs(project_file) -> dict:
    s = _opened(project_file({"scenarios": SCENARIOS}))
    return design_inputs(s.design_result.project, s.database)


def _nan_column(d):
    d["database"]["columns"]["M_alpha"][4] = np.nan


def _bad_schema(d):
    d["project"]["text"] = d["project"]["text"].replace('"R"', '"R_typo"', 1)


def _decreasing_time(d):
    d["database"]["t_s"][[2, 3]] = d["database"]["t_s"][[3, 2]]


def _bad_gain_edit(d):
    d["gain_edits"] = [["KX", 20.0, 1.0]]


def _escaping_path(d):
    # the database travels as data: the one file a worker reads is the gain table a project names
    d["project"]["text"] = d["project"]["text"].replace('"database"', '"gains": {"table": "../../etc/passwd"}, '
                                                        '"database"', 1)


def _tune(inputs):
    return tune_task, (inputs, 3)


def _report(inputs):
    return report_task, ({"design": inputs, "mode_worst": None, "performance": None},)


@pytest.mark.parametrize("tamper, words, tasks", [
    (_nan_column, "column 'M_alpha'", (_tune, _report)),
    (_bad_schema, "R", (_tune, _report)),
    (_decreasing_time, "t_s", (_tune, _report)),
    (_bad_gain_edit, "column 'KX'", (_report,)),  # the tuner designs without the session's gain edits
    (_escaping_path, "'..'", (_report,)),  # the tuner counts a design that fails as one evaluation (below)
])
def test_bad_data_reaching_a_worker_is_refused_there_in_one_line(cluster, project_file, tamper, words, tasks):
    """What a worker receives is re-validated there: a sender that skipped the checks (or data
    altered on the way) gets the loaders' own one-line error."""
    inputs = _inputs(project_file)
    tamper(inputs)
    for task in tasks:
        fn, args = task(copy.deepcopy(inputs))
        with pytest.raises(InputError) as err:
            run_task(cluster.scheduler_address, fn, *args, what="test")
        assert words in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_a_tuner_whose_designs_fail_on_the_worker_evaluates_none(cluster, project_file):
    inputs = _inputs(project_file)
    _escaping_path(inputs)
    fn, args = _tune(inputs)
    done = run_task(cluster.scheduler_address, fn, *args, what="test")
    assert done.result.project is None and done.design_result is None
    assert done.result.history and all("'..'" in row["error"] for row in done.result.history)


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_a_scheduler_that_does_not_answer_is_one_notification_and_the_work_stays(project_file, monkeypatch):
    import gcs_core.cluster

    address = f"tcp://127.0.0.1:{_closed_port()}"
    monkeypatch.setenv("GCS_DASK_SCHEDULER", address)
    monkeypatch.setattr(gcs_core.cluster, "CONNECT_TIMEOUT_S", 2.0)
    s = _opened(project_file(OVER))
    before = (s.project, s.design_result)
    s.tune(max_evals=3)
    s.build_report()
    errors = [m for m in s.messages if m[0] == "error"]
    assert len(errors) == 2 and all(m[1].startswith(f"no Dask scheduler answers at {address}") for m in errors)
    assert all("\n" not in m[1] for m in errors)
    assert (s.project, s.design_result) == before and s.tune_done is None and s.report_files == {}
    assert not s.working and not s.tune_running and not s.report_running


@pytest.fixture(scope="module")
def fragile():
    """A cluster that gives up on a task at once when its worker dies (``allowed-failures`` 0)."""
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                     dashboard_address=None) as c:
        yield c


def _kill_worker(client) -> None:
    import os

    client.run(os._exit, 1, on_error="ignore")  # the worker process dies (its nanny starts another)


def test_a_worker_lost_under_the_tuner_is_one_notification_and_the_work_stays(fragile, project_file, monkeypatch):
    """The cluster gives up on the search whose worker died: the Tune job ends with one line naming
    the cluster; the session's design stays, nothing is applied."""
    monkeypatch.setenv("GCS_DASK_SCHEDULER", fragile.scheduler_address)
    with distributed.Client(fragile) as client:
        async def kill(s):
            before = (s.project, s.design_result)
            _kill_worker(client)
            await until(lambda: not s.tune_running, timeout_s=120)
            assert (s.project, s.design_result) == before

        s, seen = run_loop(lambda: tuning(project_file(UNREACHABLE), 400, kill))
    errors = [m[1] for m in s.messages if m[0] == "error"]
    assert len(errors) == 1 and "lost the worker running the tuner" in errors[0] and "\n" not in errors[0], s.messages
    assert s.tune_done is None and not s.working


def test_a_worker_lost_under_a_monte_carlo_is_a_cluster_error(fragile, project_file):
    from gcs_core.cluster import ClusterError
    from gcs_core.montecarlo import run_montecarlo

    s = _state(project_file)
    project = s.design_result.project.updated("montecarlo", dict(SECTION, runs=24, chunk_size=2))
    with distributed.Client(fragile) as client:
        killed = []

        def progress(done, total):  # after the first chunk, while the next ones are in flight
            if done and not killed:
                killed.append(done)
                _kill_worker(client)

        with pytest.raises(ClusterError, match="lost the worker running the Monte Carlo") as err:
            run_montecarlo(project, scheduler=client, progress=progress, design_result=s.design_result,
                           design_inputs=design_inputs(project, s.database, s.gain_edits))
    assert killed and "\n" not in str(err.value)
