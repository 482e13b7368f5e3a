"""simulate(): run files, the reader, MDAnalysis, equations of state, restart."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr

import granpost
from granpost import Scene
from granpost.io import open_run
from granpost.generate import checkpoint_path
from tests import naive
from tests.conftest import periodic_scene

ROOT = Path(__file__).resolve().parents[1]


def test_snapshot_velocities_match_event_log(small_run):
    """Between events a particle flies freely: the log and the snapshots agree."""
    run = open_run(small_run[0])
    ev = run.events.load()
    snap = run.snapshots
    t1 = float(snap.time[10])
    before = ev.time.values <= t1
    last_v = {}
    for i, j, va, vb in zip(ev.i.values[before], ev.j.values[before],
                            ev.velocity_i_after.values[before], ev.velocity_j_after.values[before]):
        last_v[i] = va
        if j >= 0:
            last_v[j] = vb
    v_snap = snap.velocity.isel(time=10).values
    for i, v in last_v.items():
        np.testing.assert_array_equal(v_snap[i], v)


@pytest.mark.parametrize("d, phi, eos, n, end", [
    (2, 0.3, naive.henderson, 1000, 60.0),
    (2, 0.5, naive.henderson, 1000, 40.0),
    (3, 0.3, naive.carnahan_starling, 1000, 40.0),
])
def test_virial_equation_of_state(tmp_path, d, phi, eos, n, end):
    sc = periodic_scene(d, n, phi, end=end, dt=1.0, log=False,
                        time=dict(equilibrate=10.0, end=end, snapshot_every=1.0))
    s = granpost.simulate(sc, tmp_path / "eos.h5md", progress=False)
    # Henderson's and Carnahan-Starling's forms are within 0.5 % of simulation data
    # at these densities; ~1e6 collisions give a statistical error near 0.3 %
    assert s.compressibility == pytest.approx(eos(phi), rel=0.015)


def _run_cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "granpost", *args], cwd=ROOT,
                          capture_output=True, text=True, **kw)


def test_killed_run_is_readable_and_resumes_identically(tmp_path):
    """SIGKILL a run, read what it left, resume: the events equal an uninterrupted run."""
    scene = dict(
        name="restart", dimension=2, box=[20.0, 20.0], periodic=[True, False],
        particles=dict(count=200, diameter=1.0), restitution=0.95,
        walls=dict(y_low=dict(kind="thermal", temperature=1.0),
                   y_high=dict(kind="thermal", temperature=3.0, tangential="diffusive")),
        initial=dict(kind="lattice", temperature=1.0, seed=7),
        time=dict(equilibrate=1.0, end=401.0, snapshot_every=0.5, checkpoint_every=20.0))
    path = tmp_path / "restart.yaml"
    import yaml

    path.write_text(yaml.safe_dump(scene))
    full = tmp_path / "full.h5md"
    granpost.simulate(Scene.from_yaml(path), full, progress=False)

    part = tmp_path / "part.h5md"
    ck = checkpoint_path(part)
    # a checkpoint at every time.checkpoint_every (by default they wait a minute of wall clock)
    env = dict(os.environ, GRANPOST_CHECKPOINT_SECONDS="0")
    proc = subprocess.Popen([sys.executable, "-m", "granpost", "simulate", str(path), "--out",
                             str(part), "--quiet"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=env)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            if ck.exists() and int(np.load(ck)["snapshot"][0]) >= 200:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the run wrote no second checkpoint in time")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    run = open_run(part)
    assert not run.complete
    assert run.n_snapshots >= 1
    ev_part = run.events.time.values  # readable up to the last flush
    assert np.all(np.diff(ev_part) >= 0)

    res = _run_cli(["simulate", str(path), "--out", str(part), "--resume", "--quiet"])
    assert res.returncode == 0, res.stderr
    assert not ck.exists()
    a, b = open_run(full), open_run(part)
    assert b.complete
    with h5py.File(full) as fa, h5py.File(part) as fb:
        for name in fa["granpost/events"]:
            np.testing.assert_array_equal(fa["granpost/events"][name][:],
                                          fb["granpost/events"][name][:])
        np.testing.assert_array_equal(fa["particles/trajectory/position/value"][:],
                                      fb["particles/trajectory/position/value"][:])
    assert a.n_collisions == b.n_collisions


def test_event_log_written_incrementally_and_resumable_twice(tmp_path):
    """The writer takes whole chunk buffers and partial ones at checkpoints (only the new
    events are written). A resumed file holds all of its checkpoint's events at once, so a
    run killed again before its next checkpoint can be resumed from the same checkpoint."""
    from granpost.io import _EVENT_CHUNK, EVENT_FIELDS, RunWriter

    sc = periodic_scene(2, 10, 0.3)
    rng = np.random.default_rng(0)
    total = _EVENT_CHUNK + 5000

    def events(a, b):
        return {"time": np.arange(a, b, dtype=float), "i": np.arange(a, b) % 10,
                "j": (np.arange(a, b) + 1) % 10,
                **{k: rng.normal(size=(b - a, 2)) for k in EVENT_FIELDS[3:]}}

    log = events(0, total)
    path = tmp_path / "w.h5md"
    w = RunWriter(path, sc)
    w.add_snapshot(0.0, np.zeros((10, 2)), np.zeros((10, 2)), 0)
    first = {k: v[:_EVENT_CHUNK] for k, v in log.items()}
    for upto in (1000, 30000, _EVENT_CHUNK - 1):  # checkpoints inside the first chunk
        w.write_partial({k: v[:upto] for k, v in first.items()})
        w.sync()
    w.add_events(first)  # the full buffer: only its last event is new
    w.write_partial({k: v[_EVENT_CHUNK:] for k, v in log.items()})
    w.sync()
    counts = (w.n_frames, w.n_events)
    w.close()
    assert counts == (1, total)
    for _ in range(2):  # resume, and resume again without writing anything
        w = RunWriter(path, sc, resume_counts=counts)
        assert len(w.resume_tail["time"]) == total - _EVENT_CHUNK
        w.close()
        with h5py.File(path) as f:
            for k in EVENT_FIELDS:
                stored = f["granpost/events"][k][:]
                np.testing.assert_array_equal(stored, log[k].astype(stored.dtype))


def test_event_indices_keep_every_bit_and_lzf_files_read_as_before(tmp_path, monkeypatch):
    """``i`` and ``j`` go through HDF5's integer scale-offset filter (each chunk packed to the
    bits its range needs): indices over the whole int32 range, wall ids and a chunk of one
    value come back exact through partial writes (checkpoints rewrite the chunk they end in).
    A run written with the former lzf filter on time, i and j reads the same events and
    coarse-grains to the same fields."""
    from granpost.io import _EVENT_CHUNK, EVENT_FIELDS, RunWriter
    import granpost.io.writer as writer_module

    sc = periodic_scene(2, 10, 0.3)
    rng = np.random.default_rng(1)
    total = _EVENT_CHUNK + 9000
    big = np.iinfo(np.int32)
    i = rng.integers(big.min, big.max, total, endpoint=True).astype(np.int32)
    i[:8192] = 7  # one whole chunk of a single value: zero bits per entry
    i[8192:8200] = [big.min, big.max, 0, -1, 1, big.max, big.min, 0]
    j = np.where(rng.random(total) < 0.1, -rng.integers(1, 7, total), rng.integers(0, 256000, total)).astype(np.int32)
    log = {"time": np.cumsum(rng.random(total)), "i": i, "j": j,
           **{k: rng.normal(size=(total, 2)) for k in EVENT_FIELDS[3:]}}
    path = tmp_path / "w.h5md"
    w = RunWriter(path, sc)
    w.add_snapshot(0.0, np.zeros((10, 2)), np.zeros((10, 2)), 0)
    for upto in (1, 5000, 8191, 8193, _EVENT_CHUNK - 1):
        w.write_partial({k: v[:upto] for k, v in log.items()})
        w.sync()
    w.add_events({k: v[:_EVENT_CHUNK] for k, v in log.items()})
    w.write_partial({k: v[_EVENT_CHUNK:] for k, v in log.items()})
    w.close()
    with h5py.File(path) as f:
        ev = f["granpost/events"]
        assert ev["i"].scaleoffset == 0 and ev["time"].compression is None  # the filters in use
        for k in EVENT_FIELDS:
            np.testing.assert_array_equal(ev[k][:], log[k])

    scene = granpost.load_scene("thermal-walls-300")
    upd = {"time.equilibrate": 0.0, "time.end": 3.0}
    granpost.simulate(scene, tmp_path / "new.h5md", updates=upd, progress=False)
    lzf = dict(compression="lzf", shuffle=True)
    monkeypatch.setattr(writer_module, "_EVENT_COMPRESSION",
                        {k: ({} if k in EVENT_FIELDS[3:] else lzf) for k in EVENT_FIELDS})
    granpost.simulate(scene, tmp_path / "old.h5md", updates=upd, progress=False)
    with h5py.File(tmp_path / "old.h5md") as f:
        assert f["granpost/events/i"].compression == "lzf"
    new, old = granpost.open_run(tmp_path / "new.h5md"), granpost.open_run(tmp_path / "old.h5md")
    assert new.n_events > 1000
    xr.testing.assert_identical(new.events.load(), old.events.load())
    xr.testing.assert_equal(granpost.coarse_grain(new, (4, 4), "fields,balance"),
                            granpost.coarse_grain(old, (4, 4), "fields,balance"))


def test_whole_buffers_written_after_checkpoints_rewrite_their_chunks_in_place(tmp_path):
    """A full log buffer goes to the file chunk by chunk (HDF5's direct chunk write for the
    unfiltered fields), also when checkpoints already wrote part of it: the events read back
    exact, and the chunks written twice take no new space (a second copy of a chunk would
    add at least one vector chunk, 16 384 x 3 float64, to the file)."""
    from granpost.io import _EVENT_CHUNK, EVENT_FIELDS, RunWriter

    sc = granpost.load_scene("periodic-elastic-3d")
    rng = np.random.default_rng(3)
    total = 3 * _EVENT_CHUNK
    log = {"time": np.cumsum(rng.random(total)), "i": rng.integers(0, sc.count, total),
           "j": rng.integers(-6, sc.count, total), **{k: rng.normal(size=(total, 3)) for k in EVENT_FIELDS[3:]}}
    sizes = {}
    for partial in (False, True):
        path = tmp_path / f"p{partial}.h5md"
        w = RunWriter(path, sc)
        w.add_snapshot(0.0, np.zeros((sc.count, 3)), np.zeros((sc.count, 3)), 0)
        for b in range(3):
            e0 = b * _EVENT_CHUNK
            for upto in ((1, 8192, 9000) if partial else ()):
                w.write_partial({k: v[e0:e0 + upto] for k, v in log.items()})
                w.sync()
            w.add_events({k: v[e0:e0 + _EVENT_CHUNK] for k, v in log.items()})
        w.close()
        with h5py.File(path) as f:
            for k in EVENT_FIELDS:
                np.testing.assert_array_equal(f["granpost/events"][k][:], log[k])
        sizes[partial] = path.stat().st_size
    assert abs(sizes[True] - sizes[False]) < _EVENT_CHUNK * 3 * 8, sizes


def test_checkpoints_by_wall_clock_do_not_change_the_run(tmp_path, monkeypatch):
    """The lists are rebuilt at every time.checkpoint_every whether or not a checkpoint is
    saved there, so the wall-clock policy (a checkpoint a minute) cannot change the events."""
    sc = granpost.load_scene("thermal-walls-300")
    upd = {"time.equilibrate": 1.0, "time.end": 11.0, "time.checkpoint_every": 0.5}
    logs = []
    for seconds in ("0", "1e9"):
        monkeypatch.setenv("GRANPOST_CHECKPOINT_SECONDS", seconds)
        out = tmp_path / f"ck{seconds}.h5md"
        granpost.simulate(sc, out, updates=upd, progress=False)
        with h5py.File(out) as f:
            logs.append({k: f["granpost/events"][k][:] for k in f["granpost/events"]})
    assert logs[0]["time"].size > 1000
    for k in logs[0]:
        np.testing.assert_array_equal(logs[0][k], logs[1][k])
    monkeypatch.setenv("GRANPOST_CHECKPOINT_SECONDS", "soon")
    with pytest.raises(ValueError, match="GRANPOST_CHECKPOINT_SECONDS: expected a number"):
        granpost.simulate(sc, tmp_path / "bad.h5md", updates=upd, progress=False)


def test_a_renumbering_run_logs_the_particles_own_numbers(tmp_path, monkeypatch):
    """Renumbered at every rebuild (forced here: RENUMBER_MIN = 0), a run's log and snapshots
    still speak of each particle by its own number: every logged velocity is the one the next
    snapshot holds, and the event log rebuilds every snapshot from the one before (the
    coarse-graining's chain check) with an exact balance that closes."""
    import granpost.engine

    monkeypatch.setattr(granpost.engine, "RENUMBER_MIN", 0)
    monkeypatch.setenv("GRANPOST_CHECKPOINT_SECONDS", "0")  # a checkpoint, with its partial log, at each
    out = tmp_path / "renumbered.h5md"
    granpost.simulate("thermal-walls-300", out, progress=False,
                      updates={"time.equilibrate": 2.0, "time.end": 6.0,
                               "time.checkpoint_every": 0.5})
    run = open_run(out)
    ev = run.events.load()
    snap = run.snapshots
    assert ev.time.size > 2000
    k = snap.sizes["time"] - 1
    last_v = {}
    for i, j, va, vb in zip(ev.i.values, ev.j.values, ev.velocity_i_after.values, ev.velocity_j_after.values):
        last_v[i] = va
        if j >= 0:
            last_v[j] = vb
    v_snap = snap.velocity.isel(time=k).values
    assert len(last_v) == 300
    for i, v in last_v.items():
        np.testing.assert_array_equal(v_snap[i], v)
    ds = granpost.coarse_grain(out, (5, 5), "fields,balance")
    # the exact balance closes to round-off of the masses moved (docs/fields.md)
    assert float(np.abs(ds.mass_residual).max()) < 1e-10
