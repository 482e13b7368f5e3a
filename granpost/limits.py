"""Resource limits, checked before any work: a run file that would fill the disk, a run or a
grid that cannot fit in memory, is refused with the estimate and the key to change.

The limits default to the free disk space (of the output's folder) and the available memory
(``MemAvailable`` of ``/proc/meminfo``); ``GRANPOST_MAX_FILE_BYTES`` and
``GRANPOST_MAX_MEMORY_BYTES`` (or the functions' keywords) set them explicitly.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

__all__ = ["ResourceError", "available_memory", "check_run", "check_grid", "snapshot_bytes", "file_limit",
           "ENGINE_BYTES"]

#: bytes the engine holds per particle, measured (2D 824, 3D 1234 at N = 4000, log buffers
#: included), with room to spare; plus a fixed 64 MiB for the log buffers and the writer
ENGINE_BYTES = {2: 1000, 3: 1500}
ENGINE_FIXED = 64 << 20


class ResourceError(ValueError):
    """A run or a grid that would exceed the disk or the memory (the message names the key to change)."""


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None if unknown."""
    env = os.environ.get("GRANPOST_MAX_MEMORY_BYTES")
    if env:
        return int(float(env))
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _free_disk(path: Path) -> int | None:
    env = os.environ.get("GRANPOST_MAX_FILE_BYTES")
    if env:
        return int(float(env))
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        return shutil.disk_usage(folder).free
    except OSError:
        return None


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"


def file_limit(out) -> int | None:
    """The size a run file may reach while it is written: ``GRANPOST_MAX_FILE_BYTES``, or the free
    space of its folder now, less a reserve (1 GiB, or a tenth of the free space if that is less),
    so that a run never fills the disk; None if unknown."""
    env = os.environ.get("GRANPOST_MAX_FILE_BYTES")
    if env:
        return int(float(env))
    free = _free_disk(Path(out))
    if free is None:
        return None
    return free - min(1 << 30, free // 10)


def snapshot_bytes(scene) -> int:
    """Bytes of a run file's snapshots: positions and velocities, three components each (8 or 4
    bytes, ``snapshot_precision``)."""
    item = 4 if getattr(scene, "snapshot_precision", "float64") == "float32" else 8
    return int(scene.n_snapshots) * int(scene.count) * 2 * 3 * item


def event_bytes(dimension: int) -> int:
    """Bytes of one logged event in a run file: time (8), i and j (4 each) and six d-vectors of
    float64 (before the lzf compression of time, i and j, which is small)."""
    return 16 + 6 * 8 * int(dimension)


def projected_run_bytes(scene, events: int, elapsed: float) -> int:
    """A run file's size at its end: the snapshots, and the event log at the rate of ``events``
    logged over ``elapsed`` units of the recorded time."""
    span = scene.end - scene.equilibrate
    rate = events / elapsed if elapsed > 0 else 0.0
    return int(snapshot_bytes(scene) + rate * span * event_bytes(scene.dimension))


def check_run(scene, out, *, max_file_bytes: int | None = None, max_memory_bytes: int | None = None) -> None:
    """Refuse a run whose snapshots alone would not fit on the disk, or whose engine would not fit in memory.

    Parameters
    ----------
    scene : granpost.Scene
    out : path
        The run file (its folder's free space is the default disk limit).
    max_file_bytes, max_memory_bytes : int, optional
        Limits instead of the free disk space and the available memory.

    Raises
    ------
    ResourceError
        With the estimate and the scene keys that set it.
    """
    disk = max_file_bytes if max_file_bytes is not None else _free_disk(Path(out))
    snaps = snapshot_bytes(scene)
    if disk is not None and snaps > disk:
        raise ResourceError(
            f"time.snapshot_every: {scene.n_snapshots} snapshots of {scene.count} particles need {_size(snaps)} "
            f"(the event log comes on top), but {_size(disk)} are free for {out}; raise time.snapshot_every, "
            "lower time.end or particles.count, or write elsewhere (GRANPOST_MAX_FILE_BYTES sets the limit)")
    memory = max_memory_bytes if max_memory_bytes is not None else available_memory()
    need = scene.count * ENGINE_BYTES[scene.dimension] + ENGINE_FIXED
    if memory is not None and need > memory:
        raise ResourceError(
            f"particles.count: {scene.count} particles need about {_size(need)} of memory for the engine, but "
            f"{_size(memory)} are available; lower particles.count (GRANPOST_MAX_MEMORY_BYTES sets the limit)")


def grid_bytes(grid, radius: float, n_particles: int, snapshots_held: int, floats_per_cell: int) -> int:
    """Estimated bytes of a coarse-graining: the cell arrays of the snapshots held, and one
    snapshot's (particle, cell) pairs (a particle overlaps about ``Π (2R/h + 1)`` cells)."""
    cells_per_particle = math.prod(math.ceil(2 * radius / h) + 1 for h in grid.spacing)
    d = grid.dimension
    pairs = n_particles * cells_per_particle * (3 + 2 * d) * 8
    return grid.n_cells * snapshots_held * floats_per_cell * 8 + pairs


def check_grid(grid, radius: float, n_particles: int, snapshots_held: int, floats_per_cell: int, *,
               max_memory_bytes: int | None = None) -> None:
    """Refuse a grid whose arrays cannot be allocated (see :func:`grid_bytes`).

    Raises
    ------
    ResourceError
        Naming ``cells`` (and ``chunk`` or ``snapshots`` where they are the cause), with the estimate.
    """
    memory = max_memory_bytes if max_memory_bytes is not None else available_memory()
    need = grid_bytes(grid, radius, n_particles, snapshots_held, floats_per_cell)
    if memory is not None and need > memory:
        raise ResourceError(
            f"cells: {' x '.join(map(str, grid.shape))} cells ({grid.n_cells} in all) need about {_size(need)} of "
            f"memory ({snapshots_held} snapshot(s) held, {floats_per_cell} numbers per cell and snapshot), but "
            f"{_size(memory)} are available; use fewer cells, a smaller chunk= or coarse_grain_to_netcdf, or "
            "select fewer snapshots (GRANPOST_MAX_MEMORY_BYTES sets the limit)")
