"""Heritage gain tables: CSV and .mat, resampled onto the schedule grid; round trips of what
``gcs design`` and ``gcs export`` write; bad headers, flags and signs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.io import savemat

from gcs_core.design.gains import integrator_windows
from gcs_core.design.heritage import heritage_gains, read_gain_table, resample_gains
from gcs_core.errors import InputError

GCS = str(Path(sys.executable).with_name("gcs"))


@pytest.fixture(scope="module")
def sample(tmp_path_factory):
    """``gcs design vls_pitch`` and ``gcs export vls_pitch --format mat`` outputs, and the design."""
    out = tmp_path_factory.mktemp("heritage")
    for cmd in (["design", "vls_pitch", "--out", str(out)],
                ["export", "vls_pitch", "--format", "mat", "--out", str(out)]):
        r = subprocess.run([GCS, *cmd], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
    from gcs_core import design, load_project
    from gcs_core.samples import sample_path

    return out, design(load_project(sample_path("vls_pitch")))


def test_design_gain_table_round_trip(sample):
    out, result = sample
    csv = out / "gain_table.csv"
    ref = pd.read_csv(csv)  # independent reader of the same file
    g = heritage_gains({"table": str(csv)}, result.t_s, M_beta=result.coefficients["M_beta"],
                       integrator_off=integrator_windows(result))
    for k in ("t_s", "KP", "KI", "KD"):
        assert np.array_equal(getattr(g, k), ref[k].to_numpy()), k
    assert np.array_equal(g.integrator_on, ref["integrator_on"].to_numpy() == 1)
    assert np.array_equal(g.integrator_on, result.gains.integrator_on)
    for k in ("KP", "KI", "KD"):  # the CSV keeps 12 significant digits
        np.testing.assert_allclose(getattr(g, k), getattr(result.gains, k), rtol=1e-11, atol=0)


def test_export_mat_round_trip_is_bit_exact(sample):
    out, result = sample
    g = read_gain_table(out / "gcs_export.mat")  # default mapping: gcs_export
    for k in ("t_s", "KP", "KI", "KD", "KP_uncapped", "KD_uncapped"):
        assert getattr(g, k).tobytes() == getattr(result.gains, k).tobytes(), k
    assert np.array_equal(g.integrator_on, result.gains.integrator_on)
    assert np.array_equal(g.capped, result.gains.capped)


def test_resampling_is_linear_between_rows(sample):
    out, result = sample
    table = read_gain_table(out / "gain_table.csv")
    t = table.t_s
    mid = 0.5 * (t[:-1] + t[1:])
    g = resample_gains(table, mid)
    np.testing.assert_allclose(g.KP, 0.5 * (table.KP[:-1] + table.KP[1:]), rtol=1e-14)  # closed form
    np.testing.assert_allclose(g.KD, 0.5 * (table.KD[:-1] + table.KD[1:]), rtol=1e-14)
    both_on = table.integrator_on[:-1] & table.integrator_on[1:]
    assert np.array_equal(g.integrator_on, both_on)
    np.testing.assert_allclose(g.KI, np.where(both_on, 0.5 * (table.KI[:-1] + table.KI[1:]), 0.0), rtol=1e-14)
    sub = resample_gains(table, t[::3])  # a coarser grid on the table's instants: exact
    assert np.array_equal(sub.KP, table.KP[::3]) and np.array_equal(sub.KI, table.KI[::3])


def test_schedule_outside_the_table(sample):
    out, _ = sample
    with pytest.raises(InputError, match=r"gain_table.csv: t = 150 s is outside the table range \[0, 147.5\] s"):
        heritage_gains({"table": str(out / "gain_table.csv")}, np.arange(140.0, 151.0, 2.5))


def test_pd_schedule_from_mat(tmp_path):
    t = np.linspace(0, 100, 11)
    kp, kd = 2 + 0.01 * t, 1 + 0.002 * t
    p = tmp_path / "heritage.mat"
    savemat(p, {"sched": {"time": t.reshape(1, -1), "Ktheta": kp.reshape(-1, 1), "Kthetad": kd}})
    grid = np.arange(0.0, 100.1, 5.0)
    g = heritage_gains({"table": str(p), "mapping": {"t_s": "sched.time", "KP": "sched.Ktheta",
                                                    "KD": "sched.Kthetad"}}, grid, M_beta=-np.ones(grid.size))
    np.testing.assert_allclose(g.KP, 2 + 0.01 * grid, rtol=1e-14)
    np.testing.assert_allclose(g.KD, 1 + 0.002 * grid, rtol=1e-14)
    assert not g.KI.any() and not g.integrator_on.any() and not g.capped.any()
    assert np.array_equal(g.KP_uncapped, g.KP)


def test_eq6_sign_of_ki_negated_by_mapping(tmp_path):
    """A PACA-style table with Eq. 6's KI (negative for Mβ < 0) is refused; '-Ki' fixes it."""
    t = np.linspace(0, 10, 6)
    p = tmp_path / "paca.mat"
    savemat(p, {"t": t, "Kp": 2 + 0 * t, "Ki": -0.5 + 0 * t, "Kd": 1 + 0 * t})
    m = {"t_s": "t", "KP": "Kp", "KI": "Ki", "KD": "Kd"}
    with pytest.raises(InputError, match=r"KD and KI have opposite signs.*Eq. 6 sign of KI"):
        read_gain_table(p, m)
    g = read_gain_table(p, {**m, "KI": "-Ki"})
    assert np.all(g.KI == 0.5) and g.integrator_on.all()


def test_wrong_sign_against_m_beta(tmp_path):
    csv = tmp_path / "g.csv"
    csv.write_text("t_s,KP,KI,KD\n0,1,0.5,1\n10,1,0.5,1\n")
    table = read_gain_table(csv)
    with pytest.raises(InputError, match=r"g.csv: column 'KD', row 1, t = 0 s: KD has the sign of M_beta"):
        resample_gains(table, [0.0, 5.0], M_beta=[4.0, 4.0], source="g.csv")
    assert resample_gains(table, [0.0, 5.0], M_beta=[-4.0, -4.0]).KD.tolist() == [1.0, 1.0]


@pytest.mark.parametrize("MA, MB, KP, KI, KD, stable", [
    (2.3, -4.4, 2.64, 0.71, 1.20, True),      # the sample's design instant
    (2.3, -4.4, 2.64, 0.71, -1.20, False),    # KD of the sign of Mβ: unstable whatever Mα …
    (-50.0, -4.4, 2.64, 0.71, -1.20, False),
    (2.3, -4.4, 2.64, -0.71, 1.20, False),    # … and so is KI of that sign
    (-50.0, -4.4, 2.64, -0.71, 1.20, False),
    (-50.0, -4.4, -5.0, 0.71, 1.20, True),    # KP < 0 can be stable: it is not checked
])
def test_sign_rule_matches_eq3_roots(MA, MB, KP, KI, KD, stable):
    """Oracle for the sign rule: the roots of Eq. 3's rigid closed-loop polynomial."""
    roots = np.roots([1.0, -KD * MB, -(MA + MB * KP), -KI * MB])
    assert bool(np.all(roots.real < 0)) is stable


def test_eq7_itself_gives_negative_kp_for_a_very_stable_airframe():
    zeta, wd, p0, MB = 0.9, 2.7, 0.43, -4.4
    MA = -(wd**2 + 2 * zeta * wd * p0) - 1.0
    KP = -(MA + 2 * zeta * wd * p0 + wd**2) / MB  # Eq. 7
    assert KP < 0


def _csv(tmp_path, text, name="gains.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD = [
    ("misspelt column", "t_s,KPP,KI,KD\n0,1,0,1\n1,1,0,1\n", "column 'KPP': unknown column (did you mean 'KP'?)"),
    ("missing KI", "t_s,KP,KD\n0,1,1\n1,1,1\n", "missing required column(s) 'KI'"),
    ("not a number", "t_s,KP,KI,KD\n0,1,0,1\n1,x,0,1\n", "column 'KP', row 2: 'x' is not a number"),
    ("nan", "t_s,KP,KI,KD\n0,1,0,1\n1,nan,0,1\n", "'nan' is not a finite number"),
    ("not increasing", "t_s,KP,KI,KD\n0,1,0,1\n0,1,0,1\n", "column 't_s', row 2: must be strictly increasing"),
    ("flag", "t_s,KP,KI,KD,integrator_on\n0,1,0,1,0\n1,1,0,1,2\n", "column 'integrator_on', row 2, t = 1 s: must be 0 or 1"),
    ("KI while off", "t_s,KP,KI,KD,integrator_on\n0,1,0.1,1,0\n1,1,0.1,1,1\n",
     "column 'KI', row 1, t = 0 s: KI must be 0 where integrator_on is 0"),
    ("KD changes sign", "t_s,KP,KI,KD\n0,1,0,1\n1,1,0,1\n2,1,0,-1\n", "column 'KD', row 3, t = 2 s: KD changes sign"),
    ("KI changes sign", "t_s,KP,KI,KD\n0,1,0.1,1\n1,1,-0.1,1\n", "column 'KI', row 2, t = 1 s: KI changes sign"),
]


@pytest.mark.parametrize("name, text, words", BAD, ids=[b[0] for b in BAD])
def test_bad_csv(tmp_path, name, text, words):
    with pytest.raises(InputError) as exc:
        read_gain_table(_csv(tmp_path, text))
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("gains.csv") and words in msg, msg


def test_kp_of_either_sign_is_accepted(tmp_path):
    g = read_gain_table(_csv(tmp_path, "t_s,KP,KI,KD\n0,1,0,1\n1,-1,0,1\n"))
    assert g.KP.tolist() == [1.0, -1.0]


@pytest.mark.parametrize("entry, words", [
    ({"table": "g.txt"}, "a gain table is a .csv or a .mat file"),
    ({"table": "gains.csv", "mapping": {"t_s": "t"}}, "key 'gains.mapping': missing 'KP', 'KD'"),
    ({"table": "gains.csv", "mapping": {"t_s": "t", "KP": "KP", "KD": "KD"}},
     "gains.csv: mapping 't_s' = 't': column 't' is not in the file; its columns are t_s, KP, KI, KD"),
    ({"tabel": "gains.csv"}, "key 'gains': must be {table: PATH}"),
    ({"table": "gains.csv", "scale": 2}, "key 'gains.scale': unknown key"),
    ({"table": "none.csv"}, "file not found"),
])
def test_bad_entries(tmp_path, entry, words):
    _csv(tmp_path, "t_s,KP,KI,KD\n0,1,0,1\n1,1,0,1\n")
    _csv(tmp_path, "x", name="g.txt")
    with pytest.raises(InputError, match=words.replace("(", r"\(").replace("{", r"\{")):
        heritage_gains(entry, [0.0, 1.0], resolve=lambda rel, key: tmp_path / rel)


def test_mat_mapping_errors(tmp_path):
    p = tmp_path / "g.mat"
    savemat(p, {"t": np.arange(3.0), "Kp": np.ones(3), "Kd": np.ones(3)})
    with pytest.raises(InputError, match=r"project: key 'gains.mapping.Kp': unknown column \(did you mean 'KP'\?\)"):
        read_gain_table(p, {"t_s": "t", "Kp": "Kp", "KD": "Kd"})
    with pytest.raises(InputError, match="key 'gains.mapping': missing 'KD'"):
        read_gain_table(p, {"t_s": "t", "KP": "Kp"})
    with pytest.raises(InputError, match=r"g.mat: mapping 'KD' = 'Kdd': variable 'Kdd' is not in the file "
                                         r"\(did you mean 'Kd'\?\)"):
        read_gain_table(p, {"t_s": "t", "KP": "Kp", "KD": "Kdd"})
    with pytest.raises(InputError, match="needs a file written by gcs export"):
        read_gain_table(p)


def test_strict_path_resolver_is_used(tmp_path):
    """``resolve`` is Project.resolve on a server: its refusal reaches the user unchanged."""
    from gcs_core.project import load_project
    from gcs_core.samples import sample_path

    proj = load_project(sample_path("vls_pitch"), strict_paths=True)
    with pytest.raises(InputError, match="absolute paths and '..' are not allowed on a server"):
        heritage_gains({"table": "../../etc/passwd.csv"}, [0.0], resolve=proj.resolve)
