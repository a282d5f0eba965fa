"""Physical database → coefficient table (the paper's "calculation of the
aerodynamic coefficients for LQ design").

Stations ``x`` are metres from the vehicle base (nozzle exit plane), positive toward
the nose.  Every formula, sign and source is in ``docs/coefficients.md``:

* Mα = q·S·CNα·(x_cp − x_cg)/I                         [1/s²]  (> 0: unstable)
* Mβ = −T_c·(x_cg − x_noz)/I                            [1/s²]  (< 0: nozzle aft of c.g.)
* Mq = [q·S·CNα·(x_cp − x_cg)²/U + ṁ·(x_cg − x_exit)²]/I  [1/s]  (aero + jet damping, ≥ 0);
  with ``cm_q_per_rad`` the aerodynamic term is −q·S·l²·Cmq/(2U) instead
* Zα = (q·S·CNα + T − q·S·CA)/m                          [m/s²]  (T all the thrust along the axis)
* Zα_aero = q·S·CNα/m                                    [m/s²]  (the part the wind acts through)
* Zβ = T_c/m                                             [m/s²]
* U = V, q_dyn = q, alpha_deg = α, altitude_m = h, gamma_deg = γ of the trajectory (γ from
  sin γ = ḣ/V when the trajectory has no ``gamma_deg``), bending columns from structure.csv.

T_c is the vectored thrust (``thrust_n``), T the total thrust along the body axis
(``thrust_total_n``, default T_c), CA the axial-force coefficient (``ca``, default 0), x_exit the
nozzle exit station (``x_exit_m``, default 0: the base).  The table also carries
``thrust_n`` = T_c, ``thrust_axial_n`` = T and ``inertia_kgm2`` = I for the simulator's disturbance torques.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputError
from ..io_utils import loads_json_strict
from ..limits import check_database_bytes
from ..tables import check_rows, interp_columns, read_csv_table, read_text_input
from .coefficients import CoefficientTable, from_columns
from .events import load_events_csv

__all__ = ["load_physical_database", "flight_path_angle_deg", "PHYSICAL_FILES", "OPTIONAL_COLUMNS"]

#: The files of a physical database and their columns.
PHYSICAL_FILES: dict[str, tuple[str, ...]] = {
    "vehicle.json": ("name", "reference_area_m2", "reference_length_m", "length_m", "g0_mps2"),
    "aerodynamics.csv": ("mach", "cn_alpha_per_rad", "x_cp_m"),
    "trajectory.csv": ("t_s", "altitude_m", "velocity_mps", "mach", "q_dyn_pa", "alpha_deg"),
    "mass.csv": ("t_s", "mass_kg", "x_cg_m", "inertia_kgm2"),
    "propulsion.csv": ("t_s", "thrust_n", "x_nozzle_m"),
    "structure.csv": ("t_s", "bendN_omega_rad_s", "bendN_zeta", "bendN_slope_gyro_rad_m",
                      "bendN_slope_att_rad_m", "bendN_gain_mps2_per_rad"),
    "events.csv": ("t_s", "name", "kind"),
}
#: Optional columns of the physical files, with their meaning when absent (docs/coefficients.md).
OPTIONAL_COLUMNS: dict[str, dict[str, str]] = {
    "aerodynamics.csv": {
        "ca": "axial-force coefficient C_A per reference area (drag at α = 0); absent: 0, no drag",
        "cm_q_per_rad": "pitch-damping derivative Cm_q about the c.g. per rad of q·l/(2U), l = "
                        "reference_length_m (< 0 is damping); absent: the normal-force estimate",
    },
    "trajectory.csv": {
        "gamma_deg": "flight-path angle above the local horizontal [deg]; absent: sin γ = ḣ/V",
    },
    "propulsion.csv": {
        "thrust_total_n": "delivered thrust of all engines along the body axis [N] (≥ thrust_n); "
                          "absent: thrust_n (every engine vectored)",
        "x_exit_m": "nozzle exit-plane station [m] (flow-weighted mean when several burn); absent: 0",
    },
}
#: Below this speed [m/s] sin γ = ḣ/V is not computed: the vehicle leaves the pad vertically.
GAMMA_MIN_SPEED_MPS = 1.0
_BEND_PAT = r"bend\d+_(omega_rad_s|zeta|slope_gyro_rad_m|slope_att_rad_m|gain_mps2_per_rad)"
_BEND_MAP = {"omega_rad_s": "omega", "zeta": "zeta", "slope_gyro_rad_m": "slope_gyro",
             "slope_att_rad_m": "slope_att", "gain_mps2_per_rad": "gain"}
#: Below this gap [s] a drop in the mass table is a separation, not a burn.
_SEPARATION_GAP_S = 0.01


def load_physical_database(folder=None, files: Mapping[str, str] | None = None,
                           source: str | None = None) -> CoefficientTable:
    """Read a physical database folder (or a ``{file name: text}`` mapping) and compute
    the coefficient table on the union of the trajectory, mass and propulsion times.

    Required files: ``vehicle.json``, ``aerodynamics.csv``, ``trajectory.csv``,
    ``mass.csv``, ``propulsion.csv``.  Optional: ``structure.csv``, ``events.csv``.
    ``files`` values may be text or bytes (an upload); the table's ``inputs`` hold the SHA-256
    of every file read, and the files together obey ``Limits.max_database_bytes``.
    """
    folder = Path(folder) if folder is not None else None
    label = source or (folder.name if folder is not None else "physical database")
    if files is not None:
        check_database_bytes(sum(len(v) for v in files.values()), source=label)
    inputs = []

    def have(name):
        return (files is not None and name in files) or (folder is not None and (folder / name).exists())

    def arg(name):
        """(text, label/name) of one file, its InputFile recorded."""
        if files is not None and name in files:
            text, record = read_text_input((files[name], f"{label}/{name}"))
        elif folder is not None and (folder / name).exists():
            text, record = read_text_input(folder / name, source=f"{label}/{name}")
        else:
            raise InputError(f"required file '{name}' is missing; a physical database needs "
                             + ", ".join(n for n in PHYSICAL_FILES if n not in ("structure.csv", "events.csv")),
                             source=label)
        inputs.append(record)
        return text, record.name

    def read(name, required, optional=(), patterns=(), index=None):
        return read_csv_table(arg(name), required=required, optional=optional, patterns=patterns,
                              index=index, source=f"{label}/{name}")

    # vehicle.json
    vehicle = loads_json_strict(*arg("vehicle.json"))
    if not isinstance(vehicle, dict):
        raise InputError("must be a JSON object", source=f"{label}/vehicle.json")
    for k in vehicle:
        if k not in PHYSICAL_FILES["vehicle.json"]:
            raise InputError(f"unknown key; valid keys are {', '.join(PHYSICAL_FILES['vehicle.json'])}",
                             source=f"{label}/vehicle.json", key=f"key '{k}'")
    S = _positive_key(vehicle, "reference_area_m2", f"{label}/vehicle.json")

    def read_file(name, index):
        return read(name, PHYSICAL_FILES[name], optional=tuple(OPTIONAL_COLUMNS.get(name, ())), index=index)

    aero = read_file("aerodynamics.csv", "mach")
    traj = read_file("trajectory.csv", "t_s")
    mass = read_file("mass.csv", "t_s")
    prop = read_file("propulsion.csv", "t_s")
    for c in ("mass_kg", "inertia_kgm2"):
        check_rows(mass[c] <= 0, "must be > 0", source=f"{label}/mass.csv", column=c)
    for c in ("velocity_mps", "q_dyn_pa"):
        check_rows(traj[c] < 0, "must be ≥ 0", source=f"{label}/trajectory.csv", column=c)
    check_rows(prop["thrust_n"] < 0, "must be ≥ 0", source=f"{label}/propulsion.csv", column="thrust_n")
    if "thrust_total_n" in prop:
        check_rows(prop["thrust_total_n"] < prop["thrust_n"] * (1.0 - 1e-9),
                   "must be ≥ thrust_n (the vectored engines are part of the total thrust)",
                   source=f"{label}/propulsion.csv", column="thrust_total_n", t_s=prop["t_s"])
    if "ca" in aero:
        check_rows(aero["ca"] < 0, "must be ≥ 0 (the axial force points aft)",
                   source=f"{label}/aerodynamics.csv", column="ca")
    if "gamma_deg" in traj:
        check_rows(np.abs(traj["gamma_deg"]) > 90.0, "must be in [−90, 90] degrees",
                   source=f"{label}/trajectory.csv", column="gamma_deg", t_s=traj["t_s"])
    else:
        traj["gamma_deg"] = flight_path_angle_deg(traj["t_s"], traj["altitude_m"], traj["velocity_mps"])
    l_ref = None
    if "cm_q_per_rad" in aero:
        l_ref = _positive_key(vehicle, "reference_length_m", f"{label}/vehicle.json",
                              why="the column 'cm_q_per_rad' of aerodynamics.csv needs it")

    # Common time grid: union of the trajectory, mass and propulsion rows inside all three ranges.
    t0 = max(traj["t_s"][0], mass["t_s"][0], prop["t_s"][0])
    t1 = min(traj["t_s"][-1], mass["t_s"][-1], prop["t_s"][-1])
    if not t1 > t0:
        raise InputError(f"the trajectory, mass and propulsion tables share no time range "
                         f"(common range [{t0:g}, {t1:g}] s)", source=label)
    t = np.unique(np.concatenate([traj["t_s"], mass["t_s"], prop["t_s"]]))
    t = t[(t >= t0) & (t <= t1)]

    tr = interp_columns(traj["t_s"], {k: v for k, v in traj.items() if k != "t_s"}, t,
                        source=f"{label}/trajectory.csv")
    ms = interp_columns(mass["t_s"], {k: v for k, v in mass.items() if k != "t_s"}, t,
                        source=f"{label}/mass.csv")
    pr = interp_columns(prop["t_s"], {k: v for k, v in prop.items() if k != "t_s"}, t,
                        source=f"{label}/propulsion.csv")
    ae = interp_columns(aero["mach"], {k: v for k, v in aero.items() if k != "mach"}, tr["mach"],
                        source=f"{label}/aerodynamics.csv", extrapolate="hold")

    # Propellant flow ṁ ≥ 0 from the mass table (separations, i.e. drops over < 10 ms, excluded).
    tm, mm = mass["t_s"], mass["mass_kg"]
    dt = np.diff(tm)
    rate = np.where(dt >= _SEPARATION_GAP_S, -np.diff(mm) / dt, 0.0)
    seg = np.clip(np.searchsorted(tm, t, side="right") - 1, 0, rate.size - 1)
    mdot = np.clip(rate[seg], 0.0, None)

    q, U = tr["q_dyn_pa"], tr["velocity_mps"]
    cna, xcp = ae["cn_alpha_per_rad"], ae["x_cp_m"]
    m, xcg, inertia = ms["mass_kg"], ms["x_cg_m"], ms["inertia_kgm2"]
    T_c, xn = pr["thrust_n"], pr["x_nozzle_m"]
    T_axial = pr.get("thrust_total_n", T_c)
    x_exit = pr.get("x_exit_m", np.zeros_like(t))
    drag = q * S * ae.get("ca", np.zeros_like(t))
    arm_aero = xcp - xcg
    q_over_u = np.divide(q, U, out=np.zeros_like(q), where=U > 0)
    if l_ref is None:  # rotation-induced angle of attack q·(x − x_cg)/U at the centre of pressure
        aero_damping = q_over_u * S * cna * arm_aero**2
    else:              # Cm_q per rad of q·l/(2U): moment q·S·l·Cm_q·(θ̇·l/(2U))
        aero_damping = -q_over_u * S * l_ref**2 * ae["cm_q_per_rad"] / 2.0
    normal = q * S * cna
    cols = {
        "t_s": t,
        "M_alpha": normal * arm_aero / inertia,
        "M_beta": -T_c * (xcg - xn) / inertia,
        "M_q": (aero_damping + mdot * (xcg - x_exit) ** 2) / inertia,
        "Z_alpha": (normal + T_axial - drag) / m,
        "Z_alpha_aero": normal / m,
        "Z_beta": T_c / m,
        "U": U,
        "q_dyn": q,
        "alpha_deg": tr["alpha_deg"],
        "altitude_m": tr["altitude_m"],
        "gamma_deg": tr["gamma_deg"],
    }
    cols.update(thrust_n=T_c, thrust_axial_n=T_axial, inertia_kgm2=inertia)  # disturbance torques (simulation/disturbance.py)
    if have("structure.csv"):
        st = read("structure.csv", ["t_s"], patterns=[_BEND_PAT], index="t_s")
        sc = interp_columns(st["t_s"], {k: v for k, v in st.items() if k != "t_s"}, t,
                            source=f"{label}/structure.csv", extrapolate="hold")
        for k, v in sc.items():
            n, field = k.split("_", 1)
            cols[f"{n}_{_BEND_MAP[field]}"] = v
    events = load_events_csv(arg("events.csv"), source=f"{label}/events.csv") if have("events.csv") else ()
    return from_columns(cols, events=events, source=label, inputs=sorted(inputs, key=lambda f: f.name))


def flight_path_angle_deg(t_s, altitude_m, velocity_mps) -> np.ndarray:
    """Flight-path angle γ [deg] above the local horizontal from a trajectory table:
    sin γ = ḣ/V (ḣ by ``numpy.gradient``, second order inside, clipped to [−1, 1]), and γ = 90°
    where V < :data:`GAMMA_MIN_SPEED_MPS` (on the pad and in the first metres of a vertical
    lift-off, where ḣ/V is 0/0 and the vehicle rises vertically)."""
    t, h, v = (np.asarray(a, dtype=float) for a in (t_s, altitude_m, velocity_mps))
    hdot = np.gradient(h, t) if t.size > 1 else np.zeros_like(h)
    slow = v < GAMMA_MIN_SPEED_MPS
    sin_g = np.divide(hdot, v, out=np.ones_like(v), where=~slow)
    return np.rad2deg(np.arcsin(np.clip(np.where(slow, 1.0, sin_g), -1.0, 1.0)))


def _positive_key(vehicle: dict, key: str, source: str, why: str = "") -> float:
    """``vehicle[key]`` as a number > 0, else a one-line :class:`InputError`."""
    if key not in vehicle:
        raise InputError(f"missing key '{key}'" + (f": {why}" if why else ""), source=source)
    try:
        value = float(vehicle[key])
    except (TypeError, ValueError):
        raise InputError("must be a number", source=source, key=f"key '{key}'") from None
    if not value > 0:
        raise InputError("must be > 0", source=source, key=f"key '{key}'")
    return value
