"""Run files (granpost/io/): contents, the reader, MDAnalysis."""

import numpy as np
import pytest
import granpost

from granpost.io import open_run


def test_run_file_contents(small_run):
    out, summary = small_run
    run = open_run(out)
    assert run.complete
    assert run.scene.count == 100
    snap = run.snapshots
    assert snap.position.shape == (21, 100, 2)
    assert snap.velocity.dims == ("time", "particle", "component")
    np.testing.assert_allclose(snap.time.values, 5.0 + 0.1 * np.arange(21), atol=1e-12)
    ev = run.events
    assert ev.sizes["event"] == summary.n_collisions + summary.n_wall_events
    assert run.n_collisions == summary.n_collisions > 0
    assert run.n_wall_events == summary.n_wall_events > 0
    t = ev.time.values
    assert np.all(np.diff(t) >= 0)
    assert t[0] >= 5.0 and t[-1] <= 7.0
    walls = ev.j.values < 0
    assert set(np.unique(ev.j.values[walls])) <= {-3, -4}
    assert np.isnan(ev.position_j.values[walls]).all()
    # positions stay in the box; walls keep centres a radius away
    pos = snap.position.values
    assert pos[..., 0].min() >= 0 and pos[..., 0].max() < 20
    assert pos[..., 1].min() >= 0.5 - 1e-12 and pos[..., 1].max() <= 19.5 + 1e-12
    chunks = list(run.iter_events(chunk=1000))
    assert sum(c.sizes["event"] for c in chunks) == ev.sizes["event"]
    np.testing.assert_array_equal(chunks[-1].i.values, ev.i.values[-chunks[-1].sizes["event"]:])


def test_mdanalysis_reads_the_run(small_run):
    import MDAnalysis as mda

    out = small_run[0]
    run = open_run(out)
    u = run.to_universe()
    assert len(u.atoms) == 100
    assert u.trajectory.n_frames == 21
    u.trajectory[3]
    np.testing.assert_allclose(u.atoms.positions[:, :2], run.snapshots.position[3].values,
                               rtol=1e-6)  # MDAnalysis keeps float32 positions
    np.testing.assert_allclose(u.atoms.positions[:, 2], 0.0)
    u2 = mda.Universe(str(out))
    u2.trajectory[3]
    np.testing.assert_allclose(u2.atoms.velocities[:, :2], run.snapshots.velocity[3].values,
                               rtol=1e-5)
    assert u2.trajectory.ts.time == pytest.approx(5.3)


def test_single_precision_snapshots(tmp_path):
    """snapshot_precision: float32 stores the snapshots in 4 bytes (the log stays float64); the
    exact balance then closes to the rounding of the stored states instead of to 1e-15."""
    import h5py
    import warnings

    sc = granpost.load_scene("thermal-walls-300").with_updates(
        {"snapshot_precision": "float32", "time.equilibrate": 2.0, "time.end": 7.0})
    out = tmp_path / "single.h5md"
    granpost.simulate(sc, out, progress=False)
    with h5py.File(out) as f:
        assert f["particles/trajectory/position/value"].dtype == np.float32
        assert f["particles/trajectory/velocity/value"].dtype == np.float32
        assert f["granpost/events/position_i"].dtype == np.float64
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = granpost.coarse_grain(out, (19, 19), "fields,balance")
    assert float(ds.mass.sum("cell_x").sum("cell_y").isel(time=0)) == pytest.approx(300, rel=1e-10)
    # a stored position is off by at most eps32 L / 2 = 1.2e-6 (L = 20), which moves a grain's
    # I_c by at most 2R times that and its v I_c by |v| times it (|v| < 10 here), a velocity by
    # eps32 |v| / 2: a few grains per cell keep the momentum residual below 1e-4 and the energy
    # residual (|v|^2/2 instead of |v|) below 1e-3, where float64 snapshots give 1e-14
    assert float(np.abs(ds.momentum_residual).max()) < 1e-4
    assert float(np.abs(ds.energy_residual).max()) < 1e-3
    with pytest.raises(granpost.SceneError, match="snapshot_precision: must be float64 or float32"):
        sc.with_updates({"snapshot_precision": "half"})
