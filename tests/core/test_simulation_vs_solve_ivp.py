"""The whole sample flight, wind and hot staging included, with a filter chain of three sections
(the sample's tracking notch, a lead-lag, a low-pass on a time table), against scipy ``solve_ivp``.

Oracle: the closed loop of ``docs/simulation.md`` written out below as one ODE, with every
coefficient interpolated continuously (the database rows linearly in time, the gains between the
gain-table rows as the flight software does) and the actuator delay handled exactly: the ODE is
stepped with ``scipy.integrate.RK45`` with steps no longer than the delay τ, each accepted step's
dense output is kept, and the delayed command u_c(t − τ) is evaluated from that history (the
method of steps).  Nothing of the simulator is used but the project, the database table and
the gain table (the inputs).

Equations (SI units, radians; θref = 0; Eq. 1 realised as in ``docs/conventions.md``)::

    actuator   β̈ = ωa²·(u_c(t − τ) − β) − 2ζa·ωa·β̇
    rigid      θ̇ = q
               q̇ = Mα·(α + α_w) − Mq·q − Mβ·β
               α̇ = q − (Zα/U)·(α + α_w) + (Zβ/U)·β − (g/U)·θ,   U = max(U, U_min)
    bending    η̈ᵢ = −2ζᵢωᵢ·η̇ᵢ − ωᵢ²·ηᵢ + gainᵢ·β
    sensors    θ_m = θ + Σσ'ᵢηᵢ,   ω_raw = q + Σσᵢη̇ᵢ,   ω̈_m = ωg²·(ω_raw − ω_m) − 2ζg·ωg·ω̇_m
    controller e = −θ_m,  ξ̇ = on·e,  y_c = KP·e + KI·ξ − KD·ω_m
    filters    u_c = F₃(F₂(F₁(y_c))), the sample's notch and the sections of CHAIN_EXTRA below, each
               (b2 s² + b1 s + b0)/(a2 s² + a1 s + a0) from its parameters at t, realised as
               a2 = 1:  ẍ = −a1·ẋ − a0·x + v,  y = (b0 − b2·a0)·x + (b1 − b2·a1)·ẋ + b2·v
               a2 = 0:  a1·ẋ = −a0·x + v,      y = (b0 − b1·a0/a1)·x + (b1/a1)·v
               notch      ω_n = ratio·ω₁(t), (s² + 2ζz·ω_n·s + ω_n²)/(s² + 2ζp·ω_n·s + ω_n²)
               lead-lag   (s/ωz + 1)/(s/ωp + 1)
               low-pass   ω²/(s² + 2ζ·ω·s + ω²), ω linear in t between the table's points
    wind       α_w = V_n/U,  V_n = profile(h(t))·sin γ(t) + gust(s),  ṡ = U·[t ≥ t_gust]
               (h, γ the trajectory's altitude_m and gamma_deg columns; the horizontal profile
               wind's component normal to the path; the gust is normal to the path)
    wind terms q̇ += Mα·α_w,  α̇ −= (Zα_aero/U)·α_w   (the thrust part of Zα follows the body axis:
               the wind acts through the aerodynamic part only, docs/coefficients.md)
"""

from __future__ import annotations

import bisect
import json

import numpy as np
import pytest
from scipy.integrate import RK45

from gcs_core import design, load_project
from gcs_core.simulation import parse_scenarios, simulate_batch

G = 9.80665
COLUMNS = ("M_alpha", "M_beta", "M_q", "Z_alpha", "Z_beta", "U", "bend1_omega", "bend1_zeta", "bend1_gain",
           "bend1_slope_gyro", "bend1_slope_att", "bend2_omega", "bend2_zeta", "bend2_gain", "bend2_slope_gyro",
           "bend2_slope_att", "Z_alpha_aero", "altitude_m", "gamma_deg")
IX = {c: i for i, c in enumerate(COLUMNS)}
# state layout: the fixed states, then the filter sections' states
B, BD, TH, Q, AL, E1, E1D, E2, E2D, WM, WMD, XI, S, F0 = range(14)
#: sections added after the sample's notch (a lead-lag and a low-pass on a time table)
CHAIN_EXTRA = [{"type": "lead_lag", "name": "lead", "omega_zero_rad_s": 8.0, "omega_pole_rad_s": 12.0},
               {"type": "lowpass", "name": "lp", "omega_rad_s": {"table": {"t_s": [0.0, 60.0, 147.5],
                                                                            "values": [70.0, 80.0, 90.0]}},
                "zeta": 0.7}]


class Linear:
    """Columns linearly interpolated in time between table rows, the end rows held (written out)."""

    def __init__(self, t, values):
        self.t = list(map(float, t))
        self.v = np.asarray(values, float)
        self.slope = np.diff(self.v, axis=0) / np.diff(np.asarray(t, float))[:, None]

    def __call__(self, s):
        t = self.t
        if s <= t[0]:
            return self.v[0]
        if s >= t[-1]:
            return self.v[-1]
        i = bisect.bisect_right(t, s) - 1
        return self.v[i] + self.slope[i] * (s - t[i])


def wind_terms(c, U, alpha_w):
    """(q̇, α̇) contributions of the wind angle α_w: through Mα and the aerodynamic Zα_aero only."""
    return c[IX["M_alpha"]] * alpha_w, -c[IX["Z_alpha_aero"]] / U * alpha_w


def alpha_wind(z, c, U, wind):
    """α_w = V_n/U: the jet-stream bell at the trajectory's altitude times sin γ (pitch plane)
    plus the 1-cosine gust at the distance s flown since the gust start."""
    p, g = wind["profile"], wind["gust"]
    hp, w, vs = p.get("peak_altitude_m", 12000.0), p.get("width_m", 4000.0), p.get("surface_mps", 0.0)
    h, gamma = c[IX["altitude_m"]], np.deg2rad(c[IX["gamma_deg"]])
    v = (vs + (p["peak_mps"] - vs) * np.exp(-(((h - hp) / w) ** 2))) * np.sin(gamma)
    dm = g["half_length_m"]
    if 0.0 <= z[S] <= 2.0 * dm:
        v += 0.5 * g["speed_mps"] * (1.0 - np.cos(np.pi * z[S] / dm))
    return v / U


class Loop:
    """The ODE of the module docstring for one project."""

    def __init__(self, design_result, wind):
        p = design_result.project
        db = design_result.database
        self.plant = Linear(db.t_s, np.stack([db[c] for c in COLUMNS], axis=1))
        g = design_result.gains
        on_rows = g.integrator_on
        self.kp_kd = Linear(g.t_s, np.stack([g.KP, g.KD], axis=1))
        self.ki = Linear(g.t_s[on_rows], g.KI[on_rows][:, None])
        # the integrator-off windows from the project's event-relative entries, resolved here
        ev = {e.name: e.t_s for e in design_result.events}
        self.windows = [(ev[w["event"]] - w.get("before_s", 0.0), ev[w["event"]] + w.get("after_s", 0.0))
                        for w in p.data["schedule"]["integrator_off"]]
        a, gy = p.actuator, p.rate_gyro
        self.wa, self.za, self.tau = a.omega, a.zeta, a.delay
        self.wg, self.zg = gy.omega, gy.zeta
        self.sections = p.data["filters"]  # the project's parameters (the file), not our chain
        self.orders = [1 if sec["type"] == "lead_lag" else 2 for sec in self.sections]
        self.n_states = F0 + sum(self.orders)
        self.umin = p.analysis.min_velocity
        self.wind = wind
        self.t_gust = wind["gust"]["at_s"]
        self.hist_t, self.hist = [], []  # accepted steps: end times, dense outputs

    def section(self, sec, t, c):
        """(b2, b1, b0), (a2, a1, a0) of a section at t from its parameters."""
        if sec["type"] == "notch":
            om = sec["omega_rad_s"]
            wn = om["ratio"] * c[IX["bend1_omega"]] if isinstance(om, dict) else om
            zz, zp = sec["zeta_zero"], sec["zeta_pole"]
            return (1.0, 2 * zz * wn, wn * wn), (1.0, 2 * zp * wn, wn * wn)
        if sec["type"] == "lead_lag":
            return (0.0, 1.0 / sec["omega_zero_rad_s"], 1.0), (0.0, 1.0 / sec["omega_pole_rad_s"], 1.0)
        om = sec["omega_rad_s"]
        w = float(np.interp(t, om["table"]["t_s"], om["table"]["values"])) if isinstance(om, dict) else om
        return (0.0, 0.0, w * w), (1.0, 2 * sec["zeta"] * w, w * w)

    def chain(self, t, c, z, v, d=None):
        """The sections' output for input v; their state derivatives into d when given."""
        i = F0
        for sec, order in zip(self.sections, self.orders):
            (b2, b1, b0), (a2, a1, a0) = self.section(sec, t, c)
            if order == 2:
                a1, a0, b2, b1, b0 = a1 / a2, a0 / a2, b2 / a2, b1 / a2, b0 / a2
                y = (b0 - b2 * a0) * z[i] + (b1 - b2 * a1) * z[i + 1] + b2 * v
                if d is not None:
                    d[i] = z[i + 1]
                    d[i + 1] = -a1 * z[i + 1] - a0 * z[i] + v
            else:
                y = (b0 - b1 * a0 / a1) * z[i] + b1 / a1 * v
                if d is not None:
                    d[i] = (-a0 * z[i] + v) / a1
            i += order
            v = y
        return v

    def gains(self, t):
        kp, kd = self.kp_kd(t)
        on = not any(a <= t <= b for a, b in self.windows)
        return kp, (self.ki(t)[0] if on else 0.0), kd, float(on)

    def command(self, t, z):
        """u_c(t) from the state at t."""
        c = self.plant(t)
        kp, ki, kd, _ = self.gains(t)
        theta_m = z[TH] + c[IX["bend1_slope_att"]] * z[E1] + c[IX["bend2_slope_att"]] * z[E2]
        y = kp * (-theta_m) + ki * z[XI] - kd * z[WM]
        return self.chain(t, c, z, y)

    def delayed_command(self, t):
        s = t - self.tau
        if s <= 0.0 or not self.hist:
            return 0.0
        i = min(bisect.bisect_left(self.hist_t, s), len(self.hist) - 1)
        return self.command(s, self.hist[i](s))

    def rhs(self, t, z):
        c = self.plant(t)
        U = max(c[IX["U"]], self.umin)
        aw = alpha_wind(z, c, U, self.wind)
        kp, ki, kd, on = self.gains(t)
        theta_m = z[TH] + c[IX["bend1_slope_att"]] * z[E1] + c[IX["bend2_slope_att"]] * z[E2]
        w_raw = z[Q] + c[IX["bend1_slope_gyro"]] * z[E1D] + c[IX["bend2_slope_gyro"]] * z[E2D]
        e = -theta_m
        y = kp * e + ki * z[XI] - kd * z[WM]
        dq_w, da_w = wind_terms(c, U, aw)
        beta = z[B]
        d = np.empty_like(z)
        d[B] = z[BD]
        d[BD] = self.wa**2 * (self.delayed_command(t) - beta) - 2.0 * self.za * self.wa * z[BD]
        d[TH] = z[Q]
        d[Q] = c[IX["M_alpha"]] * z[AL] - c[IX["M_q"]] * z[Q] - c[IX["M_beta"]] * beta + dq_w
        d[AL] = z[Q] - c[IX["Z_alpha"]] / U * z[AL] + c[IX["Z_beta"]] / U * beta - G / U * z[TH] + da_w
        for i0, m in ((E1, "bend1"), (E2, "bend2")):
            w, zeta, gain = c[IX[m + "_omega"]], c[IX[m + "_zeta"]], c[IX[m + "_gain"]]
            d[i0] = z[i0 + 1]
            d[i0 + 1] = -2.0 * zeta * w * z[i0 + 1] - w * w * z[i0] + gain * beta
        d[WM] = z[WMD]
        d[WMD] = self.wg**2 * (w_raw - z[WM]) - 2.0 * self.zg * self.wg * z[WMD]
        d[XI] = on * e
        self.chain(t, c, z, y, d)
        d[S] = U if t >= self.t_gust else 0.0
        return d

    def solve(self, t0, t1, breaks, rtol=1e-7, atol=1e-10):
        z = np.zeros(self.n_states)
        edges = sorted({t0, t1, *[b for b in breaks if t0 < b < t1]})
        for a, b in zip(edges[:-1], edges[1:]):  # restart at every discontinuity of the right-hand side
            solver = RK45(self.rhs, a, z, b, max_step=self.tau, rtol=rtol, atol=atol)
            while solver.status == "running":
                solver.step()
                self.hist_t.append(solver.t)
                self.hist.append(solver.dense_output())
            z = solver.y
        return self

    def at(self, t):
        """States at the times t (after :meth:`solve`)."""
        out = np.empty((len(t), self.n_states))
        for k, s in enumerate(t):
            i = min(bisect.bisect_left(self.hist_t, s), len(self.hist) - 1)
            out[k] = self.hist[i](s)
        return out


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    from sim_helpers import sample_data

    data = sample_data("vls_pitch", one_notch=True)
    data["filters"] = data["filters"] + CHAIN_EXTRA
    # the continuous controller of this file's ODE (the sample's 100 Hz flight computer is checked
    # against its own difference equations in test_simulation_sampled.py)
    data["controller"] = {"sample_s": None}
    path = tmp_path_factory.mktemp("ivp") / "vls_pitch_chain.json"
    path.write_text(json.dumps(data))
    design_result = design(load_project(path))
    assert [s["type"] for s in design_result.project.data["filters"]] == ["notch", "lead_lag", "lowpass"]
    scen = next(s for s in parse_scenarios(design_result.project) if s.wind.gust is not None and not s.frozen)
    raw = next(s for s in design_result.project.scenarios if s["name"] == scen.name)
    sim = simulate_batch(design_result, scen)
    loop = Loop(design_result, raw["wind"])
    db = design_result.database
    # the gust's end: where the distance flown since its start reaches 2·dm
    U = np.maximum(db["U"], design_result.project.analysis.min_velocity)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (U[1:] + U[:-1]) * np.diff(db.t_s))])
    g = raw["wind"]["gust"]
    t_gust_end = float(np.interp(np.interp(g["at_s"], db.t_s, x) + 2 * g["half_length_m"], x, db.t_s))
    breaks = [e for w in loop.windows for e in w] + [g["at_s"], t_gust_end]
    loop.solve(scen.t0, scen.t1, breaks)
    return design_result, scen, sim, loop


def test_full_flight_with_wind_and_staging_matches_solve_ivp(flight):
    """Attitude and nozzle over the whole flight agree with the continuous ODE to 1 % of their
    peaks; the nozzle limits are not reached (the ODE has none)."""
    design_result, scen, sim, loop = flight
    assert scen.t0 == 0.0 and scen.t1 == pytest.approx(147.5)  # lift-off, both hot stagings, stage-3 tail-off
    a = design_result.project.actuator
    assert sim.max_nozzle[0] < 0.9 * a.max_deflection and sim.max_nozzle_rate[0] < 0.9 * a.max_rate
    assert sim.time_saturated[0] == 0.0
    step = int(round(0.01 / sim.dt))
    t = sim.t_s[::step]
    z = loop.at(t)
    theta, beta = sim["theta"][0][::step], sim["nozzle"][0][::step]
    err_theta = np.max(np.abs(theta - z[:, TH])) / np.max(np.abs(z[:, TH]))
    err_beta = np.max(np.abs(beta - z[:, B])) / np.max(np.abs(z[:, B]))
    assert err_theta < 0.01, err_theta
    assert err_beta < 0.01, err_beta
    # and the peaks themselves (the performance indexes)
    assert np.max(np.abs(theta)) == pytest.approx(np.max(np.abs(z[:, TH])), rel=0.01)
    assert np.max(np.abs(beta)) == pytest.approx(np.max(np.abs(z[:, B])), rel=0.01)


def test_wind_angle_is_the_one_written_out(flight):
    """The simulator's recorded α_w is the wind model of this file (the trajectory's altitude and
    flight-path angle, gust in distance), so the agreement above tests the dynamics with the same
    excitation."""
    design_result, scen, sim, loop = flight
    step = int(round(0.01 / sim.dt))
    t = sim.t_s[::step]
    z = loop.at(t)
    U = np.array([max(loop.plant(s)[IX["U"]], loop.umin) for s in t])
    aw = np.array([alpha_wind(zz, loop.plant(s), u, loop.wind) for zz, s, u in zip(z, t, U)])
    ours = sim["alpha_wind"][0][::step]
    assert np.max(np.abs(ours - aw)) < 2e-3 * np.max(np.abs(aw))
