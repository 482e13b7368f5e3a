"""Coarse-grained fields, balance terms and temperatures (docs/physics.md §1-§4)."""

from __future__ import annotations

import math
import os

import h5py
import numpy as np
import pytest
import xarray as xr

import granpost
from granpost import Scene, coarse_grain, coarse_grain_to_netcdf, combine, error_measures
from granpost.coarse import CoarseGrainError, EventLogError
from tests import naive

# the exact estimator's residual is a sum of a few hundred terms of the size of the
# largest term, each exact to round-off: 1e-10 of that size leaves a wide margin
EXACT = 1e-10


def cells_sum(da):
    return da.sum([d for d in da.dims if d.startswith("cell_")])


@pytest.fixture(scope="module")
def walls_run(tmp_path_factory):
    """300 discs between thermal walls (T = 1, 5), periodic in x: wall events and crossings."""
    path = tmp_path_factory.mktemp("cg") / "walls.h5md"
    granpost.simulate("thermal-walls-300", path, progress=False,
                      updates={"time.equilibrate": 10.0, "time.end": 30.0})
    return granpost.open_run(path)


@pytest.fixture(scope="module")
def gravity_run(tmp_path_factory):
    doc = dict(name="gravity-2d", dimension=2, box=[12.0, 20.0], periodic=[True, False],
               particles=dict(count=60, diameter=1.0), restitution=0.9, gravity=1.0,
               walls=dict(y_low=dict(kind="thermal", temperature=2.0), y_high=dict(kind="hard", restitution=1.0)),
               initial=dict(kind="random", temperature=2.0, seed=3),
               time=dict(equilibrate=5.0, end=25.0, snapshot_every=0.2))
    path = tmp_path_factory.mktemp("cg") / "gravity.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    return granpost.open_run(path)


@pytest.fixture(scope="module")
def periodic3d_run(tmp_path_factory):
    doc = dict(name="periodic-3d-small", dimension=3, box=[6.0, 6.0, 6.0], periodic=[True] * 3,
               particles=dict(count=60, diameter=1.0), restitution=0.8,
               initial=dict(kind="random", temperature=1.0, seed=2),
               time=dict(equilibrate=0.0, end=4.0, snapshot_every=0.1))
    path = tmp_path_factory.mktemp("cg") / "p3.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    return granpost.open_run(path)


# ------------------------------------------------------------------- fields
@pytest.mark.parametrize("cells", [(100, 100), (19, 19), (7, 3), (2, 2)])  # 0.2 to 10 diameters
def test_total_mass_every_grid_2d(walls_run, cells):
    ds = coarse_grain(walls_run, cells, "fields", kernel="both", snapshots=slice(0, None, 20))
    N = walls_run.scene.count
    np.testing.assert_allclose(cells_sum(ds.mass), N, rtol=1e-12)
    np.testing.assert_allclose(cells_sum(ds.mass_point), N, rtol=1e-12)
    np.testing.assert_allclose(cells_sum(ds.number), N, rtol=1e-12)
    # total momentum and kinetic energy agree between the kernels (same grains, every grain counted)
    np.testing.assert_allclose(cells_sum(ds.momentum), cells_sum(ds.momentum_point), atol=1e-10)
    np.testing.assert_allclose(cells_sum(ds.kinetic_energy), cells_sum(ds.kinetic_energy_point), rtol=1e-12)
    assert "potential_energy" not in ds and "no gravity" in ds.attrs["skipped"]


@pytest.mark.parametrize("cells", [(30, 30, 30), (6, 6, 6), (1, 2, 3)])
def test_total_mass_every_grid_3d(periodic3d_run, cells):
    ds = coarse_grain(periodic3d_run, cells, "fields", kernel="both", snapshots=slice(0, None, 10))
    np.testing.assert_allclose(cells_sum(ds.mass), 60, rtol=1e-12)
    np.testing.assert_allclose(cells_sum(ds.mass_point), 60, rtol=1e-12)


def test_centre_of_mass_smooth_across_periodic_wall(tmp_path):
    # one disc crossing the periodic wall at x = L: the point centre of mass jumps by L,
    # the volume one moves smoothly (4.5 vs 4.6)
    doc = dict(name="one-disc", dimension=2, box=[6.0, 6.0], periodic=[True, True],
               particles=dict(count=1, diameter=1.0), restitution=1.0,
               initial=dict(kind="explicit", positions=[[5.0, 3.0]], velocities=[[1.0, 0.0]]),
               time=dict(equilibrate=0.0, end=2.0, snapshot_every=0.05))
    path = tmp_path / "one.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    ds = coarse_grain(path, (6, 6), "fields")
    x = ds.center_of_mass.sel(component="x").values
    xp = ds.center_of_mass_point.sel(component="x").values
    assert np.max(np.abs(np.diff(xp))) > 5.0  # the jump
    # the volume one moves by V dt between snapshots, except when the disc straddles the wall,
    # where the part on the far side is counted near x = 0: smooth, |step| <= V dt + L * (dI/V)
    assert np.max(np.abs(np.diff(x))) < 6.0 * 0.05 * 2
    # and at every instant it is the mass-weighted mean of the parts where they lie
    t = ds.time.values
    xc = 5.0 + t
    ov = granpost.geometry.overlap_volume
    V = math.pi / 4
    expect = [(c * V - 6.0 * ov([c, 3.0], 0.5, [6.0, 0.0], [7.0, 6.0])) / V if c < 6.0  # part beyond L, near 0
              else ((c - 6.0) * V + 6.0 * ov([c - 6.0, 3.0], 0.5, [-1.0, 0.0], [0.0, 6.0])) / V  # part below 0, near L
              for c in xc]
    np.testing.assert_allclose(x, expect, atol=1e-12)


# ------------------------------------------------------------------ balance
def _check_exact(ds, names=("mass", "momentum", "energy"), suffix=""):
    for name in names:
        terms = [v for v in ds.data_vars if v.startswith(name + "_") and not v.endswith("_euler")
                 and not v.endswith("_residual")]
        scale = max(float(np.abs(ds[v]).max()) for v in terms)
        res = float(np.abs(ds[f"{name}_residual{suffix}"]).max())
        assert res <= EXACT * scale, (name, res, scale)


@pytest.mark.parametrize("cells", [(60, 60), (19, 19), (3, 2)])
def test_exact_residuals_walls_and_periodic_crossings(walls_run, cells):
    # 60 x 60: cells a third of a diameter (a grain spans up to 16 cells)
    ds = coarse_grain(walls_run, cells, "balance", snapshots=slice(0, 81))
    _check_exact(ds)
    assert float(np.abs(ds.momentum_wall).sum()) > 0 and float(np.abs(ds.momentum_collision).sum()) > 0
    # a sum over all cells of the mass flux vanishes (mass moves between cells only)
    np.testing.assert_allclose(cells_sum(ds.mass_flux), 0.0, atol=1e-10)


def test_exact_residuals_gravity(gravity_run):
    ds = coarse_grain(gravity_run, (6, 10), "balance", estimator="both")
    _check_exact(ds)
    # the impulse of gravity on the whole system is -N m g dt (the quadrature of a constant is exact)
    tot = cells_sum(ds.momentum_gravity.sel(component="y"))
    np.testing.assert_allclose(tot, -60 * 1.0 * 0.2, rtol=1e-12)
    # K and U separately (thesis 6.26): what gravity takes from K it gives to U, cell by cell
    _check_exact(ds, names=("potential_energy",))
    np.testing.assert_allclose(ds.potential_energy_gravity, -ds.energy_gravity, rtol=0, atol=1e-14)
    # the system's total energy changes only at the walls and in the (inelastic) collisions
    dE = cells_sum(ds.energy_change + ds.potential_energy_change)
    np.testing.assert_allclose(dE, cells_sum(ds.energy_wall + ds.energy_collision), atol=1e-10)
    assert "potential_energy" in coarse_grain(gravity_run, (6, 10), "fields", snapshots=slice(0, 2))


def test_exact_residuals_3d(periodic3d_run):
    ds = coarse_grain(periodic3d_run, (5, 5, 5), "balance", estimator="both")
    _check_exact(ds)
    assert "momentum_wall" not in ds and "no walls" in ds.attrs["skipped"]


def test_euler_residual_shrinks_like_dt(walls_run):
    # every k-th snapshot: dt = 0.1 ... 0.8.  At these dt a grain has about one to ten
    # collisions per interval (the regime of the thesis's figs. 4.13, 4.17, 4.20, where
    # the mean absolute error grows like dt); a log-log slope between 0.8 and 1.5 says
    # "like dt" rather than constant (0) or smooth-flight (2)
    dts, ers = [], []
    for k in (1, 2, 4, 8):
        ds = coarse_grain(walls_run, (19, 19), "balance", estimator="euler", snapshots=slice(0, None, k))
        dts.append(0.1 * k)
        ers.append(float(np.abs(ds.momentum_residual).mean()))
    slope = np.polyfit(np.log(dts), np.log(ers), 1)[0]
    assert np.all(np.diff(ers) > 0)
    assert 0.8 <= slope <= 1.5, (ers, slope)


def _explicit(tmp_path, name, pos, vel, box, alpha, dt, end):
    doc = dict(name=name, dimension=2, box=box, periodic=[True, True],
               particles=dict(count=len(pos), diameter=1.0), restitution=alpha,
               initial=dict(kind="explicit", positions=pos, velocities=vel),
               time=dict(equilibrate=0.0, end=end, snapshot_every=dt))
    path = tmp_path / f"{name}.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    return path


def test_thesis_single_disc_crossing(tmp_path):
    # thesis 2.9.1: a disc entering a cell, d(t) = R - V t; f_rho = d(delta I)/dt = g_rho = delta v.H
    R, V, dt = 0.5, 1.0, 0.05
    path = _explicit(tmp_path, "single", [[2.0, 1.5]], [[V, 0.0]], [6.0, 3.0], 1.0, dt, 0.5)
    ds = coarse_grain(path, (12, 1), ["fields", "balance"], estimator="both")
    delta = 1.0 / (math.pi * R * R)
    t = ds.time.values
    d = R - V * t
    I2c = R * R * (np.arccos(d / R) - d / R * np.sqrt(1 - (d / R) ** 2))
    cell = dict(cell_x=5, cell_y=0)  # [2.5, 3.0]
    np.testing.assert_allclose(ds.mass.isel(**cell), delta * I2c, atol=1e-13)
    g_rho = 2 * delta * V * np.sqrt(np.clip(V * t * (2 * R - V * t), 0, None))
    # the Euler flux of an interval is dt * g_rho(t_n)
    np.testing.assert_allclose(ds.mass_flux_euler.isel(**cell), dt * g_rho[:-1], atol=1e-13)
    # the exact flux integrates f_rho = g_rho over the interval
    np.testing.assert_allclose(ds.mass_flux.isel(**cell), np.diff(delta * I2c), atol=1e-13)


@pytest.mark.parametrize("alpha", [0.7, 1.0])
def test_thesis_two_disc_collision(tmp_path, alpha):
    # thesis 2.9.2-2.9.3, fig. 2.10/2.11: discs with velocities +-V meet when disc 1's centre
    # is on the wall at x = 4 of cell I = [4, 4 + R]; the interval (t' - dt, t'] holds the
    # collision.  The contact is put 1e-9 before t' so that it falls inside the interval
    # whatever the rounding of the contact time (an error of order 1e-9 in I).
    R, V, dt, eps = 0.5, 1.0, 0.25, 1e-9
    x1, x2 = 4.0 - V * dt, 5.0 + V * dt - 2 * V * eps
    path = _explicit(tmp_path, "two", [[x1, 2.0], [x2, 2.0]], [[V, 0.0], [-V, 0.0]], [8.0, 4.0], alpha, dt, 2 * dt)
    ds = coarse_grain(path, (16, 1), ["balance"]).isel(interval=0, cell_x=8, cell_y=0)
    delta = 1.0 / (math.pi * R * R)
    x = V * dt / R
    acos_term = math.acos(x) - x * math.sqrt(1 - x * x)
    f_p = -delta * V * R * R * (math.pi * alpha / 2 + acos_term)
    collision = -delta * V * math.pi * R * R * (alpha + 1) / 2
    flux = delta * V * R * R * (x * math.sqrt(1 - x * x) + math.asin(x))
    tol = 1e-7  # the 1e-9 offset times the size of H
    mx = ds.sel(component="x")
    assert float(mx.momentum_change) == pytest.approx(f_p, abs=tol)
    assert float(mx.momentum_collision) == pytest.approx(collision, abs=tol)
    assert float(mx.momentum_flux) == pytest.approx(flux, abs=tol)
    assert float(mx.momentum_collision + mx.momentum_flux) == pytest.approx(f_p, abs=tol)  # g_p = f_p
    f_E = delta * V * V * R * R / 2 * (math.pi * alpha**2 / 2 - math.acos(x) + x * math.sqrt(1 - x * x))
    assert float(ds.energy_change) == pytest.approx(f_E, abs=tol)
    assert float(ds.energy_collision) == pytest.approx(delta * (alpha**2 - 1) * V * V / 2 * math.pi * R * R / 2, abs=tol)
    assert float(ds.energy_collision + ds.energy_flux) == pytest.approx(f_E, abs=tol)  # g_E = f_E


# -------------------------------------------------------------- temperature
def test_T2_equals_wall_temperature_in_the_bulk(tmp_path):
    # elastic gas between two thermal walls at T = 1: equilibrium at T everywhere
    path = tmp_path / "eq.h5md"
    granpost.simulate("thermal-walls-300-equal-elastic", path, progress=False,
                      updates={"time.equilibrate": 50.0, "time.end": 450.0, "time.snapshot_every": 0.5,
                               "log_events": False})
    # statistical error from 8 blocks of 50 time units: the total kinetic energy (exchanged
    # with the walls) has an autocorrelation of 0.9 at 0.5, 0.1 at 10 and 0.05 at 40 time
    # units (measured on a 2000-unit run), so 50-unit blocks are close to independent
    blocks = [coarse_grain(path, (5, 5), "temperature", snapshots=slice(100 * b, 100 * (b + 1) + 1))
              for b in range(8)]
    bulk = dict(cell_y=slice(1, 4))  # away from the Knudsen layers at the walls
    per_block = np.array([float(b.T2.isel(**bulk).mean()) for b in blocks])
    mean, err = per_block.mean(), per_block.std(ddof=1) / math.sqrt(len(per_block))
    assert abs(mean - 1.0) < 3 * err, (mean, err)
    whole = coarse_grain(path, (5, 5), "temperature")
    assert not np.any(np.isnan(whole.T2)) and not np.any(np.isnan(whole.T1))
    assert whole.T2.attrs["units"] and whole.T2.attrs["long_name"]


def test_temperature_of_empty_instants(tmp_path):
    # a single disc: its cell is empty most of the time; empty instants add nothing
    path = _explicit(tmp_path, "lone", [[1.0, 1.0]], [[1.0, 0.5]], [6.0, 6.0], 1.0, 0.1, 20.0)
    ds = coarse_grain(path, (3, 3), "temperature", kernel="both")
    for v in ("T1", "T2", "T1_point", "T2_point"):
        assert not np.any(np.isnan(ds[v].values[ds.temperature_samples.values > 0]))
    # one grain: no fluctuation about its own cell mean
    np.testing.assert_allclose(ds.T1_point.where(ds.temperature_samples_point > 0), 0.0, atol=1e-12)


# ------------------------------------------------------------ chunks / output
def test_time_chunks_combine_to_the_whole(walls_run):
    q = "fields,balance,temperature"
    whole = coarse_grain(walls_run, (7, 7), q, estimator="both", kernel="both")
    parts = [coarse_grain(walls_run, (7, 7), q, estimator="both", kernel="both", snapshots=slice(a, b))
             for a, b in ((0, 71), (70, 150), (149, 201))]
    joined = combine(parts)
    assert set(joined.data_vars) == set(whole.data_vars)
    for v in whole.data_vars:
        np.testing.assert_allclose(joined[v].values, whole[v].values, rtol=1e-12, atol=1e-12, err_msg=v)


def _assert_same(a, b, single=()):
    """Equal to round-off: a split run sums the temperatures' accumulators and the kinetic
    energy chunk by chunk, a reordering of the same additions (relative 1e-16 per term, so
    1e-12 is a wide margin); a float32 variable in a file may then round to the neighbouring
    float32 (one ulp, 1.2e-7 relative)."""
    assert set(a.data_vars) == set(b.data_vars)
    for v in a.data_vars:
        x, y = a[v].values, b[v].values
        assert x.shape == y.shape, v
        if x.dtype.kind != "f":
            np.testing.assert_array_equal(x, y, err_msg=v)
            continue
        rtol = 2.4e-7 if v in single else 1e-12
        scale = float(np.nanmax(np.abs(x))) if np.isfinite(x).any() else 0.0
        np.testing.assert_allclose(y, x, rtol=rtol, atol=rtol * scale, equal_nan=True, err_msg=v)


def test_event_reads_stop_at_the_selections_last_snapshot(walls_run, monkeypatch):
    """The event reader reads ahead in chunks of 2^18 events, but never past the last snapshot
    of the selection (each time chunk of a run split in time is such a selection): every read
    ends at the selection's last event."""
    from granpost import CoarseGrain
    from granpost.coarse import eventlog

    ends = []
    load = eventlog.EventReader._load

    def recording(self, e0, e1):
        load(self, e0, e1)
        ends.append((self.b1, self.last))

    monkeypatch.setattr(eventlog.EventReader, "_load", recording)
    cg = CoarseGrain(walls_run, (5, 5), "fields,balance")
    counts = eventlog.EventReader(walls_run, cg.source.n, 2).counts
    for stop in (12, 40):
        ends.clear()
        cg.run(stop=stop, progress=False)
        assert ends and all(b1 == last == counts[stop - 1] for b1, last in ends)
    assert counts[39] < walls_run.n_events  # the whole log would have been one read before


def test_threads_split_the_run_in_time_and_give_the_one_thread_result(walls_run, tmp_path):
    from granpost import CoarseGrain

    q = "fields,balance,temperature,pressure,heat_flux,viscosity"
    cg = CoarseGrain(walls_run, (7, 7), q)
    sel = range(len(cg.source.times))
    assert len(cg._pieces(sel, 2, len(sel))) == 2 and len(cg._pieces(sel, 2, 30)) == 7
    one = cg.run(threads=1).results
    two = CoarseGrain(walls_run, (7, 7), q).run(threads=2).results
    _assert_same(one, two)
    assert two.attrs["snapshots"] == one.attrs["snapshots"] == f"0:{len(sel)}"
    np.testing.assert_allclose(two.attrs["kinetic_temperature"], one.attrs["kinetic_temperature"], rtol=1e-12)
    f1 = coarse_grain_to_netcdf(walls_run, tmp_path / "one.nc", (7, 7), q, chunk=30, threads=1)
    f2 = coarse_grain_to_netcdf(walls_run, tmp_path / "two.nc", (7, 7), q, chunk=30, threads=2)
    with xr.open_dataset(f1) as a, xr.open_dataset(f2) as b:
        _assert_same(a, b, single=[v for v in a.data_vars if a[v].dtype == np.float32])
        assert a.attrs["snapshots"] == b.attrs["snapshots"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.nc", "two.nc"]


def test_derived_variables_in_blocks_are_the_one_pass_values(walls_run, tmp_path, monkeypatch):
    """The derived step over a file runs a block of intervals at a time (derived.derived_blocks,
    docs/fields.md): each per-interval variable is computed interval by interval, so its blocks
    are the one-pass values to the bit; the per-cell means are sums over the blocks, a
    reordering of the same additions (1e-12 is a wide margin).  In the file the inputs are
    stored in float32: the derived variables then differ from the in-memory ones by the
    inputs' rounding, 2^-24 relative, over a few terms and one more rounding to float32
    (4e-7 of the variable's scale), and the means over intervals are summed in float64 (summed
    in float32 as stored, a long run's missed by 3e-6)."""
    import importlib

    dv = importlib.import_module("granpost.coarse.derived")  # the module (the package exports the function)
    q = "fields,balance,temperature,pressure,heat_flux,viscosity"
    ds = coarse_grain(walls_run, (7, 7), q)
    new = [v for v in dv.derived(ds, only_new=True).data_vars]
    parts = list(dv.derived_blocks(ds, block_bytes=40_000))
    rows = [r for r, _ in parts if r is not None]
    assert len(rows) > 5 and rows[0].start == 0 and rows[-1].stop == ds.sizes["interval"]
    assert all(a.stop == b.start for a, b in zip(rows, rows[1:]))
    joined = xr.merge([xr.concat([p for r, p in parts if r is not None], "interval"), parts[-1][1]],
                      combine_attrs="override")
    assert set(joined.data_vars) == set(new)
    for v in new:
        if "interval" in joined[v].dims:
            np.testing.assert_array_equal(joined[v].values, ds[v].values, err_msg=v)
    _assert_same(ds[new], joined)

    monkeypatch.setattr(dv, "BLOCK_BYTES", 40_000)
    out = coarse_grain_to_netcdf(walls_run, tmp_path / "blocks.nc", (7, 7), q, chunk=30)
    with xr.open_dataset(out) as f:
        for v in new:
            x, y = ds[v].values, f[v].values
            scale = float(np.nanmax(np.abs(x)))
            np.testing.assert_allclose(y, x, rtol=4e-7, atol=4e-7 * scale, equal_nan=True, err_msg=v)
            assert f[v].attrs.get("units") and f[v].attrs.get("long_name"), v
            if "interval" in f[v].dims:
                assert f[v].dtype == np.float32 and f[v].encoding["chunksizes"][0] > 1, v
        # the equation of state from the stored collisional tensors, summed in float64 as the
        # blocks sum them (a reordering: 1e-12)
        c = f["pressure_collisional_ik"].values.astype(float)
        pc = (c[..., 0, 0] + c[..., 1, 1]).sum(axis=0) / c.shape[0] / 2
        n = f["number_time_mean"].values / float(np.prod(f.attrs["cell_size"]))
        np.testing.assert_allclose(f["eos_ik"].values, 1.0 + pc / (n * f["T2"].values), rtol=1e-12)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_files_derived_variables_are_those_of_the_finished_file(walls_run, tmp_path, monkeypatch, threads):
    """to_netcdf derives from the written file a block of intervals at a time (here blocks of
    about 40 kB, a dozen) and adds every sum over intervals and snapshots row after row in
    time order (derived.Derivation): the file holds, to the bit, what deriving from the
    finished file in one block gives, for one thread and for two (the run cut in time
    pieces, joined)."""
    import importlib

    dv = importlib.import_module("granpost.coarse.derived")
    monkeypatch.setattr(dv, "BLOCK_BYTES", 40_000)
    q = "fields,balance,temperature,pressure,heat_flux,viscosity"
    out = coarse_grain_to_netcdf(walls_run, tmp_path / "f.nc", (7, 7), q, chunk=30, threads=threads)
    with xr.open_dataset(out) as f:
        f = f.load()
    assert len(dv._blocks(f, "interval", dv._INTERVAL_INPUTS, dv.BLOCK_BYTES)) > 5
    again = dv.derived(f, only_new=True)
    per_interval = [v for v in again.data_vars if "interval" in again[v].dims]
    assert {"pressure_total_ik", "p_thesis", "heat_flux_total", "pressure_kinetic_flow"} <= set(per_interval)
    assert {"eos_ik", "eta_d1_thesis", "eta_gk_unbiased_ik", "pressure_kinetic_flow_mean"} <= set(again.data_vars)
    for v in again.data_vars:
        np.testing.assert_array_equal(f[v].values, again[v].values.astype(f[v].dtype), err_msg=v)


def test_a_derivation_refuses_a_flow_that_is_not_the_runs(walls_run):
    """A Derivation forms the per-interval variables with the time-mean flow it is given: the
    per-cell step checks that it is the run's, and that every interval was added."""
    import importlib

    dv = importlib.import_module("granpost.coarse.derived")
    ds = coarse_grain(walls_run, (7, 7), "temperature,pressure", snapshots=slice(0, 21))
    der = dv.Derivation(ds.attrs, ds.sizes["interval"], ds.sizes["time"], ds["velocity_time_mean"] * 1.5)
    _, sums = der.intervals(ds[[k for k in dv._INTERVAL_INPUTS if k in ds]])
    der.add(sums)
    with pytest.raises(ValueError, match="velocity_time_mean"):
        der.cells(ds)
    short = dv.Derivation(ds.attrs, ds.sizes["interval"] + 1, ds.sizes["time"], ds["velocity_time_mean"])
    short.add(sums)
    with pytest.raises(ValueError, match="intervals: 20 of the run's 21"):
        short.cells(ds)


def test_cores_are_handed_out_first_come_first_served():
    """A split run's writing thread takes a core from its workers (analysis._Cores): a worker
    that gives its core back and asks again queues behind the thread already waiting, and no
    more threads than cores ever hold one."""
    import threading
    import time

    from granpost.coarse.analysis import _Cores

    cores, order = _Cores(1), []
    waiting = threading.Event()

    def writer():
        waiting.set()
        with cores:
            order.append("writer")

    with cores:
        t = threading.Thread(target=writer)
        t.start()
        waiting.wait()
        while not cores._waiting:  # the writer is queued before the worker lets go
            time.sleep(1e-3)
    with cores:  # the worker asks again at once
        order.append("worker")
    t.join()
    assert order == ["writer", "worker"]

    cores, lock, held, most = _Cores(2), threading.Lock(), [0], [0]

    def work():
        for _ in range(50):
            with cores:
                with lock:
                    held[0] += 1
                    most[0] = max(most[0], held[0])
                time.sleep(1e-4)
                with lock:
                    held[0] -= 1

    threads = [threading.Thread(target=work) for _ in range(5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert most[0] == 2 and held[0] == 0 and cores._free == 2


def test_netcdf_streaming_matches_memory(walls_run, tmp_path):
    q = ["fields", "balance", "temperature"]
    ds = coarse_grain(walls_run, (9, 9), q, snapshots=slice(0, 60))
    out = coarse_grain_to_netcdf(walls_run, tmp_path / "f.nc", (9, 9), q, snapshots=slice(0, 60), chunk=7)
    with xr.open_dataset(out) as f:
        assert set(f.data_vars) == set(ds.data_vars)
        for v in ds.data_vars:
            # cell fields per snapshot are stored in float32, balance terms, time means and system
            # series in float64
            # (docs/file-format.md): the file holds the value rounded once to its type
            single = ds[v].dims[:1] == ("time",) and "cell_x" in ds[v].dims
            assert f[v].dtype == (np.float32 if single and ds[v].dtype.kind == "f" else ds[v].dtype), v
            np.testing.assert_array_equal(f[v].values, ds[v].values.astype(f[v].dtype), err_msg=v)
            assert f[v].attrs.get("units") and f[v].attrs.get("long_name"), v
        assert f.attrs["estimator"] == "exact" and f.attrs["granpost_version"] == granpost.__version__
        assert f.cell_x.attrs["bounds"] == "cell_x_bounds"
        assert f.mass_residual.encoding.get("zlib")  # mostly zeros: compressed (netcdf.COMPRESS_MIN_RATIO)
    assert [p.name for p in tmp_path.iterdir()] == ["f.nc"]

def test_single_frame_steps_give_the_run_rows(walls_run):
    """The analysis object's per-snapshot step (``_prepare`` / ``_single_frame``): the first
    snapshot opens the selection and closes no interval; each later one gives the terms of the
    interval it closes, row for row those of the whole run."""
    from granpost.coarse import CoarseGrain

    q = "fields,balance,pressure"
    whole = coarse_grain(walls_run, (9, 9), q, snapshots=slice(0, 4))
    cg = CoarseGrain(walls_run, (9, 9), q)
    cg._prepare()
    frame, terms = cg._single_frame(0, True)
    assert terms is None and frame.pos.shape == (300, 2)
    for k in (1, 2, 3):
        _, terms = cg._single_frame(k, False)
        assert {"mass_change", "energy_residual", "pressure_collisional_ik"} <= set(terms)
        for name in ("mass_change", "momentum_flux", "pressure_collisional_ik"):
            np.testing.assert_array_equal(terms[name].reshape(whole[name].isel(interval=k - 1).shape),
                                          whole[name].isel(interval=k - 1).values, err_msg=name)


def test_netcdf_appends_hold_a_bounded_chunk_cache(walls_run, tmp_path, monkeypatch):
    """The file the chunks are appended to stays open for every append; with netCDF's default
    chunk cache (64 MB per variable) it held the whole output in memory until closed.  Every
    variable written by an append or by the derived step keeps a cache of
    ``netcdf.APPEND_CACHE_BYTES`` (:func:`test_netcdf_streaming_matches_memory` checks the
    file's values against memory)."""
    from granpost.coarse import netcdf

    caches = {}
    opened = netcdf._appending

    def spy(path):
        nc = opened(path)
        caches.update({k: v.get_var_chunk_cache()[0] for k, v in nc.variables.items()})
        return nc

    monkeypatch.setattr(netcdf, "_appending", spy)
    q = "fields,balance,temperature,pressure,heat_flux,viscosity"
    out = coarse_grain_to_netcdf(walls_run, tmp_path / "f.nc", (9, 9), q, snapshots=slice(0, 40), chunk=9)
    assert len(caches) > 30 and set(caches.values()) == {netcdf.APPEND_CACHE_BYTES}
    assert netcdf.APPEND_CACHE_BYTES < 64 << 20
    # the derived step creates its per-interval variables through _write_rows, with the same cache
    created = []
    write_rows = netcdf._write_rows

    def spy_rows(nc, part, rows, dim="interval"):
        write_rows(nc, part, rows, dim)
        created.extend(nc.variables[k].get_var_chunk_cache()[0] for k in part.data_vars)

    monkeypatch.setattr(netcdf, "_write_rows", spy_rows)
    coarse_grain_to_netcdf(walls_run, out, (9, 9), q, snapshots=slice(0, 40), chunk=9, overwrite=True)
    assert created and set(created) == {netcdf.APPEND_CACHE_BYTES}



# --------------------------------------------------------------- MDAnalysis
def _write_lammps_dump(path, run, frames, with_velocities=True):
    # the writer of tests/test_lammps_dump.py, with the box at the origin as MDAnalysis reads it
    from tests.test_lammps_dump import write_dump

    write_dump(path, run, frames, lo=(0.0, 0.0), shuffle=False,
               cols="id type x y z vx vy vz" if with_velocities else "id type x y z")


def test_mdanalysis_lammps_dump_gives_the_same_fields(walls_run, tmp_path):
    import MDAnalysis as mda

    dump = tmp_path / "d.lammpstrj"
    frames = [0, 5, 10, 15]
    _write_lammps_dump(dump, walls_run, frames)
    u = mda.Universe(str(dump), format="LAMMPSDUMP", dt=1.0)
    ds_u = coarse_grain(u, (19, 19), "fields", dimension=2, diameter=1.0, mass=1.0,
                        periodic=(True, False), box=walls_run.scene.box, kernel="both")
    ds_r = coarse_grain(walls_run, (19, 19), "fields", kernel="both").isel(time=frames)
    # MDAnalysis holds positions in float32: 1e-6 in a coordinate of 20 moves I by
    # at most |H| 1e-6 ~ 1e-6 and the mass of a cell (delta = 4/pi) by ~2e-6
    for v in ("mass", "number", "kinetic_energy", "mass_point"):
        np.testing.assert_allclose(ds_u[v].values, ds_r[v].values, atol=2e-5, err_msg=v)


def test_universe_without_velocities_or_balance(walls_run, tmp_path):
    import MDAnalysis as mda

    dump = tmp_path / "nov.lammpstrj"
    _write_lammps_dump(dump, walls_run, [0, 1], with_velocities=False)
    u = mda.Universe(str(dump), format="LAMMPSDUMP")
    with pytest.raises(CoarseGrainError, match="run: the trajectory has no velocities"):
        coarse_grain(u, (4, 4), "fields", dimension=2, diameter=1.0)
    dump2 = tmp_path / "v.lammpstrj"
    _write_lammps_dump(dump2, walls_run, [0, 1])
    u2 = mda.Universe(str(dump2), format="LAMMPSDUMP", dt=1.0)
    with pytest.raises(CoarseGrainError, match="'balance' needs the event log"):
        coarse_grain(u2, (4, 4), "balance", dimension=2, diameter=1.0)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("cells,match", [
    ((19,), "cells: the run is 2-D, so give 2 counts"),
    ((19, 19, 4), "give 2 counts"),
    ((0, 5), "cells: axis x needs at least one cell"),
    ((5, -1), "cells: axis y needs at least one cell"),
])
def test_bad_grid(walls_run, cells, match):
    with pytest.raises(CoarseGrainError, match=match):
        coarse_grain(walls_run, cells)


def test_bad_options(walls_run):
    with pytest.raises(CoarseGrainError, match="quantities: unknown quantity 'presure'"):
        coarse_grain(walls_run, (4, 4), ["fields", "presure"])
    with pytest.raises(CoarseGrainError, match="estimator: must be one of"):
        coarse_grain(walls_run, (4, 4), "balance", estimator="rk4")
    with pytest.raises(CoarseGrainError, match="kernel: must be one of"):
        coarse_grain(walls_run, (4, 4), kernel="gauss")
    with pytest.raises(CoarseGrainError, match="snapshots: selects no snapshot"):
        coarse_grain(walls_run, (4, 4), snapshots=slice(500, 600))


def _broken_copy(run, tmp_path, how):
    import shutil

    path = tmp_path / f"{how}.h5md"
    shutil.copy(run.path, path)
    with h5py.File(path, "r+") as f:
        ev = f["granpost/events"]
        if how == "truncated":
            n = ev["time"].shape[0]
            for k in ev:
                ev[k].resize(n // 2, axis=0)
        elif how == "order":
            t = ev["time"][:1000]
            t[500], t[501] = t[501], t[500] + 1.0
            ev["time"][:1000] = t
        elif how == "nan_time":
            t = ev["time"][:1000]
            t[700] = np.nan
            ev["time"][:1000] = t
        elif how == "index":
            i = ev["i"][:10]
            i[3] = 10_000
            ev["i"][:10] = i
        elif how == "velocity":
            v = ev["velocity_i_before"][:10]
            v[4] += 0.5
            ev["velocity_i_before"][:10] = v
    return path


@pytest.mark.parametrize("how,match", [
    ("truncated", "truncated log"),
    ("order", "out of time order at event"),
    ("nan_time", "event 700 has time nan"),
    ("index", "event 3 names particle"),
    ("velocity", "velocity before the event differs"),
])
def test_bad_event_log_leaves_no_file(walls_run, tmp_path, how, match):
    path = _broken_copy(walls_run, tmp_path, how)
    out = tmp_path / "out" / "f.nc"
    with pytest.raises(EventLogError, match=match):
        coarse_grain_to_netcdf(path, out, (5, 5), "fields,balance", chunk=4)
    assert not out.exists() and list(out.parent.iterdir()) == []


def test_balance_needs_the_log(tmp_path):
    path = tmp_path / "nolog.h5md"
    granpost.simulate("periodic-elastic-2d", path, progress=False,
                      updates={"time.end": 1.0, "time.equilibrate": 0.0, "log_events": False})
    with pytest.raises(CoarseGrainError, match="log_events: false"):
        coarse_grain(path, (4, 4), "balance")


def test_error_measures():
    a = xr.DataArray(np.array([[1.0, -2.0], [3.0, 4.0]]), dims=("interval", "cell_x"), attrs={"units": "u"})
    b = a + xr.DataArray(np.array([[0.5, 0.5], [-0.5, 0.5]]), dims=("interval", "cell_x"))
    e = error_measures(a, b)
    np.testing.assert_allclose(e.Er, [0.5, 0.5])
    np.testing.assert_allclose(e.ECM, [0.5, 0.5])
    # |a| - |b|: (1 - 1.5, 3 - 2.5) and (2 - 1.5, 4 - 4.5)
    np.testing.assert_allclose(e.Er2, [0.0, 0.0])
    assert float(e.Er_mean) == 0.5 and e.Er.attrs["units"] == "u"
    with pytest.raises(CoarseGrainError, match="dim: both series need"):
        error_measures(a, b, dim="time")


def test_kinetic_pressure_about_the_time_mean_flow_from_snapshots_alone(walls_run):
    """pressure_kinetic_flow_mean needs no event log: with trapezoid weights over the snapshots it
    is the interval mean of the log's pressure_kinetic_flow (the same linear combination of the
    same snapshot sums, round-off only); a Universe of the same run gets it too."""
    ds = coarse_grain(walls_run, (5, 5), "fields,temperature,pressure")
    a = ds.pressure_kinetic_flow.mean("interval")
    np.testing.assert_allclose(ds.pressure_kinetic_flow_mean.values, a.values, rtol=0, atol=1e-12)
    u = walls_run.to_universe()
    du = coarse_grain(u, (5, 5), "fields,temperature,pressure", dimension=2, periodic=walls_run.scene.periodic,
                      box=walls_run.scene.box, diameter=1.0)
    assert "pressure_kinetic_flow" not in du  # per interval: the log's
    # MDAnalysis's float32 positions: 1e-6 relative (as the fields above)
    np.testing.assert_allclose(du.pressure_kinetic_flow_mean.values, a.values, rtol=1e-5, atol=1e-5)
    assert float(du.p_kinetic_flow_mean.mean()) == pytest.approx(float(ds.p_kinetic_flow_mean.mean()), rel=1e-5)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("in_order", [True, False])
@pytest.mark.parametrize("elastic", [True, False])
def test_event_rows_kernel_matches_the_lexsort_reference(d, in_order, elastic):
    """``participants`` (the counting-sort kernel ``_kernels.flights.event_rows``) against
    ``naive.participants`` (concatenate, then ``np.lexsort`` by grain, time and event): random
    pair and wall events of a few grains, with ties in time (a grain in two events at one
    instant, and events of different grains at one instant) and, out of order, times shuffled
    (the kernel's stable insertion pass).  Rows are moved, never computed, but for the elastic
    velocity change, one division: the same bits."""
    from types import SimpleNamespace

    from granpost.coarse.eventlog import participants

    rng = np.random.default_rng(11 + d)
    n, E = 9, 240
    t = np.round(np.sort(rng.uniform(0.0, 2.0, E)), 1)  # ties
    if not in_order:
        rng.shuffle(t)
    i = rng.integers(0, n, E)
    j = (i + rng.integers(1, n, E)) % n
    wall = rng.random(E) < 0.3
    j[wall] = -rng.integers(1, 2 * d + 1, int(wall.sum()))
    ev = {"time": t, "i": i.astype(np.int32), "j": j.astype(np.int32)}
    for k in ("position_i", "position_j", "velocity_i_before", "velocity_i_after", "velocity_j_before",
              "velocity_j_after"):
        ev[k] = rng.normal(size=(E, d))
        if k.endswith("_j") or "_j_" in k:
            ev[k][wall] = np.nan
    mass = rng.uniform(0.5, 2.0, n)
    dpi_el = rng.normal(size=(int((~wall).sum()), d)) if elastic else None
    got = participants(ev, d, SimpleNamespace(dpi_el=dpi_el) if elastic else None, mass)
    ref = naive.participants(ev, d, dpi_el, mass)
    assert got.size == ref["time"].size == E + int((~wall).sum())
    for key, val in ref.items():
        np.testing.assert_array_equal(getattr(got, key), val, err_msg=key)
    assert got.particle.dtype == np.int64 and got.wall.dtype == np.int64


@pytest.mark.parametrize("d", [2, 3])
def test_pair_collisions_kernel_matches_the_event_by_event_reference(d):
    """``pair_collisions`` (one pass, ``_kernels.flights.pair_columns``) against
    ``naive.pair_collisions``: random pair and wall events of unequal grains in a box periodic
    on every axis but the last, with separations across the periodic edges.  The rows, the
    contact positions, the velocities, ``r_ij`` and ``Δp_i`` are moved or formed by the same
    operations: equal to the bit.  ``Δp_el`` is a dot product and a division: its error is a
    few ulps of ``2 μ |v_j - v_i|``, its largest possible size; 8 ulps of it are allowed."""
    from granpost.coarse.eventlog import pair_collisions

    rng = np.random.default_rng(5 + d)
    n, E = 12, 400
    box = np.array([4.0, 5.0, 6.0][:d])
    periodic = [True] * (d - 1) + [False]
    i = rng.integers(0, n, E)
    j = (i + rng.integers(1, n, E)) % n
    wall = rng.random(E) < 0.25
    j[wall] = -rng.integers(1, 2 * d + 1, int(wall.sum()))
    ev = {"time": np.sort(rng.uniform(0, 1, E)), "i": i.astype(np.int32), "j": j.astype(np.int32)}
    ev["position_i"] = rng.uniform(0, 1, (E, d)) * box
    # contacts across the periodic edges as well as inside the box: r_j = r_i - r_ij, wrapped
    sep = rng.normal(size=(E, d))
    sep *= 1.0 / np.linalg.norm(sep, axis=1)[:, None]
    pj = ev["position_i"] - sep
    for ax in range(d - 1):
        pj[:, ax] %= box[ax]
    ev["position_j"] = pj
    for k in ("velocity_i_before", "velocity_i_after", "velocity_j_before", "velocity_j_after"):
        ev[k] = rng.normal(size=(E, d))
    for k in ("position_j", "velocity_j_before", "velocity_j_after"):
        ev[k][wall] = np.nan
    mass = rng.uniform(0.5, 2.0, n)
    got = pair_collisions(ev, d, box, periodic, mass)
    ref = naive.pair_collisions(ev, d, box, periodic, mass)
    assert got.n == int((~wall).sum())
    assert np.max(np.abs(np.abs(got.rij) - np.abs(sep[~wall]))) < 1e-12  # the minimum image is the contact
    for key in ("i", "j", "ri", "rj", "rij", "dpi", "vib", "via", "vjb", "vja"):
        np.testing.assert_array_equal(getattr(got, key), ref[key], err_msg=key)
    mu = mass[ref["i"]] * mass[ref["j"]] / (mass[ref["i"]] + mass[ref["j"]])
    scale = 2.0 * mu * np.linalg.norm(ref["vjb"] - ref["vib"], axis=1)
    assert np.all(np.abs(got.dpi_el - ref["dpi_el"]) <= 8 * np.finfo(float).eps * scale[:, None])
    assert got.i.dtype == got.j.dtype == np.int64


@pytest.mark.parametrize("g", [0.0, 1.3])
def test_chain_kernel_matches_the_row_by_row_reference(g):
    """The flights kernel against ``naive.chain_rows``: flights consistent with free flight
    under gravity ``g`` along y (x periodic), with one row's velocity and a later row's
    position put off; the kernel must give the same flights and name those two rows."""
    from granpost._kernels.flights import chain_rows

    rng = np.random.default_rng(7)
    n, d, box, periodic = 5, 2, np.array([3.0, 50.0]), np.array([True, False])
    a_t = np.zeros(n)
    a_pos, a_vel = rng.uniform(0, 3, (n, d)), rng.normal(size=(n, d))
    p, t, pos, vb, va = [], [], [], [], []
    for q in range(n):  # each grain's events: flights from the snapshot on, kicked at each
        r, v, tq = a_pos[q].copy(), a_vel[q].copy(), 0.0
        for s in np.sort(rng.uniform(0, 1, 4)):
            dt = s - tq
            r = r + v * dt
            r[1] -= 0.5 * g * dt * dt
            v = v.copy()
            v[1] -= g * dt
            r[0] %= box[0]  # the log wraps positions on the periodic axis
            p.append(q), t.append(s), pos.append(r.copy()), vb.append(v.copy())
            v = v + rng.normal(size=d)
            va.append(v.copy())
            tq = s
    p, t, pos, vb, va = map(np.array, (p, t, pos, vb, va))
    vb[6, 1] += 1e-3  # grain 1's third event: a velocity off
    pos[13, 0] += 1e-3  # grain 3's second event: a position off
    tol = 1e-9
    m = p.size
    out = [np.empty(m), np.empty((m, d)), np.empty((m, d))]
    last = [np.full(n, -1.0), np.zeros((n, d)), np.zeros((n, d))]
    bad, off = np.empty(2, np.int64), np.empty(2)
    chain_rows(p, t, pos, vb, va, a_t, a_pos, a_vel, g, box, periodic, tol, tol, *out, *last, bad, off)
    ref_t, ref_r, ref_v, ref_last, ref_bad = naive.chain_rows(p, t, pos, vb, va, a_t, a_pos, a_vel, g, box, periodic,
                                                              tol, tol)
    assert bad.tolist() == ref_bad == [6, 13]
    # the two offsets are the perturbations, to round-off of the flights (about 1e-15)
    assert off[0] == pytest.approx(1e-3, rel=1e-9) and off[1] == pytest.approx(1e-3, rel=1e-9)
    np.testing.assert_array_equal(out[0], ref_t)
    np.testing.assert_array_equal(out[1], ref_r)
    np.testing.assert_array_equal(out[2], ref_v)
    for q, k in ref_last.items():
        assert last[0][q] == t[k] and np.array_equal(last[1][q], pos[k]) and np.array_equal(last[2][q], va[k])


def test_keep_freed_memory_is_set_once_and_can_be_declined():
    """granpost/_allocator.py: glibc's thresholds and its arena limit are set (mallopt returns 1
    for each) unless GRANPOST_KEEP_FREED_MEMORY=0; each in a fresh process (the setting is once
    per process)."""
    import platform
    import subprocess
    import sys

    code = "from granpost._allocator import keep_freed_memory as k; print(k(), k())"
    for value, expected in (("1", platform.libc_ver()[0] == "glibc"), ("0", False)):
        env = dict(os.environ, GRANPOST_KEEP_FREED_MEMORY=value)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert out.stdout.split() == [str(expected)] * 2, (value, out.stdout, out.stderr)
