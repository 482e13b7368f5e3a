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
import os
from collections.abc import Callable
from dataclasses import dataclass, replace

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
        return pos.astype(np.float64), vel.astype(np.float64)

    def read_block(ks):
        # one hyperslab read of the range, then the selected rows (a step or a list)
        k0, k1 = int(ks[0]), int(ks[-1]) + 1
        try:
            with h5open(path) as f:
                pos = f["particles/trajectory/position/value"][k0:k1, :, :d]
                vel = f["particles/trajectory/velocity/value"][k0:k1, :, :d]
        except (OSError, KeyError):
            for k in ks:  # one by one: the error names the first damaged snapshot
                read_frame(int(k))
            raise
        if len(ks) != k1 - k0:
            pos, vel = pos[ks - k0], vel[ks - k0]
        return pos.astype(np.float64), vel.astype(np.float64)

    n = int(diameter.shape[0])
    return Source(
        name=sc.name, dimension=d, box=np.asarray(sc.box, float), periodic=tuple(sc.periodic),
        radius=_per_particle(0.5 * diameter, n, "diameter"), mass=_per_particle(mass, n, "mass"),
        gravity=float(sc.gravity), walls=bool(sc.walls), times=np.asarray(times, float), read_frame=read_frame,
        run=run, scene_yaml=sc.to_yaml(), read_block=read_block,
        snapshot_eps=float(np.finfo(stored).eps) if stored != np.float64 else 0.0,
    )


def from_universe(u, dimension=None, box=None, periodic=None, diameter=None, mass=None, gravity=0.0) -> Source:
    """The :class:`Source` of an MDAnalysis ``Universe`` with positions and velocities."""
    n = u.atoms.n_atoms
    traj = u.trajectory
    if not getattr(traj.ts, "has_velocities", False):
        raise CoarseGrainError("run: the trajectory has no velocities (fields need them); "
                               "write velocities to the dump (vx vy vz)")
    d = int(dimension) if dimension is not None else 3
    if d not in (2, 3):
        raise CoarseGrainError(f"dimension: must be 2 or 3, got {dimension!r}")
    if box is None:
        dims = traj.ts.dimensions
        if dims is None:
            raise CoarseGrainError("box: the trajectory has no box; pass box=(Lx, Ly[, Lz])")
        box = dims[:d]
    box = np.asarray(box, float)
    if box.shape != (d,) or not np.all(box > 0):
        raise CoarseGrainError(f"box: expected {d} positive lengths, got {box.tolist()}")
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
    if isinstance(run, (str, os.PathLike)):
        return from_run(open_run(run))
    if hasattr(run, "trajectory") and hasattr(run, "atoms"):
        return from_universe(run, **options)
    raise CoarseGrainError(f"run: expected a run file path, granpost.open_run(...) or an MDAnalysis "
                           f"Universe, got {type(run).__name__}")
