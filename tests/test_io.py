"""Run files (granpost/io/): contents, the reader, MDAnalysis."""

import numpy as np
import pytest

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
