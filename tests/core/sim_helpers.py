"""Shared helpers of the simulation tests: small projects and the reference closed loops."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gcs_core.pipeline import design
from gcs_core.project import load_project
from gcs_core.simulation import parse_scenario, simulate_batch
from gcs_core.simulation.simulator import scheduled_gains

SAMPLES = Path(__file__).resolve().parents[2] / "sample_projects"
RIGID_IDEAL = {"actuator": None, "sensors": {"rate_gyro": None}, "filters": [],
               "analysis": {"plant": "simplified", "bending_modes": False}}


def frozen_step(t_s, amplitude_deg=0.1, duration=20.0, dt=0.001, **extra):
    sc = {"name": "step", "reference": {"type": "step", "amplitude_deg": amplitude_deg, "start_s": 0.0},
          "frozen_time_s": t_s, "duration_s": duration, "dt_s": dt}
    sc.update(extra)
    return parse_scenario(sc)


def design_of(path):
    return design(load_project(path))


def rigid_closed_loop(design_result, t_s):
    """(A, B, C) of the Eq. 6 rigid loop, state [θ, θ̇, ξ], input θref, output θ:
    θ̈ = Mα θ − Mβ β, β = KP(θref − θ) + KI ξ − KD θ̇, ξ̇ = θref − θ."""
    c = design_result.database.at([t_s])
    Ma, Mb = float(c["M_alpha"][0]), float(c["M_beta"][0])
    g = scheduled_gains(design_result, np.array([t_s]))
    KP, KI, KD = (float(v[0]) for v in (g.KP, g.KI, g.KD))
    A = np.array([[0.0, 1.0, 0.0], [Ma + Mb * KP, Mb * KD, -Mb * KI], [-1.0, 0.0, 0.0]])
    B = np.array([[0.0], [-Mb * KP], [1.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    return A, B, C, dict(Ma=Ma, Mb=Mb, KP=KP, KI=KI, KD=KD)


def run(design_result, scenario, **kw):
    return simulate_batch(design_result, scenario, **kw)


def scenario_error(extra: dict, key: str = "scenarios[0]") -> str:
    """The message of the InputError ``parse_scenario`` raises on a 1 s frozen scenario with the
    keys ``extra`` (checked to be one line)."""
    import pytest

    from gcs_core.errors import InputError

    with pytest.raises(InputError) as err:
        parse_scenario({"name": "e", "reference": {"type": "none"}, "frozen_time_s": 1.0, "duration_s": 1.0,
                        **extra}, "p.json", key)
    msg = str(err.value)
    assert "\n" not in msg
    return msg


def sample_data(name="vls_pitch", one_notch: bool = False) -> dict:
    """A fresh copy of a sample project's JSON, its database path made absolute; with
    ``one_notch`` the one-notch untuned form of ``sample_helpers.one_notch_data``."""
    if one_notch:
        from sample_helpers import one_notch_data

        data = one_notch_data(name)
    else:
        data = json.loads((SAMPLES / f"{name}.json").read_text())
    data["database"]["physical"] = str((SAMPLES / data["database"]["physical"]).resolve())
    return data


def simulate_cli(data, tmp_path, capsys):
    """``gcs simulate`` on the project ``data`` written to ``tmp_path``: (exit code, stderr)."""
    from gcs_core.cli import main

    path = tmp_path / "project.json"
    path.write_text(json.dumps(data))
    code = main(["simulate", str(path), "--out", str(tmp_path / "out")])
    return code, capsys.readouterr()[1]
