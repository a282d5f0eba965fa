"""The analysed designs of the shared sample tables are computed once per process and shared by
the sessions that show the same design (``app.state._compute_design_shared``): read-only, equal
to the design and analysis computed directly by the core, never shared with a gain edit or an
uploaded table, and a session's change never reaches another."""

from __future__ import annotations

import numpy as np
import pytest

from app.state import ProjectState
from gcs_core.pipeline import design
from gcs_core.stability import analyze


def _session() -> ProjectState:
    s = ProjectState(doc=None, strict_paths=True, want_stability=False)
    s.load_default()
    s.ensure_stability()
    return s


def test_two_sessions_share_the_read_only_analysis_of_the_same_design():
    a, b = _session(), _session()
    assert a.stability is b.stability and a.design_result is b.design_result
    assert b.timing["stability_ms"] == 0.0, "the second session computed nothing"
    assert not a.stability.gm_low_db.flags.writeable and not a.design_result.gains.KP.flags.writeable
    assert not a.stability.poles.flags.writeable
    with pytest.raises(ValueError):
        a.stability.pm_deg[0] = 0.0
    # the oracle: the core's design and analysis of b's project and table, without the app
    d = design(b.project, b.database)
    st = analyze(d, mode_dispersions=False)
    np.testing.assert_array_equal(b.design_result.gains.KP, d.gains.KP)
    for k in ("gm_low_db", "gm_high_db", "pm_deg", "bend_peak_db"):
        np.testing.assert_array_equal(getattr(b.stability, k), getattr(st, k))
    np.testing.assert_array_equal(b.stability.discrete.gm_low_db, st.discrete.gm_low_db)


def test_a_change_in_one_session_does_not_reach_the_other():
    a, b = _session(), _session()
    shared = b.stability
    a.set_R(0.41)
    assert a.stability is not shared and b.stability is shared and b.design_result.lq.R != 0.41
    c = _session()
    c.set_R(0.41)
    assert c.stability is a.stability, "the same design is shared again"


def test_gain_edits_and_uploaded_tables_are_never_shared():
    a, b = _session(), _session()
    t = float(b.design_result.t_s[10])
    b.set_gain_edit("KP", t, 1.5 * float(b.design_result.gains.KP[10]))
    assert b.stability is not a.stability and b.design_result.gains.KP[10] != a.design_result.gains.KP[10]
    assert b.design_result.gains.KP.flags.writeable, "a session's own result"
    up2 = ProjectState(doc=None, strict_paths=True, want_stability=True)
    up2.load_default()
    up2.upload_database(b.database_csv().encode(), "copy.csv")
    assert up2.stability is not None and up2.stability is not a.stability
