"""A small synthetic launcher for tests: a coefficient CSV and a project JSON in a folder.

Smooth, physically shaped profiles (Mα peaking near max-q, |Mβ| growing as mass burns,
one or two bending modes rising in frequency).  Not the sample vehicle: tests that must
not depend on the sample data use this.
"""

from __future__ import annotations

import copy
import io
import json
import zipfile
from pathlib import Path

import numpy as np

BASE_PROJECT = {
    "schema_version": 2,
    "name": "synthetic",
    "plane": "pitch",
    "database": {"coefficients": "coefficients.csv"},
    "lq": {"Q": [0.1, 1.0, 0.2], "R": 0.4, "design_time": "max_qalpha"},
    "schedule": {"step_s": 0.5, "t_start_s": 0.0, "t_end_s": 100.0, "integrator_off": [[0.0, 5.0]]},
    "actuator": {"omega_rad_s": 60.0, "zeta": 0.7, "delay_s": 0.012, "max_deflection_deg": 3.0,
                 "max_rate_deg_s": 20.0},
    "sensors": {"rate_gyro": {"omega_rad_s": 150.0, "zeta": 0.7}},
    "filters": [],
    "analysis": {"plant": "detailed", "bending_modes": True},
    "requirements": {"gm_low_db": 6.0, "gm_high_db": 6.0, "pm_deg": 30.0, "rise_time_s": [0.3, 3.0],
                     "overshoot_pct": 30.0, "nozzle_max_deg": 3.0},
    "scenarios": [],
}


def coefficient_columns(t=None, n_modes=1, seed=None):
    """Column dict of a synthetic coefficient table on times ``t`` [s]."""
    t = np.arange(0.0, 120.0 + 1e-9, 0.5) if t is None else np.asarray(t, float)
    bell = np.exp(-((t - 55.0) / 22.0) ** 2)
    cols = {
        "t_s": t,
        "M_alpha": 0.05 + 2.8 * bell,
        "M_beta": -(3.6 + 0.022 * t),
        "M_q": 0.02 + 0.05 * bell,
        "Z_alpha": 22.0 + 40.0 * bell,
        "Z_beta": 18.0 + 0.15 * t,
        "U": np.maximum(0.0, 9.0 * t + 0.05 * t**2),
        "q_dyn": 45000.0 * bell,
        "alpha_deg": 0.5 + 2.5 * np.exp(-((t - 58.0) / 12.0) ** 2),
    }
    if seed is not None:
        rng = np.random.default_rng(seed)
        for k in ("M_alpha", "M_beta"):
            cols[k] = cols[k] * (1.0 + 0.05 * rng.standard_normal(t.size))
    for i in range(1, n_modes + 1):
        f = (3.0 + 0.012 * t) * (2.6 if i == 2 else 1.0)
        cols[f"bend{i}_omega"] = 2 * np.pi * f
        cols[f"bend{i}_zeta"] = np.full(t.size, 0.01)
        cols[f"bend{i}_gain"] = np.full(t.size, 12.0 / i)
        cols[f"bend{i}_slope_gyro"] = np.full(t.size, -0.05 * i)
    return cols


def write_project(folder, overrides=None, columns=None, n_modes=1, name="project.json") -> Path:
    """Write ``coefficients.csv`` and a project file into ``folder``; return the project path.

    ``overrides`` is a dict of dotted keys → values (``{"lq.R": 1.0, "filters": []}``).  The
    shorthand ``"notch": {omega_rad_s, zeta_zero, zeta_pole[, track_bending_mode, tracking_ratio]}``
    (or None) sets ``filters`` to that one notch section named "notch" (or to none).
    """
    from gcs_core.project.filters import notch_to_section

    import pandas as pd

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cols = coefficient_columns(n_modes=n_modes) if columns is None else columns
    pd.DataFrame(cols).to_csv(folder / "coefficients.csv", index=False, float_format="%.12g")
    data = copy.deepcopy(BASE_PROJECT)
    for key, value in (overrides or {}).items():
        if key == "notch":
            key, value = "filters", ([] if value is None or value is _DELETE else [notch_to_section(value)])
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        if value is _DELETE:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    path = folder / name
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


class _Delete:
    def __repr__(self):
        return "DELETE"


#: Use as an override value to remove a key.
_DELETE = DELETE = _Delete()


def zip_bytes(members: dict) -> bytes:
    """A deflated zip archive of ``{member name: text}`` (uploads of physical-file folders)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, text in members.items():
            zf.writestr(name, text)
    return buf.getvalue()
