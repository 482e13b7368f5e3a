"""The speed work must not change a result beyond round-off: two fixed runs (tests/data/regression,
written by its make.py) coarse-grained with every quantity, both estimators and both kernels,
against the values granpost d5d6084 gave before the batched coarse-graining."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import granpost

HERE = Path(__file__).resolve().parent / "data" / "regression"
ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"
CELLS = {"walls2d": (5, 4), "gravity3d": (2, 2, 3)}


@pytest.mark.parametrize("name", sorted(CELLS))
def test_datasets_match_the_reference_to_round_off(name):
    ref = np.load(HERE / f"{name}.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # empty cells: NaN temperatures by design
        ds = granpost.coarse_grain(HERE / f"{name}.h5md", CELLS[name], ALL, estimator="both", kernel="both")
    # nothing lost; what came after the reference is named here (3D: the viscosity of each
    # off-diagonal component, thesis 7.26, and the dilute hard-sphere viscosity; any dimension: the
    # kinetic pressure about the time-mean flow from the snapshots alone; Enskog's viscosity per cell)
    new = set(ds.data_vars) - set(ref.files)
    assert set(ref.files) <= set(ds.data_vars)
    added3d = {v for v in new if v.startswith("eta_gk_component_")} | ({"eta_theory"} & new)
    later = {"momentum_flux_kinetic_snapshot", "pressure_kinetic_flow_mean", "p_kinetic_flow_mean",
             "eta_enskog"}
    assert new == added3d | (later & new), sorted(new - added3d - later)
    assert not added3d or ds.attrs["dimension"] == 3
    for v in ref.files:
        a, b = ds[v].values, ref[v]
        assert a.shape == b.shape, v
        if a.dtype.kind != "f":
            np.testing.assert_array_equal(a, b, err_msg=v)
            continue
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=v)
        # round-off of sums reordered between kernel calls: 1e-12 of the variable's scale
        # (a relative test per entry would fail on terms that cancel to ~1e-16, the residuals)
        scale = float(np.nanmax(np.abs(b))) if np.isfinite(b).any() else 0.0
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(scale, 1.0), equal_nan=True, err_msg=v)
