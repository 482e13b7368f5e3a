"""Faults a user or a machine can cause: each gets a clear error or a bounded, correct run.

So far: outputs never clobbered (an input, an existing file, a killed run, two writers),
files written with the user's umask, grains outside the walls, bad particle data and grids.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import granpost
from granpost import OutputError
from granpost._files import WriterLock
from granpost.coarse import CoarseGrainError

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(300)  # none of these may hang

UPDATES = {"time.equilibrate": 2.0, "time.end": 3.0, "particles.count": 60}


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("faults") / "run.h5md"
    granpost.simulate("thermal-walls-300", path, progress=False, updates=UPDATES)
    return path


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "granpost", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True)


def test_coarse_grain_refuses_to_write_over_its_run(run_file, tmp_path):
    run = tmp_path / "run.h5md"
    shutil.copy(run_file, run)
    before = run.read_bytes()
    res = _cli("coarse-grain", run, "--cells", 4, 4, "--out", run, "--quiet")
    assert res.returncode == 2 and "is an input of this command" in res.stderr
    assert run.read_bytes() == before
    with pytest.raises(OutputError, match="is an input"):
        granpost.coarse_grain_to_netcdf(run, run, (4, 4), overwrite=True)


def test_existing_outputs_need_overwrite(run_file, tmp_path):
    out = tmp_path / "f.nc"
    granpost.coarse_grain_to_netcdf(run_file, out, (4, 4))
    stamp = out.stat().st_mtime_ns
    with pytest.raises(OutputError, match="exists; pass --overwrite"):
        granpost.coarse_grain_to_netcdf(run_file, out, (4, 4))
    assert out.stat().st_mtime_ns == stamp
    granpost.coarse_grain_to_netcdf(run_file, out, (5, 5), overwrite=True)
    import xarray as xr

    with xr.open_dataset(out) as ds:
        assert ds.sizes["cell_x"] == 5
    res = _cli("simulate", "thermal-walls-300", "--out", run_file, "--quiet", *sum((["--set", f"{k}={v}"]
                                                                                     for k, v in UPDATES.items()), []))
    assert res.returncode == 2 and "exists; pass --overwrite" in res.stderr


def test_simulate_refuses_to_write_over_its_scene(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text(granpost.load_scene("few-discs-12").to_yaml())
    text = scene.read_text()
    with pytest.raises(OutputError, match="is an input"):
        granpost.simulate(scene, scene, progress=False, overwrite=True)
    assert scene.read_text() == text


def test_killed_run_needs_resume_or_overwrite(run_file, tmp_path):
    out = tmp_path / "killed.h5md"
    shutil.copy(run_file, out)
    out.with_name(out.name + ".ckpt").write_bytes(b"checkpoint")  # what a killed run leaves
    with pytest.raises(OutputError, match="--resume to continue it"):
        granpost.simulate("thermal-walls-300", out, progress=False, updates=UPDATES)
    assert out.read_bytes() == run_file.read_bytes()


def test_a_second_writer_fails_at_once_naming_the_first(tmp_path):
    out = tmp_path / "busy.h5md"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from granpost._files import WriterLock;"
                               f"WriterLock({str(out)!r}).acquire(); print('held', flush=True); time.sleep(60)"],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match=f"being written by process {holder.pid}"):
            granpost.simulate("few-discs-12", out, progress=False, updates={"time.end": 101.0})
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale and is taken over
    granpost.simulate("few-discs-12", out, progress=False, updates={"time.equilibrate": 1.0, "time.end": 2.0})
    assert out.exists() and not out.with_name(out.name + ".lock").exists()


def test_outputs_have_the_users_permissions(run_file, tmp_path):
    old = os.umask(0o022)
    try:
        nc = granpost.coarse_grain_to_netcdf(run_file, tmp_path / "p.nc", (4, 4))
        lock = WriterLock(tmp_path / "x").acquire()
        lock.release()
    finally:
        os.umask(old)
    assert nc.stat().st_mode & 0o777 == 0o644


def test_a_grain_beyond_a_wall_is_refused_in_a_run_file(run_file, tmp_path):
    bad = tmp_path / "flipped.h5md"
    shutil.copy(run_file, bad)
    with h5py.File(bad, "r+") as f:
        f["particles/trajectory/position/value"][3, 7, 1] = -2.0  # y is a wall axis
    with pytest.raises(CoarseGrainError, match=r"snapshot 3: 1 grain\(s\) reach beyond the walls of axis y"):
        granpost.coarse_grain(bad, (4, 4), "fields")


def test_an_error_in_a_time_chunk_of_a_split_run_reaches_the_caller(tmp_path):
    """With threads=2 the run is cut in time chunks; a bad snapshot in the last chunk still
    stops the call with its own message, and the netCDF output is not left behind."""
    bad = tmp_path / "late.h5md"
    granpost.simulate("thermal-walls-300", bad, progress=False, updates=dict(UPDATES, **{"time.end": 22.0}))
    sel = range(granpost.open_run(bad).n_snapshots)
    assert len(granpost.CoarseGrain(bad, (4, 4), "fields")._pieces(sel, 2, len(sel))) == 2
    with h5py.File(bad, "r+") as f:
        k = f["particles/trajectory/position/value"].shape[0] - 2
        f["particles/trajectory/position/value"][k, 7, 1] = -2.0
    with pytest.raises(CoarseGrainError, match=rf"snapshot {k}: 1 grain\(s\) reach beyond the walls"):
        granpost.coarse_grain(bad, (4, 4), "fields", threads=2)
    with pytest.raises(CoarseGrainError, match=rf"snapshot {k}: "):
        granpost.coarse_grain_to_netcdf(bad, tmp_path / "late.nc", (4, 4), "fields", threads=2, chunk=16)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["late.h5md"]


def test_a_trajectory_with_grains_outside_warns_with_count_and_distance(run_file):
    u = granpost.open_run(run_file).to_universe()
    with pytest.warns(UserWarning, match=r"grain\(s\) reach beyond the walls of axis y .* beyond the box \[0, 15\]"):
        ds = granpost.coarse_grain(u, (4, 4), "fields", dimension=2, box=(20.0, 15.0), periodic=(True, False),
                                   diameter=1.0)
    assert float(ds.mass.isel(time=0).sum()) < 60.0  # the outside parts are missing, as the warning said


@pytest.mark.parametrize("mass, match", [(-1.0, "mass: must be positive"), (0.0, "mass: must be positive"),
                                         (np.nan, "mass: must be positive")])
def test_bad_masses_are_refused(run_file, mass, match):
    u = granpost.open_run(run_file).to_universe()
    with pytest.raises(CoarseGrainError, match=match):
        granpost.coarse_grain(u, (4, 4), "fields", dimension=2, periodic=(True, False), diameter=1.0, mass=mass)


@pytest.mark.parametrize("cells, match", [((2.5, 3.7), "whole numbers"), ((4, 0), "at least one cell"),
                                          ((4, 4, 4), "give 2 counts")])
def test_bad_grids_are_refused(run_file, cells, match):
    with pytest.raises(CoarseGrainError, match=match):
        granpost.coarse_grain(run_file, cells, "fields")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("cut", [1000, "half"])
def test_a_truncated_run_file_is_refused_at_once(run_file, tmp_path, cut):
    bad = tmp_path / "cut.h5md"
    shutil.copy(run_file, bad)
    size = bad.stat().st_size
    os.truncate(bad, size - cut if cut != "half" else size // 2)
    with pytest.raises(granpost.io.RunFileError, match="is truncated: it has .* bytes, but its HDF5 superblock"):
        granpost.open_run(bad)
    with pytest.raises(granpost.io.RunFileError, match="is truncated"):
        granpost.coarse_grain(bad, (4, 4), "fields")
    res = _cli("info", bad)
    assert res.returncode == 2 and "is truncated" in res.stderr


def test_a_file_that_is_not_hdf5_is_named(tmp_path):
    bad = tmp_path / "not.h5md"
    bad.write_bytes(b"not an HDF5 file at all" * 100)
    with pytest.raises(granpost.io.RunFileError, match="cannot be opened as an HDF5 run file"):
        granpost.open_run(bad)


# ------------------------------------------------------------ resource limits
def test_a_run_that_would_fill_the_disk_is_refused_before_it_starts(tmp_path):
    res = _cli("simulate", "thermal-walls-300", "--out", tmp_path / "r.h5md", "--quiet",
               "--set", "time.snapshot_every=1e-9")
    assert res.returncode == 2
    assert "time.snapshot_every: 1000000000001 snapshots of 300 particles need" in res.stderr
    assert not list(tmp_path.iterdir())  # nothing written, not even a lock


def test_a_run_that_cannot_fit_in_memory_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANPOST_MAX_MEMORY_BYTES", str(10 << 20))  # 10 MiB
    from granpost.limits import ResourceError

    with pytest.raises(ResourceError, match="particles.count: 300 particles need about"):
        granpost.simulate("thermal-walls-300", tmp_path / "r.h5md", progress=False)


@pytest.mark.parametrize("cells", [(20000, 20000), (1000000, 1000000)])
def test_grids_that_cannot_be_allocated_are_refused(run_file, tmp_path, cells):
    from granpost.limits import ResourceError

    with pytest.raises(ResourceError, match=r"cells: .* cells \(.* in all\) need about .* of memory"):
        granpost.coarse_grain(run_file, cells, "fields")
    with pytest.raises(ResourceError, match="cells: "):
        granpost.coarse_grain_to_netcdf(run_file, tmp_path / "g.nc", cells)
    assert not list(tmp_path.glob("*.tmp")) and not (tmp_path / "g.nc").exists()


def test_sigterm_during_coarse_graining_leaves_no_temporary(tmp_path):
    import signal
    import time

    run = tmp_path / "long.h5md"  # 201 snapshots on 200 x 200 cells with every quantity: tens of seconds
    granpost.simulate("thermal-walls-300", run, progress=False,
                      updates={"time.equilibrate": 2.0, "time.end": 22.0, "particles.count": 100})
    out = tmp_path / "slow.nc"
    proc = subprocess.Popen([sys.executable, "-m", "granpost", "coarse-grain", str(run), "--cells", "200", "200",
                             "--quantities", "fields,balance,temperature,pressure,heat_flux", "--chunk", "4",
                             "--out", str(out), "--quiet"], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob("*.tmp")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.5)  # well inside the work
        assert proc.poll() is None and list(tmp_path.glob("*.tmp")), "the coarse-graining should still be writing"
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=60)
    finally:
        proc.kill()
    assert rc == 128 + signal.SIGTERM
    assert not list(tmp_path.glob("*.tmp")) and not out.exists()


# ------------------------------------------------------------ damaged files
def _damaged(run_file, tmp_path, how):
    bad = tmp_path / f"{how}.h5md"
    shutil.copy(run_file, bad)
    if how == "deleted-dataset":
        with h5py.File(bad, "r+") as f:
            del f["particles/trajectory/velocity/value"]
    elif how == "bad-scene":
        with h5py.File(bad, "r+") as f:
            f["granpost"].attrs["scene"] = "name: [unclosed"
    elif how == "flipped-snapshot-bytes":
        with h5py.File(bad, "r") as f:
            info = f["particles/trajectory/position/value"].id.get_chunk_info(0)
        with open(bad, "r+b") as fh:
            fh.seek(info.byte_offset + 100)
            byte = fh.read(1)
            fh.seek(info.byte_offset + 100)
            fh.write(bytes([byte[0] ^ 0x10]))
    return bad


@pytest.mark.parametrize("how, match", [
    ("deleted-dataset", "is damaged: .*(doesn't exist|not found|velocity)"),
    ("bad-scene", r"is damaged: its scene attribute .* is not valid YAML \(expected ',' or '\]', .* at line 1, column"),
    ("flipped-snapshot-bytes", r"is damaged: snapshot 0 cannot be read"),
])
def test_damaged_files_name_the_damage(run_file, tmp_path, how, match):
    bad = _damaged(run_file, tmp_path, how)
    with pytest.raises(granpost.io.RunFileError, match=match):
        granpost.coarse_grain(bad, (4, 4), "fields")
    res = _cli("coarse-grain", bad, "--cells", 4, 4, "--out", tmp_path / "o.nc", "--quiet")
    assert res.returncode == 2 and "granpost: error:" in res.stderr and "Traceback" not in res.stderr


def test_a_damaged_checkpoint_is_named(run_file, tmp_path):
    out = tmp_path / "k.h5md"
    shutil.copy(run_file, out)
    out.with_name(out.name + ".ckpt").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(granpost.io.RunFileError, match=r"checkpoint .*k\.h5md\.ckpt is damaged"):
        granpost.simulate("thermal-walls-300", out, progress=False, resume=True, updates=UPDATES)


def test_coarse_graining_an_incomplete_run_says_how_much_it_used(run_file, tmp_path):
    part = tmp_path / "part.h5md"
    shutil.copy(run_file, part)
    with h5py.File(part, "r+") as f:
        f["granpost"].attrs["complete"] = False
    with pytest.warns(UserWarning, match=r"is incomplete .* holds 11 of the scene's 11 snapshots"):
        granpost.coarse_grain(part, (4, 4), "fields")


@pytest.mark.parametrize("value", [2.0, np.int64(2)])
def test_scene_numbers_may_be_floats_with_integer_values_or_numpy_scalars(value):
    doc = granpost.load_scene("few-discs-12").to_dict()
    doc["dimension"] = value
    doc["box"] = np.array(doc["box"])
    doc["particles"]["count"] = np.int64(doc["particles"]["count"])
    sc = granpost.Scene.from_dict(doc)
    assert sc.dimension == 2 and isinstance(sc.count, int) and sc.box == (4.0, 4.0)


# ------------------------------------------------------------ granpost check
def test_check_passes_a_good_run_and_names_the_damage_of_a_bad_one(run_file, tmp_path):
    res = _cli("check", run_file, "--quiet")
    assert res.returncode == 0 and "ok, complete" in res.stdout and "chains with the snapshots" in res.stdout
    bad = _damaged(run_file, tmp_path, "flipped-snapshot-bytes")
    res = _cli("check", bad, "--quiet")
    assert res.returncode == 2 and "dataset /particles/trajectory/position/value is damaged" in res.stderr
    edited = tmp_path / "edited.h5md"
    shutil.copy(run_file, edited)
    with h5py.File(edited, "r+") as f:
        f["granpost/events/velocity_i_after"][5] = f["granpost/events/velocity_i_after"][5] + 1.0
    res = _cli("check", edited, "--quiet")
    assert res.returncode == 2 and "event log does not match the snapshots" in res.stderr


# ------------------------------------------------------------ the settled bed
def _bed(floor, tc, end, elastic_below=0.0, log_events=True, dimension=2):
    """400 discs (or spheres) at phi = 0.5 in a closed box of inelastic hard walls, under gravity,
    with ``floor`` as the bottom wall."""
    import math

    d = dimension
    L = (400 * (math.pi / 4 if d == 2 else math.pi / 6) / 0.5) ** (1 / d)
    faces = ("x_low", "x_high", "y_low", "y_high", "z_low", "z_high")[:2 * d]
    walls = {f: dict(kind="hard", restitution=0.5) for f in faces[:-2] + faces[-1:]}
    walls[faces[-2]] = floor
    return granpost.Scene.from_dict(dict(
        name="bed", dimension=d, box=[L] * d, periodic=[False] * d, gravity=1.0, restitution=0.5,
        particles=dict(count=400, diameter=1.0), walls=walls, initial=dict(kind="lattice", temperature=1.0, seed=1),
        time=dict(equilibrate=0.0, end=end, snapshot_every=0.5), log_events=log_events,
        collapse=dict(tc=tc, elastic_below=elastic_below)))


@pytest.mark.timeout(120)
def test_a_bed_settling_on_an_inelastic_floor_stops_with_advice_that_helps(tmp_path):
    """The case that wrote 5.5 GB in 120 s without finishing: now the guard, scaled to the rate the
    scene predicts, stops it within seconds, and its advice is the remedy the next test runs."""
    from granpost.engine import CollapseError

    sc = _bed(dict(kind="hard", restitution=0.5), 1e-4, 50.0)
    out = tmp_path / "bed.h5md"
    with pytest.raises(CollapseError, match=r"settled onto the floor.*collapse\.elastic_below: 0\.1 .*thermal floor"):
        granpost.simulate(sc, out, progress=False)
    assert out.stat().st_size < 1 << 30  # bounded: it stopped within a few time units


@pytest.mark.timeout(120)
@pytest.mark.parametrize("d", [2, 3])
def test_the_settled_bed_runs_50_time_units_with_the_advised_threshold(tmp_path, d):
    """The same bed with what the advice above says (collapse.elastic_below = 0.1 sqrt(g d)):
    it settles and rattles at a bounded rate through t = 50. The total energy (kinetic plus
    m g z) never grows, as no collision gains energy; it falls to the settled bed's."""
    sc = _bed(dict(kind="hard", restitution=0.5), 0.0, 50.0, elastic_below=0.1, log_events=False, dimension=d)
    out = tmp_path / "settled.h5md"
    s = granpost.simulate(sc, out, progress=False)
    run = granpost.open_run(out)
    assert run.complete and s.n_slow_elastic > 0
    events = s.n_collisions + s.n_wall_events
    # bounded: below the guard (100 x the rate the scene predicts), ~700 per disc and unit time measured
    assert events < sc.event_rate_limit * sc.count * sc.end
    pos, v = run.snapshots.position.values, run.snapshots.velocity.values
    energy = 0.5 * (v ** 2).sum((1, 2)) + sc.gravity * pos[:, :, d - 1].sum(1)
    # each snapshot's energy is a sum of 400 terms of ~10: round-off 1e-12 of it
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    kinetic = 0.5 * (v[-1] ** 2).sum()
    assert kinetic < 0.01 * sc.count * sc.gravity * sc.diameter  # settled: 1 % of m g d per grain
    final = pos[-1]
    r = np.sqrt(((final[:, None] - final[None]) ** 2).sum(-1)) + 10 * np.eye(len(final))
    assert r.min() > 1.0 - 1e-9  # no overlap
    assert final.min() > 0.5 - 1e-9 and final.max() < sc.box[0] - 0.5 + 1e-9  # inside the walls


@pytest.mark.timeout(120)
def test_the_bed_driven_by_a_thermal_floor_runs_with_tc(tmp_path):
    sc = _bed(dict(kind="thermal", temperature=1.0), 1e-4, 5.0)
    out = tmp_path / "driven.h5md"
    summary = granpost.simulate(sc, out, progress=False)
    run = granpost.open_run(out)
    assert run.complete and summary.n_tc_elastic > 0
    pos = run.snapshots.position.isel(time=-1).values[:, :2]
    r = np.sqrt(((pos[:, None] - pos[None]) ** 2).sum(-1)) + 10 * np.eye(len(pos))
    assert r.min() > 1.0 - 1e-9  # no overlap
    assert pos.min() > 0.5 - 1e-9 and pos.max() < sc.box[0] - 0.5 + 1e-9  # inside the walls
    v = run.snapshots.velocity.values
    assert np.all(np.isfinite(v)) and 0.0 < summary.temperature < 10 * sc.energy_scale


def test_the_guard_scales_with_the_scene_and_can_be_set():
    sc = _bed(dict(kind="hard", restitution=0.5), 0.0, 1.0)
    assert sc.event_rate_limit == pytest.approx(100 * sc.predicted_event_rate)
    dense = granpost.load_scene("thermal-walls-300")
    # 300 discs at phi = 0.59 between walls at T = 1 and 5 make 6.5 events per disc and unit
    # time (benchmarks/coarse_grain.py): the prediction bounds it, the guard by far
    assert 6.5 < dense.predicted_event_rate < 100 and dense.event_rate_limit > 1000
    fixed = granpost.Scene.from_dict(dict(dense.to_dict(), collapse={"max_events_per_particle_per_time": 50.0}))
    assert fixed.event_rate_limit == 50.0


def test_pressure_of_a_trajectory_without_a_log_says_what_it_skipped(run_file):
    u = granpost.open_run(run_file).to_universe()
    ds = granpost.coarse_grain(u, (4, 4), "pressure", dimension=2, periodic=(True, False), diameter=1.0)
    assert "pressure_kinetic" in ds and "T2" in ds
    assert "no event log" in ds.attrs["skipped"]


def _outgrow_then_resume(tmp_path, monkeypatch, match):
    """Run thermal-walls-300 (51 small snapshots) under a 2 MB file limit: it must stop with
    ``match``, readable and incomplete; without the limit ``--resume`` completes it.
    Returns the stopped run's snapshot count and file size."""
    from granpost.limits import ResourceError

    updates = {"time.equilibrate": 5.0, "time.end": 55.0, "time.snapshot_every": 1.0}
    out = tmp_path / "big.h5md"
    monkeypatch.setenv("GRANPOST_MAX_FILE_BYTES", str(2_000_000))
    with pytest.raises(ResourceError, match=match):
        granpost.simulate("thermal-walls-300", out, progress=False, updates=updates)
    part = granpost.open_run(out)
    assert not part.complete
    stopped = (part.n_snapshots, out.stat().st_size)
    monkeypatch.delenv("GRANPOST_MAX_FILE_BYTES")
    granpost.simulate("thermal-walls-300", out, progress=False, updates=updates, resume=True)
    whole = granpost.open_run(out)
    assert whole.complete and whole.n_snapshots == 51
    return stopped


def test_a_run_whose_log_would_outgrow_its_disk_stops_after_its_probe(tmp_path, monkeypatch):
    """The pre-start check sees the snapshots only; the event rate of the first 2 % of the run
    projects the log, and the run stops there (readable, with a checkpoint) when the projection
    passes the limit, instead of writing until the disk is full."""
    n, _ = _outgrow_then_resume(tmp_path, monkeypatch, r"its event log, at the \d+ events of its first 1 time "
                                                       r"units, projects a file of .* GB, above the 2000000 bytes "
                                                       r".* stopped at t = 6, readable")
    assert n == 2


def test_a_run_that_outgrows_its_disk_stops_readable_and_resumes(tmp_path, monkeypatch):
    """Where the probe underestimates (a rate that grows later), the file's size is still watched
    at every snapshot: the run stops where the file passes the limit, with a checkpoint."""
    import granpost.generate

    def underestimate(_scene, _events, _elapsed):
        return 0

    monkeypatch.setattr(granpost.generate, "projected_run_bytes", underestimate)
    n, size = _outgrow_then_resume(tmp_path, monkeypatch, r"it reached .* bytes at t = .* it stopped at t = .*, "
                                                          r"readable, with a checkpoint")
    assert 1 < n < 51
    assert size < 2_000_000 + 4_000_000  # stopped within a snapshot's worth of events