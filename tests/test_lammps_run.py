"""The LAMMPS cross-check (granpost/lammps.py, docs/lammps.md): the soft contact's restitution,
the thesis's thermal wall, a run file that the coarse-graining reads like the generator's, the
scenes it refuses, and (slow) the collisional pressure of the thesis's system against the
event-driven generator's."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import granpost
from granpost import Scene, load_scene
from granpost.lammps import LammpsError, LammpsWarning, SoftSpheres, import_lammps, run_lammps



def _two(pos, vel, walls=None, periodic=(True, True), restitution=0.9, end=1.0, every=0.5):
    return Scene.from_dict(dict(
        name="lammps-test", dimension=2, box=[10.0, 10.0], periodic=list(periodic),
        particles=dict(count=len(pos), diameter=1.0), restitution=restitution, walls=walls or {},
        initial=dict(kind="explicit", positions=pos, velocities=vel),
        time=dict(equilibrate=0.0, end=end, snapshot_every=every), log_events=False))


def _velocities(path):
    with h5py.File(path) as f:
        return f["particles/trajectory/velocity/value"][:, :, :2]


def test_a_head_on_contact_has_the_scenes_restitution(tmp_path):
    # two discs approaching at relative speed 2: after the contact (t_c = 1e-3) the relative
    # speed is alpha times it, to the soft contact's discretisation error. Measured at 25, 50
    # and 100 steps per contact (docs/lammps.md): at most 2e-3 for alpha >= 0.8 (the thesis's
    # q <= 0.1), not shrinking with the step (where a contact starts between two steps
    # dominates); 1.4e-2 at alpha = 0.5, outside the tested range
    for alpha in (0.8, 0.9, 0.98, 1.0):
        sc = _two([[3.0, 5.0], [5.0, 5.0]], [[1.0, 0.0], [-1.0, 0.0]], restitution=alpha)
        v = _velocities(run_lammps(sc, tmp_path / f"pair{alpha}.h5md", progress=False))
        after = v[-1, 1, 0] - v[-1, 0, 0]
        assert after / 2.0 == pytest.approx(alpha, abs=3e-3), alpha
        # momentum is conserved exactly by the pair force
        assert v[-1, :, 0].sum() == pytest.approx(0.0, abs=1e-12)


def test_the_thermal_wall_keeps_the_tangential_velocity(tmp_path):
    # the thesis's wall (tangential kept, normal from the flux Maxwellian): one disc bounced
    # off the wall many times keeps v_x exactly and leaves each time into the box
    walls = dict(y_low=dict(kind="thermal", temperature=4.0), y_high=dict(kind="thermal", temperature=9.0))
    sc = _two([[5.0, 5.0]], [[0.37, 1.5]], walls=walls, periodic=(True, False), end=60.0, every=0.05)
    out = run_lammps(sc, tmp_path / "wall.h5md", progress=False)
    v = _velocities(out)
    with h5py.File(out) as f:
        y = f["particles/trajectory/position/value"][:, 0, 1]
    flips = int(np.sum(np.sign(v[1:, 0, 1]) != np.sign(v[:-1, 0, 1])))
    assert flips >= 10  # it met the walls
    assert np.all(v[:, 0, 0] == 0.37)
    assert y.min() >= 0.5 - 0.05 and y.max() <= 9.5 + 0.05  # the centre's planes, within a step's move
    # diffusive tangential: v_x redrawn
    walls = {k: dict(w, tangential="diffusive") for k, w in walls.items()}
    sc = _two([[5.0, 5.0]], [[0.37, 1.5]], walls=walls, periodic=(True, False), end=60.0, every=0.05)
    assert len(np.unique(_velocities(run_lammps(sc, tmp_path / "diffusive.h5md", progress=False))[:, 0, 0])) > 5


def test_a_lammps_run_coarse_grains_like_a_generated_one(tmp_path):
    sc = load_scene("thermal-walls-300").with_updates(
        {"time": {"equilibrate": 0.5, "end": 1.5, "snapshot_every": 0.1}})
    out = run_lammps(sc, tmp_path / "run.h5md", progress=False)
    run = granpost.open_run(out)
    assert run.complete and run.n_events == 0
    ds = granpost.coarse_grain(out, cells=(4, 5), quantities=["fields", "temperature", "pressure"])
    np.testing.assert_allclose(ds["time"].values, [sc.snapshot_time(k) for k in range(sc.n_snapshots)],
                               rtol=0, atol=1e-12)
    # the cells hold every grain's whole area: mass N m in every snapshot (round-off)
    mass = ds["mass"].sum(("cell_x", "cell_y"))
    np.testing.assert_allclose(mass.values, sc.count * sc.mass, rtol=1e-12)
    assert "collisional" in ds.attrs["skipped"]  # no event log: the plan says what it left out
    with pytest.raises(granpost.CoarseGrainError, match="log_events: false"):
        granpost.coarse_grain(out, cells=(4, 5), quantities=["balance"])
    with h5py.File(out) as f:
        p = f["observables/collisional_pressure/value"]
        assert p.shape == (sc.n_snapshots, 2, 2) and p.attrs["long_name"]
        assert np.all(np.isfinite(p[:])) and np.all(np.diagonal(p[:], axis1=1, axis2=2) > 0)
    # an existing output is never replaced without asking
    with pytest.raises(granpost.OutputError, match="exists"):
        run_lammps(sc, out, progress=False)


def test_scenes_lammps_cannot_run_are_refused_or_warned(tmp_path):
    bad = _two([[3.0, 5.0], [5.0, 5.0]], [[1.0, 0.0], [-1.0, 0.0]], restitution=1.0)
    with pytest.raises(LammpsError, match=r"steps_per_contact: 5 steps cannot resolve a contact"):
        run_lammps(bad, tmp_path / "b.h5md", soft=SoftSpheres(steps_per_contact=5), progress=False)
    assert not (tmp_path / "b.h5md").exists()
    with pytest.warns(LammpsWarning, match="collapse.elastic_below"):
        run_lammps(bad.with_updates({"collapse": {"elastic_below": 0.1}}), tmp_path / "e.h5md", progress=False)
    tc = _two([[3.0, 5.0], [5.0, 5.0]], [[1.0, 0.0], [-1.0, 0.0]]).with_updates({"collapse": {"tc": 1e-4}})
    with pytest.warns(LammpsWarning, match="collapse.tc"):
        run_lammps(tc, tmp_path / "tc.h5md", progress=False)


def test_a_missing_lammps_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "lammps", None)  # import lammps then raises ImportError
    with pytest.raises(LammpsError, match=r"granpost\[lammps\]"):
        import_lammps()


@pytest.mark.slow
def test_collisional_pressure_of_the_thesis_system_against_the_generator(tmp_path):
    # thermal-walls-300 over t in [20, 60] from the same start: LAMMPS's mean virial pressure
    # against the generator's exact collisional pressure. Two independent trajectories: allowed
    # 3 block errors (8 blocks of 5 time units) plus the soft contacts' bias, measured
    # ~30 % x t_c / tau = 0.4 % at t_c = 1e-3 (tau = 0.079, the mean free time)
    sc = load_scene("thermal-walls-300").with_updates(
        {"time": {"equilibrate": 20.0, "end": 60.0, "snapshot_every": 0.5}, "log_events": False})
    s = granpost.simulate(sc, tmp_path / "ed.h5md", progress=False)
    p_ed = s.pressure_virial - sc.count / sc.box_volume * s.temperature
    with h5py.File(run_lammps(sc, tmp_path / "lmp.h5md", progress=False)) as f:
        p = np.trace(f["observables/collisional_pressure/value"][1:], axis1=1, axis2=2) / 2
    blocks = [b.mean() for b in np.array_split(p, 8)]
    err = np.std(blocks, ddof=1) / math.sqrt(len(blocks))
    assert abs(p.mean() - p_ed) <= 3 * err + 0.004 * p_ed, (p.mean(), p_ed, err)


@pytest.mark.parametrize("phase", [0.0, 0.3])
def test_a_sphere_bounces_off_the_vibrating_plates_as_in_the_generator(tmp_path, phase):
    """Spheres under gravity between the thesis's plates (A = 0.01, omega = 10, elastic, a free
    phase), dropped at 1: their velocities after each bounce against the generator's exact
    v' = 2u - v. The soft contact lasts t_c = 1e-3, over which the plate's velocity changes by up
    to A w^2 t_c = 1e-3 and gravity adds g t_c = 1e-3; allowed 4e-3 (the measured gap is ~1e-3).

    Two spheres, 5 apart and falling straight down, never meet, so each bounces as one alone
    would; the second one starts higher and later, so the plates meet them at other phases.  (A
    3D scene of one grain would also compile a loop of its own: its record views are contiguous,
    granpost/engine.py ``_carve_record``, 2.7 minutes of a clean machine's test suite.)"""
    walls = {f: dict(kind="vibrating", amplitude=0.01, omega=10.0, phase=phase, restitution=1.0)
             for f in ("z_low", "z_high")}
    sc = Scene.from_dict(dict(
        name="plate-bounce", dimension=3, box=[10.0, 10.0, 1.85], periodic=[True, True, False], gravity=1.0,
        particles=dict(count=2, diameter=1.0), restitution=1.0, walls=walls,
        initial=dict(kind="explicit", positions=[[2.5, 5.0, 0.92], [7.5, 5.0, 1.2]],
                     velocities=[[0.0, 0.0, -1.0], [0.0, 0.0, 0.3]]),
        time=dict(equilibrate=0.0, end=3.0, snapshot_every=0.01), log_events=False))
    granpost.simulate(sc, tmp_path / "ed.h5md", progress=False)
    run_lammps(sc, tmp_path / "lmp.h5md", soft=SoftSpheres(contact_time=1e-3), progress=False)
    with h5py.File(tmp_path / "ed.h5md") as f:
        vz_ed = f["particles/trajectory/velocity/value"][:, :, 2]
    with h5py.File(tmp_path / "lmp.h5md") as f:
        vz_lmp = f["particles/trajectory/velocity/value"][:, :, 2]
    for grain in range(2):
        v_ed, v_lmp = vz_ed[:, grain], vz_lmp[:, grain]
        bounces = np.flatnonzero(np.diff(np.sign(v_ed)) != 0)
        assert len(bounces) >= 3, grain  # floor, ceiling, floor...
        # compare two snapshots after each bounce, away from the soft contact's t_c
        after = bounces[np.diff(np.append(bounces, len(v_ed))) > 3] + 2
        assert len(after) >= 2, grain
        np.testing.assert_allclose(v_lmp[after], v_ed[after], rtol=0, atol=4e-3, err_msg=f"grain {grain}")


def test_the_per_cell_collisional_stress_sums_to_lammps_virial(tmp_path):
    """Each grain's share of its contacts' virial spread over its area with the exact overlaps: the
    cells' stresses times their area, summed, are LAMMPS's own virial pressure times the box area,
    interval by interval (sums of ~300 terms of order 1: round-off 1e-13; asked 1e-12)."""
    from granpost.lammps import collisional_stress

    sc = load_scene("thermal-walls-300").with_updates(
        {"time": {"equilibrate": 1.0, "end": 3.0, "snapshot_every": 0.1}})
    path = run_lammps(sc, tmp_path / "l.h5md", soft=SoftSpheres(contact_time=5e-3), progress=False)
    ds = collisional_stress(path, (7, 5))
    cell_area = sc.box_volume / 35
    total = ds.pressure_collisional_grain.sum(["cell_x", "cell_y"]).values * cell_area / sc.box_volume
    with h5py.File(path) as f:
        virial = f["observables/collisional_pressure/value"][1:]
    assert np.abs(virial).max() > 1.0  # a dense gas: p_col ~ 4
    np.testing.assert_allclose(total, virial, rtol=0, atol=1e-12 * np.abs(virial).max())
    ed = granpost.simulate(sc, tmp_path / "ed.h5md", progress=False).path
    with pytest.raises(LammpsError, match="has no observables/grain_virial"):
        collisional_stress(ed, (7, 5))


def test_a_run_on_two_mpi_ranks_gathers_every_grain(tmp_path):
    """ranks=2: mpiexec runs the same commands on two ranks and rank 0 writes the file; the grains'
    virial shares, gathered from both ranks, still sum to LAMMPS's global virial (a grain missing
    or doubled in the gather would break it)."""
    from granpost.lammps import collisional_stress

    sc = load_scene("thermal-walls-300").with_updates(
        {"time": {"equilibrate": 1.0, "end": 2.0, "snapshot_every": 0.1}})
    path = run_lammps(sc, tmp_path / "r2.h5md", soft=SoftSpheres(contact_time=5e-3), ranks=2, progress=False)
    run = granpost.open_run(path)
    assert run.complete and run.n_snapshots == 11 and run.attrs["ranks"] == 2
    assert not list(tmp_path.glob("*.tmp*"))
    ds = collisional_stress(path, (4, 4))
    total = ds.pressure_collisional_grain.sum(["cell_x", "cell_y"]).values / 16
    with h5py.File(path) as f:
        virial = f["observables/collisional_pressure/value"][1:]
    np.testing.assert_allclose(total, virial, rtol=0, atol=1e-12 * np.abs(virial).max())
    with pytest.raises(LammpsError, match="ranks: must be a whole number >= 1"):
        run_lammps(sc, tmp_path / "r0.h5md", ranks=0, progress=False)


@pytest.mark.skipif(not Path("/dev/shm").is_dir(), reason="MPICH's shared memory lives in /dev/shm (Linux)")
def test_a_process_that_ran_lammps_leaves_no_shared_memory(tmp_path):
    """MPICH's segment in /dev/shm is removed when MPI is finalized: a process that ran LAMMPS
    in itself (twice) and one that ran it on two MPI ranks leave none behind."""
    import subprocess

    def segments():
        return {p.name for p in Path("/dev/shm").glob("mpich_shm_*")}

    before = segments()
    code = ("import sys; from granpost import load_scene; from granpost.lammps import run_lammps, SoftSpheres;"
            "sc = load_scene('thermal-walls-300').with_updates({'time': {'equilibrate': 0.0, 'end': 0.2,"
            " 'snapshot_every': 0.1}});"
            "[run_lammps(sc, sys.argv[1] + f'/{r}-{k}.h5md', soft=SoftSpheres(contact_time=5e-3), ranks=r,"
            " progress=False) for r, k in ((1, 0), (1, 1), (2, 0))]")
    subprocess.run([sys.executable, "-c", code, str(tmp_path)], check=True, capture_output=True, text=True)
    assert len(list(tmp_path.glob("*.h5md"))) == 3
    assert segments() - before == set()


def test_a_lammps_command_that_fails_shows_lammps_error_and_leaves_nothing(tmp_path, monkeypatch):
    import granpost.lammps as gl

    real = gl.lammps_commands

    def broken(scene, *args, **kw):
        setup, rest = real(scene, *args, **kw)
        return setup, rest + ["fix bad all no-such-style"]

    monkeypatch.setattr(gl, "lammps_commands", broken)
    sc = _two([[3.0, 5.0], [5.0, 5.0]], [[1.0, 0.0], [-1.0, 0.0]])
    with pytest.raises(LammpsError, match=r"LAMMPS failed on `fix bad all no-such-style`: ERROR: .*no-such-style"):
        run_lammps(sc, tmp_path / "x.h5md", progress=False)
    assert not list(tmp_path.iterdir())
