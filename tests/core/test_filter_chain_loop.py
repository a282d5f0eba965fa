"""The filter chain in the full loop of the sample vehicle (``docs/stability.md`` § the filter chain),
and issue 14's known case: a notch mistuned by 20 % makes the flex class of mode 1 fail, retuned it
passes.

Oracles, written here and sharing no code with ``gcs_core.model`` or ``gcs_core.stability``:
* L(jω) from python-control transfer functions of each block (Eq. 1, the bending equations, the gyro,
  the actuator, the PI + rate law, each filter section) combined with ``control.series`` and evaluated
  with ``control.frequency_response``, times the exact delay e^(−jωτ);
* the closed-loop poles as ``numpy.roots`` of the characteristic polynomial den·D_p + num·N_p,
  multiplied out here with ``numpy.polymul`` from the same blocks (Padé from ``control.pade``).
"""

from __future__ import annotations

import copy
import functools

import control
import numpy as np
import pytest

from gcs_core import design
from gcs_core.model import loop_model_from_design, open_loop_response
from gcs_core.project import parse_project
from gcs_core.samples import sample_path
from gcs_core.stability import analyze
from gcs_core.units import G0
from sample_helpers import one_notch_data

CHAIN = [
    {"type": "notch", "name": "notch", "omega_rad_s": {"track_mode": 1, "ratio": 1.0, "fallback_rad_s": 27.0},
     "zeta_zero": 0.01, "zeta_pole": 0.5},
    {"type": "lead_lag", "omega_zero_rad_s": 30.0, "omega_pole_rad_s": 45.0},
    {"type": "lowpass", "omega_rad_s": 120.0, "zeta": 0.5},
    {"type": "biquad", "num": [0.0, 0.0, 6400.0], "den": [1.0, 96.0, 6400.0]},
]


def _sample(filters=None, ratio=None):
    d = one_notch_data("vls_pitch")
    if filters is not None:
        d["filters"] = copy.deepcopy(filters)
    if ratio is not None:
        d["filters"][0]["omega_rad_s"]["ratio"] = ratio
    return parse_project(d, path=sample_path("vls_pitch"))


@pytest.fixture(scope="module")
def chained():
    return design(_sample(CHAIN))


def _section_tf(sec, w1):
    """python-control tf of one section (ω of a tracking notch = ratio·ω₁ at the instant)."""
    t = sec["type"]
    if t == "notch":
        w = sec["omega_rad_s"]
        w = w["ratio"] * w1 if isinstance(w, dict) else w
        return control.tf([1, 2 * sec["zeta_zero"] * w, w * w], [1, 2 * sec["zeta_pole"] * w, w * w])
    if t == "lowpass":
        w = sec["omega_rad_s"]
        return control.tf([w * w], [1, 2 * sec["zeta"] * w, w * w])
    if t == "lead_lag":
        return control.tf([1 / sec["omega_zero_rad_s"], 1], [1 / sec["omega_pole_rad_s"], 1])
    return control.tf(sec["num"], sec["den"])


def _blocks(m, i, project):
    """The loop's blocks at instant i as polynomials (descending): θ/β = Nr/Dr (Eq. 1), each mode
    kⱼ/Dⱼ with slopes, gyro, actuator, gains; read from the model's data arrays."""
    Ma, Mb, Mq, Za, Zb, U = (float(getattr(m, k)[i]) for k in ("M_alpha", "M_beta", "M_q", "Z_alpha", "Z_beta", "U"))
    za, zb = Za / U, Zb / U
    Nr = -np.array([Mb, Mb * za - Ma * zb])
    Dr = np.array([1.0, Mq + za, Mq * za - Ma, Ma * G0 / U])
    modes = [(np.array([1.0, 2 * m.bend_zeta[i, j] * m.bend_omega[i, j], m.bend_omega[i, j] ** 2]),
              m.bend_gain[i, j], m.bend_slope_gyro[i, j], m.bend_slope_att[i, j]) for j in range(m.n_modes)]
    return Nr, Dr, modes


def _L_python_control(m, i, project, filters, w):
    Nr, Dr, modes = _blocks(m, i, project)
    theta = control.tf(Nr, Dr)
    s = control.tf("s")
    theta_m, rate = theta, s * theta
    for D, k, sg, sa in modes:
        eta = control.tf([k], D)
        theta_m, rate = theta_m + sa * eta, rate + sg * s * eta
    g, a = project.rate_gyro, project.actuator
    gyro = control.tf([g.omega**2], [1, 2 * g.zeta * g.omega, g.omega**2])
    act = control.tf([a.omega**2], [1, 2 * a.zeta * a.omega, a.omega**2])
    ctrl = (m.KP[i] + m.KI[i] / s) * theta_m + m.KD[i] * control.series(rate, gyro)
    L0 = control.series(ctrl, act, *[_section_tf(sec, m.bend_omega[i, 0]) for sec in filters])
    resp = control.frequency_response(L0, w)
    return np.asarray(resp.complex).ravel() * np.exp(-1j * w * a.delay)


def _chi_roots(m, i, project, filters):
    """numpy.roots of den·Dp + num·Np, multiplied out here (the loop closed by u = −y)."""
    Nr, Dr, modes = _blocks(m, i, project)
    pm = np.polymul
    prodD = np.array([1.0])
    for D, *_ in modes:
        prodD = pm(prodD, D)

    def others(j):
        out = np.array([1.0])
        for l, (D, *_) in enumerate(modes):
            if l != j:
                out = pm(out, D)
        return out

    n_theta = pm(Nr, prodD)
    n_rate = pm(Nr, prodD)
    for j, (D, k, sg, sa) in enumerate(modes):
        n_theta = np.polyadd(n_theta, pm(Dr, k * sa * others(j)))
        n_rate = np.polyadd(n_rate, pm(Dr, k * sg * others(j)))
    n_rate = pm(n_rate, [1.0, 0.0])  # ω_raw = s·(…)
    g, a = project.rate_gyro, project.actuator
    Dg = np.array([1.0, 2 * g.zeta * g.omega, g.omega**2])
    Da = np.array([1.0, 2 * a.zeta * a.omega, a.omega**2])
    # over s·Dg·Dr·ΠD: (KP s + KI)·Dg·Nθ + KD·ωg²·s·Nω
    num = np.polyadd(pm(pm([m.KP[i], m.KI[i]], Dg), n_theta), m.KD[i] * g.omega**2 * pm([1.0, 0.0], n_rate))
    num = a.omega**2 * num
    den = pm(pm(pm(pm([1.0, 0.0], Dg), Dr), prodD), Da)
    for sec in filters:
        f = _section_tf(sec, m.bend_omega[i, 0])
        num, den = pm(num, f.num[0][0]), pm(den, f.den[0][0])
    pn, pd = control.pade(a.delay, m.pade_order)
    return np.roots(np.polyadd(pm(den, pd), pm(num, pn)))


def _match(roots, poles, rtol):
    """Every root has a pole within rtol·max(1, |root|) (one to one, nearest first)."""
    left = list(poles)
    for r in sorted(roots, key=abs):
        d = np.abs(np.asarray(left) - r)
        j = int(np.argmin(d))
        assert d[j] <= rtol * max(1.0, abs(r)), (r, left[j])
        left.pop(j)


INSTANTS = [38.5, 64.0, 120.0]


@pytest.mark.parametrize("t", INSTANTS)
def test_chain_in_the_loop_against_python_control(chained, t):
    m = loop_model_from_design(chained)
    i = int(np.argmin(np.abs(m.t_s - t)))
    assert m.integrator_on[i] and m.filters.K == 4
    w = np.geomspace(0.05, 2000.0, 2001)
    ref = _L_python_control(m, i, chained.project, CHAIN, w)
    np.testing.assert_allclose(open_loop_response(m.select([i]), w)[0], ref, rtol=1e-8)


@pytest.fixture(scope="module")
def chained_stability(chained):
    return analyze(chained, zeros=False, mode_dispersions=False)


@pytest.mark.parametrize("t", INSTANTS)
def test_chain_closed_loop_poles_against_numpy_roots(chained, chained_stability, t):
    st = chained_stability
    m = st.model
    i = int(np.argmin(np.abs(m.t_s - t)))
    roots = _chi_roots(m, i, chained.project, CHAIN)
    poles = st.poles[i][~st.poles_hidden[i]]
    assert roots.size == poles.size
    _match(roots, poles, 1e-6)
    assert st.stable[i] == bool(np.max(roots.real) < 0)


# -- the known case: a notch mistuned by 20 % -------------------------------------------------
@functools.lru_cache(maxsize=None)
def _tuned(ratio):
    dr = design(_sample(ratio=ratio))
    return dr, analyze(dr, zeros=False, mode_dispersions=False)


@pytest.mark.parametrize("ratio", [0.8, 1.0, 1.2])
def test_mistuned_notch_fails_the_flex_class_and_retuned_passes(ratio):
    dr, st = _tuned(ratio)
    assert st.model.filters.names == ("notch",)
    np.testing.assert_allclose(st.model.filters.centre_rad_s()[:, 0], ratio * st.model.bend_omega[:, 0], rtol=1e-15)
    bend1 = st.passes["bend1"]
    if ratio == 1.0:
        assert np.all(bend1) and np.all(np.isin(st.bend_class[:, 0], ("gain", "phase")))
    else:
        assert np.count_nonzero(~bend1) >= 20
        assert np.any(np.isin(st.bend_class[:, 0], ("insufficient", "unstable")))


#: The instants of the known case: at max Qα (38.5 s) the low notch makes the mode unstable, at 96 s,
#: late in the second stage, the high notch leaves it not phase-stabilised; the integrator is on at both.
@pytest.mark.parametrize("ratio, t", [(0.8, 38.5), (1.0, 38.5), (1.0, 96.0), (1.2, 96.0)])
def test_known_case_against_independent_L_and_poles(ratio, t):
    """|L(jω₁)| and the closed-loop poles from the python-control / numpy oracles of this file: with
    the notch on ω₁ every pole is stable and the mode is gain- or phase-stabilised; mistuned by 20 %
    (at the instant where that ratio fails), |L(jω₁)| is more than 20 dB higher, above flex_gain_db,
    and the class fails (an unstable mode pair where the class says so)."""
    dr, st = _tuned(ratio)
    m, p = st.model, dr.project
    i = int(np.argmin(np.abs(m.t_s - t)))
    assert m.integrator_on[i]
    w1 = m.bend_omega[i, 0]
    L1 = _L_python_control(m, i, p, p.data["filters"], np.array([w1]))[0]
    np.testing.assert_allclose(open_loop_response(m.select([i]), np.array([w1]))[0, 0], L1, rtol=1e-9)
    db = 20 * np.log10(abs(L1))
    assert st.bend_peak_db[i, 0] >= db - 1e-9  # the peak near the mode is at least |L(jω₁)|
    roots = _chi_roots(m, i, p, p.data["filters"])
    _match(roots, st.poles[i][~st.poles_hidden[i]], 1e-6)
    assert st.stable[i] == bool(np.max(roots.real) < 0)
    flex = p.requirements.flex_gain_db
    if ratio == 1.0:
        assert np.max(roots.real) < 0 and st.bend_class[i, 0] in ("gain", "phase") and st.passes["bend1"][i]
        assert db < flex + 1.0
        return
    tuned_db = 20 * np.log10(abs(L1 / _notch_tf(p, ratio, w1) * _notch_tf(p, 1.0, w1)))  # same loop, notch on ω₁
    assert db > flex and db > tuned_db + 20.0
    assert st.bend_class[i, 0] in ("insufficient", "unstable") and not st.passes["bend1"][i]
    if st.bend_class[i, 0] == "unstable":  # the mode's closed-loop pair is the unstable one
        bad = roots[roots.real > 0]
        assert bad.size and np.all(np.abs(np.abs(bad) / w1 - 1.0) < 0.3)
    else:
        assert np.max(roots.real) < 0


def _notch_tf(p, ratio, w1):
    sec = p.data["filters"][0]
    w = ratio * w1
    s = 1j * w1
    return (s * s + 2 * sec["zeta_zero"] * w * s + w * w) / (s * s + 2 * sec["zeta_pole"] * w * s + w * w)
