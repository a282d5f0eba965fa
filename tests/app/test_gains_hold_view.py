"""The Gain tables tab shades the gain-hold windows (``schedule.gain_hold``) beside the
integrator-off ones, from the project's windows resolved against its events (oracle: the windows
written in the project)."""

from app.state import ProjectState
from app.views.gains import GainsView


def test_gain_hold_windows_are_shaded(project_file):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file({"events": [{"name": "Staging", "t_s": 40.0, "kind": "ignition"}],
                                      "schedule.gain_hold": [{"event": "Staging", "before_s": 1.0, "after_s": 4.0}],
                                      "schedule.integrator_off": [[0.0, 5.0]]}))
    v = GainsView(state=s)
    v._update()
    assert v.src_hold.data == {"x0": [39.0], "x1": [44.0]}
    assert v.src_off.data == {"x0": [0.0], "x1": [5.0]}
    assert "blue: gains held" in v.caption.object
    s.load_project_file(project_file(folder="plain"))
    v._update()
    assert v.src_hold.data == {"x0": [], "x1": []}
    assert "gains held" not in v.caption.object
