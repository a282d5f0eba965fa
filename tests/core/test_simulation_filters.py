"""The simulator runs the project's filter chain (issue 14 item 1): K sections in series after the
PI + rate law, continuous (the exact C block) and sampled (``gcs_core.digital``).

Oracles: python-control transfer functions built here from the sections' parameters (not from
the project's coefficients), closed around the rigid plant θ̈ = Mα·θ − Mβ·β and stepped by
``control.forced_response``; the closed loop's poles (the case is stable and not trivially
damped); and for the sampled chain the product of each section's Tustin image from
``scipy.signal.cont2discrete`` (bilinear prewarped at the section's centre frequency).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim

from gcs_core.simulation.sampled import digital_spec, sampled_controller
from gcs_core.simulation.simulator import scheduled_gains

from sim_helpers import RIGID_IDEAL, design_of, frozen_step, run

#: notch + lead-lag + low-pass, in this order.
CHAIN = [{"type": "notch", "name": "notch1", "omega_rad_s": 18.0, "zeta_zero": 0.05, "zeta_pole": 0.5},
         {"type": "lead_lag", "name": "lead", "omega_zero_rad_s": 4.0, "omega_pole_rad_s": 12.0},
         {"type": "lowpass", "name": "lp", "omega_rad_s": 40.0, "zeta": 0.6}]


def section_tf(sec: dict):
    """A section as a python-control transfer function, from its parameters."""
    if sec["type"] == "notch":
        w, zz, zp = sec["omega_rad_s"], sec["zeta_zero"], sec["zeta_pole"]
        return control.tf([1.0, 2 * zz * w, w * w], [1.0, 2 * zp * w, w * w])
    if sec["type"] == "lead_lag":
        return control.tf([1.0 / sec["omega_zero_rad_s"], 1.0], [1.0 / sec["omega_pole_rad_s"], 1.0])
    if sec["type"] == "lowpass":
        w, z = sec["omega_rad_s"], sec["zeta"]
        return control.tf([w * w], [1.0, 2 * z * w, w * w])
    b, a = sec["num"], sec["den"]
    return control.tf(b, a)


def chain_tf(chain):
    out = control.tf([1.0], [1.0])
    for sec in chain:
        out = out * section_tf(sec)
    return out


def rigid_loop_with_chain(design_result, t_s, chain):
    """(θref → θ, θref → β) of θ̈ = Mα θ − Mβ β, β = F(s)·[KP(θref − θ) + KI/s·(θref − θ) − KD·s·θ]."""
    c = design_result.database.at([t_s])
    Ma, Mb = float(c["M_alpha"][0]), float(c["M_beta"][0])
    g = scheduled_gains(design_result, np.array([t_s]))
    KP, KI, KD = (float(v[0]) for v in (g.KP, g.KI, g.KD))
    s = control.tf("s")
    P = -Mb / (s * s - Ma)
    F = chain_tf(chain)
    pi = KP + KI / s
    loop = F * (pi + KD * s) * P
    theta = control.minreal(F * pi * P / (1 + loop), verbose=False)
    beta = control.minreal(F * pi / (1 + loop), verbose=False)
    return theta, beta


@pytest.mark.parametrize("t_s", [30.0, 55.0])
def test_frozen_step_with_a_chain_matches_python_control(synthetic_project, t_s):
    """Rigid ideal loop with notch + lead-lag + low-pass, frozen at t_s: the simulated attitude
    and command agree with python-control's closed loop built from the sections' parameters to
    0.5 % of the step (attitude) and 1 % of the command's peak."""
    dr = design_of(synthetic_project({**RIGID_IDEAL, "filters": CHAIN}))
    amp = 0.1
    sim = run(dr, frozen_step(t_s, amp, duration=12.0, dt=0.001))
    theta_tf, beta_tf = rigid_loop_with_chain(dr, t_s, CHAIN)
    poles = control.poles(theta_tf)
    assert np.all(poles.real < 0) and np.min(-poles.real / np.abs(poles)) < 0.7  # stable, some overshoot
    ref = np.full(sim.t_s.size, np.deg2rad(amp))
    th = control.forced_response(theta_tf, sim.t_s, ref).outputs
    beta = control.forced_response(beta_tf, sim.t_s, ref).outputs
    assert np.max(np.abs(sim["theta"][0] - th)) < 0.005 * np.deg2rad(amp)
    # the command's error is first order in dt (without an actuator delay the plant holds u_c over
    # the step): 0.75 % of its peak at dt = 1 ms, at the lead-lag's transient
    assert np.max(np.abs(sim["command"][0] - beta)) < 0.01 * np.max(np.abs(beta))
    # the chain matters: without it the response is visibly different
    plain = run(design_of(synthetic_project({**RIGID_IDEAL, "filters": []})), frozen_step(t_s, amp, 12.0, 0.001))
    assert np.max(np.abs(plain["theta"][0] - th)) > 0.05 * np.deg2rad(amp)


def test_chain_order_matters_only_through_the_product(synthetic_project):
    """The chain in reverse order is the same linear system: the same attitude to 1e-9 of the step
    (a check that every section, not only the first, is in the loop: dropping one changes it)."""
    amp = 0.1
    sc = frozen_step(55.0, amp, duration=4.0, dt=0.001)
    fwd = run(design_of(synthetic_project({**RIGID_IDEAL, "filters": CHAIN})), sc)
    rev = run(design_of(synthetic_project({**RIGID_IDEAL, "filters": CHAIN[::-1]})), sc)
    two = run(design_of(synthetic_project({**RIGID_IDEAL, "filters": CHAIN[:2]})), sc)
    np.testing.assert_allclose(fwd["theta"][0], rev["theta"][0], atol=1e-9 * np.deg2rad(amp))
    assert np.max(np.abs(fwd["theta"][0] - two["theta"][0])) > 1e-3 * np.deg2rad(amp)


def test_sampled_chain_is_the_product_of_the_tustin_sections(synthetic_project):
    """The simulator's sampled controller with the chain (one row per tick) fed a rate-gyro
    sequence with θref = θ_m = 0: β_c = −KD·F(z)·ω_m with F(z) the product of each section's
    bilinear transform prewarped at its centre frequency (scipy ``cont2discrete``, ``dlsim``)."""
    T = 0.01
    dr = design_of(synthetic_project({"filters": CHAIN, "controller": {"sample_s": T}}))
    n = 400
    ctrl = sampled_controller(dr, digital_spec(dr.project), np.full(n, 50.0))
    rng = np.random.default_rng(3)
    w_m = rng.standard_normal(n)
    u = np.zeros((n, 3))
    u[:, 2] = w_m
    beta, _ = ctrl.run(u)
    y = -ctrl.KD[0] * w_m
    for sec in CHAIN:
        tf = section_tf(sec)
        wc = sec["omega_pole_rad_s"] if sec["type"] == "lead_lag" else sec["omega_rad_s"]
        num, den, _ = _prewarped(tf, T, wc)
        y = dlsim((np.ravel(num), den, T), y)[1][:, 0]
    np.testing.assert_allclose(beta, y, atol=1e-10 * np.max(np.abs(y)))
    assert [s.order for s in ctrl.sections] == [2, 1, 2]


def _prewarped(tf, T, wc):
    """Bilinear transform prewarped at wc: scipy's bilinear of H(s·wc·T/2/tan(wc·T/2))."""
    k = wc * T / 2 / np.tan(wc * T / 2)
    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    # H(k·s): scale the coefficient of s^p by k^p
    num = num * k ** np.arange(num.size - 1, -1, -1)
    den = den * k ** np.arange(den.size - 1, -1, -1)
    b, a, _ = cont2discrete((num, den), T, method="bilinear")
    return b, a, T


def test_sampled_section_above_nyquist_is_a_one_line_error(tmp_path, capsys):
    """A chain section at or above π/T with a sampled controller: ``gcs simulate`` exits 2 with one
    line naming filters[i] and its parameter (here the low-pass, the second section)."""
    from sim_helpers import sample_data, simulate_cli

    data = sample_data("vls_pitch", one_notch=True)
    data["filters"] = data["filters"] + [{"type": "lowpass", "name": "lp", "omega_rad_s": 400.0, "zeta": 0.7}]
    data["controller"] = {"sample_s": 0.01}
    code, err = simulate_cli(data, tmp_path, capsys)
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "filters[1].omega_rad_s" in lines[0] and "Nyquist" in lines[0], err
