"""LAMMPS soft-sphere runs of a scene: the cross-check of the event-driven generator.

A scene (docs/scenes.md) becomes a LAMMPS granular run of the same grains, box, walls and
gravity, started from the same initial state (:func:`granpost.initial.initial_state`), and its
snapshots land in a run file of the generator's layout (no event log), so that
:func:`granpost.coarse_grain` reads it unchanged. docs/lammps.md gives the translation and what
it cannot reproduce.

* grains: ``pair_style granular`` with ``hooke kn e ... damping coeff_restitution``: a linear
  spring whose contact lasts ``contact_time`` t_c and whose restitution is the scene's alpha,
  ``kn = m_eff (pi^2 + ln^2 alpha) / t_c^2`` with ``m_eff = m / 2`` (a pair); time step
  t_c / 25 (or less, so that the snapshot interval is a whole number of steps);
* thermal walls: ``fix wall/reflect/stochastic ccl`` with accommodation 1 along the normal and 0
  along the wall (tangential velocity kept: the thesis's wall) or 1 (``tangential: diffusive``),
  on the planes the grains' centres reach (a radius inside the box's faces), ``units box``;
* hard walls: ``fix wall/reflect`` on the same planes when ``restitution`` is 1, else
  ``fix wall/gran`` with the same spring (``m_eff = m``) at the box's faces;
* gravity: ``fix gravity`` along minus the last axis.

* vibrating plates: a ``region ... plane`` at the plate's mean position moved by
  ``A sin(omega t + phase)`` (an equal-style variable of LAMMPS's ``time``, the scene's), with
  ``fix wall/gran/region`` and the same spring (``m_eff = m``), which takes the plate's velocity
  from the region's motion.

Soft grains overlap a wall in contact by up to ``v t_c / pi``; the snapshots put them back at
contact (the largest shift is the attribute ``wall_overlap_max``), so that the cells hold every
grain's whole mass.

Not reproduced, and named in a :class:`LammpsWarning` or refused: the TC collapse model and
``collapse.elastic_below`` (a soft sphere has no such model), and exact event times (a soft
contact lasts t_c).

The LAMMPS library from PyPI links MPICH's ``libmpi.so.12``; :func:`import_lammps` loads it from
the environment first, so a user never sets ``LD_LIBRARY_PATH``. One MPI rank by default;
``run_lammps(..., ranks=N)`` runs ``mpiexec -n N`` of MPICH's wheel.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import time as _time
import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ._files import check_output, discard, publish, temporary
from .initial import initial_state
from .io.writer import RunWriter
from .scene import AXES, FACES, Scene, load_scene

__all__ = ["LammpsError", "LammpsWarning", "SoftSpheres", "import_lammps", "lammps_commands", "run_lammps"]

#: time steps per contact: the restitution measured on our machines is 0.98009 for 0.98 at t_c/25
STEPS_PER_CONTACT = 25


class LammpsError(RuntimeError):
    """LAMMPS is missing, or a scene it cannot run."""


class LammpsWarning(UserWarning):
    """A feature of the scene the LAMMPS run does not reproduce."""


def import_lammps():
    """The ``lammps`` module, with MPICH's ``libmpi.so.12`` loaded first (the PyPI wheels link it)."""
    for folder in (Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"):
        lib = folder / "libmpi.so.12"
        if lib.exists():
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
            break
    try:
        import lammps
    except (ImportError, OSError) as exc:
        raise LammpsError(f"LAMMPS is not available ({exc}): install it with "
                          "pip install 'granpost[lammps]' (the lammps and mpich wheels)") from None
    return lammps


#: whether this process finalizes MPI at exit (:func:`_instance`)
_MPI_FINALIZE_AT_EXIT = False


def _instance(lammps, at_exit: bool = True):
    """A LAMMPS instance (no log, no screen output).

    MPICH leaves its shared-memory segment in ``/dev/shm`` (1-2 MB) when a process exits
    without ``MPI_Finalize``, one per process that ran LAMMPS; ``close`` alone does not
    finalize, and after ``finalize`` no instance can be made in the process again.  So the
    first instance of a process registers its ``finalize`` to run at exit (``at_exit``), and
    a one-shot rank of :func:`run_lammps` finalizes when it is done."""
    global _MPI_FINALIZE_AT_EXIT
    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    if at_exit and not _MPI_FINALIZE_AT_EXIT:
        import atexit

        atexit.register(lmp.finalize)  # closes it if still open, then MPI
        _MPI_FINALIZE_AT_EXIT = True
    return lmp


@dataclass(frozen=True)
class SoftSpheres:
    """The soft-sphere contact of a LAMMPS run: a linear spring of contact time ``contact_time``."""

    #: duration of a contact t_c (time units of the scene); the error of the collision rate and of
    #: the collisional pressure grows as t_c over the mean free time (docs/lammps.md)
    contact_time: float = 1e-3
    steps_per_contact: int = STEPS_PER_CONTACT

    def stiffness(self, restitution: float, m_eff: float) -> float:
        """``kn = m_eff (pi^2 + ln^2 e) / t_c^2``: a contact of the spring and dashpot lasts t_c."""
        return m_eff * (math.pi**2 + math.log(restitution) ** 2) / self.contact_time**2


def _timestep(scene: Scene, soft: SoftSpheres) -> tuple[float, int]:
    """The time step (at most t_c / steps_per_contact) and the steps per snapshot interval."""
    target = soft.contact_time / soft.steps_per_contact
    per = max(1, math.ceil(scene.snapshot_every / target - 1e-9))
    return scene.snapshot_every / per, per


def _check(scene: Scene, soft: SoftSpheres) -> None:
    if not (math.isfinite(soft.contact_time) and soft.contact_time > 0):
        raise LammpsError(f"contact_time: must be a positive number, got {soft.contact_time!r}")
    if soft.steps_per_contact < 10:
        raise LammpsError(f"steps_per_contact: {soft.steps_per_contact} steps cannot resolve a contact; "
                          "give at least 10 (25 keeps the restitution within 1e-4)")
    if scene.restitution <= 0.0:
        raise LammpsError(f"restitution: {scene.restitution} cannot be a soft-sphere run (needs > 0)")
    if scene.tc > 0.0:
        warnings.warn(f"collapse.tc = {scene.tc:g}: the TC collapse model has no soft-sphere counterpart; "
                      "the LAMMPS run collides every contact with the scene's restitution", LammpsWarning,
                      stacklevel=3)
    if scene.elastic_below > 0.0:
        warnings.warn(f"collapse.elastic_below = {scene.elastic_below:g} has no soft-sphere counterpart here; "
                      "the LAMMPS run collides every contact with the scene's restitution", LammpsWarning,
                      stacklevel=3)


def lammps_commands(scene: Scene, soft: SoftSpheres = SoftSpheres(), *,
                    seed: int | None = None) -> tuple[list[str], list[str]]:
    """The LAMMPS commands of ``scene``: those that make the box, before its atoms are created,
    and those that set the grains, walls, gravity and outputs, after."""
    _check(scene, soft)
    d, r, m, L = scene.dimension, scene.radius, scene.mass, scene.box
    seed = int(scene.initial["seed"] if seed is None else seed) % 900_000_000 + 1
    bounds = " ".join("p" if p else "f" for p in scene.periodic) + (" p" if d == 2 else "")
    region = " ".join(f"0 {L[k]!r}" for k in range(d)) + (" -0.5 0.5" if d == 2 else "")
    dt, per = _timestep(scene, soft)
    setup = ["units lj", f"dimension {d}", f"boundary {bounds}", "atom_style sphere", "comm_modify vel yes",
             "newton off", f"region box block {region}", "create_box 1 box"]
    volume = math.pi * r * r if d == 2 else 4.0 / 3.0 * math.pi * r**3
    rest = [f"set type 1 diameter {2 * r!r}",
            f"set type 1 {'density/disc' if d == 2 else 'density'} {m / volume!r}",
            "pair_style granular",
            f"pair_coeff * * hooke {soft.stiffness(scene.restitution, m / 2)!r} {scene.restitution!r} "
            "tangential linear_nohistory 0 0 damping coeff_restitution",
            f"neighbor {0.2 * r!r} bin", "neigh_modify delay 0 every 1 check yes",
            f"timestep {dt!r}", f"fix integrate all nve/sphere{' disc' if d == 2 else ''}"]
    thermal, reflect = [], []
    for f, face in enumerate(FACES[:2 * d]):
        w = scene.walls.get(face)
        if w is None:
            continue
        k, side = f // 2, ("lo" if f % 2 == 0 else "hi")
        plane = r if f % 2 == 0 else L[k] - r  # where the grain's centre meets the wall
        axis = AXES[k]
        if w.kind == "vibrating":
            # a plane region at the plate's mean position, facing into the box, displaced by
            # A sin(omega t + phase) along its axis (LAMMPS's `time` is the scene's: both start at
            # 0); fix wall/gran/region takes the wall's velocity from the region's motion
            normal = ["0", "0", "0"]
            normal[k] = "1" if f % 2 == 0 else "-1"
            point = ["0", "0", "0"]
            point[k] = repr(scene.plate_centre(face))
            move = ["NULL", "NULL", "NULL"]
            move[k] = f"v_plate_{face}"
            rest += [f"variable plate_{face} equal {w.amplitude!r}*sin({w.omega!r}*time+{w.phase!r})",
                     f"region plate_{face} plane {' '.join(point)} {' '.join(normal)} move {' '.join(move)} units box",
                     f"fix wall_{face} all wall/gran/region granular hooke {soft.stiffness(w.restitution, m)!r} "
                     f"{w.restitution!r} tangential linear_nohistory 0 0 damping coeff_restitution region plate_{face}"]
        elif w.kind == "thermal":
            acc = [1 if (j == k or w.tangential == "diffusive") and j < d else 0 for j in range(3)]
            thermal.append(f"{axis}{side} {plane!r} {w.temperature!r} 0 0 0 {acc[0]} {acc[1]} {acc[2]}")
        elif w.restitution == 1.0:
            reflect.append(f"{axis}{side} {plane!r}")
        else:
            lo_hi = ("0.0 NULL" if f % 2 == 0 else f"NULL {L[k]!r}")
            rest.append(f"fix wall_{face} all wall/gran granular hooke {soft.stiffness(w.restitution, m)!r} "
                        f"{w.restitution!r} tangential linear_nohistory 0 0 damping coeff_restitution "
                        f"{axis}plane {lo_hi}")
    if thermal:
        rest.append(f"fix thermal_walls all wall/reflect/stochastic ccl {seed} {' '.join(thermal)} units box")
    if reflect:
        rest.append(f"fix hard_walls all wall/reflect {' '.join(reflect)} units box")
    if scene.gravity:
        vec = "0 -1 0" if d == 2 else "0 0 -1"
        rest.append(f"fix gravity all gravity {scene.gravity!r} vector {vec}")
    if d == 2:
        rest.append("fix two_d all enforce2d")
    # the collisional (virial) part of the pressure tensor, and the number of contacts
    # the collisional (virial) part of the pressure tensor and the number of contacts, each the
    # mean over every step of a snapshot interval (fix ave/time), read at the snapshots
    rest += ["compute virial all pressure NULL virial", "compute contacts all contact/atom",
             "compute n_contacts all reduce sum c_contacts",
             f"fix interval_means all ave/time 1 {per} {per} " + " ".join(f"c_virial[{c}]" for c in range(1, 7))
             + " c_n_contacts",
             # each grain's share of the contacts' virial (half of every r_ij (x) F_ij, damping included):
             # stress/atom is minus it; the same interval means, per grain
             "compute grain_stress all stress/atom NULL pair",
             f"fix grain_means all ave/atom 1 {per} {per} " + " ".join(f"c_grain_stress[{c}]" for c in range(1, 7)),
             "thermo_style custom step time", f"thermo {per}"]
    return setup, rest


def _state(lmp, n, d):
    """Positions (wrapped into the box) and velocities of the atoms, ordered by id, gathered from
    every rank (a collective call: every rank makes it)."""
    natoms = int(lmp.get_natoms())
    if natoms != n:
        raise LammpsError(f"LAMMPS holds {natoms} atoms of {n}: grains were lost (check the walls and "
                          "the contact time)")
    x = np.ctypeslib.as_array(lmp.gather_atoms("x", 1, 3), shape=(3 * n,)).reshape(n, 3)[:, :d].copy()
    v = np.ctypeslib.as_array(lmp.gather_atoms("v", 1, 3), shape=(3 * n,)).reshape(n, 3)[:, :d].copy()
    return x, v


def run_lammps(scene: Scene | str, out: str | os.PathLike, *, soft: SoftSpheres = SoftSpheres(), ranks: int = 1,
               overwrite: bool = False, progress: bool | None = None) -> Path:
    """Run ``scene`` in LAMMPS and write its snapshots as a run file (no event log) at ``out``.

    The snapshots are those of the generator (``time.equilibrate`` to ``time.end`` every
    ``time.snapshot_every``), from the same initial state. The file also holds, per snapshot,
    LAMMPS's collisional (virial) pressure tensor (``observables/collisional_pressure``), the
    number of contacts (``observables/contacts``) and each grain's share of the contacts' virial
    (``observables/grain_virial``), each the mean over every time step of the interval that ends
    at the snapshot (nan at the first without equilibration). Written to a temporary beside
    ``out`` and moved into place when complete.

    Parameters
    ----------
    scene : Scene or str
    out : path
    soft : SoftSpheres
        The contact time and the steps per contact.
    ranks : int
        MPI ranks (1: in this process; more: ``mpiexec -n ranks`` of MPICH's wheel runs the same
        commands, rank 0 writes). The thermal walls' random numbers depend on the rank count.
    overwrite : bool
    progress : bool, optional
        A progress bar (default: on a terminal).
    """
    sc = load_scene(scene) if isinstance(scene, str) else scene
    lammps_commands(sc, soft)  # refuses what LAMMPS cannot run, before any output
    if not (isinstance(ranks, (int, np.integer)) and not isinstance(ranks, bool) and ranks >= 1):
        raise LammpsError(f"ranks: must be a whole number >= 1, got {ranks!r}")
    out = check_output(out, overwrite=overwrite)
    tmp = temporary(out)
    try:
        if ranks == 1:
            lmp = _instance(import_lammps())
            try:
                _simulate(lmp, sc, soft, tmp, progress, writes=True)
            finally:
                lmp.close()
        else:
            _simulate_ranks(sc, soft, tmp, int(ranks), progress)
        publish(tmp, out)
    except BaseException:
        discard(tmp)
        raise
    return out


def _simulate_ranks(sc: Scene, soft: SoftSpheres, tmp: Path, ranks: int, progress) -> None:
    """``mpiexec -n ranks python -m granpost.lammps ...``: the same run on several ranks."""
    import shutil
    import subprocess

    mpiexec = Path(sys.prefix) / "bin" / "mpiexec"
    launcher = str(mpiexec) if mpiexec.exists() else shutil.which("mpiexec")
    if launcher is None:
        raise LammpsError("ranks: no mpiexec found (pip install mpich, which 'granpost[lammps]' installs)")
    scene_file = tmp.with_name(tmp.name + ".scene.yaml")
    scene_file.write_text(sc.to_yaml())
    try:
        cmd = [launcher, "-n", str(ranks), sys.executable, "-m", "granpost.lammps", str(scene_file), str(tmp),
               repr(soft.contact_time), str(soft.steps_per_contact), "1" if progress else "0"]
        res = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=None if progress else subprocess.PIPE, text=True)
        if res.returncode != 0:
            tail = (res.stderr or "").strip().splitlines()[-3:]
            raise LammpsError(f"ranks: the run on {ranks} MPI ranks failed (exit {res.returncode}): "
                              + " | ".join(tail))
    finally:
        scene_file.unlink(missing_ok=True)


def _command(lmp, command: str) -> None:
    """One LAMMPS command; LAMMPS's error (its first line, and the input line) as a LammpsError."""
    try:
        lmp.command(command)
    except Exception as exc:  # the lammps module raises a bare Exception with LAMMPS's message
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip() and set(ln.strip()) != {"^"}]
        raise LammpsError(f"LAMMPS failed on `{command}`: " + " | ".join(lines[:2])) from None


def _simulate(lmp, sc: Scene, soft: SoftSpheres, tmp: Path, progress, writes: bool) -> None:
    """Run the scene in ``lmp`` (on every rank alike); the rank that ``writes`` writes ``tmp``."""
    from tqdm.auto import tqdm

    setup, rest = lammps_commands(sc, soft)
    d, n = sc.dimension, sc.count
    dt, per = _timestep(sc, soft)
    pos, vel = initial_state(sc)
    run_scene = sc.with_updates({"log_events": False})
    wall0 = _time.perf_counter()
    for c in setup:
        _command(lmp, c)
    x3 = np.zeros((n, 3))
    v3 = np.zeros((n, 3))
    x3[:, :d], v3[:, :d] = pos, vel
    lmp.create_atoms(n, list(range(1, n + 1)), [1] * n, x3.ravel().tolist(), v3.ravel().tolist())
    for c in rest:
        _command(lmp, c)
    if sc.equilibrate > 0:
        _command(lmp, f"run {int(round(sc.equilibrate / dt))}")
    writer = RunWriter(tmp, run_scene) if writes else None
    n_snap = sc.n_snapshots
    virial = np.zeros((n_snap, d, d))
    contacts = np.zeros(n_snap)
    grain_virial = np.zeros((n_snap, n, d, d))
    shift = 0.0
    pairs = [(0, 0, 0), (1, 1, 1), (2, 2, 2), (0, 1, 3), (0, 2, 4), (1, 2, 5)]
    bar = tqdm(total=n_snap - 1, desc=f"{sc.name} (LAMMPS)", unit="snapshot",
               disable=True if (not writes or progress is False) else None)  # None: only on a terminal
    try:
        for k in range(n_snap):
            if k > 0:
                _command(lmp, f"run {per} pre no post no")
                bar.update(1)
            p, v = _state(lmp, n, d)
            # a soft contact with a wall overlaps it by up to v t_c / pi: such a grain is put back
            # at contact, so that the cells hold its whole mass (the largest shift is recorded)
            for a in range(d):
                if not sc.periodic[a]:
                    clipped = np.clip(p[:, a], sc.radius, sc.box[a] - sc.radius)
                    shift = max(shift, float(np.abs(clipped - p[:, a]).max()))
                    p[:, a] = clipped
            if writer is not None:
                writer.add_snapshot(sc.snapshot_time(k), p, v, 0)
            if k == 0 and sc.equilibrate < per * dt:
                virial[k], contacts[k], grain_virial[k] = np.nan, np.nan, np.nan  # no interval before it
                continue
            per_grain = -np.ctypeslib.as_array(lmp.gather("f_grain_means", 1, 6), shape=(6 * n,)).reshape(n, 6)
            for a, b, c in pairs:
                if a < d and b < d:
                    virial[k, a, b] = virial[k, b, a] = lmp.extract_fix("interval_means", 0, 1, c)
                    grain_virial[k, :, a, b] = grain_virial[k, :, b, a] = per_grain[:, c]
            contacts[k] = lmp.extract_fix("interval_means", 0, 1, 6)
    finally:
        bar.close()
    if writer is None:
        return
    ranks = int(lmp.extract_setting("world_size"))
    writer.finish(dict(generator=f"LAMMPS {lmp.version()}", contact_time=soft.contact_time, timestep=dt,
                       steps=int(round((sc.end - sc.equilibrate) / dt)), ranks=ranks,
                       wall_time=_time.perf_counter() - wall0, wall_overlap_max=shift))
    with h5py.File(tmp, "r+") as f:
        times = np.array([sc.snapshot_time(k) for k in range(n_snap)])
        for name, value, unit, long in (
                ("collisional_pressure", virial, "m sigma-2 tau-2" if d == 2 else "m sigma-1 tau-2",
                 "LAMMPS's virial pressure tensor (soft contacts, whole box), mean over the interval "
                 "ending at the snapshot"),
                # contact/atom counts each pair twice
                ("contacts", contacts / 2.0, "1", "pairs of grains in contact, mean over the interval "
                 "ending at the snapshot"),
                ("grain_virial", grain_virial, "m sigma2 tau-2",
                 "each grain's share of the contacts' virial, sum over j of r_ij (x) F_ij / 2 (damping "
                 "included; minus LAMMPS's stress/atom NULL pair), mean over the interval ending at the "
                 "snapshot; its sum over the grains is the collisional pressure times the box volume")):
            g = f.create_group(f"observables/{name}")
            g.create_dataset("time", data=times).attrs["unit"] = "ps"
            g.create_dataset("step", data=np.arange(n_snap))
            ds = g.create_dataset("value", data=value)
            ds.attrs["unit"], ds.attrs["long_name"] = unit, long


def _worker(argv: list[str]) -> int:
    """One MPI rank of :func:`run_lammps` with ``ranks > 1`` (``python -m granpost.lammps``)."""
    scene_file, tmp, contact_time, steps, progress = argv
    sc = load_scene(scene_file)
    soft = SoftSpheres(contact_time=float(contact_time), steps_per_contact=int(steps))
    lmp = _instance(import_lammps(), at_exit=False)
    try:
        rank = int(lmp.extract_setting("world_rank"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LammpsWarning)  # the parent warned
            _simulate(lmp, sc, soft, Path(tmp), progress == "1", writes=rank == 0)
    finally:
        lmp.finalize()  # this rank's process ends here: close it and MPI (see _instance)
    return 0


def collisional_stress(run, cells):
    """The collisional stress per cell and interval of a LAMMPS run (:func:`run_lammps`).

    Each grain's share of its contacts' virial, ``W_i = Σ_j r_ij ⊗ F_ij / 2`` (the run file's
    ``observables/grain_virial``, LAMMPS's per-atom virial, damping included, as an interval mean),
    spread over the grain's own area or volume with the exact cell overlaps, the mean of those at
    the interval's two ends: ``P_c = Σ_i W_i (I_c(a) + I_c(b)) / (2 V_i A_c)``. The overlaps of a
    grain sum to its volume, so ``Σ_c P_c A_c / V`` is LAMMPS's virial pressure of the interval
    (``observables/collisional_pressure``) to round-off. (Per-contact forces would allow the line of
    centres; LAMMPS's ``compute pair/local`` recomputes them without the damping's share.)

    Parameters
    ----------
    run : path
        A run file written by :func:`run_lammps`.
    cells : sequence of int
        Cells per axis covering the box.

    Returns
    -------
    xarray.Dataset
        ``pressure_collisional_grain`` over ``interval``, ``cell_*``, ``component``,
        ``component2`` (interval ``k`` ends at snapshot ``k + 1``).
    """
    import xarray as xr

    from .coarse.dataset import grid_coords
    from .geometry import Grid, grid_overlaps
    from .io import open_run

    r = open_run(run)
    sc = r.scene
    d = sc.dimension
    with h5py.File(run, "r") as f:
        if "observables/grain_virial" not in f:
            raise LammpsError(f"run: {run} has no observables/grain_virial (not a run of granpost.lammps, or an "
                              "older one)")
        W = f["observables/grain_virial/value"][:]
    grid = Grid.from_box(sc.box, [int(c) for c in cells], sc.periodic)
    nc = int(np.prod(grid.shape))
    Ac = float(np.prod(sc.box)) / nc
    volume = sc.particle_volume
    pos = r.snapshots.position.values[:, :, :d]
    out = np.zeros((r.n_snapshots - 1, nc, d, d))
    prev = None
    for k in range(r.n_snapshots):
        ov = grid_overlaps(pos[k], sc.radius, grid, what="volume")
        here = (ov.particle, ov.cell, ov.volume / volume)
        if k > 0:
            for part, cell, frac in (prev, here):
                np.add.at(out[k - 1], cell, 0.5 * frac[:, None, None] * W[k][part])
        prev = here
    out /= Ac
    times = r.snapshots.time.values
    coords = grid_coords(grid)
    coords["interval_start"] = ("interval", times[:-1])
    coords["interval_end"] = ("interval", times[1:])
    shape = (r.n_snapshots - 1, *grid.shape, d, d)
    dims = ("interval", *[f"cell_{a}" for a in "xyz"[:d]], "component", "component2")
    ds = xr.Dataset({"pressure_collisional_grain": (dims, out.reshape(shape), {
        "long_name": "collisional stress: each grain's share of its contacts' virial spread over its own area "
                     "or volume (LAMMPS, soft contacts)", "units": "m sigma-d+2 tau-2"})}, coords=coords)
    ds.attrs.update(title=f"granpost collisional stress of the LAMMPS run {Path(run).name}", cells=list(grid.shape))
    return ds


if __name__ == "__main__":
    sys.exit(_worker(sys.argv[1:]))
