"""Trajectory sources: what the coarse-graining needs from a run, whatever its origin.

A :class:`Source` holds the per-particle constants (radius, mass), the box, the
snapshot times and a reader of one frame.  :func:`open_source` builds one from a
granpost run file (:class:`granpost.io.Run`, which also carries the event log) or an
MDAnalysis ``Universe``; the arrays are validated here, once, and every module
downstream uses them as they are.

A new trajectory format goes here: a function returning a :class:`Source`, and a
branch of :func:`open_source` that recognises it (docs/architecture.md).
"""

from __future__ import annotations

import math
import warnings
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..io import Run, RunFileError, h5open, open_run
from .errors import CoarseGrainError

__all__ = ["Source", "open_source"]


@dataclass(frozen=True)
class Source:
    """A trajectory to coarse-grain.

    Attributes
    ----------
    name : str
        The scene's name or the trajectory's file name.
    dimension : int
        2 or 3.
    box : numpy.ndarray, shape (d,)
        Box lengths; the box is ``[0, box]``.
    periodic : tuple of bool
        Periodic axes.
    radius, mass : numpy.ndarray, shape (n,)
        Per-particle radius and mass (positive, finite).
    gravity : float
        Gravitational acceleration along ``-z`` (the last axis).
    walls : bool
        Whether the box has walls (any non-periodic axis).
    times : numpy.ndarray, shape (n_frames,)
        Snapshot times.
    read_frame : callable
        ``k -> (positions, velocities)``, each ``(n, d)`` float64.
    read_block : callable or None
        ``indices -> (positions, velocities)``, each ``(len(indices), n, d)``: several
        snapshots in one read (increasing indices); None reads them one by one.
    snapshot_eps : float
        Relative rounding of the stored snapshots (0 for float64 files, float32's
        epsilon for ``snapshot_precision: float32``): the consistency checks widen by it.
    replicas : int
        1, or the number of intervals stacked in one system (:meth:`stacked`): grain
        ``f * grains + i`` is grain ``i`` of interval ``f``.
    run : granpost.io.Run or None
        The run file (its event log), or None for a third-party trajectory.
    scene_yaml : str
        The scene, for provenance.
    """

    name: str
    dimension: int
    box: np.ndarray
    periodic: tuple[bool, ...]
    radius: np.ndarray
    mass: np.ndarray
    gravity: float
    walls: bool
    times: np.ndarray
    read_frame: Callable[[int], tuple[np.ndarray, np.ndarray]]
    run: Run | None
    scene_yaml: str = ""
    read_block: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    snapshot_eps: float = 0.0
    replicas: int = 1

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.radius.shape[0])

    @property
    def grains(self) -> int:
        """Grains of one replica (``n`` unless stacked)."""
        return self.n // self.replicas

    def stacked(self, count: int) -> Source:
        """``count`` copies of this source as one system (the per-grain constants repeated),
        so that ``count`` intervals go through the interval kernels in one call."""
        if count == 1:
            return self
        return replace(self, radius=np.tile(self.radius, count), mass=np.tile(self.mass, count), replicas=count)

    @property
    def volume(self) -> np.ndarray:
        """Per-particle area (2D) or volume (3D)."""
        if self.dimension == 2:
            return math.pi * self.radius**2
        return 4.0 / 3.0 * math.pi * self.radius**3

    @property
    def density(self) -> np.ndarray:
        """Per-particle mass density ``δ_i = m_i / V_i``."""
        return self.mass / self.volume

    @property
    def has_event_log(self) -> bool:
        """Whether the trajectory comes with a granpost event log."""
        return self.run is not None and bool(self.run.scene.log_events)

    def frame(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of snapshot ``k``, checked for shape and finiteness."""
        pos, vel = self.read_frame(k)
        pos, vel = self._checked([k], np.asarray(pos)[None], np.asarray(vel)[None])
        return pos[0], vel[0]

    def block(self, indices) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of the snapshots ``indices`` (increasing), shape
        ``(len(indices), n, d)`` each, checked for shape and finiteness: one read where the
        source can (a run file), else one per snapshot."""
        ks = np.asarray(indices, dtype=np.int64)
        if self.read_block is not None:
            pos, vel = self.read_block(ks)
        else:
            frames = [self.read_frame(int(k)) for k in ks]
            pos = np.stack([np.asarray(p, np.float64) for p, _ in frames])
            vel = np.stack([np.asarray(v, np.float64) for _, v in frames])
        return self._checked(ks, pos, vel)

    def _checked(self, ks, pos, vel):
        d, F = self.dimension, len(ks)
        if pos.shape != (F, self.n, d) or vel.shape != (F, self.n, d):
            raise CoarseGrainError(f"run: snapshot {int(ks[0])} has positions {pos.shape[1:]} / velocities "
                                   f"{vel.shape[1:]}, expected ({self.n}, {d})")
        bad = ~(np.isfinite(pos).all(axis=(1, 2)) & np.isfinite(vel).all(axis=(1, 2)))
        if np.any(bad):
            k = int(ks[int(np.argmax(bad))])
            raise CoarseGrainError(f"run: snapshot {k} (t={float(self.times[k]):g}) has non-finite positions or "
                                   "velocities")
        return pos, vel


def _read_rows(ds, k0: int, k1: int, d: int) -> np.ndarray:
    """Rows ``k0:k1`` of a snapshot dataset, its first ``d`` columns, as a fresh C-contiguous
    float64 array (HDF5 converts a float32 file); as a slice, fewer past the dataset's end (the
    caller's shape check names them)."""
    k1 = max(min(k1, ds.shape[0]), k0)
    out = np.empty((k1 - k0, ds.shape[1], d), np.float64)
    if k1 > k0:
        ds.read_direct(out, np.s_[k0:k1, :, :d], np.s_[:, :, :])
    return out


def _per_particle(value, n: int, name: str) -> np.ndarray:
    """A number or ``(n,)`` array of positive finite values (the boundary check)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise CoarseGrainError(f"{name}: expected a number or {n} values (one per particle), got shape {arr.shape}")
    bad = ~(np.isfinite(arr) & (arr > 0))
    if np.any(bad):
        k = int(np.argmax(bad))
        raise CoarseGrainError(f"{name}: must be positive and finite; particle {k} has {arr[k]!r}")
    return np.ascontiguousarray(arr)


def from_run(run: Run) -> Source:
    """The :class:`Source` of a granpost run file."""
    sc = run.scene
    d = sc.dimension
    try:
        with h5open(run.path) as f:
            times = f["particles/trajectory/position/time"][: run.n_snapshots]
            stored = f["particles/trajectory/position/value"].dtype
            mass = f["granpost/particles/mass"][...]
            diameter = f["granpost/particles/diameter"][...]
    except (OSError, KeyError) as exc:
        raise RunFileError(f"run file {run.path} is damaged: the snapshot times or the particles cannot be read "
                           f"({exc})") from None
    path = run.path

    def read_frame(k):
        try:
            with h5open(path) as f:
                pos = f["particles/trajectory/position/value"][k, :, :d]
                vel = f["particles/trajectory/velocity/value"][k, :, :d]
        except (OSError, KeyError) as exc:
            raise RunFileError(f"run file {path} is damaged: snapshot {k} cannot be read ({exc}); "
                               f"snapshots before it read (granpost check {path.name})") from None
        return pos.astype(np.float64, copy=False), vel.astype(np.float64, copy=False)  # h5py gives fresh arrays

    def read_block(ks):
        # one read of the range's first d columns straight into contiguous float64 (no chunk
        # cache: each chunk is read once), then the selected rows (a step or a list).  1001
        # snapshots of 300 discs: 9.2-9.7 ms, against 11.6-12.3 for whole rows (a view of two
        # columns, which the kernels then read 2.7 times slower) and 15 for h5py's slicing
        k0, k1 = int(ks[0]), int(ks[-1]) + 1
        try:
            with h5open(path, rdcc_nbytes=0) as f:
                pos, vel = (_read_rows(f[f"particles/trajectory/{name}/value"], k0, k1, d)
                            for name in ("position", "velocity"))
        except (OSError, KeyError):
            for k in ks:  # one by one: the error names the first damaged snapshot
                read_frame(int(k))
            raise
        if len(ks) != k1 - k0:
            pos, vel = pos[ks - k0], vel[ks - k0]
        return pos, vel

    n = int(diameter.shape[0])
    return Source(
        name=sc.name, dimension=d, box=np.asarray(sc.box, float), periodic=tuple(sc.periodic),
        radius=_per_particle(0.5 * diameter, n, "diameter"), mass=_per_particle(mass, n, "mass"),
        gravity=float(sc.gravity), walls=bool(sc.walls), times=np.asarray(times, float), read_frame=read_frame,
        run=run, scene_yaml=sc.to_yaml(), read_block=read_block,
        snapshot_eps=float(np.finfo(stored).eps) if stored != np.float64 else 0.0,
    )


def _dimension(value, default=None):
    """2 or 3 from ``2``, ``3``, ``"2d"``, ``"3d"`` (any case), or ``default`` when None."""
    if value is None:
        return default
    if isinstance(value, str) and value.strip().lower() in ("2", "3", "2d", "3d"):
        return int(value.strip()[0])
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and int(value) in (2, 3):
        return int(value)
    raise CoarseGrainError(f"dimension: must be 2, 3, '2d' or '3d', got {value!r}")


def from_lammps_dump(path, dt=None, dimension=None, box=None, periodic=None, diameter=None, mass=None,
                     gravity=0.0) -> Source:
    """The :class:`Source` of a LAMMPS text dump (``dump custom`` with ``id``, positions and velocities).

    Time is the dump's ``ITEM: TIME`` (``dump_modify time yes``) or its timestep times ``dt``
    (required then); the dimension is ``dimension`` or, when not given, 2 if every z and vz of the
    first frame is equal (a 2D run's dump), else 3; the periodic axes come from the dump's
    boundary flags (``pp``) unless ``periodic`` is given; radii from a ``radius`` or ``diameter``
    column or ``diameter=``; masses from a ``mass`` column, ``mass=``, else 1. The box is the
    dump's bounds, shifted to start at 0. Grains reaching outside a wall are reported by the
    coarse-graining (a warning with their count and the worst distance), never dropped silently.
    """
    from ..io.lammps import DumpError, index_dump

    try:
        idx = index_dump(path)
    except DumpError as exc:
        raise CoarseGrainError(str(exc)) from None
    cols = {c: i for i, c in enumerate(idx.columns)}
    if "id" not in cols:
        raise CoarseGrainError(f"run: {path} has no 'id' column (columns: {' '.join(idx.columns)}); write it "
                               "(dump ... custom ... id x y z vx vy vz) so that grains can be followed")
    if not all(c in cols for c in ("vx", "vy")):
        raise CoarseGrainError(f"run: {path} has no velocities (columns: {' '.join(idx.columns)}); fields need "
                               "them: write vx vy vz to the dump")
    pos_cols = next((c for c in (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs")) if c[0] in cols), None)
    if pos_cols is None or pos_cols[1] not in cols:
        raise CoarseGrainError(f"run: {path} has no positions x y (or xu yu, xs ys) among its columns "
                               f"({' '.join(idx.columns)})")
    scaled = pos_cols[0] == "xs"
    lo, L = idx.lo, idx.hi - idx.lo
    first = idx.read(0)
    order0 = np.argsort(first[:, cols["id"]], kind="stable")
    if dimension is None:
        flat = (pos_cols[2] not in cols or np.ptp(first[:, cols[pos_cols[2]]]) == 0.0) and \
            ("vz" not in cols or not np.any(first[:, cols["vz"]]))
        d = 2 if flat else 3
    else:
        d = _dimension(dimension)
    if d == 3 and (pos_cols[2] not in cols or "vz" not in cols):
        raise CoarseGrainError(f"dimension: 3, but {path} has no z or vz column; pass dimension=2 for discs")
    if dt is None and idx.times is None:
        raise CoarseGrainError(f"dt: {path} stores timesteps, not times (no ITEM: TIME); pass dt= (the run's "
                               "LAMMPS timestep) so that time is timestep x dt")
    times = idx.times if idx.times is not None else idx.timesteps * float(dt)
    if np.any(np.diff(times) <= 0):
        raise CoarseGrainError(f"run: the times of {path} do not increase (frame "
                               f"{int(np.argmax(np.diff(times) <= 0)) + 1})")
    if box is None:
        box = L[:d]
    box = np.asarray(box, float)
    if box.shape != (d,) or not np.all(box > 0):
        raise CoarseGrainError(f"box: expected {d} positive lengths, got {box.tolist()}")
    if periodic is None:
        periodic = tuple(f == "pp" for f in idx.flags[:d])
    periodic = tuple(bool(p) for p in periodic)
    if len(periodic) != d:
        raise CoarseGrainError(f"periodic: expected {d} flags, got {len(periodic)}")
    n = idx.n
    if diameter is not None:
        radius = 0.5 * _per_particle(diameter, n, "diameter")
    elif "radius" in cols:
        radius = _per_particle(first[order0, cols["radius"]], n, "radius (the dump's column)")
    elif "diameter" in cols:
        radius = 0.5 * _per_particle(first[order0, cols["diameter"]], n, "diameter (the dump's column)")
    else:
        raise CoarseGrainError(f"diameter: {path} has no radius or diameter column; pass diameter=")
    if mass is None:
        mass = first[order0, cols["mass"]] if "mass" in cols else 1.0
    mass = _per_particle(mass, n, "mass")
    pc = [cols[c] for c in pos_cols[:d]]
    vc = [cols[c] for c in ("vx", "vy", "vz")[:d]]

    def read_frame(k):
        try:
            a = idx.read(k)
        except DumpError as exc:
            raise CoarseGrainError(str(exc)) from None
        a = a[np.argsort(a[:, cols["id"]], kind="stable")]
        p = a[:, pc]
        p = p * L[:d] if scaled else p - lo[:d]
        for ax in range(d):
            if periodic[ax]:
                p[:, ax] -= box[ax] * np.floor(p[:, ax] / box[ax])
        return np.ascontiguousarray(p), np.ascontiguousarray(a[:, vc])

    return Source(name=Path(path).name, dimension=d, box=box, periodic=periodic, radius=radius, mass=mass,
                  gravity=float(gravity), walls=not all(periodic), times=np.asarray(times, float),
                  read_frame=read_frame, run=None)


def _lammps_dump_behind(u):
    """The :class:`~granpost.io.lammps.DumpIndex` of the LAMMPS text dump a Universe reads, or None."""
    from ..io.lammps import index_dump, is_lammps_dump

    name = getattr(u.trajectory, "filename", None)
    if not isinstance(name, (str, os.PathLike)) or not os.path.isfile(name):
        return None
    try:
        return index_dump(name) if is_lammps_dump(name) else None
    except Exception:  # an unreadable header: MDAnalysis's reading stands
        return None


def _dt_given(traj) -> bool:
    """Whether the reader's dt came from the user (MDAnalysis falls back to 1 ps for dumps)."""
    kw = getattr(traj, "_ts_kwargs", None) or {}
    return "dt" in kw or "time_offset" in kw


def from_path_mdanalysis(path, format=None, topology=None, **options) -> Source:
    """A :class:`Source` from a file MDAnalysis reads (``format=``, ``topology=`` as MDAnalysis's)."""
    try:
        import MDAnalysis as mda

        u = mda.Universe(topology, str(path), format=format) if topology is not None else \
            mda.Universe(str(path), format=format)
    except Exception as exc:  # MDAnalysis raises many kinds
        what = "format" if format is not None else "topology" if topology is not None else "run"
        raise CoarseGrainError(f"{what}: MDAnalysis cannot read {path}"
                               + (f" as {format}" if format else "") + f" ({type(exc).__name__}: {exc})") from None
    return from_universe(u, **options)


def from_universe(u, dimension=None, box=None, periodic=None, diameter=None, mass=None, gravity=0.0) -> Source:
    """The :class:`Source` of an MDAnalysis ``Universe`` with positions and velocities."""
    n = u.atoms.n_atoms
    traj = u.trajectory
    if not getattr(traj.ts, "has_velocities", False):
        raise CoarseGrainError("run: the trajectory has no velocities (fields need them); "
                               "write velocities to the dump (vx vy vz)")
    d = _dimension(dimension, 3)
    if box is None:
        dims = traj.ts.dimensions
        if dims is None:
            raise CoarseGrainError("box: the trajectory has no box; pass box=(Lx, Ly[, Lz])")
        box = dims[:d]
    box = np.asarray(box, float)
    if box.shape != (d,) or not np.all(box > 0):
        raise CoarseGrainError(f"box: expected {d} positive lengths, got {box.tolist()}")
    dump = _lammps_dump_behind(u)
    if periodic is None and dump is not None:
        periodic = tuple(f == "pp" for f in dump.flags[:d])  # the dump's boundary flags
    if dump is not None and not _dt_given(traj):
        warnings.warn(f"run: MDAnalysis read {Path(dump.path).name} without a dt, so its times are the "
                      "timesteps x 1 ps; pass dt=<LAMMPS timestep> to MDAnalysis.Universe, or give granpost the "
                      "dump's path itself (with dt=)", UserWarning, stacklevel=3)
    periodic = tuple(bool(p) for p in periodic) if periodic is not None else (True,) * d
    if len(periodic) != d:
        raise CoarseGrainError(f"periodic: expected {d} flags, got {len(periodic)}")
    if diameter is None:
        radii = getattr(u.atoms, "radii", None)
        if radii is None:
            raise CoarseGrainError("diameter: the trajectory carries no radii; pass diameter=")
        radius = _per_particle(radii, n, "radii")
    else:
        radius = 0.5 * _per_particle(diameter, n, "diameter")
    if mass is None:
        m = getattr(u.atoms, "masses", None)
        mass = np.asarray(m, float) if m is not None and np.all(np.asarray(m) > 0) else np.ones(n)
    mass = _per_particle(mass, n, "mass")
    times = np.array([ts.time for ts in traj], float)

    def read_frame(k):
        ts = traj[k]
        return ts.positions[:, :d].astype(np.float64), ts.velocities[:, :d].astype(np.float64)

    return Source(name=str(getattr(u, "filename", "universe")), dimension=d, box=box, periodic=periodic,
                  radius=radius, mass=mass, gravity=float(gravity), walls=not all(periodic), times=times,
                  read_frame=read_frame, run=None)


def open_source(run, **options) -> Source:
    """A :class:`Source` from a run file path, a :class:`granpost.io.Run` or an MDAnalysis ``Universe``.

    Parameters
    ----------
    run : str, os.PathLike, granpost.io.Run or MDAnalysis.Universe
        The trajectory.
    **options
        For a Universe only: ``dimension``, ``box``, ``periodic``, ``diameter``,
        ``mass``, ``gravity`` (see :func:`granpost.coarse_grain`).

    Returns
    -------
    Source
    """
    if isinstance(run, Source):
        return run
    if isinstance(run, Run):
        return from_run(run)
    fmt, top = options.pop("format", None), options.pop("topology", None)
    if isinstance(run, (str, os.PathLike)):
        from ..io.lammps import is_lammps_dump

        if fmt is not None or top is not None:
            options.pop("dt", None)
            return from_path_mdanalysis(run, format=fmt, topology=top, **options)
        if is_lammps_dump(run):
            return from_lammps_dump(run, **options)
        options.pop("dt", None)
        try:
            return from_run(open_run(run))
        except RunFileError as exc:
            # not a granpost run (another program's H5MD, an XYZ, a GSD ...): MDAnalysis may read it
            if "is not a granpost run file" not in str(exc) and "cannot be opened as an HDF5" not in str(exc):
                raise
            try:
                return from_path_mdanalysis(run, **options)
            except CoarseGrainError as mda_exc:
                raise CoarseGrainError(f"run: {exc}; nor can MDAnalysis read it without format= "
                                       f"({str(mda_exc).split(' (', 1)[-1]}") from None
    if hasattr(run, "trajectory") and hasattr(run, "atoms"):
        options.pop("dt", None)
        return from_universe(run, **options)
    raise CoarseGrainError(f"run: expected a run file path, granpost.open_run(...) or an MDAnalysis "
                           f"Universe, got {type(run).__name__}")
