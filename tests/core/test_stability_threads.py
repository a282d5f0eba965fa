"""The two-thread split of the stability kernels (``_kernels.split``) against one call in one
thread: every figure bit-identical, and the poles identical to ``closed_loop_poles_poly`` and
equal (as sets) to the eigenvalues of the state-space closed loop."""

import threading

import numpy as np
import pytest

from gcs_core.model import loop_model_from_design
from gcs_core.pipeline import design
from gcs_core.project import load_project
from gcs_core.stability import _kernels, analyze_model
from gcs_core.stability.charpoly import closed_loop_poles_poly
from gcs_core.stability.poles import closed_loop_poles

from stability_helpers import make_model

FIELDS = ("stable", "max_real_pole", "gm_low_db", "gm_high_db", "k_low", "k_high", "omega_gm_low",
          "omega_gm_high", "pm_deg", "omega_pm", "delay_margin_s", "omega_dm", "bend_peak_db",
          "bend_peak_omega", "bend_pm_deg", "bend_class", "poles", "poles_hidden", "omega")


def _varied(n=60):
    """n instants whose coefficients vary (every split boundary falls between different rows)."""
    s = np.linspace(0.0, 1.0, n)
    return make_model(2.5 + s, -4.5 + s, 2.0 + 0.5 * s, np.where(s < 0.3, 0.0, 0.7), 1.1 + 0.2 * s,
                      actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
                      modes=[(25, 0.002, 3.0, -0.05, 0.01), (60, 0.01, 1.0, 0.02, -0.01)],
                      notch=(30, 0.05, 0.5))


def _synthetic(synthetic_project):
    return loop_model_from_design(design(load_project(synthetic_project(n_modes=2))))


def _run(model, monkeypatch, split):
    monkeypatch.setattr(_kernels, "SPLIT", split)
    monkeypatch.setattr(_kernels, "SPLIT_MIN", 2)  # split even the small kernel calls
    monkeypatch.setattr(_kernels, "n_cpus", lambda: 2)  # also on a one-CPU machine
    return analyze_model(model)


def _assert_same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    for f in ("omega", "R", "phase_deg", "lnmag", "arg_R"):
        np.testing.assert_array_equal(getattr(a.grid, f), getattr(b.grid, f), err_msg=f"grid.{f}")
    for kind in ("phase", "gain"):
        x, y = getattr(a.crossings, kind), getattr(b.crossings, kind)
        for f in ("instant", "omega", "gain_db", "phase_deg"):
            np.testing.assert_array_equal(getattr(x, f), getattr(y, f), err_msg=f"{kind}.{f}")


@pytest.mark.parametrize("make", [lambda sp: _varied(), lambda sp: _varied(3), _synthetic],
                         ids=["varied-60", "varied-3", "synthetic-2-modes"])
def test_split_is_bit_identical_to_one_thread(make, synthetic_project, monkeypatch):
    model = make(synthetic_project)
    split, one = _run(model, monkeypatch, True), _run(model, monkeypatch, False)
    _assert_same(split, one)
    assert split.crossings.phase.omega.size > 0 and split.crossings.gain.omega.size > 0
    poles, hidden = closed_loop_poles_poly(model)
    np.testing.assert_array_equal(split.poles, poles)
    np.testing.assert_array_equal(split.poles_hidden, hidden)
    eig, eig_hidden = closed_loop_poles(model, split.loop)
    for i in range(model.n):
        np.testing.assert_allclose(np.sort_complex(poles[i]), np.sort_complex(eig[i]), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.sort_complex(poles[i][hidden[i]]), np.sort_complex(eig[i][eig_hidden[i]]),
                                   rtol=1e-9, atol=1e-9)


def test_split_runs_the_second_half_on_a_worker_thread(monkeypatch):
    """The split path really hands work to another thread (the test above is not vacuous)."""
    seen = set()
    real = _kernels.grid_rows

    def spy(*args):
        seen.add(threading.get_ident())
        return real(*args)

    monkeypatch.setattr(_kernels, "grid_rows", spy)
    _run(_varied(), monkeypatch, True)
    assert len(seen) == 2 and threading.get_ident() in seen


def test_concurrent_analyses_agree(monkeypatch):
    """Analyses from several threads at once (as the app's worker does) share the pool safely."""
    model = _varied()
    ref = _run(model, monkeypatch, False)
    monkeypatch.setattr(_kernels, "SPLIT", True)
    out = [None] * 4

    def work(j):
        out[j] = analyze_model(model)

    ts = [threading.Thread(target=work, args=(j,)) for j in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for r in out:
        _assert_same(r, ref)
