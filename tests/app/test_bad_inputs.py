"""Every bad input of the app, as the browser meets it: a widget callback (``guarded``) calls the
session state with a document on a real loop, so a refusal before any work and an error inside a
worker both end as the same kind of message.  For each case: one notification, one line, naming
what is wrong (and the limit's setting past a limit), without any path of the server, and the
session's project, database and design are the ones it had."""

from __future__ import annotations

import asyncio
import json
import re
import sys
import tempfile
from pathlib import Path

import pytest

from app.guard import guarded
from app.state import ProjectState
from gcs_core.limits import current_limits
from gcs_core.samples import samples_dir
from loop_doc import FakeDoc, run_loop, until
from synthetic import zip_bytes

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = [{"name": "step at 55 s", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 0.2},
              "frozen_time_s": 55.0, "duration_s": 3.0}]
CSV_HEAD = "t_s,M_alpha,M_beta\n"




def _corrupt_zip() -> bytes:
    """A zip whose member data is damaged (its directory is intact): the CRC check fails on reading."""
    data = bytearray(zip_bytes({"trajectory.csv": "t_s,altitude_m\n" + "0,0\n" * 5000}))
    data[60:90] = b"\xff" * 30
    return bytes(data)


def _project_text(**changes) -> str:
    data = json.loads((ROOT / "sample_projects" / "vls_pitch.json").read_text())
    data.update(changes)
    return json.dumps(data)


def _with_R(literal: str) -> str:
    """The sample's project text with the JSON literal ``literal`` (NaN, Infinity) as lq.R."""
    text, n = re.subn(r'"R": [0-9.eE+-]+', f'"R": {literal}', _project_text(), count=1)
    assert n == 1
    return text


def _upload_db(data: bytes, name: str):
    return lambda s: s.upload_database(data, name)


def _upload_project(text, name: str = "p.json"):
    data = text.encode() if isinstance(text, str) else text
    return lambda s: s.load_project_bytes(data, name)


def _big_field_csv() -> bytes:
    return (CSV_HEAD + "0,1,-3\n1," + "9" * (6 * 2**20) + ",-3\n").encode()


#: (case, action on the session, substrings the notification must hold)
CASES = [
    ("csv: a value that is not a number", _upload_db(f"{CSV_HEAD}0,1,-3\n1,abc,-3\n".encode(), "bad.csv"),
     ["bad.csv", "row 2", "M_alpha"]),
    ("csv: an unknown column", _upload_db(b"t_s,M_alfa,M_beta\n0,1,-3\n", "bad.csv"), ["bad.csv", "M_alfa"]),
    ("csv: not UTF-8", _upload_db(b"t_s,M_alpha\xff\n", "latin.csv"), ["latin.csv", "UTF-8"]),
    ("csv: a 6 MiB field", _upload_db(_big_field_csv(), "field.csv"), ["field.csv"]),
    ("csv: larger than max_upload_bytes", lambda s: s.upload_database(
        b"x" * (current_limits().max_upload_bytes + 2**20), "big.csv"), ["big.csv", "GCS_MAX_UPLOAD_BYTES"]),
    ("upload: empty", _upload_db(b"", "empty.csv"), ["empty.csv", "empty"]),
    ("upload: neither csv nor zip", _upload_db(b"abc", "db.xlsx"), ["db.xlsx", ".csv", ".zip"]),
    ("zip: not a zip", _upload_db(b"PK\x03\x04 not really", "x.zip"), ["x.zip", "not a valid zip"]),
    ("zip: damaged member", _upload_db(_corrupt_zip(), "damaged.zip"), ["damaged.zip", "trajectory.csv"]),
    ("zip: path traversal", _upload_db(zip_bytes({"../vehicle.json": "{}"}), "x.zip"), ["x.zip", "'..'"]),
    ("zip: expands past max_database_bytes", _upload_db(
        zip_bytes({"trajectory.csv": "0" * (current_limits().max_database_bytes + 10)}), "bomb.zip"),
     ["bomb.zip", "expands", "GCS_MAX_DATABASE_BYTES"]),
    ("json: syntax error", _upload_project('{"name": ', "p.json"), ["p.json", "invalid JSON", "line 1"]),
    ("json: NaN", _upload_project(_with_R("NaN")), ["p.json", "NaN"]),
    ("json: Infinity", _upload_project(_with_R("Infinity")),
     ["p.json", "Infinity"]),
    ("json: 10^5-deep nesting", _upload_project("[" * 100_000 + "]" * 100_000), ["p.json", "GCS_MAX_JSON_DEPTH"]),
    ("json: a 3 MiB string", _upload_project('{"name": "' + "x" * (3 * 2**20) + '"}'),
     ["p.json", "GCS_MAX_JSON_BYTES"]),
    ("json: duplicate key", _upload_project('{"name": "a", "name": "b"}'), ["p.json", "name"]),
    ("project: an absolute database path", _upload_project(_project_text(database={"coefficients": "/etc/passwd"})),
     ["not allowed"]),
    ("project: a database file that does not exist", _upload_project(
        _project_text(database={"coefficients": "data/none.csv"})), ["none.csv"]),
    ("project: a folder as the database", _upload_project(_project_text(database={"coefficients": "data"})),
     ["data"]),
    ("monte carlo: runs past max_montecarlo_runs", lambda s: s.run_montecarlo(
        runs=current_limits().max_montecarlo_runs + 1), ["runs", "GCS_MAX_MONTECARLO_RUNS"]),
    ("monte carlo: a negative seed", lambda s: s.run_montecarlo(runs=2, seed=-1), ["montecarlo.seed"]),
    ("monte carlo: an unknown scenario", lambda s: s.run_montecarlo(runs=2, scenario="no such"), ["no such"]),
    ("performance: a 10^6 s run", lambda s: s.run_performance(instants=[55.0], duration_s=1e6),
     ["duration", "GCS_MAX_SIM_DURATION_S"]),
    ("performance: an instant outside the schedule", lambda s: s.run_performance(instants=[1e6]), ["outside"]),
    ("lq: a negative R", lambda s: s.set_R(-1.0), ["R"]),
]


def _server_paths(tmp_path) -> list[str]:
    return [str(p) for p in {ROOT, Path(sys.prefix), samples_dir(), Path(tempfile.gettempdir()), tmp_path,
                             Path.home()}]


@pytest.mark.parametrize("action, needles", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_clear_notification_and_the_session_keeps_its_work(project_file, tmp_path, action, needles):
    async def main():
        s = ProjectState(doc=FakeDoc(asyncio.get_running_loop()), strict_paths=True)
        s.load_project_file(project_file({"scenarios": SCENARIOS}))
        await until(lambda: s.project is not None and not s.working)
        before = (s.project, s.database, s.design_result, s.saved_text)
        n = len(s.messages)
        guarded(s)(action)(s)
        await until(lambda: not s.working)
        return s, before, s.messages[n:]

    s, before, messages = run_loop(main)
    assert [level for level, _ in messages] == ["error"], messages
    text = messages[0][1]
    assert "\n" not in text and "internal error" not in text, text
    for needle in needles:
        assert needle in text, (needle, text)
    for path in _server_paths(tmp_path):
        assert path not in text, (path, text)
    assert not re.search(r"(?<![\w.])/(?:[\w.-]+/)+[\w.-]+", text), text  # no absolute path at all
    assert (s.project, s.database, s.design_result, s.saved_text) == before


def test_an_error_message_with_a_server_path_shows_the_file_name_only(project_file):
    """The one place notifications are made strips the paths of the server, whatever raised."""
    s = ProjectState(strict_paths=True)
    s.load_project_file(project_file())
    venv_file = Path(sys.prefix) / "lib" / "site.py"
    guarded(s, "open")(lambda: open(venv_file.with_name("missing.py")))()
    s.notify("error", f"cannot read {samples_dir() / 'data' / 'vls_pitch' / 'mass.csv'}: denied")
    assert s.messages == [("error", "open: missing.py: No such file or directory"),
                          ("error", "cannot read mass.csv: denied")]
