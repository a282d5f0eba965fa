"""Integrator-off windows given relative to flight events, resolved where the design is made.

Oracles: the events of the sample's ``events.csv`` read here, the windows written out by hand,
and the gain table's flags.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.database import Event
from gcs_core.design.gains import format_integrator_off, integrator_mask, integrator_windows, resolve_integrator_off
from gcs_core.digital import gains_at_samples
from gcs_core.errors import InputError

EVENTS = (Event("Lift-off", 0.0, "liftoff"), Event("Stage 2 burnout", 102.0, "burnout"),
          Event("Stage 3 burnout", 148.0, "burnout"))


@pytest.mark.parametrize("entries, expected", [
    ([[0.0, 6.0]], ((0.0, 6.0),)),
    ([{"event": "Lift-off", "after_s": 6.0}], ((0.0, 6.0),)),
    ([{"event": "Stage 2 burnout", "before_s": 1.0, "after_s": 2.0}, [50.0, 51.0]], ((101.0, 104.0), (50.0, 51.0))),
    ([{"event": "Stage 3 burnout"}], ((148.0, 148.0),)),
])
def test_resolve_windows(entries, expected):
    assert resolve_integrator_off(entries, EVENTS) == expected


def test_unknown_event_is_a_one_line_error_with_a_hint_and_the_known_events():
    with pytest.raises(InputError) as err:
        resolve_integrator_off([[0, 1], {"event": "Stage 2 burn-out", "before_s": 1}], EVENTS, source="p.json")
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith("p.json: key 'schedule.integrator_off[1].event': unknown event 'Stage 2 burn-out'")
    assert "did you mean 'Stage 2 burnout'?" in msg
    assert "'Lift-off', 'Stage 2 burnout', 'Stage 3 burnout'" in msg


def test_event_names_are_exact():
    with pytest.raises(InputError, match="unknown event 'stage2_burnout'"):
        resolve_integrator_off([{"event": "stage2_burnout"}], EVENTS)


def test_an_event_at_two_times_is_ambiguous():
    events = EVENTS + (Event("Stage 2 burnout", 103.0, "burnout"),)
    with pytest.raises(InputError, match=r"integrator_off\[0\]\.event.*several times \(102 s, 103 s\)"):
        resolve_integrator_off([{"event": "Stage 2 burnout"}], events)


def test_mask_refuses_unresolved_entries():
    with pytest.raises(TypeError, match="resolve"):
        integrator_mask([0.0], [{"event": "Lift-off"}])


@pytest.mark.parametrize("name", ["vls_pitch", "vls_yaw"])
def test_sample_windows_come_from_their_events(name):
    """Lift-off, stage-2 and stage-3 burnouts (the paper's rule), as event entries in the file."""
    data = json.loads(Path(f"sample_projects/{name}.json").read_text())
    entries = data["schedule"]["integrator_off"]
    assert all(isinstance(e, dict) for e in entries)
    assert [e["event"] for e in entries] == ["Lift-off", "Stage 2 burnout", "Stage 3 burnout"]
    with open(f"sample_projects/data/{name}/events.csv") as f:
        t_event = {row["name"]: float(row["t_s"]) for row in csv.DictReader(f)}
    dr = design(load_project(f"sample_projects/{name}.json"))
    windows = integrator_windows(dr)
    assert windows == ((0.0, 6.0), (100.0, 104.0), (145.0, 148.5))
    for (a, b), e in zip(windows, entries):
        assert a <= t_event[e["event"]] <= b
    g = dr.gains
    inside = np.zeros(g.t_s.size, bool)
    for a, b in windows:
        inside |= (g.t_s >= a) & (g.t_s <= b)
    assert np.array_equal(~g.integrator_on, inside) and np.all(g.KI[inside] == 0.0)
    assert format_integrator_off(entries) == "Lift-off −0/+6 s, Stage 2 burnout −2/+2 s, Stage 3 burnout −3/+0.5 s"


def test_project_events_can_be_named(synthetic_project):
    """A coefficient CSV has no events: the project's own ``events`` list is used."""
    path = synthetic_project({"events": [{"name": "Max Q", "t_s": 55.0, "kind": "other"}],
                              "schedule.integrator_off": [[0.0, 5.0], {"event": "Max Q", "before_s": 2.0,
                                                                       "after_s": 1.0}]})
    dr = design(load_project(path))
    assert integrator_windows(dr) == ((0.0, 5.0), (53.0, 56.0))
    g = dr.gains
    assert not np.any(g.integrator_on[(g.t_s >= 53.0) & (g.t_s <= 56.0)])
    assert np.all(g.integrator_on[(g.t_s > 56.0) | ((g.t_s > 5.0) & (g.t_s < 53.0))])


def test_design_and_cli_reject_an_unknown_event(synthetic_project, tmp_path, capsys):
    from gcs_core.cli import main

    path = synthetic_project({"schedule.integrator_off": [{"event": "Stage 2 burnout", "after_s": 1.0}]})
    with pytest.raises(InputError, match=r"integrator_off\[0\]\.event.*known events are none"):
        design(load_project(path))
    code = main(["design", str(path), "--out", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and "integrator_off[0].event" in err


def test_gains_at_samples_windows_give_the_edges_and_table_rows_keep_their_own_off_rows():
    """With windows the edges are exact; a row that is off outside every window (a heritage
    table) still switches the integrator off from that row to the next."""
    t_rows = np.arange(0.0, 5.01, 0.5)
    on_rows = ~((t_rows >= 1.2) & (t_rows <= 1.7))  # the window [1.2, 1.7] on the rows (1.5 s) …
    on_rows[t_rows == 4.0] = False                   # … and the table's own off row at 4 s
    KI = np.where(on_rows, 0.5, 0.0)
    t = np.arange(0.0, 5.0, 0.01)
    g = gains_at_samples(t_rows, np.ones_like(t_rows), KI, np.ones_like(t_rows), on_rows, t,
                         off_windows=[(1.2, 1.7)])
    expected = ~((t >= 1.2) & (t <= 1.7)) & ~((t >= 4.0) & (t < 4.5))
    assert np.array_equal(g.integrator_on, expected)
    assert np.all(g.KI[~expected] == 0.0) and np.all(g.KI[expected] == 0.5)
