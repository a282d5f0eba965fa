#!/usr/bin/env python3
"""Generate the physical database of the GCS Studio sample vehicle ("VLS-like").

Run from anywhere::

    python sample_projects/generate_vls_data.py [OUT_DIR]

It writes, deterministically (rerunning gives byte-identical files), the files of a
physical database for two manoeuvring planes (into OUT_DIR instead of ``sample_projects/data``
when given)::

    sample_projects/data/vls_pitch/{vehicle.json, aerodynamics.csv, trajectory.csv,
                                    mass.csv, propulsion.csv, structure.csv, events.csv}
    sample_projects/data/vls_yaw/  (same files)

and prints a sanity summary.  Only the Python standard library, numpy and scipy are
used; nothing from ``gcs_core`` is imported, so the data are an independent input.
Every number in the files comes from the small physics model below; no result table
is typed in.  The model, its assumptions and its sources are explained in
``docs/sample-vehicle.md``.

Station convention (mandatory for every file): stations ``x`` are metres from the
vehicle base at lift-off (the nozzle exit plane), positive toward the nose.  The frame
stays attached to the vehicle after separations (the 3rd-stage nozzle is at x ≈ 9.6 m).

Model summary
-------------
* Atmosphere: U.S. Standard Atmosphere 1976 (NOAA/NASA/USAF, NOAA-S/T 76-1562,
  Washington DC, 1976), the seven geopotential layers up to 84.852 km' (86 km
  geometric), hydrostatic layer formulas implemented here; above 86 km an isothermal
  extension at 186.946 K (the standard itself is isothermal at 186.87 K from 86 to
  91 km; dynamic pressure there is < 0.1 kPa).  The variation of the molecular weight
  between 80 and 86 km (< 0.05 %) is neglected.
* Vehicle: four-stage all-solid launcher of ≈ 50 t, 19 m, 1.0 m core diameter; stage 1
  is four strap-on boosters burning together from lift-off; stage 2 is the central
  motor; stage 3 sits above it; stage 4 (spin-stabilised, outside the attitude-control
  phase) sits under the fairing with the payload.  Reference area = core cross
  section S = π d²/4 with d = 1.0 m; reference length = d.
* Booster layout (a deliberate, documented asymmetry): the four boosters are grouped
  in two pairs on the ±y sides of the core, at azimuths ±35° from the +y and −y axes
  (Fig. 2 of the seed paper: "y-axis aligned with boosters").  A real VLS has a 90°
  layout, for which every pitch and yaw coefficient would coincide; the 2-fold layout
  makes the two planes share the method but not the coefficients.
* Thrust-vector control: stages 2 and 3 have one gimballed nozzle (two axes).  In
  stage 1 each booster nozzle swivels about one axis: one diagonal pair deflects
  parallel to z (pitch), the other parallel to y (yaw); roll by differential
  deflection.  So the vectored thrust of a plane is 2 boosters in stage 1 and the
  whole stage thrust in stages 2 and 3.  Staging is hot (no coast): during the overlaps
  62.0–64.5 s and 100.5–102.5 s both stages' nozzles steer, the vectored thrust is their sum
  and the gimbal station their thrust-weighted mean.  ``propulsion.csv`` gives that vectored
  thrust (``thrust_n``, half the total during stage 1), the total thrust of every burning engine
  along the body axis (``thrust_total_n``) and the nozzle exit-plane station (``x_exit_m``, the
  propellant-flow-weighted mean during an overlap; jet damping).
* Propulsion: piecewise-linear normalised vacuum-thrust shape (ignition ramp, plateau,
  tail-off; the boosters have a "max-q bucket"), scaled so that ∫T_vac dt =
  m_p·Isp_vac·g0; delivered thrust T = T_vac − p_a·A_exit; ṁ = T_vac/(Isp_vac·g0).
* Mass properties: components are thin shells, solid cylinders or radially burning
  tubular grains at fixed stations; mass, c.g. and the pitch (yaw) moment of inertia
  about the c.g. (parallel-axis theorem, booster lateral offsets included) follow the
  propellant consumption and the separations.
* Trajectory: 2-D point mass over a spherical, non-rotating Earth (R = 6 371 km),
  inverse-square gravity (μ = 3.986004418e14 m³/s²), still air, drag with a
  Mach-dependent CD, normal force q·S·CNα·α; a 2.5 s vertical rise, a smooth pitch-over
  kick (programmed α of −10°, 5 s) and then a zero-lift gravity turn (the kick α
  decays with a 2 s time constant).  RK4 with 0.01 s steps, output every 0.1 s.
* Aerodynamics: slender-body normal force of the ogive nose (CNα = 2 per nose base
  area, Munk/Allen slender-body theory, cf. Barrowman 1967 and DATCOM) with a
  transonic bump and a supersonic afterbody carry-over; the booster noses add
  2·K_int·(1 − κ_s·cos²θ) each, θ being the angle between the booster's radial
  direction and the cross-flow (tandem bodies shield each other).  Centre of
  pressure = moment-weighted mean station.  The axial-force coefficient ``ca`` is the
  drag curve of the trajectory (CA = CD at α = 0).  Table = first-stage configuration.
* Design wind: synthetic scalar profile in the manner of NASA-HDBK-1001 / Saturn and
  Shuttle design winds: 1/7 power law near the ground, linear growth, a shear build-up
  to a jet-stream peak at 12 km, decay above.  Pitch: tail wind with a 55 m/s peak;
  yaw: cross wind with a 40 m/s peak.  α_w is the angle between the inertial and the
  air-relative velocity (≈ V_w·sinγ/U in pitch, ≈ V_w/U in yaw); the design α of the
  pitch plane adds the (small) programmed gravity-turn α.
* Structure: first two free-free bending modes of a non-uniform Euler–Bernoulli beam
  (finite elements, Hermite cubics, consistent mass) built at every instant from the
  same mass model and from section stiffnesses EI = E·π·R³·t (steel cases, aluminium
  skirts with joint knock-down, composite fairing).  During stage 1 the boosters add
  their mass and a frame-action stiffness η_c·Σ(EI_b + E·A_b·d²), d being the booster
  offset normal to the neutral axis of the plane: this is where the planes differ.
  Modes normalised to φ = 1 at the gimbal: gain = T_c·φ(x_gimbal)/M_gen = T_c/M_gen,
  slopes σ = dφ/dx at the rate-gyro and inertial-unit stations (Greensite 1970 form).
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

# ----------------------------------------------------------------------------- constants
G0 = 9.80665                 # standard gravity [m/s²]
MU_EARTH = 3.986004418e14    # gravitational parameter [m³/s²]
R_EARTH = 6_371_000.0        # mean Earth radius used for the trajectory [m]
OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
SIG = 6                      # significant digits written to the files

# ============================================================== US Standard Atmosphere 1976
_R_STAR = 8314.32            # universal gas constant [J/(kmol·K)]  (US76 value)
_M0 = 28.9644                # sea-level mean molecular weight [kg/kmol]
_GAMMA = 1.4
_R0_US76 = 6_356_766.0       # effective Earth radius for geopotential altitude [m]
_HB = np.array([0.0, 11.0, 20.0, 32.0, 47.0, 51.0, 71.0, 84.8520]) * 1000.0  # geopotential [m']
_LB = np.array([-6.5, 0.0, 1.0, 2.8, 0.0, -2.8, -2.0]) / 1000.0             # lapse rate [K/m']
_TB = np.empty(8)
_PB = np.empty(8)
_TB[0], _PB[0] = 288.15, 101_325.0
_GMR = G0 * _M0 / _R_STAR    # hydrostatic constant g0·M0/R* [K/m']
for _i in range(7):          # base temperatures and pressures of the layers, from the formulas
    _dh = _HB[_i + 1] - _HB[_i]
    _TB[_i + 1] = _TB[_i] + _LB[_i] * _dh
    if _LB[_i] == 0.0:
        _PB[_i + 1] = _PB[_i] * math.exp(-_GMR * _dh / _TB[_i])
    else:
        _PB[_i + 1] = _PB[_i] * (_TB[_i] / _TB[_i + 1]) ** (_GMR / _LB[_i])


def atmosphere(z_m: float) -> tuple[float, float, float, float]:
    """US Standard Atmosphere 1976 at geometric altitude ``z_m`` [m].

    Returns (temperature [K], pressure [Pa], density [kg/m³], speed of sound [m/s]).
    Layers (geopotential H): T = Tb + Lb·(H − Hb);  p = pb·(Tb/T)^(g0·M0/(R*·Lb)) if
    Lb ≠ 0, else p = pb·exp(−g0·M0·(H − Hb)/(R*·Tb));  ρ = p·M0/(R*·T);
    a = sqrt(γ·R*·T/M0).  Above 84.852 km' the last (isothermal) formula is extended.
    """
    z = max(z_m, 0.0)
    h = _R0_US76 * z / (_R0_US76 + z)           # geopotential altitude [m']
    i = int(np.searchsorted(_HB, h, side="right") - 1)
    i = min(max(i, 0), 7)
    if i == 7:                                  # isothermal extension above 86 km
        T = _TB[7]
        p = _PB[7] * math.exp(-_GMR * (h - _HB[7]) / T)
    elif _LB[i] == 0.0:
        T = _TB[i]
        p = _PB[i] * math.exp(-_GMR * (h - _HB[i]) / T)
    else:
        T = _TB[i] + _LB[i] * (h - _HB[i])
        p = _PB[i] * (_TB[i] / T) ** (_GMR / _LB[i])
    rho = p * _M0 / (_R_STAR * T)
    a = math.sqrt(_GAMMA * _R_STAR * T / _M0)
    return T, p, rho, a


# ===================================================================== vehicle definition
D_CORE = 1.0                          # core diameter [m]
R_CORE = D_CORE / 2.0
S_REF = math.pi * D_CORE ** 2 / 4.0   # reference area = core cross-section [m²]
L_VEHICLE = 19.0                      # overall length [m]
RHO_PROP = 1750.0                     # HTPB/AP/Al composite propellant density [kg/m³]

# booster layout: two pairs at ±35° about the ±y axes, radial distance of the axes
BOOSTER_RADIUS_M = 1.08               # core axis → booster axis [m]
BOOSTER_AZIMUTH_DEG = (35.0, 145.0, 215.0, 325.0)   # from +y toward +z
# plane → index of the lateral coordinate normal to the rotation axis:
#   pitch = rotation about y, lateral motion along z;  yaw = rotation about z, along y.
PLANES = ("pitch", "yaw")


def booster_offsets(plane: str) -> np.ndarray:
    """Lateral offset [m] of each booster axis along the plane's displacement direction
    (z for pitch, y for yaw)."""
    psi = np.radians(BOOSTER_AZIMUTH_DEG)
    y, z = BOOSTER_RADIUS_M * np.cos(psi), BOOSTER_RADIUS_M * np.sin(psi)
    return z if plane == "pitch" else y


@dataclass(frozen=True)
class Part:
    """A dry (inert) component: uniform over [x0, x1].

    kind: 'shell' (thin cylinder of radius r), 'solid' (solid cylinder of radius r).
    group: which stack it leaves with ('booster', 'stage2', 'stage3', 'upper').
    count: number of identical items (4 for booster parts, placed at the booster axes).
    """

    name: str
    group: str
    mass: float
    x0: float
    x1: float
    r: float
    kind: str = "shell"
    count: int = 1


@dataclass(frozen=True)
class Motor:
    """A solid rocket motor: cylindrical grain with a central port burning radially."""

    name: str
    group: str
    m_prop: float          # propellant mass per motor [kg]
    isp_vac: float         # vacuum specific impulse [s]
    t_ign: float           # ignition time [s]
    t_burn: float          # burn time, ignition to end of tail-off [s]
    a_exit: float          # nozzle exit area [m²]
    x_gimbal: float        # nozzle pivot station [m]
    x_exit: float          # nozzle exit-plane station [m] (jet-damping arm)
    grain_x0: float        # grain stations [m]
    grain_x1: float
    grain_r: float         # grain outer radius [m]
    count: int = 1         # identical motors (4 boosters)
    n_vectored: int = 1    # motors whose nozzle acts in a given plane
    # normalised vacuum-thrust shape: knots (τ, s) with τ = (t − t_ign)/t_burn, linear
    # in between; ignition ramp, plateau and tail-off (s = 0 at τ = 1 = burnout)
    profile: tuple = ((0.0, 0.0), (0.01, 1.0), (0.88, 0.90), (0.94, 0.45), (1.0, 0.0))

    def _shape(self, tau: np.ndarray) -> np.ndarray:
        k = np.array(self.profile, dtype=float)
        return np.interp(np.asarray(tau, dtype=float), k[:, 0], k[:, 1], left=0.0, right=0.0)

    def _tables(self):
        if not hasattr(self, "_tab"):
            tau = np.linspace(0.0, 1.0, 20001)
            s = self._shape(tau)
            cum = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(tau))])
            object.__setattr__(self, "_tab", (tau, s / cum[-1], cum / cum[-1]))
        return self._tab

    def thrust_vac(self, t: float) -> float:
        """Vacuum thrust of one motor [N]."""
        tau = (t - self.t_ign) / self.t_burn
        if tau < 0.0 or tau > 1.0:
            return 0.0
        tt, f, _ = self._tables()
        return float(np.interp(tau, tt, f)) * self.m_prop * self.isp_vac * G0 / self.t_burn

    def mass_flow(self, t: float) -> float:
        """Propellant flow of one motor ṁ = T_vac/(Isp_vac·g0) [kg/s]."""
        return self.thrust_vac(t) / (self.isp_vac * G0)

    def thrust(self, t: float, p_amb: float) -> float:
        """Delivered thrust of one motor [N] at ambient pressure ``p_amb``."""
        tv = self.thrust_vac(t)
        return max(tv - p_amb * self.a_exit, 0.0) if tv > 0.0 else 0.0

    def burned_fraction(self, t: float) -> float:
        tau = (t - self.t_ign) / self.t_burn
        if tau <= 0.0:
            return 0.0
        if tau >= 1.0:
            return 1.0
        tt, _, c = self._tables()
        return float(np.interp(tau, tt, c))

    def prop_left(self, t: float) -> float:
        return self.m_prop * (1.0 - self.burned_fraction(t))

    @property
    def t_burnout(self) -> float:
        return self.t_ign + self.t_burn


# -- timeline [s] (stage 1 = boosters).  Staging is "hot": each upper stage ignites during
# the tail-off of the stage below, so the movable nozzles never lose all thrust between
# lift-off and the end of the gain schedule (Mβ ≠ 0 at every schedule instant, as the gain
# computation of Eq. 7 requires).  Both nozzles are gimballed during the overlap.
T_BO1 = 64.0            # booster burnout (end of tail-off)
T_IGN2 = T_BO1 - 2.0    # 62.0: stage-2 ignition during the booster tail-off
T_SEP1 = 64.5           # booster separation
T_BURN2 = 40.0          # stage-2 burnout 102.0
T_IGN3 = T_IGN2 + T_BURN2 - 1.5      # 100.5: stage-3 ignition during the stage-2 tail-off
T_SEP2 = T_IGN2 + T_BURN2 + 0.5      # 102.5
T_BURN3 = 47.5                       # stage-3 burnout 148.0
T_SEP3 = T_IGN3 + T_BURN3 + 0.5      # 148.5: 3rd-stage separation = end of attitude control
T_END = T_SEP3

# Booster grain with a "max-q bucket" (vacuum thrust cut to 62 % of the lift-off level
# from ≈ 21 s to ≈ 44 s, as on the Shuttle SRB or the Ariane 5 EAP): with the VLS-like
# impulse (4 × 7 t in ≈ 64 s) a flat profile gives q_max ≈ 80–85 kPa; the bucket keeps
# it near 64 kPa.
BOOSTER_RAMP_S = 0.32          # booster ignition transient, completed at lift-off (t = 0)
_TB1 = T_BO1 + BOOSTER_RAMP_S  # booster burn time, ignition (t = −0.32 s) to burnout
BOOSTER_PROFILE = ((0.0, 0.0), (BOOSTER_RAMP_S / _TB1, 1.0), (0.18, 0.97), (0.33, 0.62),
                   (0.68, 0.62), (0.78, 0.85), (0.89, 0.80), (0.95, 0.25), (1.0, 0.0))

MOTORS = (
    Motor("booster", "booster", m_prop=7000.0, isp_vac=265.0, t_ign=-BOOSTER_RAMP_S, t_burn=_TB1,
          a_exit=0.55, x_gimbal=0.75, x_exit=0.0, grain_x0=1.1, grain_x1=7.8, grain_r=0.48,
          count=4, n_vectored=2, profile=BOOSTER_PROFILE),
    Motor("stage2", "stage2", m_prop=7400.0, isp_vac=275.0, t_ign=T_IGN2, t_burn=T_BURN2,
          a_exit=0.60, x_gimbal=0.80, x_exit=0.0, grain_x0=1.3, grain_x1=8.7, grain_r=0.48,
          profile=((0.0, 0.0), (0.01, 1.0), (0.88, 0.85), (0.94, 0.42), (1.0, 0.0))),
    Motor("stage3", "stage3", m_prop=4400.0, isp_vac=275.0, t_ign=T_IGN3, t_burn=T_BURN3,
          a_exit=0.50, x_gimbal=9.60, x_exit=9.0, grain_x0=9.95, grain_x1=13.85, grain_r=0.48,
          profile=((0.0, 0.0), (0.01, 1.0), (0.86, 0.70), (0.93, 0.35), (1.0, 0.0))),
)
MOTOR = {m.name: m for m in MOTORS}

PARTS = (
    # boosters (each; 4 off, at the booster axes)
    Part("booster nozzle + actuator", "booster", 300.0, 0.0, 0.9, 0.40, "solid", 4),
    Part("booster case + insulation", "booster", 720.0, 0.9, 8.0, 0.50, "shell", 4),
    Part("booster nose cone", "booster", 80.0, 8.0, 9.2, 0.30, "shell", 4),
    Part("booster attachments", "booster", 150.0, 1.0, 8.4, 0.50, "shell", 4),
    # stage 2 (central motor)
    Part("stage-2 nozzle + actuators", "stage2", 320.0, 0.0, 1.0, 0.40, "solid"),
    Part("stage-2 aft skirt", "stage2", 120.0, 0.0, 1.0, R_CORE, "shell"),
    Part("stage-2 case", "stage2", 780.0, 1.0, 9.0, R_CORE, "shell"),
    Part("stage-2 liner, igniter", "stage2", 130.0, 1.0, 9.0, 0.47, "shell"),
    Part("interstage 2/3", "stage2", 200.0, 9.0, 9.8, R_CORE, "shell"),
    # stage 3
    Part("stage-3 nozzle + actuators", "stage3", 180.0, 9.0, 9.9, 0.35, "solid"),
    Part("stage-3 case + liner", "stage3", 550.0, 9.8, 14.0, R_CORE, "shell"),
    Part("stage-3 forward skirt", "stage3", 70.0, 14.0, 14.3, R_CORE, "shell"),
    # upper composite (stage 4, bay, payload, fairing): not separated before end of control
    Part("interstage 3/4", "upper", 150.0, 14.3, 15.9, R_CORE, "shell"),
    Part("stage 4 (loaded motor)", "upper", 1200.0, 14.5, 15.8, 0.30, "solid"),
    Part("equipment bay", "upper", 400.0, 15.9, 16.5, 0.45, "solid"),
    Part("payload", "upper", 400.0, 16.5, 18.0, 0.40, "solid"),
    Part("payload fairing", "upper", 400.0, 15.9, 19.0, 0.45, "shell"),
)

X_GYRO = 14.15      # rate-gyro package (stage-3 forward skirt) [m]
X_IMU = 16.20       # inertial unit (equipment bay) [m]
X_NOSE_OGIVE = 16.6  # start of the ogive nose of the fairing [m]


def groups_attached(t: float) -> tuple[str, ...]:
    """Stacks attached at time t (a separation at t_sep acts for t > t_sep, so that the
    row at t_sep is the vehicle before and the row at t_sep + 1 ms the vehicle after)."""
    g = ["upper", "stage3"]
    if t <= T_SEP2:
        g.append("stage2")
    if t <= T_SEP1:
        g.append("booster")
    return tuple(g)


def config_of(t: float) -> int:
    return 1 if t <= T_SEP1 else (2 if t <= T_SEP2 else 3)


def x_base(cfg: int) -> float:
    return 0.0 if cfg < 3 else 9.0


# ================================================================ mass properties
@dataclass
class Item:
    """A uniform mass element for mass properties and the beam model."""

    mass: float
    x0: float
    x1: float
    own_r2: float      # radial term of the own transverse inertia per unit mass [m²]
    offset: float = 0.0  # lateral offset from the core axis in the plane [m]
    tag: str = ""


def mass_items(t: float, plane: str) -> list[Item]:
    """All mass elements attached at time t, booster items split per booster."""
    att = groups_attached(t)
    off = booster_offsets(plane)
    items: list[Item] = []

    def add(mass, x0, x1, r2, tag, count):
        if count == 1:
            items.append(Item(mass, x0, x1, r2, 0.0, tag))
        else:
            for d in off:
                items.append(Item(mass, x0, x1, r2, float(d), tag))

    for p in PARTS:
        if p.group not in att:
            continue
        r2 = p.r ** 2 / 2.0 if p.kind == "shell" else p.r ** 2 / 4.0
        add(p.mass, p.x0, p.x1, r2, p.name, p.count)
    for m in MOTORS:
        if m.group not in att:
            continue
        mp = m.prop_left(t)
        if mp <= 0.0:
            continue
        length = m.grain_x1 - m.grain_x0
        ri2 = max(m.grain_r ** 2 - mp / (RHO_PROP * math.pi * length), 0.0)  # port radius²
        r2 = (m.grain_r ** 2 + ri2) / 4.0      # thick tube: (Ro² + Ri²)/4
        add(mp, m.grain_x0, m.grain_x1, r2, m.name + " propellant", m.count)
    return items


def mass_properties(t: float, plane: str) -> tuple[float, float, float]:
    """(mass [kg], x_cg [m], moment of inertia about the c.g. in the plane [kg·m²])."""
    it = mass_items(t, plane)
    m = np.array([i.mass for i in it])
    xc = np.array([(i.x0 + i.x1) / 2 for i in it])
    ln = np.array([i.x1 - i.x0 for i in it])
    r2 = np.array([i.own_r2 for i in it])
    d = np.array([i.offset for i in it])
    M = m.sum()
    xcg = float((m * xc).sum() / M)
    inertia = float((m * (ln ** 2 / 12.0 + r2 + (xc - xcg) ** 2 + d ** 2)).sum())
    return float(M), xcg, inertia


def total_thrust(t: float, p_amb: float) -> float:
    """Delivered thrust of every burning motor [N]: all along the body axis (the nozzles
    deflect by β only, so T·cos β ≈ T)."""
    att = groups_attached(t)
    return sum(m.count * m.thrust(t, p_amb) for m in MOTORS if m.group in att)


def exit_station(t: float) -> float:
    """Nozzle exit-plane station [m] of the burning motors, weighted with their propellant
    flow (during a hot-staging overlap); the stage's own exit when nothing burns."""
    att = groups_attached(t)
    parts = [(m.count * m.mass_flow(t), m.x_exit) for m in MOTORS if m.group in att]
    flow = sum(f for f, _ in parts)
    if flow <= 0.0:
        m = MOTOR["booster"] if t <= T_SEP1 else (MOTOR["stage2"] if t <= T_SEP2 else MOTOR["stage3"])
        return m.x_exit
    return sum(f * x for f, x in parts) / flow


def vectored_thrust(t: float, p_amb: float) -> tuple[float, float]:
    """(thrust of the nozzles acting in one plane [N], their equivalent gimbal station [m]).

    Stage 1: the pair of booster nozzles of the plane; stage 2 and 3: the single nozzle.
    During a hot-staging overlap both stages' nozzles steer; the station is the thrust-
    weighted mean, so T·(x_cg − x_noz) is the sum of the two control moments.
    """
    att = groups_attached(t)
    parts = [(m.n_vectored * m.thrust(t, p_amb), m.x_gimbal) for m in MOTORS
             if m.group in att and m.group != "upper"]
    total = sum(T for T, _ in parts)
    if total <= 0.0:
        m = MOTOR["booster"] if t <= T_SEP1 else (MOTOR["stage2"] if t <= T_SEP2 else MOTOR["stage3"])
        return 0.0, m.x_gimbal
    return total, sum(T * x for T, x in parts) / total


# ================================================================== aerodynamics
NOSE_LEN = L_VEHICLE - X_NOSE_OGIVE          # ogive nose length [m]
X_CP_NOSE = L_VEHICLE - 0.466 * NOSE_LEN     # tangent-ogive centre of pressure (0.466 L)
X_CP_AFTERBODY = X_NOSE_OGIVE - 1.5 * D_CORE  # supersonic carry-over load, 1.5 d behind shoulder
BOOSTER_NOSE = (8.0, 9.2)                     # booster cone stations [m]
X_CP_BOOSTER = BOOSTER_NOSE[1] - (2.0 / 3.0) * (BOOSTER_NOSE[1] - BOOSTER_NOSE[0])  # cone: 2/3 L
K_INT = 0.22        # close-coupling interference factor of the booster noses
KAPPA_SHIELD = 0.6  # tandem shielding of a booster in line with the cross-flow


def _transonic_bump(mach):
    return np.exp(-((np.asarray(mach) - 1.05) / 0.35) ** 2)


def _carryover(mach):
    m = np.asarray(mach, dtype=float)
    return np.clip((m - 0.9) / 1.1, 0.0, 1.0)


def aero_components(mach, plane: str, boosters: bool = True):
    """Normal-force slopes [1/rad per S_REF] and their stations: list of (CNα, x)."""
    mach = np.asarray(mach, dtype=float)
    nose = 2.0 * (1.0 + 0.18 * _transonic_bump(mach))
    after = 0.55 * _carryover(mach)
    comps = [(nose, X_CP_NOSE), (after, X_CP_AFTERBODY)]
    if boosters:
        psi = np.radians(BOOSTER_AZIMUTH_DEG)
        # cos² of the angle between the booster's radial direction and the cross-flow
        cos2 = np.sin(psi) ** 2 if plane == "pitch" else np.cos(psi) ** 2
        factor = float(np.sum(1.0 - KAPPA_SHIELD * cos2))
        cn_b = 2.0 * K_INT * factor * (1.0 + 0.18 * _transonic_bump(mach))
        comps.append((cn_b, X_CP_BOOSTER))
    return comps


def aero(mach, plane: str, boosters: bool = True):
    comps = aero_components(mach, plane, boosters)
    cn = sum(c for c, _ in comps)
    xcp = sum(c * x for c, x in comps) / cn
    return cn, xcp


_CD_MACH = np.array([0.0, 0.6, 0.8, 0.95, 1.05, 1.2, 1.5, 2.0, 3.0, 4.0, 6.0, 10.0, 30.0])
_CD_BODY = np.array([0.30, 0.30, 0.33, 0.50, 0.60, 0.58, 0.52, 0.44, 0.35, 0.30, 0.25, 0.20, 0.20])


def drag_coefficient(mach: float, cfg: int) -> float:
    """CD per S_REF: single-body curve (forebody, friction, power-on base) times the
    number of bodies (core + 4 boosters with 0.9 interference) in configuration 1."""
    cd = float(np.interp(mach, _CD_MACH, _CD_BODY))
    return cd * (1.0 + 4 * 0.9) if cfg == 1 else cd


# ===================================================================== design wind
@dataclass(frozen=True)
class WindProfile:
    """Synthetic scalar design wind speed vs altitude (NASA-HDBK-1001 style)."""

    w10: float          # wind at 10 m [m/s]
    w_peak: float       # jet-stream peak [m/s]
    z_peak: float = 12_000.0
    shear_depth: float = 3_000.0   # shear build-up layer below the peak [m]
    shear_dw: float = 0.40         # fraction of the peak gained in the build-up layer
    z_top: float = 20_000.0        # end of the decay above the peak [m]
    w_top_frac: float = 0.25

    def __call__(self, z: float) -> float:
        z = max(z, 0.0)
        z1 = 1000.0
        w1 = self.w10 * (z1 / 10.0) ** (1.0 / 7.0)
        zb = self.z_peak - self.shear_depth
        wb = self.w_peak * (1.0 - self.shear_dw)
        if z <= z1:
            return self.w10 * (z / 10.0) ** (1.0 / 7.0)
        if z <= zb:
            return w1 + (wb - w1) * (z - z1) / (zb - z1)
        if z <= self.z_peak:
            s = (z - zb) / self.shear_depth
            return wb + (self.w_peak - wb) * 0.5 * (1.0 - math.cos(math.pi * s))
        w_top = self.w_top_frac * self.w_peak
        if z <= self.z_top:
            s = (z - self.z_peak) / (self.z_top - self.z_peak)
            return w_top + (self.w_peak - w_top) * 0.5 * (1.0 + math.cos(math.pi * s))
        return w_top


WIND = {"pitch": WindProfile(w10=6.0, w_peak=55.0), "yaw": WindProfile(w10=5.0, w_peak=40.0)}

# ==================================================================== trajectory
T_VERTICAL = 2.5       # end of the vertical rise [s]
T_KICK = 5.0           # duration of the pitch-over kick [s]
ALPHA_KICK_DEG = 10.0  # kick angle of attack (programmed, nose below the velocity)
TAU_ALPHA = 2.0        # decay of the residual programmed α after the kick [s]
DT = 0.01              # integration step [s]
DT_OUT = 0.1           # output step of trajectory / mass / propulsion [s]
DT_STRUCT = 0.2        # output step of structure.csv [s]


def alpha_program(t: float) -> float:
    """Programmed angle of attack [rad] (negative: nose below the velocity vector).

    0 during the vertical rise, a smooth sin² ramp to −α_k over the kick, then an
    exponential return to the zero-lift gravity turn (time constant TAU_ALPHA).
    """
    a = math.radians(ALPHA_KICK_DEG)
    if t < T_VERTICAL:
        return 0.0
    if t < T_VERTICAL + T_KICK:
        return -a * math.sin(0.5 * math.pi * (t - T_VERTICAL) / T_KICK) ** 2
    return -a * math.exp(-(t - T_VERTICAL - T_KICK) / TAU_ALPHA)


def _derivs(t: float, s: np.ndarray) -> np.ndarray:
    r, _, v, gam = s
    h = r - R_EARTH
    _, p, rho, a_snd = atmosphere(h)
    cfg = config_of(t)
    m, _, _ = mass_properties(t, "pitch")
    T = total_thrust(t, p)
    mach = v / a_snd
    q = 0.5 * rho * v * v
    D = q * S_REF * drag_coefficient(mach, cfg)
    al = alpha_program(t)
    cn, _ = aero(mach, "pitch", boosters=(cfg == 1))
    N = q * S_REF * cn * al
    g = MU_EARTH / r ** 2
    dv = (T * math.cos(al) - D) / m - g * math.sin(gam)
    if t < T_VERTICAL or v < 1.0:
        dgam = 0.0
        if h <= 0.0 and dv < 0.0 and v <= 0.0:   # held on the pad until T > W
            dv = 0.0
    else:
        dgam = (T * math.sin(al) + N) / (m * v) - (g / v - v / r) * math.cos(gam)
    return np.array([v * math.sin(gam), v * math.cos(gam) / r, dv, dgam])


def fly() -> dict[str, np.ndarray]:
    """Integrate the ascent; returns the state every DT_OUT up to T_END."""
    n = int(round(T_END / DT))
    k_out = int(round(DT_OUT / DT))
    s = np.array([R_EARTH, 0.0, 0.0, math.pi / 2])
    rows = []
    for k in range(n + 1):
        t = k * DT
        if k % k_out == 0:
            rows.append((t, *s))
        if k == n:
            break
        k1 = _derivs(t, s)
        k2 = _derivs(t + DT / 2, s + DT / 2 * k1)
        k3 = _derivs(t + DT / 2, s + DT / 2 * k2)
        k4 = _derivs(t + DT, s + DT * k3)
        s = s + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    arr = np.array(rows)
    return {"t": arr[:, 0], "r": arr[:, 1], "theta": arr[:, 2], "v": arr[:, 3], "gamma": arr[:, 4]}


def design_alpha(t: float, v: float, gam: float, h: float, plane: str) -> float:
    """Design angle of attack magnitude [rad] of the plane at a trajectory point."""
    if v <= 0.0:
        return 0.0                                   # on the pad
    w = WIND[plane](h)
    if plane == "pitch":
        # tail wind (blowing downrange): air-relative path is steeper than the inertial one
        gam_air = math.atan2(v * math.sin(gam), v * math.cos(gam) - w)
        alpha = alpha_program(t) - (gam_air - gam)   # both terms negative (nose below)
        return abs(alpha)
    return abs(math.atan2(w, v))                     # cross wind, normal to the plane


# ====================================================================== structure
E_STEEL, E_AL, E_COMP = 200e9, 71e9, 45e9


def _core_section_ei(x: float) -> float:
    """Bending stiffness EI [N·m²] of the core stack at station x (thin shells E·π·R³·t,
    joints and stiffened skirts with a knock-down)."""
    R = R_CORE
    shell = lambda E, t_w, k=1.0: k * E * math.pi * R ** 3 * t_w  # noqa: E731
    if x < 1.0:
        return shell(E_AL, 0.006, 0.4)       # stage-2 aft skirt
    if x < 9.0:
        return shell(E_STEEL, 0.0030)        # stage-2 case (maraging steel)
    if x < 9.8:
        return shell(E_AL, 0.006, 0.3)       # interstage 2/3 (two joints)
    if x < 14.0:
        return shell(E_STEEL, 0.0030)        # stage-3 case
    if x < 15.9:
        return shell(E_AL, 0.005, 0.35)      # forward skirt + interstage 3/4
    if x < 16.5:
        return shell(E_AL, 0.006, 0.7)       # equipment bay
    if x < X_NOSE_OGIVE:
        return shell(E_COMP, 0.005, 0.7)     # fairing cylinder
    s = (x - X_NOSE_OGIVE) / NOSE_LEN        # ogive: radius shrinks toward the tip
    rr = max(1.0 - s ** 2, 0.12)
    return shell(E_COMP, 0.005, 0.7) * rr ** 3


BOOSTER_ATTACH = (1.0, 8.4)     # aft and forward attachment rings [m]
ETA_FRAME = 0.05                # frame-action efficiency of the booster attachments
_BOOSTER_EI = E_STEEL * math.pi * 0.5 ** 3 * 0.0030
_BOOSTER_EA = E_STEEL * 2 * math.pi * 0.5 * 0.0030


def _booster_ei(plane: str) -> float:
    d = booster_offsets(plane)
    return ETA_FRAME * float(np.sum(_BOOSTER_EI + _BOOSTER_EA * d ** 2))


ZETA = {1: (0.010, 0.012), 2: (0.008, 0.010), 3: (0.006, 0.008)}   # assumed modal damping
EL_LEN = 0.25   # finite-element length [m]


def _hermite(xi, le):
    """Cubic Hermite shape functions and their x-derivatives at ξ ∈ [0, 1]."""
    n = np.array([1 - 3 * xi ** 2 + 2 * xi ** 3, le * (xi - 2 * xi ** 2 + xi ** 3),
                  3 * xi ** 2 - 2 * xi ** 3, le * (-xi ** 2 + xi ** 3)])
    dn = np.array([-6 * xi + 6 * xi ** 2, le * (1 - 4 * xi + 3 * xi ** 2),
                   6 * xi - 6 * xi ** 2, le * (-2 * xi + 3 * xi ** 2)]) / le
    return n, dn


def beam_fe(xn: np.ndarray, mu: np.ndarray, ei: np.ndarray):
    """Free-free Euler–Bernoulli beam: nodes ``xn``, mass per length ``mu`` and EI per
    element.  Returns (ω² sorted, eigenvectors [w, w'] per node, mass matrix)."""
    ne = len(xn) - 1
    le = xn[1] - xn[0]
    ndof = 2 * (ne + 1)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    k0 = np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le ** 2, -6 * le, 2 * le ** 2],
                   [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le ** 2, -6 * le, 4 * le ** 2]]) / le ** 3
    m0 = np.array([[156, 22 * le, 54, -13 * le], [22 * le, 4 * le ** 2, 13 * le, -3 * le ** 2],
                   [54, 13 * le, 156, -22 * le], [-13 * le, -3 * le ** 2, -22 * le, 4 * le ** 2]]) * le / 420
    for e in range(ne):
        idx = slice(2 * e, 2 * e + 4)
        K[idx, idx] += ei[e] * k0
        M[idx, idx] += mu[e] * m0
    w2, vec = eigh(K, M)
    order = np.argsort(w2)
    return w2[order], vec[:, order], M


def bending_modes(t: float, plane: str, n_modes: int = 2):
    """First ``n_modes`` elastic free-free modes at time t.

    Returns a list of dicts (omega, zeta, slope_gyro, slope_att, m_gen) with the mode
    shape normalised to φ(x_gimbal) = 1 (so that the modal gain is T_c/m_gen).
    """
    cfg = config_of(t)
    x0 = x_base(cfg)
    ne = int(round((L_VEHICLE - x0) / EL_LEN))
    xn = np.linspace(x0, L_VEHICLE, ne + 1)
    le = xn[1] - xn[0]
    # mass per element from the mass items (uniform distributions), boosters included
    mu = np.zeros(ne)
    for it in mass_items(t, plane):
        lo = np.clip(it.x0, xn[:-1], xn[1:])
        hi = np.clip(it.x1, xn[:-1], xn[1:])
        mu += it.mass * np.clip(hi - lo, 0.0, None) / (it.x1 - it.x0) / le
    xm = 0.5 * (xn[:-1] + xn[1:])
    ei = np.array([_core_section_ei(x) for x in xm])
    if cfg == 1:
        inside = (xm > BOOSTER_ATTACH[0]) & (xm < BOOSTER_ATTACH[1])
        ei = ei + inside * _booster_ei(plane)
    w2, vec, M = beam_fe(xn, mu, ei)
    elastic = [i for i in range(len(w2)) if w2[i] > 1.0][:n_modes]   # skip the 2 rigid modes
    x_g = vectored_thrust(t, 0.0)[1]
    out = []
    for k, i in enumerate(elastic):
        m_gen, s_gyro, s_imu = modal_data(vec[:, i], M, xn, x_g)
        out.append({"omega": math.sqrt(w2[i]), "zeta": ZETA[cfg][k], "slope_gyro": s_gyro,
                    "slope_att": s_imu, "m_gen": m_gen})
    return out


def _beam_value(phi: np.ndarray, xn: np.ndarray, x: float) -> tuple[float, float]:
    """(w, dw/dx) of the FE shape ``phi`` at station x (Hermite interpolation)."""
    le = xn[1] - xn[0]
    e = min(max(int((x - xn[0]) // le), 0), len(xn) - 2)
    n, dn = _hermite((x - xn[e]) / le, le)
    d = phi[2 * e:2 * e + 4]
    return float(n @ d), float(dn @ d)


def modal_data(phi: np.ndarray, M: np.ndarray, xn: np.ndarray, x_g: float):
    """Generalised mass and sensor slopes of a mode shape, in the GCS sign convention.

    The lateral coordinate w is positive in the direction of the nozzle side force T·β
    for β > 0; φ is normalised to φ(x_gimbal) = +1, so the modal gain is T_c/M_gen.  A
    positive β pitches the vehicle up (θ̈ = −Mβ·β, Mβ < 0), which moves the nose toward
    −w: a rigid rotation θ is w = −θ·(x − x_cg), and the attitude seen by a sensor at x
    is θ − ∂w/∂x.  Hence slope σ = −dφ/dx [rad per metre of η].
    Returns (M_gen [kg], σ at the rate gyro, σ at the inertial unit).
    """
    phi_g, _ = _beam_value(phi, xn, x_g)
    phi = phi / phi_g
    m_gen = float(phi @ M @ phi)
    s_gyro = -_beam_value(phi, xn, X_GYRO)[1]
    s_imu = -_beam_value(phi, xn, X_IMU)[1]
    return m_gen, s_gyro, s_imu


def self_check() -> None:
    """Verify the building blocks against published values; raises AssertionError."""
    # US76 tabulated base pressures [Pa] (NOAA-S/T 76-1562, Table 4) and ρ0, a0
    ref = [101325.0, 22632.06, 5474.889, 868.0187, 110.9063, 66.93887, 3.956420, 0.3733836]
    assert np.allclose(_PB, ref, rtol=2e-5), _PB
    _, _, rho0, a0 = atmosphere(0.0)
    assert abs(rho0 - 1.2250) < 1e-4 and abs(a0 - 340.294) < 1e-3
    # free-free uniform beam: ω_n = (β_n L)² sqrt(EI/(μ L⁴)), β1 L = 4.7300, β2 L = 7.8532
    xn = np.linspace(0.0, 10.0, 41)
    w2, _, _ = beam_fe(xn, np.full(40, 100.0), np.full(40, 1e6))
    el = np.sqrt(w2[w2 > 1e-3][:2]) / math.sqrt(1e6 / (100.0 * 10.0 ** 4))
    assert np.allclose(el, [4.7300 ** 2, 7.8532 ** 2], rtol=1e-3), el
    # sign convention: the rigid rotation used as a "mode" must give gain·σ = −Mβ = T·l/I
    mu = np.linspace(300.0, 100.0, 40)
    xm = 0.5 * (xn[1:] + xn[:-1])
    mass = float(np.sum(mu * 0.25))
    xcg = float(np.sum(mu * 0.25 * xm)) / mass
    _, _, M = beam_fe(xn, mu, np.full(40, 1e6))
    rot = np.ravel(np.column_stack([-(xn - xcg), -np.ones_like(xn)]))   # θ = 1: w = −(x − x_cg)
    inertia = float(rot @ M @ rot)
    x_g = 0.5
    m_gen, s_g, _ = modal_data(rot, M, xn, x_g)
    assert abs((1.0 / m_gen) * s_g - (xcg - x_g) / inertia) < 1e-9 * (xcg - x_g) / inertia
    # propulsion: each motor's vacuum impulse is m_p·Isp·g0 and its flow burns exactly m_p
    for mot in MOTORS:
        tt = np.linspace(mot.t_ign, mot.t_burnout, 4001)
        tv = np.array([mot.thrust_vac(x) for x in tt])
        fl = np.array([mot.mass_flow(x) for x in tt])
        trap = lambda y: float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(tt)))  # noqa: E731
        assert abs(trap(tv) / (mot.m_prop * mot.isp_vac * G0) - 1.0) < 1e-3, mot.name
        assert abs(trap(fl) / mot.m_prop - 1.0) < 1e-3, mot.name
    # stage 1 before stage-2 ignition: two of the four boosters steer in each plane
    for tt in (1.0, 30.0, 60.0):
        assert abs(total_thrust(tt, 5e4) - 2.0 * vectored_thrust(tt, 5e4)[0]) < 1e-6 * total_thrust(tt, 5e4)


# ====================================================================== output helpers
def fmt(x) -> str:
    if isinstance(x, str):
        return x
    v = float(x)
    if v == 0.0:
        return "0"
    return format(v, f".{SIG}g")


def write_csv(path: str, header: list[str], rows) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(fmt(v) for v in r) + "\n")


def time_grid(step: float, jumps: list[float]) -> list[float]:
    """Uniform grid 0…T_END plus, for each jump at t_j, the pair (t_j, t_j + 1e-3)."""
    n = int(round(T_END / step))
    ts = {round(k * step, 6) for k in range(n + 1)}
    for tj in jumps:
        if tj < T_END:
            ts.add(round(tj, 6))
            ts.add(round(tj + 1e-3, 6))
    return sorted(ts)


# ============================================================================ main
def main(out_dir: str = OUT_DIR) -> None:
    """Check the building blocks (:func:`self_check`), then write both planes' files into
    ``out_dir``/vls_pitch and ``out_dir``/vls_yaw (default: the shipped ``data`` folder).

    BLAS runs on one thread meanwhile: the last bits of the mode shapes (``eigh``) depend on the
    number of BLAS threads, and so would the 6th digit of a few numbers in ``structure.csv`` on a
    machine with another number of CPUs, or in a process where GCS Studio already set the limit."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        _main(out_dir)


def _main(out_dir: str) -> None:
    self_check()
    traj = fly()
    t = traj["t"]
    h = traj["r"] - R_EARTH
    v = traj["v"]
    gam = traj["gamma"]
    atm = [atmosphere(z) for z in h]
    a_snd = np.array([a[3] for a in atm])
    p_amb = np.array([a[1] for a in atm])
    rho = np.array([a[2] for a in atm])
    mach = v / a_snd
    q = 0.5 * rho * v ** 2

    def p_at(tt):
        return float(np.interp(tt, t, p_amb))

    events = [
        (0.0, "Lift-off", "liftoff"),
        (MOTOR["booster"].t_burnout, "Stage 1 burnout", "burnout"),
        (T_SEP1, "Stage 1 separation", "separation"),
        (T_IGN2, "Stage 2 ignition", "ignition"),
        (MOTOR["stage2"].t_burnout, "Stage 2 burnout", "burnout"),
        (T_SEP2, "Stage 2 separation", "separation"),
        (T_IGN3, "Stage 3 ignition", "ignition"),
        (MOTOR["stage3"].t_burnout, "Stage 3 burnout", "burnout"),
        (T_SEP3, "Stage 3 separation", "separation"),
        (T_END, "End of attitude control", "end_of_control"),
    ]
    jumps = [T_SEP1, T_SEP2]
    mach_grid = np.unique(np.round(np.concatenate([
        np.arange(0.0, 3.0, 0.1), np.arange(3.0, 5.0, 0.25), np.arange(5.0, 10.0 + 1e-9, 0.5)]), 6))

    summary = {}
    for plane in PLANES:
        d = os.path.join(out_dir, f"vls_{plane}")
        os.makedirs(d, exist_ok=True)
        vehicle = {"name": f"VLS-like sample launcher ({plane} plane)",
                   "reference_area_m2": round(S_REF, 6), "reference_length_m": D_CORE,
                   "length_m": L_VEHICLE, "g0_mps2": G0}
        with open(os.path.join(d, "vehicle.json"), "w", encoding="utf-8", newline="\n") as f:
            json.dump(vehicle, f, indent=2)
            f.write("\n")
        cn, xcp = aero(mach_grid, plane, boosters=True)
        ca = [drag_coefficient(mi, 1) for mi in mach_grid]   # axial force = drag at α = 0
        write_csv(os.path.join(d, "aerodynamics.csv"), ["mach", "cn_alpha_per_rad", "x_cp_m", "ca"],
                  zip(mach_grid, cn, xcp, ca))
        alpha = np.array([design_alpha(ti, vi, gi, hi, plane) for ti, vi, gi, hi in zip(t, v, gam, h)])
        write_csv(os.path.join(d, "trajectory.csv"),
                  ["t_s", "altitude_m", "velocity_mps", "mach", "q_dyn_pa", "alpha_deg", "gamma_deg"],
                  zip(t, h, v, mach, q, np.degrees(alpha), np.degrees(gam)))
        tg = time_grid(DT_OUT, jumps)
        mrows = [(ti, *mass_properties(ti, plane)) for ti in tg]
        write_csv(os.path.join(d, "mass.csv"), ["t_s", "mass_kg", "x_cg_m", "inertia_kgm2"], mrows)
        prows = [(ti, *vectored_thrust(ti, p_at(ti)), total_thrust(ti, p_at(ti)), exit_station(ti)) for ti in tg]
        write_csv(os.path.join(d, "propulsion.csv"), ["t_s", "thrust_n", "x_nozzle_m", "thrust_total_n", "x_exit_m"],
                  prows)
        srows = []
        for ti in time_grid(DT_STRUCT, jumps):
            modes = bending_modes(ti, plane)
            T_c, _ = vectored_thrust(ti, p_at(ti))
            row = [ti]
            for md in modes:
                row += [md["omega"], md["zeta"], md["slope_gyro"], md["slope_att"], T_c / md["m_gen"]]
            srows.append(row)
        hdr = ["t_s"]
        for k in (1, 2):
            hdr += [f"bend{k}_omega_rad_s", f"bend{k}_zeta", f"bend{k}_slope_gyro_rad_m",
                    f"bend{k}_slope_att_rad_m", f"bend{k}_gain_mps2_per_rad"]
        write_csv(os.path.join(d, "structure.csv"), hdr, srows)
        write_csv(os.path.join(d, "events.csv"), ["t_s", "name", "kind"], events)
        summary[plane] = (alpha, srows)

    # ------------------------------------------------------------------ sanity summary
    print(f"Files written to {out_dir}/vls_pitch and vls_yaw")
    m0, xcg0, i0 = mass_properties(0.0, "pitch")
    print(f"Lift-off: mass {m0/1000:.2f} t, x_cg {xcg0:.2f} m, I {i0:.4g} kg m2, "
          f"total thrust at 1 s {total_thrust(1.0, p_at(1.0))/1e3:.0f} kN, "
          f"T/W {total_thrust(1.0, p_at(1.0))/(m0*G0):.2f}")
    iq = int(np.argmax(q))
    print(f"Max q: {q[iq]/1e3:.1f} kPa at t = {t[iq]:.1f} s, Mach {mach[iq]:.2f}, "
          f"altitude {h[iq]/1e3:.1f} km")
    print(f"Booster burnout t = {T_BO1:.1f} s: Mach {np.interp(T_BO1, t, mach):.2f}, "
          f"altitude {np.interp(T_BO1, t, h)/1e3:.1f} km, V {np.interp(T_BO1, t, v):.0f} m/s")
    print(f"End of control t = {T_END:.1f} s: altitude {h[-1]/1e3:.1f} km, V {v[-1]:.0f} m/s, "
          f"flight-path angle {math.degrees(gam[-1]):.1f} deg")
    for plane in PLANES:
        alpha, srows = summary[plane]
        qa = q * np.degrees(alpha)
        iqa = int(np.argmax(qa))
        tq = t[iqa]
        m, xcg, inertia = mass_properties(tq, plane)
        cn, xcp = aero(mach[iqa], plane)
        T_c, xnz = vectored_thrust(tq, p_at(tq))
        m_alpha = q[iqa] * S_REF * cn * (xcp - xcg) / inertia
        m_beta = -T_c * (xcg - xnz) / inertia
        print(f"[{plane}] max Q·alpha = {qa[iqa]/1e3:.0f} kPa·deg at t = {tq:.1f} s "
              f"(q {q[iqa]/1e3:.1f} kPa, alpha {np.degrees(alpha[iqa]):.2f} deg, Mach {mach[iqa]:.2f}, "
              f"h {h[iqa]/1e3:.1f} km)")
        print(f"[{plane}]   CNa {float(cn):.2f} /rad, x_cp {float(xcp):.2f} m, x_cg {xcg:.2f} m, "
              f"I {inertia:.4g} kg m2, T_c {T_c/1e3:.0f} kN -> M_alpha {float(m_alpha):.2f} 1/s2, "
              f"M_beta {m_beta:.2f} 1/s2")
        T_tot = total_thrust(tq, p_at(tq))
        drag = q[iqa] * S_REF * drag_coefficient(mach[iqa], 1)
        z_aero = q[iqa] * S_REF * float(cn) / m
        print(f"[{plane}]   T {T_tot/1e3:.0f} kN, D {drag/1e3:.0f} kN -> Z_alpha {z_aero + (T_tot - drag) / m:.2f}, "
              f"Z_alpha_aero {z_aero:.2f} m/s2")
        for tt in (0.5, 30.0, 50.0, 60.0):
            m, xcg, inertia = mass_properties(tt, plane)
            mi = float(np.interp(tt, t, mach))
            cn, xcp = aero(mi, plane)
            T_c, xnz = vectored_thrust(tt, p_at(tt))
            qq = float(np.interp(tt, t, q))
            ma = qq * S_REF * float(cn) * (float(xcp) - xcg) / inertia
            print(f"[{plane}]   t = {tt:5.1f} s: M_alpha {ma:6.2f}, "
                  f"M_beta {-T_c * (xcg - xnz) / inertia:6.2f} 1/s2")
        st = np.array(srows)
        cfg = np.array([config_of(x) for x in st[:, 0]])
        for c in (1, 2, 3):
            f1 = st[cfg == c, 1] / (2 * math.pi)
            f2 = st[cfg == c, 6] / (2 * math.pi)
            print(f"[{plane}]   configuration {c}: bend1 {f1.min():.2f}-{f1.max():.2f} Hz, "
                  f"bend2 {f2.min():.2f}-{f2.max():.2f} Hz")
    print("Events:")
    for te, name, kind in events:
        print(f"  {te:7.2f} s  {name} ({kind})")


if __name__ == "__main__":
    main(*sys.argv[1:2])
