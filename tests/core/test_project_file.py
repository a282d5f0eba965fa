"""Project files: schema validation with hints, round trip, atomic saves, path rules."""

import json
import os

import pytest

from gcs_core import InputError, load_project, save_project
from gcs_core.project import loads_project
from gcs_core.samples import list_samples, sample_path


def test_load_save_round_trip_is_byte_identical(synthetic_project, tmp_path):
    path = synthetic_project()
    # canonical form first (the synthetic writer uses the same format)
    p = load_project(path)
    save_project(p, tmp_path / "copy.json")
    save_project(load_project(tmp_path / "copy.json"), tmp_path / "copy2.json")
    assert (tmp_path / "copy.json").read_bytes() == (tmp_path / "copy2.json").read_bytes()
    assert json.loads((tmp_path / "copy.json").read_text()) == json.loads(path.read_text())


@pytest.mark.parametrize("name", list_samples())
def test_sample_round_trip(name, tmp_path):
    src = sample_path(name)
    save_project(load_project(src), tmp_path / "x.json")
    assert (tmp_path / "x.json").read_bytes() == src.read_bytes()


@pytest.mark.parametrize("key,value,match", [
    ("lq.Rr", 1.0, r"key 'lq.Rr': unknown key \(did you mean 'R'\?\)"),
    ("shedule", {}, r"key 'shedule': unknown key \(did you mean 'schedule'\?\)"),
    ("actuator.omega", 50.0, r"key 'actuator.omega': unknown key \(did you mean 'omega_rad_s'\?\)"),
    ("plane", "sideways", r"key 'plane'"),
    ("lq.R", "big", r"key 'lq.R'"),
    ("lq.R", 0.0, r"key 'lq.R': must be > 0"),
    ("lq.Q", [[1, 2, 0], [0, 1, 0], [0, 0, 1]], r"key 'lq.Q': must be symmetric"),
    ("lq.Q", [1, -1, 1], r"key 'lq.Q': must be positive semidefinite"),
    ("schedule.t_end_s", -1.0, r"key 'schedule.t_end_s'"),
    ("schedule.step_s", 0, r"key 'schedule.step_s'"),
    ("schema_version", 3, r"key 'schema_version': schema_version 3 is newer than this version of GCS Studio"),
    ("schema_version", 0, r"key 'schema_version': unsupported schema_version 0"),
    ("schema_version", "2", r"key 'schema_version': schema_version must be an integer"),
    ("notch", {"omega_rad_s": 20, "zeta_zero": 0.5, "zeta_pole": 0.1}, r"zeta_zero < zeta_pole"),
])
def test_bad_project_keys(synthetic_project, key, value, match):
    path = synthetic_project({key: value})
    with pytest.raises(InputError, match=match) as exc:
        load_project(path)
    assert "project.json" in str(exc.value) and "\n" not in str(exc.value)


def test_database_needs_exactly_one_source(synthetic_project):
    with pytest.raises(InputError, match="exactly one of 'coefficients'"):
        load_project(synthetic_project({"database": {"coefficients": "a.csv", "physical": "b"}}))


def test_invalid_json_names_line(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"schema_version": 1,\n "name": }')
    with pytest.raises(InputError, match=r"bad.json: invalid JSON: .* line 2"):
        load_project(p)


def test_paths_are_relative_to_the_file(synthetic_project, tmp_path, monkeypatch):
    from gcs_core import design

    path = synthetic_project()
    monkeypatch.chdir(tmp_path.parent)
    assert design(load_project(path)).gains.t_s.size == 201


@pytest.mark.parametrize("rel", ["../elsewhere/coefficients.csv", "/etc/passwd"])
def test_strict_paths_refuse_escapes(synthetic_project, rel):
    from gcs_core import design

    path = synthetic_project({"database": {"coefficients": rel}})
    with pytest.raises(InputError, match="not allowed on a server|leaves the project folder"):
        design(load_project(path, strict_paths=True))


def test_atomic_save_keeps_old_file_on_failure(synthetic_project, monkeypatch):
    path = synthetic_project()
    before = path.read_bytes()
    p = load_project(path)

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError):
        save_project(p.updated("lq.R", 2.0), path)
    assert path.read_bytes() == before
    assert [f.name for f in path.parent.iterdir() if f.name.endswith(".tmp")] == []


def test_updated_validates():
    p = loads_project(sample_path(list_samples()[0]).read_text(), base_dir=sample_path(list_samples()[0]).parent)
    assert p.updated("lq.R", 2.5).data["lq"]["R"] == 2.5
    with pytest.raises(InputError):
        p.updated("lq.R", -1)
