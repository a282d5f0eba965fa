"""Loop models built directly from parameters, for the stability tests (no database)."""

from __future__ import annotations

import numpy as np

from gcs_core.model import FilterChain, LoopModel
from gcs_core.model.filters import section_coefficients
from gcs_core.project import ActuatorSpec, SecondOrderSpec
from gcs_core.units import G0


def make_model(Ma, Mb, KP, KI, KD, *, integrator_on=None, plant="simplified", Mq=0.0, Za=0.0, Zb=0.0,
               U=np.inf, actuator=None, gyro=None, modes=(), notch=None, filters=(), pade_order=4, t_s=None):
    """A LoopModel of n instants (n from the longest array argument).

    ``actuator`` = (omega, zeta, delay[, max_deflection, backlash, dead_zone]) [rad/s, -, s, rad…],
    ``gyro`` = (omega, zeta), ``modes`` = [(omega, zeta, gain, slope_gyro, slope_att), …],
    ``notch`` = (omega, zeta_zero, zeta_pole): a chain of one notch section named "notch";
    ``filters`` = [(type, params), …] (:func:`make_chain`), after the notch.
    """
    arrs = [np.atleast_1d(np.asarray(x, float)) for x in (Ma, Mb, KP, KI, KD, Mq, Za, Zb, U)]
    n = max(a.size for a in arrs)
    Ma, Mb, KP, KI, KD, Mq, Za, Zb, U = (np.broadcast_to(a, (n,)).copy() for a in arrs)
    on = (KI != 0) if integrator_on is None else np.broadcast_to(np.asarray(integrator_on, bool), (n,)).copy()
    N = len(modes)
    m = np.zeros((5, n, N))
    for j, mode in enumerate(modes):
        for q in range(5):
            m[q, :, j] = mode[q]
    act = None
    if actuator is not None:
        a = list(actuator) + [np.deg2rad(3.0), 0.0, 0.0][len(actuator) - 3:]
        act = ActuatorSpec(omega=a[0], zeta=a[1], delay=a[2], max_deflection=a[3], backlash=a[4],
                           dead_zone=a[5])
    sections = list(filters)
    if notch is not None:
        sections.insert(0, ("notch", dict(zip(("omega_rad_s", "zeta_zero", "zeta_pole"), notch))))
    t = np.arange(n, dtype=float) if t_s is None else np.asarray(t_s, float)
    chain = make_chain(t, sections, names=(["notch"] if notch is not None else [])) if sections else None
    return LoopModel(
        t_s=t, plant=plant,
        M_alpha=Ma, M_beta=Mb, M_q=Mq, Z_alpha=Za, Z_beta=Zb, U=U, g=G0, KP=KP, KI=np.where(on, KI, 0.0),
        KD=KD, integrator_on=on, bend_omega=m[0], bend_zeta=m[1], bend_gain=m[2], bend_slope_gyro=m[3],
        bend_slope_att=m[4], filters=chain, actuator=act,
        rate_gyro=None if gyro is None else SecondOrderSpec(*gyro), pade_order=pade_order)


def make_chain(t_s, sections, names=()) -> FilterChain:
    """A :class:`FilterChain` at the instants ``t_s`` from [(type, params), …]: params as in the
    project (numbers, or (n,) arrays), ``num``/``den`` [x2, x1, x0] for a biquad; names
    ``names[k]`` or ``<type><k+1>``."""
    t = np.asarray(t_s, float)
    n = t.size
    K = len(sections)
    num, den, centre, zeta = np.zeros((n, K, 3)), np.zeros((n, K, 3)), np.full((n, K), np.nan), np.full((n, K), np.nan)
    for k, (typ, p) in enumerate(sections):
        if typ == "biquad":
            num[:, k], den[:, k] = p["num"], p["den"]
        else:
            num[:, k], den[:, k], centre[:, k], zeta[:, k] = section_coefficients(
                typ, {key: np.broadcast_to(np.asarray(v, float), (n,)).copy() for key, v in p.items()})
    nm = tuple(names[k] if k < len(names) else f"{typ}{k + 1}" for k, (typ, _) in enumerate(sections))
    chain = FilterChain(t, nm, tuple(typ for typ, _ in sections), num, den)  # centre, ζ from the coefficients
    given = ~np.isnan(centre)
    return FilterChain(t, nm, chain.types, num, den, np.where(given, centre, chain.centre), (),
                       np.where(given, zeta, chain.zeta))


def block_loop_response(w, *, Ma, Mb, KP, KI, KD, gyro, actuator, mode, notch=None):
    """Test oracle: L(jω) of the simplified loop broken at the actuator input, written out from the
    block transfer functions (plant −Mβ/(s² − Mα), one bending mode seen by the rate gyro only,
    actuator ``(omega, zeta, delay)`` with its exact delay, rate gyro ``(omega, zeta)``, notch
    ``(omega, zeta_zero, zeta_pole)`` or None); ``mode`` = (omega, zeta, gain, slope_gyro)."""
    s = 1j * np.asarray(w, float)
    wb, zb, k, slope_gyro = mode
    theta = -Mb / (s * s - Ma)
    eta = k / (s * s + 2 * zb * wb * s + wb * wb)
    rate = s * theta + slope_gyro * s * eta
    g = gyro[0] ** 2 / (s * s + 2 * gyro[1] * gyro[0] * s + gyro[0] ** 2)
    a = actuator[0] ** 2 / (s * s + 2 * actuator[1] * actuator[0] * s + actuator[0] ** 2) * np.exp(-s * actuator[2])
    n = 1.0 if notch is None else ((s * s + 2 * notch[1] * notch[0] * s + notch[0] ** 2)
                                   / (s * s + 2 * notch[2] * notch[0] * s + notch[0] ** 2))
    return n * a * ((KP + KI / s) * theta + KD * g * rate)


def control_ss(ol, i):
    """python-control ss of instant i of a StackedSS (test oracle only)."""
    import control

    return control.ss(ol.A[i], ol.B[i], ol.C[i], ol.D[i])
