"""Every bad input of issue 15 through the command line, in-process (``gcs_core.cli.main``): exit
code 2, exactly one line on stderr that names the file or key, no traceback, no "internal error".

Each row builds its inputs in a fresh folder and returns the command line; ``patch`` (optional)
simulates what root cannot produce with chmod (EACCES) or what a full disk does (EFBIG).
"""

from __future__ import annotations

import builtins
import errno
import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat

from gcs_core.cli import main
from gcs_core.samples import sample_path
from synthetic import coefficient_columns, write_project


def _project(folder: Path, **overrides) -> Path:
    return write_project(folder, overrides=overrides)


def _edit_json(path: Path, text_edit) -> Path:
    path.write_text(text_edit(path.read_text()))
    return path


def _mat_columns(folder: Path, name="db.mat") -> Path:
    cols = coefficient_columns(n_modes=0)
    savemat(folder / name, {"traj": {"time": cols["t_s"], "qbar": cols["q_dyn"], "alpha": cols["alpha_deg"]},
                            "coef": {"A6": cols["M_alpha"], "K1": -cols["M_beta"]}}, do_compression=True)
    return folder / name


MAT_MAPPING = {"t_s": "traj.time", "M_alpha": "coef.A6", "M_beta": "-coef.K1", "q_dyn": "traj.qbar",
               "alpha_deg": "traj.alpha"}


def _physical_copy(folder: Path) -> Path:
    src = Path(sample_path("vls_pitch")).parent / "data" / "vls_pitch"
    shutil.copytree(src, folder / "phys")
    data = json.loads(Path(sample_path("vls_pitch")).read_text())
    data["database"] = {"physical": "phys"}
    path = folder / "phys_project.json"
    path.write_text(json.dumps(data))
    return path


# -- the cases: (id, setup(folder) -> argv, words in the message, patch or None) ---------------
def corrupt_mat(d):
    (d / "db.mat").write_bytes(b"MATLAB 5.0 MAT-file, corrupt" + bytes(range(256)) * 8)
    return ["design", str(_project(d, database={"mat": {"file": "db.mat", "mapping": MAT_MAPPING}})), "--out", str(d / "o")]


def truncated_mat(d):
    raw = _mat_columns(d).read_bytes()
    (d / "db.mat").write_bytes(raw[: len(raw) // 2])
    return ["design", str(_project(d, database={"mat": {"file": "db.mat", "mapping": MAT_MAPPING}})), "--out", str(d / "o")]


def zip_as_csv(d):
    with zipfile.ZipFile(d / "db.zip", "w") as zf:
        zf.writestr("coefficients.csv", "t_s,M_alpha,M_beta\n0,1,-1\n1,1,-1\n")
    return ["design", str(_project(d, database={"coefficients": "db.zip"})), "--out", str(d / "o")]


def corrupt_zip_as_mat(d):
    (d / "db.mat").write_bytes(b"PK\x03\x04" + b"\x00" * 200)
    return ["design", str(_project(d, database={"mat": {"file": "db.mat", "mapping": MAT_MAPPING}})), "--out", str(d / "o")]


def csv_field_200kB(d):
    p = _project(d)
    text = (d / "coefficients.csv").read_text().splitlines()
    text[3] = text[3].split(",", 1)[0] + ',"' + "9" * 200_000 + '"' + "," + text[3].split(",", 2)[2]
    (d / "coefficients.csv").write_text("\n".join(text) + "\n")
    return ["design", str(p), "--out", str(d / "o")]


def csv_10MB_field(d):
    p = _project(d)
    with open(d / "coefficients.csv", "a") as fh:
        fh.write('120.5,"' + "1" * 10_000_000 + '",-4\n')
    return ["design", str(p), "--out", str(d / "o")]


def json_nan(d):
    return ["design", str(_edit_json(_project(d), lambda t: t.replace('"R": 0.4', '"R": NaN'))), "--out", str(d / "o")]


def json_infinity_step(d):
    """The root of "M_beta changes sign … t = nan s": a step of Infinity gave a one-instant grid
    at t0 + inf·0 = NaN, which passed the range check."""
    return ["design", str(_edit_json(_project(d), lambda t: t.replace('"step_s": 0.5', '"step_s": Infinity'))),
            "--out", str(d / "o")]


def json_1e400(d):
    return ["design", str(_edit_json(_project(d), lambda t: t.replace('"step_s": 0.5', '"step_s": 1e400'))),
            "--out", str(d / "o")]


def json_deep(d):
    deep = "[" * 100_000 + "]" * 100_000
    return ["design", str(_edit_json(_project(d), lambda t: t.replace('"name": "synthetic"',
                                                                      f'"name": "synthetic", "description": {deep}'))),
            "--out", str(d / "o")]


def json_repeated_key(d):
    return ["design", str(_edit_json(_project(d), lambda t: t.replace('"R": 0.4', '"R": 0.4, "R": 4'))),
            "--out", str(d / "o")]


def vehicle_json_nan(d):
    p = _physical_copy(d)
    _edit_json(d / "phys" / "vehicle.json", lambda t: t.replace('"reference_area_m2": ', '"reference_area_m2": NaN, "x": '))
    return ["design", str(p), "--out", str(d / "o")]


def vehicle_json_infinity(d):
    p = _physical_copy(d)
    v = json.loads((d / "phys" / "vehicle.json").read_text())
    v["reference_area_m2"] = "@"
    (d / "phys" / "vehicle.json").write_text(json.dumps(v).replace('"@"', "Infinity"))
    return ["design", str(p), "--out", str(d / "o")]


def folder_as_csv(d):
    (d / "dbdir").mkdir()
    return ["design", str(_project(d, database={"coefficients": "dbdir"})), "--out", str(d / "o")]


def folder_as_mat(d):
    (d / "db.mat").mkdir()
    return ["design", str(_project(d, database={"mat": {"file": "db.mat"}})), "--out", str(d / "o")]


def file_as_physical(d):
    return ["design", str(_project(d, database={"physical": "coefficients.csv"})), "--out", str(d / "o")]


def folder_as_project(d):
    (d / "proj.json").mkdir()
    return ["design", str(d / "proj.json"), "--out", str(d / "o")]


def _eacces_on(name):
    def patch(monkeypatch, d):
        import gcs_core.io_utils as io_utils

        def fake_open(path, *a, **k):
            if Path(path).name == name:
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
            return builtins.open(path, *a, **k)

        monkeypatch.setattr(io_utils, "open", fake_open, raising=False)
    return patch


def eacces_database(d):
    return ["design", str(_project(d)), "--out", str(d / "o")]


def eacces_physical_member(d):
    return ["design", str(_physical_copy(d)), "--out", str(d / "o")]


def eacces_project(d):
    return ["design", str(_project(d)), "--out", str(d / "o")]


def eacces_out(d):
    return ["design", str(_project(d)), "--out", str(d / "o")]


def _eacces_on_out_folder(monkeypatch, d):
    real = os.open

    def fake(path, *a, **k):
        if str(path).endswith(".gcs-outputs.lock"):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(os, "open", fake)


def _efbig_on_first_write(monkeypatch, d):
    """The first file written fails like a file-size limit or a full quota: ``write`` raises
    EFBIG with no file name (what the kernel gives)."""
    from test_atomic_outputs import _failing_write_after

    _failing_write_after(monkeypatch, 0, errno.EFBIG)


def write_error(d):
    return ["design", str(_project(d)), "--out", str(d / "o")]


def schedule_step_1e9(d):
    return ["design", str(_project(d, **{"schedule.step_s": 1e-9})), "--out", str(d / "o")]


def database_rows(d):
    cols = coefficient_columns(t=np.linspace(0.0, 120.0, 3000), n_modes=0)
    return ["design", str(write_project(d, columns=cols)), "--out", str(d / "o")]


def _env(**env):
    def patch(monkeypatch, d):
        for k, v in env.items():
            monkeypatch.setenv(k, v)
    return patch


def simulation_duration(d):
    sc = {"name": "long", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 0.5},
          "frozen_time_s": 50.0, "duration_s": 1e6}
    return ["simulate", str(_project(d, scenarios=[sc])), "--out", str(d / "o")]


def montecarlo_runs(d):
    sc = {"name": "w", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 50.1},
          "t_start_s": 50.0, "t_end_s": 51.0}
    return ["montecarlo", str(_project(d, scenarios=[sc])), "--runs", "1000000", "--out", str(d / "o")]


def mat_mapping_key(d):
    _mat_columns(d)
    bad = dict(MAT_MAPPING, M_bta="coef.K1")
    return ["design", str(_project(d, database={"mat": {"file": "db.mat", "mapping": bad}})), "--out", str(d / "o")]


def mat_mapping_variable(d):
    _mat_columns(d)
    bad = dict(MAT_MAPPING, M_alpha="coef.A66")
    return ["design", str(_project(d, database={"mat": {"file": "db.mat", "mapping": bad}})), "--out", str(d / "o")]


def gains_table_folder(d):
    (d / "gains.csv").mkdir()
    return ["design", str(_project(d, gains={"table": "gains.csv"})), "--out", str(d / "o")]


def _sampled(d, command, **controller):
    sc = {"name": "s", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 0.1},
          "frozen_time_s": 50.0, "duration_s": 0.5}
    path = _project(d, controller=controller, scenarios=[sc], notch={"omega_rad_s": 24.0, "zeta_zero": 0.01,
                                                                      "zeta_pole": 0.5})
    return [command, str(path), "--out", str(d / "o")]


def export_compute_delay(d):
    return _sampled(d, "export", sample_s=0.02, compute_delay_s=0.03)


def simulate_prewarp_nyquist(d):
    return _sampled(d, "simulate", sample_s=0.02, prewarp_rad_s=200.0)


def simulate_discretization(d):
    return _sampled(d, "simulate", sample_s=0.02, discretization={"notch": "bilinear"})


def export_notch_above_nyquist(d):
    return _sampled(d, "export", sample_s=0.2)


CASES = [
    ("corrupt .mat", corrupt_mat, ["db.mat", "not a MATLAB .mat file"], None),
    ("truncated .mat", truncated_mat, ["db.mat", "truncated or corrupt"], None),
    ("a zip given as the coefficient CSV", zip_as_csv, ["db.zip", "not a UTF-8 text CSV file"], None),
    ("a corrupt zip given as the .mat", corrupt_zip_as_mat, ["db.mat", "not a MATLAB .mat file"], None),
    ("CSV with a 200 kB field", csv_field_200kB, ["coefficients.csv", "row 3", "field larger than field limit"], None),
    ("CSV with a 10 MB field", csv_10MB_field, ["coefficients.csv", "the database is 9.5", "GCS_MAX_DATABASE_BYTES"], None),
    ("JSON NaN", json_nan, ["project.json", "NaN is not allowed", "line"], None),
    ("JSON Infinity step", json_infinity_step, ["project.json", "Infinity is not allowed", "line"], None),
    ("JSON 1e400", json_1e400, ["project.json", "too large for a double"], None),
    ("JSON 10^5-deep nesting", json_deep, ["project.json", "100001 levels deep", "GCS_MAX_JSON_DEPTH"], None),
    ("JSON repeated key", json_repeated_key, ["project.json", "duplicate key 'R'"], None),
    ("vehicle.json NaN", vehicle_json_nan, ["phys/vehicle.json", "NaN is not allowed"], None),
    ("vehicle.json Infinity", vehicle_json_infinity, ["phys/vehicle.json", "Infinity is not allowed"], None),
    ("a folder as the coefficient CSV", folder_as_csv, ["key 'database.coefficients' = 'dbdir'", "is a folder"], None),
    ("a folder as the .mat", folder_as_mat, ["key 'database.mat.file' = 'db.mat'", "is a folder"], None),
    ("a file as the physical folder", file_as_physical, ["key 'database.physical'", "is a file, not a folder"], None),
    ("a folder as the project", folder_as_project, ["proj.json", "is a folder, not a file"], None),
    ("gain table is a folder", gains_table_folder, ["gains.csv", "is a folder, not a file"], None),
    ("EACCES on the database CSV", eacces_database, ["coefficients.csv", "cannot read: Permission denied (EACCES)"],
     _eacces_on("coefficients.csv")),
    ("EACCES on a physical file", eacces_physical_member, ["phys/mass.csv", "Permission denied (EACCES)"],
     _eacces_on("mass.csv")),
    ("EACCES on the project", eacces_project, ["project.json", "cannot read: Permission denied (EACCES)"],
     _eacces_on("project.json")),
    ("EACCES on the output folder", eacces_out, ["/o", "cannot write into the output folder", "EACCES"],
     _eacces_on_out_folder),
    ("write error (EFBIG)", write_error, ["o/coefficients.csv", "cannot write: File too large (EFBIG)"],
     _efbig_on_first_write),
    ("schedule step 1e-9 s", schedule_step_1e9, ["project.json", "key 'schedule.step_s'", "GCS_MAX_INSTANTS"], None),
    ("too many database rows", database_rows, ["coefficients.csv", "3000 rows", "GCS_MAX_DATABASE_ROWS"],
     _env(GCS_MAX_DATABASE_ROWS="2000")),
    ("a 10^6 s simulation", simulation_duration, ["project.json", "key 'scenarios' ('long')", "GCS_MAX_SIM_DURATION_S"],
     None),
    ("10^6 Monte Carlo runs", montecarlo_runs, ["project.json", "--runs", "GCS_MAX_MONTECARLO_RUNS_BATCH"], None),
    ("mapping key", mat_mapping_key, ["project.json", "key 'database.mat.mapping.M_bta'", "did you mean 'M_beta'"],
     None),
    ("mapping variable", mat_mapping_variable, ["db.mat", "mapping 'M_alpha' = 'coef.A66'", "did you mean 'A6'"], None),
    ("export: compute delay > T", export_compute_delay,
     ["project.json", "key 'controller.compute_delay_s'", "longer than the sample period"], None),
    ("simulate: prewarp above Nyquist", simulate_prewarp_nyquist, ["key 'controller.prewarp_rad_s'", "Nyquist"], None),
    ("simulate: unknown discretization", simulate_discretization,
     ["key 'controller.discretization.notch'", "unknown discretization 'bilinear'"], None),
    ("export: notch above Nyquist", export_notch_above_nyquist, ["key 'filters[0].omega_rad_s'", "Nyquist"], None),
]


@pytest.mark.parametrize("setup, words, patch", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, monkeypatch, setup, words, patch):
    monkeypatch.delenv("GCS_DEBUG", raising=False)
    argv = setup(tmp_path)
    if patch is not None:
        patch(monkeypatch, tmp_path)
    code = main(argv)
    err = capsys.readouterr().err
    monkeypatch.undo()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("gcs: error: "), line
    assert "Traceback" not in err and "internal error" not in err
    for w in words:
        assert w in line, (w, line)
    assert not list(tmp_path.glob("o/*.csv")), "nothing is written on a bad input"
