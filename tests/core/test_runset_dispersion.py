"""``RunSet.disperse``: the one rule that applies the per-run plant dispersions, for the
simulator and the Monte Carlo stability margins alike.  The expected columns are written out
here from the coefficient table, one multiplication per column."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.samples import sample_path
from gcs_core.simulation import RunSet


@pytest.fixture(scope="module")
def coeffs_two_runs():
    res = design(load_project(sample_path("vls_pitch")))
    t = np.array([10.0, 38.5, 70.0])
    return res.database.at(np.tile(t, 2)), t.size


SCALES = dict(M_alpha_scale=[1.0, 1.2], M_beta_scale=[1.0, 0.9], M_q_scale=[1.0, 1.5],
              Z_alpha_scale=[1.0, 1.3], Z_beta_scale=[1.0, 0.8], bend_omega_scale=[1.0, 1.1],
              bend_zeta_scale=[1.0, 0.5])


@pytest.mark.parametrize("column, scale", [
    ("M_alpha", "M_alpha_scale"), ("M_beta", "M_beta_scale"), ("M_q", "M_q_scale"),
    ("Z_alpha", "Z_alpha_scale"),
    ("Z_alpha_aero", "Z_alpha_scale"),  # the wind acts through it: dispersed with the normal force
    ("Z_beta", "Z_beta_scale"), ("bend1_omega", "bend_omega_scale"), ("bend2_zeta", "bend_zeta_scale")])
def test_each_column_is_multiplied_by_its_runs_scale(coeffs_two_runs, column, scale):
    c, n = coeffs_two_runs
    assert column in c, f"the sample's table has no {column}"
    cols = RunSet.from_arrays(2, **SCALES).disperse(c, n)
    f = SCALES[scale]
    np.testing.assert_array_equal(cols[column][:n], c[column][:n] * f[0])
    np.testing.assert_allclose(cols[column][n:], c[column][n:] * f[1], rtol=1e-15)


def test_the_ratio_of_the_normal_force_parts_is_kept(coeffs_two_runs):
    c, n = coeffs_two_runs
    cols = RunSet.from_arrays(2, Z_alpha_scale=[1.0, 1.3]).disperse(c, n)
    np.testing.assert_allclose(cols["Z_alpha_aero"] / cols["Z_alpha"], c["Z_alpha_aero"] / c["Z_alpha"], rtol=1e-14)


def test_nominal_runs_leave_the_table_unchanged(coeffs_two_runs):
    c, n = coeffs_two_runs
    for name, v in RunSet.nominal(2).disperse(c, n).items():
        np.testing.assert_array_equal(v, c[name])
