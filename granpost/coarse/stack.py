"""Intervals stacked as replicas of one system, so that the interval kernels run once for many.

``F`` consecutive intervals of ``n`` grains on a grid of ``nc`` cells are one system of
``F n`` grains (grain ``f n + i`` is grain ``i`` in interval ``f``) on ``F`` disjoint copies
of the grid (cell ``f nc + c``), with a start and an end time per copy.  Every sum over a
cell then runs over the rows of one interval, in the order it would alone, so a stacked
call gives each interval's terms to the bit.  :meth:`Source.stacked
<granpost.coarse.source.Source.stacked>` repeats the per-grain constants; the helpers here
turn a grain's index into its copy's cells and times.  With one replica they are the
identity, and the interval modules read as for a single interval.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..geometry import CellOverlaps, Grid, _grid_overlaps

__all__ = ["n_cells", "cells_of", "overlaps", "particle_times", "cell_times", "replica_of"]


def _replicas(src) -> int:
    return getattr(src, "replicas", 1)


def n_cells(src, grid: Grid) -> int:
    """Cells of all the copies of the grid."""
    return grid.n_cells * _replicas(src)


def replica_of(src, particles: np.ndarray) -> np.ndarray:
    """The interval (replica) of each stacked grain index."""
    return particles // src.grains if _replicas(src) > 1 else np.zeros(len(particles), np.int64)


def cells_of(src, grid: Grid, cell: np.ndarray, particles: np.ndarray) -> np.ndarray:
    """Cells of one grid, moved to the copy of the grain in each row."""
    if _replicas(src) == 1:
        return cell
    return cell + (particles // src.grains) * grid.n_cells


def cell_shift(src, grid: Grid, particles: np.ndarray) -> np.ndarray:
    """Per row, the offset of the row's grain's copy of the grid (``int64``; 0 for one system)."""
    return np.ascontiguousarray(cells_of(src, grid, np.zeros(len(particles), np.int64), particles), dtype=np.int64)


def overlaps(src, grid: Grid, pos: np.ndarray, particles: np.ndarray, what) -> CellOverlaps:
    """Cell overlaps of grains ``particles`` at ``pos`` (row ``k`` of ``ov.particle`` indexes
    ``particles``), the cells in each grain's copy of the grid."""
    ov = _grid_overlaps(pos, src.radius[particles], grid, what)
    if _replicas(src) > 1:
        ov = replace(ov, cell=cells_of(src, grid, ov.cell, particles[ov.particle]))
    return ov


def particle_times(src, t) -> np.ndarray:
    """A time per grain from a frame's time (a number, or one per replica)."""
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    return np.repeat(t, src.grains) if t.size > 1 else np.full(src.n, t[0])


def cell_times(grid: Grid, t):
    """A frame's time per cell of the stacked grid (a number stays a number)."""
    t = np.asarray(t, dtype=np.float64)
    if t.ndim == 0:
        return float(t)
    return np.repeat(t, grid.n_cells)


def replica_ends(rep: np.ndarray, F: int) -> np.ndarray:
    """Where each replica's run of the non-decreasing ``rep`` starts (``F + 1`` offsets, the last
    ``len(rep)``): replica ``f``'s rows are ``ends[f]:ends[f + 1]``."""
    if rep.size and np.any(rep[1:] < rep[:-1]):
        raise ValueError("rep: the rows must run replica after replica")
    return np.searchsorted(rep, np.arange(F + 1), side="left")


#: at most this many blocks of whole replicas for the parallel row kernels
MAX_BLOCKS = 64


def replica_blocks(src, particles: np.ndarray) -> np.ndarray:
    """Bounds of up to :data:`MAX_BLOCKS` runs of whole replicas of rows whose grains are
    ``particles`` (rows running replica after replica, as the event rows and the collisions
    do): blocks that write disjoint cells, for the parallel row kernels (``int64``, first 0,
    last ``len(particles)``).  One block for a single interval."""
    n = int(len(particles))
    F = _replicas(src)
    if F == 1 or n == 0:
        return np.array([0, n], np.int64)
    ends = replica_ends(np.asarray(particles) // src.grains, F)
    nb = min(F, MAX_BLOCKS)
    return np.ascontiguousarray(ends[np.linspace(0, F, nb + 1).astype(np.int64)], dtype=np.int64)
