"""LAMMPS text dumps coarse-grained directly (granpost/io/lammps.py, coarse/source.py): the time
axis, the dimension, the boundary flags, radii and masses read from the dump; bad dumps refused."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import granpost
from granpost import Scene, coarse_grain
from granpost.coarse import CoarseGrainError
from granpost.io import lammps

DT = 0.005  # the dump's timestep: frame k of the run at step k * 0.1 / DT


@pytest.fixture(scope="module")
def walls_run(tmp_path_factory):
    """30 discs between thermal walls, periodic in x: 11 snapshots 0.1 apart."""
    doc = dict(name="dump-2d", dimension=2, box=[10.0, 8.0], periodic=[True, False],
               particles=dict(count=30, diameter=1.0), inelasticity=0.01,
               walls=dict(y_low=dict(kind="thermal", temperature=1.0), y_high=dict(kind="thermal", temperature=2.0)),
               initial=dict(kind="random", temperature=1.0, seed=5),
               time=dict(equilibrate=1.0, end=2.0, snapshot_every=0.1))
    path = tmp_path_factory.mktemp("dump") / "walls.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    return granpost.open_run(path)


def write_dump(path, run, frames=None, *, lo=(-5.0, 2.0), cols="id type x y z vx vy vz radius mass",
               time=False, shuffle=True, edit=None):
    """A LAMMPS `dump custom` of the run's snapshots, as LAMMPS writes a 2D run: z = 0, the
    boundary flags `pp ff pp`, the box at ``lo`` (not at 0), atoms in a shuffled order."""
    s = run.snapshots
    L = run.scene.box
    rng = np.random.default_rng(0)
    frames = range(run.n_snapshots) if frames is None else frames
    with open(path, "w") as fh:
        for k in frames:
            pos = s.position[k].values + np.asarray(lo)
            vel = s.velocity[k].values
            step = int(round(float(s.time[k]) / DT))
            if time:
                fh.write(f"ITEM: TIME\n{float(s.time[k])!r}\n")
            fh.write(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{pos.shape[0]}\n")
            fh.write(f"ITEM: BOX BOUNDS pp ff pp\n{lo[0]} {lo[0] + L[0]}\n{lo[1]} {lo[1] + L[1]}\n-0.5 0.5\n")
            fh.write(f"ITEM: ATOMS {cols}\n")
            order = rng.permutation(pos.shape[0]) if shuffle else range(pos.shape[0])
            for i in order:
                val = dict(id=i + 1, type=1, x=pos[i, 0], y=pos[i, 1], z=0.0, vx=vel[i, 0], vy=vel[i, 1], vz=0.0,
                           radius=0.5, mass=1.0)
                if edit is not None:
                    edit(k, i, val)
                fh.write(" ".join(repr(float(val[c])) if c not in ("id", "type") else str(val[c])
                                  for c in cols.split()) + "\n")


def test_a_dump_gives_the_runs_fields_with_its_time_dimension_and_walls(walls_run, tmp_path):
    dump = tmp_path / "d.lammpstrj"
    write_dump(dump, walls_run)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to warn about: every grain inside, every key read
        ds = coarse_grain(dump, (5, 4), "fields,temperature", kernel="both", dt=DT)
    ref = coarse_grain(walls_run, (5, 4), "fields,temperature", kernel="both")
    assert ds.attrs["dimension"] == 2 and "cell_z" not in ds.dims
    assert list(ds.attrs["periodic"]) == [1, 0]
    # time = timestep x dt (the steps were rounded from the run's times: round-off of 0.1 / DT)
    np.testing.assert_allclose(ds.time.values, walls_run.snapshots.time.values, rtol=1e-12)
    # the dump's box starts at (-5, 2): the cells are the run's; positions written with repr()
    # carry the run's doubles up to the shift's rounding (1e-15 of 10)
    for v in ("mass", "momentum", "kinetic_energy", "mass_point", "T2"):
        np.testing.assert_allclose(ds[v].values, ref[v].values, atol=1e-11, err_msg=v)


def test_dump_time_from_its_time_item_and_the_dimension_as_a_word(walls_run, tmp_path):
    dump = tmp_path / "t.lammpstrj"
    write_dump(dump, walls_run, frames=[0, 3, 7], time=True)
    ds = coarse_grain(dump, (5, 4), "fields", dimension="2D")
    np.testing.assert_array_equal(ds.time.values, walls_run.snapshots.time.values[[0, 3, 7]])
    with pytest.raises(CoarseGrainError, match="dimension: must be 2, 3, '2d' or '3d', got '4d'"):
        coarse_grain(dump, (5, 4), "fields", dimension="4d")


def test_selected_frames_are_the_only_ones_read(walls_run, tmp_path, monkeypatch):
    dump = tmp_path / "s.lammpstrj"
    write_dump(dump, walls_run)
    reads = []
    real = lammps.DumpIndex.read
    monkeypatch.setattr(lammps.DumpIndex, "read", lambda self, k: reads.append(k) or real(self, k))
    coarse_grain(dump, (5, 4), "fields", dt=DT, snapshots=slice(4, 7))
    # frame 0 once for the radii, masses and dimension, then the three selected
    assert sorted(reads) == [0, 4, 5, 6]


def test_grains_outside_a_wall_are_reported(walls_run, tmp_path):
    dump = tmp_path / "o.lammpstrj"

    def push(_k, i, val):
        if i == 3:
            val["y"] = 2.0 - 0.25  # its centre below the bottom wall (the box starts at y = 2)

    write_dump(dump, walls_run, frames=[0, 1], edit=push)
    with pytest.warns(UserWarning, match=r"snapshot 0: 1 grain\(s\) reach beyond the walls of axis y \(worst: grain 3, "
                      r"0.75 beyond"):
        coarse_grain(dump, (5, 4), "fields", dt=DT)


@pytest.mark.parametrize("kwargs,edit,match", [
    (dict(cols="type x y z vx vy vz radius"), None, "has no 'id' column"),
    (dict(cols="id type x y z radius"), None, "has no velocities"),
    (dict(cols="id type x y z vx vy vz"), None, "diameter: .* has no radius or diameter column; pass diameter="),
    (dict(), "nan", "non-finite positions or velocities"),
])
def test_bad_dumps_are_refused_by_name(walls_run, tmp_path, kwargs, edit, match):
    dump = tmp_path / "bad.lammpstrj"

    def nan(k, i, val):
        if k == 1 and i == 2:
            val["vx"] = float("nan")

    write_dump(dump, walls_run, frames=[0, 1], edit=nan if edit == "nan" else None, **kwargs)
    with pytest.raises(CoarseGrainError, match=match):
        coarse_grain(dump, (5, 4), "fields", dt=DT)


def test_dump_without_dt_box_changing_or_truncated(walls_run, tmp_path):
    dump = tmp_path / "nodt.lammpstrj"
    write_dump(dump, walls_run, frames=[0, 1])
    with pytest.raises(CoarseGrainError, match=r"dt: .* stores timesteps, not times .* pass dt="):
        coarse_grain(dump, (5, 4), "fields")
    # a box that grows at the second frame
    text = dump.read_text().split("ITEM: TIMESTEP")
    text[2] = text[2].replace("\n-5.0 5.0\n", "\n-5.0 5.5\n")
    grown = tmp_path / "grown.lammpstrj"
    grown.write_text("ITEM: TIMESTEP".join(text))
    with pytest.raises(CoarseGrainError, match="box: the dump's box changes size at frame 1"):
        coarse_grain(grown, (5, 4), "fields", dt=DT)
    cut = tmp_path / "cut.lammpstrj"
    cut.write_bytes(dump.read_bytes()[:-500])
    with pytest.raises(CoarseGrainError, match="frame 1 .* is truncated"):
        coarse_grain(cut, (5, 4), "fields", dt=DT)


def test_a_file_that_is_neither_run_nor_dump(tmp_path):
    other = tmp_path / "x.xyz"
    other.write_text("3\ncomment\n")
    with pytest.raises(Exception, match="x.xyz"):
        coarse_grain(other, (2, 2), "fields")


def test_a_dump_lists_what_it_cannot_give(walls_run, tmp_path):
    dump = tmp_path / "q.lammpstrj"
    write_dump(dump, walls_run, frames=range(6))
    ds = coarse_grain(dump, (5, 4), "fields,temperature,pressure,heat_flux,viscosity", dt=DT)
    skipped = ds.attrs["skipped"]
    for what in ("collisional pressure", "eta_gk_*", "eta_d1", "wall pressure"):
        assert what in skipped, what
    assert "pressure_kinetic" in ds and "heat_flux_kinetic" in ds and "T2" in ds
    assert not any(v.startswith(("pressure_collisional", "eta_gk")) for v in ds.data_vars)


def test_a_universe_of_a_dump_takes_its_boundary_flags_and_warns_of_its_times(walls_run, tmp_path):
    """MDAnalysis's reader keeps neither the dump's boundary flags nor a time without dt=: granpost
    reads the flags from the dump behind the Universe and says what the times are."""
    import MDAnalysis as mda

    path = tmp_path / "d.lammpstrj"
    write_dump(path, walls_run, lo=(0.0, 0.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MDAnalysis's own "Reader has no dt information"
        u = mda.Universe(str(path), format="LAMMPSDUMP")
    with pytest.warns(UserWarning, match=r"without a dt, so its times are the timesteps x 1 ps; pass dt="):
        ds = coarse_grain(u, (4, 4), "fields", dimension=2, diameter=1.0)
    assert list(ds.attrs["periodic"]) == [1, 0]  # pp ff, not MDAnalysis's all-periodic
    u = mda.Universe(str(path), format="LAMMPSDUMP", dt=DT)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        ds = coarse_grain(u, (4, 4), "fields", dimension=2, diameter=1.0)
    np.testing.assert_allclose(ds.time.values, walls_run.snapshots.time.values, rtol=1e-9)


def test_another_programs_h5md_is_read_through_mdanalysis(walls_run, tmp_path):
    """An H5MD file that is not a granpost run (here: one with its /granpost group removed) goes to
    MDAnalysis, by itself or with format=; the fields are the run's to MDAnalysis's float32
    positions (1e-6 in a coordinate of 10 moves a cell's mass by ~2e-6: allowed 2e-5)."""
    import shutil

    import h5py

    other = tmp_path / "other.h5md"
    shutil.copy(walls_run.path, other)
    with h5py.File(other, "r+") as f:
        del f["granpost"]
    opts = dict(dimension=2, diameter=1.0, periodic=(True, False), box=walls_run.scene.box)
    want = coarse_grain(walls_run.path, (4, 4), "fields")
    for fmt in (None, "H5MD"):
        ds = coarse_grain(other, (4, 4), "fields", format=fmt, **opts)
        np.testing.assert_allclose(ds.mass.values, want.mass.values, rtol=0, atol=2e-5)
    with pytest.raises(CoarseGrainError, match=r"format: MDAnalysis cannot read .* as XYZ"):
        coarse_grain(other, (4, 4), "fields", format="XYZ", **opts)
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "granpost", "coarse-grain", str(other), "--format", "H5MD",
                          "--dimension", "2", "--diameter", "1", "--periodic", "1", "0", "--box", "10", "8",
                          "--cells", "4", "4", "--out", str(tmp_path / "o.nc"), "--quiet"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
