"""A regular grid of cells and the sparse (particle, cell) integrals on it (docs/geometry.md)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from .._kernels import geometry as _k
from .cell import _box

# ----------------------------------------------------------------------- grid
@dataclass(frozen=True)
class Grid:
    """A regular grid of ``shape`` cells covering ``[lo, hi]``.

    Cells are numbered in C order: ``flat = (ix * ny + iy) * nz + iz``.
    On a ``periodic`` axis the grid must cover one period of the box: a particle
    across the boundary contributes to the cells on both sides.  On the other axes
    the parts of a particle outside ``[lo, hi]`` are not counted.

    Parameters
    ----------
    lo, hi : tuple of float
        Corners of the gridded region (``lo < hi``).
    shape : tuple of int
        Cells per axis (2 or 3 axes).
    periodic : tuple of bool
        Periodic axes.
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...]

    def __post_init__(self):
        d = len(self.shape)
        if d not in (2, 3):
            raise ValueError(f"shape: the grid must be 2- or 3-dimensional, got {self.shape!r}")
        for name in ("lo", "hi", "periodic"):
            if len(getattr(self, name)) != d:
                raise ValueError(f"{name}: expected {d} entries (one per axis of `shape`), got {getattr(self, name)!r}")
        for ax, n in enumerate(self.shape):
            if int(n) != n or n < 1:
                raise ValueError(f"shape: axis {ax} needs a positive whole number of cells, got {n!r}")
        _box(self.lo, self.hi, d)
        object.__setattr__(self, "lo", tuple(float(v) for v in self.lo))
        object.__setattr__(self, "hi", tuple(float(v) for v in self.hi))
        object.__setattr__(self, "shape", tuple(int(v) for v in self.shape))
        object.__setattr__(self, "periodic", tuple(bool(v) for v in self.periodic))

    @classmethod
    def from_box(cls, box: Sequence[float], cells: Sequence[int], periodic: Sequence[bool] | None = None) -> Grid:
        """The grid of ``cells`` covering ``[0, box]`` (a scene's box)."""
        d = len(box)
        return cls(tuple([0.0] * d), tuple(box), tuple(cells), tuple(periodic) if periodic is not None else (False,) * d)

    @property
    def dimension(self) -> int:
        return len(self.shape)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    @property
    def spacing(self) -> np.ndarray:
        return (np.asarray(self.hi) - np.asarray(self.lo)) / np.asarray(self.shape)

    @property
    def cell_volume(self) -> float:
        """Area (2D) or volume (3D) of one cell."""
        return float(np.prod(self.spacing))

    def edges(self, axis: int) -> np.ndarray:
        """Cell edges along ``axis``, shape ``(shape[axis] + 1,)``."""
        return np.linspace(self.lo[axis], self.hi[axis], self.shape[axis] + 1)

    def centres(self, axis: int) -> np.ndarray:
        """Cell centres along ``axis``, shape ``(shape[axis],)``."""
        e = self.edges(axis)
        return 0.5 * (e[1:] + e[:-1])

    def unravel(self, flat) -> tuple[np.ndarray, ...]:
        """Per-axis cell indices of the ``flat`` cell numbers."""
        return np.unravel_index(np.asarray(flat), self.shape)

    def cell_box(self, flat: int) -> tuple[np.ndarray, np.ndarray]:
        """Corners ``(lo, hi)`` of the cell with flat number ``flat``."""
        idx = np.array([int(i) for i in self.unravel(int(flat))])
        lo = np.asarray(self.lo) + idx * self.spacing
        return lo, lo + self.spacing

    def cell_index(self, positions) -> np.ndarray:
        """Per-axis index of the cell holding each point.

        Periodic axes wrap (a point at ``hi`` is in the first cell); on the other axes a
        point outside the grid is given the nearest cell.

        Parameters
        ----------
        positions : array_like, shape (n, d)

        Returns
        -------
        numpy.ndarray of int64, shape (n, d)
        """
        pos = np.asarray(positions, dtype=np.float64)
        idx = np.floor((pos - np.asarray(self.lo)) / self.spacing).astype(np.int64)
        for ax in range(self.dimension):
            n = self.shape[ax]
            idx[:, ax] = np.mod(idx[:, ax], n) if self.periodic[ax] else np.clip(idx[:, ax], 0, n - 1)
        return idx

    def cell_of(self, positions) -> np.ndarray:
        """Flat index of the cell holding each point (see :meth:`cell_index`).

        Parameters
        ----------
        positions : array_like, shape (n, d)

        Returns
        -------
        numpy.ndarray of int64, shape (n,)
        """
        return np.ravel_multi_index(tuple(self.cell_index(positions).T), self.shape)

    def _arrays(self):
        return (
            np.asarray(self.lo, dtype=np.float64),
            self.spacing.astype(np.float64),
            np.asarray(self.shape, dtype=np.int64),
            np.asarray(self.periodic, dtype=np.bool_),
        )


@dataclass
class CellOverlaps:
    """Sparse (particle, cell) pairs with their exact cell integrals.

    Rows are grouped by particle, in increasing particle order.

    Attributes
    ----------
    grid : Grid
    particle, cell : numpy.ndarray of int64, shape (m,)
        The particle and flat cell index of each row.
    volume : numpy.ndarray, shape (m,)
        ``I_c``.
    normal, moment : numpy.ndarray, shape (m, d) or (m, 0)
        ``H_c`` and ``K_c`` (no columns when not asked for).
    """

    grid: Grid
    particle: np.ndarray
    cell: np.ndarray
    volume: np.ndarray
    normal: np.ndarray
    moment: np.ndarray

    def __len__(self) -> int:
        return int(self.cell.shape[0])

    def cell_sum(self, weights=None, what: str = "volume") -> np.ndarray:
        """``Σ_i w_i X_{c,i}`` on the grid.

        Parameters
        ----------
        weights : array_like, shape (n_particles,), optional
            Per-particle weights ``w_i`` (default 1).
        what : {"volume", "normal", "moment"}
            The integral ``X`` summed.

        Returns
        -------
        numpy.ndarray
            Shape ``grid.shape`` (volume) or ``grid.shape + (d,)``.
        """
        x = getattr(self, what)
        w = np.ones(len(self)) if weights is None else np.asarray(weights, dtype=np.float64)[self.particle]
        n = self.grid.n_cells
        if x.ndim == 1:
            out = np.bincount(self.cell, weights=w * x, minlength=n)
            return out.reshape(self.grid.shape)
        out = np.stack([np.bincount(self.cell, weights=w * x[:, q], minlength=n) for q in range(x.shape[1])], axis=-1)
        return out.reshape(self.grid.shape + (x.shape[1],))


@dataclass
class SegmentFractions:
    """Sparse (segment, cell) pairs: ``fraction[k]`` of segment ``segment[k]`` lies in ``cell[k]``.

    Attributes
    ----------
    grid : Grid
    segment, cell : numpy.ndarray of int64, shape (m,)
    fraction : numpy.ndarray, shape (m,)
    """

    grid: Grid
    segment: np.ndarray
    cell: np.ndarray
    fraction: np.ndarray

    def __len__(self) -> int:
        return int(self.cell.shape[0])


def _particles(centers, radii, grid: Grid, name="centers"):
    pos = np.asarray(centers, dtype=np.float64)
    d = grid.dimension
    if pos.ndim != 2 or pos.shape[1] != d:
        raise ValueError(f"{name}: expected shape (n, {d}) for a {d}-D grid, got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        bad = int(np.nonzero(~np.isfinite(pos).all(axis=1))[0][0])
        raise ValueError(f"{name}: row {bad} is not finite ({pos[bad].tolist()})")
    rad = np.asarray(radii, dtype=np.float64)
    if rad.ndim == 0:
        rad = np.full(pos.shape[0], float(rad))
    if rad.shape != (pos.shape[0],):
        raise ValueError(f"radii: expected a number or shape ({pos.shape[0]},), got {rad.shape}")
    if not np.all(np.isfinite(rad) & (rad > 0)):
        bad = int(np.nonzero(~(np.isfinite(rad) & (rad > 0)))[0][0])
        raise ValueError(f"radii: must be positive and finite, entry {bad} is {rad[bad]}")
    lo, h, shape, per = grid._arrays()
    for ax in range(d):
        if per[ax] and np.any(2 * rad > (grid.hi[ax] - grid.lo[ax])):
            raise ValueError(
                f"radii: a particle is wider than the periodic axis {ax} of the grid "
                f"({grid.hi[ax] - grid.lo[ax]}); it would overlap its own image"
            )
    return np.ascontiguousarray(pos), np.ascontiguousarray(rad)


_WHAT = {"volume": 0, "normal": 1, "moment": 2}


def _columns(what, d: int) -> int:
    if isinstance(what, str):
        what = (what,)
    level = 0
    for w in what:
        if w not in _WHAT:
            raise ValueError(f"what: unknown integral {w!r}; choose from {sorted(_WHAT)}")
        level = max(level, _WHAT[w])
    return 1 + level * d


def grid_overlaps(centers, radii, grid: Grid, what=("volume", "normal", "moment")) -> CellOverlaps:
    """Every (particle, cell) pair where the particle touches the cell, with I, H, K.

    Pairs that only touch (zero overlap) are left out; one cut within round-off of
    tangency may come with a volume of order 1e-16 V, of either sign.

    Parameters
    ----------
    centers : array_like, shape (n, d)
        Particle centres; on a periodic axis they may lie anywhere (they are wrapped).
    radii : float or array_like, shape (n,)
        Positive radii, narrower than every periodic axis.
    grid : Grid
    what : str or sequence of str
        The integrals wanted, ``"volume"``, ``"normal"``, ``"moment"``; the others are
        not computed and come back as arrays with no columns.

    Returns
    -------
    CellOverlaps
        Rows grouped by particle, in increasing particle order.

    Raises
    ------
    ValueError
        Naming the argument with a bad shape, a non-finite entry or a bad radius.
    """
    pos, rad = _particles(centers, radii, grid)
    return _overlaps(pos, rad, grid, 0, _columns(what, grid.dimension))


def _grid_overlaps(pos: np.ndarray, rad: np.ndarray, grid: Grid, what) -> CellOverlaps:
    """:func:`grid_overlaps` on arrays already validated by the caller (contiguous float64
    ``(n, d)`` positions, ``(n,)`` positive radii narrower than every periodic axis)."""
    return _overlaps(pos, rad, grid, 0, _columns(what, grid.dimension))


def iter_grid_overlaps(
    centers, radii, grid: Grid, chunk: int = 65536, what=("volume", "normal", "moment")
) -> Iterator[CellOverlaps]:
    """:func:`grid_overlaps` in chunks of ``chunk`` particles (bounded memory).

    Parameters
    ----------
    centers, radii, grid, what
        As :func:`grid_overlaps`.
    chunk : int
        Particles per chunk.

    Yields
    ------
    CellOverlaps
        One per chunk, with global particle indices.
    """
    pos, rad = _particles(centers, radii, grid)
    if chunk < 1:
        raise ValueError(f"chunk: must be at least 1, got {chunk}")
    nq = _columns(what, grid.dimension)
    for start in range(0, pos.shape[0], chunk):
        yield _overlaps(pos[start : start + chunk], rad[start : start + chunk], grid, start, nq)


def _offsets(counts):
    """Row offsets of a sparse output: the rows of item ``i`` are ``offsets[i]:offsets[i+1]``."""
    offsets = np.zeros(counts.shape[0] + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    return offsets


def _max_span(radius: float, spacing) -> int:
    """Cells per axis a particle of ``radius`` can touch: at most floor(2R/h) + 2, plus one at
    each end where the kernels widen the span against rounding (``_kernels.geometry._span``)."""
    return int(np.max(np.floor(2 * radius / np.asarray(spacing)))) + 4


def _overlaps(pos, rad, grid: Grid, first: int, nq: int) -> CellOverlaps:
    lo, h, shape, per = grid._arrays()
    d = grid.dimension
    n = pos.shape[0]
    counts = np.empty(n, np.int64)
    if n:
        _k.count_cells(n, pos, rad, lo, h, shape, per, counts)
    offsets = _offsets(counts)
    total = int(offsets[-1])
    cell = np.empty(total, np.int64)
    val = np.empty((total, nq))
    if total:
        max_span = _max_span(float(rad.max()), h)
        _k.fill_cells(n, pos, rad, lo, h, shape, per, offsets, max_span, cell, val)
    particle = np.repeat(np.arange(first, first + n, dtype=np.int64), counts)
    # a cell touched within round-off of tangency; H alone may be nonzero there
    # (a slice 1e-16 inside the surface is 1e-8 wide) and must stay for Σ H = 0
    empty = ~np.any(val != 0.0, axis=1)
    if np.any(empty):
        keep = ~empty
        particle, cell, val = particle[keep], cell[keep], val[keep]
        total = int(cell.shape[0])
    normal = val[:, 1 : 1 + d].copy() if nq > 1 else np.empty((total, 0))
    moment = val[:, 1 + d :].copy() if nq > 1 + d else np.empty((total, 0))
    return CellOverlaps(grid, particle, cell, val[:, 0].copy(), normal, moment)


def grid_segments(starts, vectors, grid: Grid) -> SegmentFractions:
    """Fraction of each segment ``starts[k] → starts[k] + vectors[k]`` in each cell it crosses.

    Pieces outside a non-periodic grid are dropped (their fractions are missing
    from the sum).  A zero-length segment gets fraction 1 in the cell holding it.

    Parameters
    ----------
    starts : array_like, shape (n, d)
        Segment starts.
    vectors : array_like, shape (n, d)
        Segment vectors, the minimum image on periodic axes (the walk wraps there).
    grid : Grid

    Returns
    -------
    SegmentFractions
    """
    a = np.ascontiguousarray(np.asarray(starts, dtype=np.float64))
    r = np.ascontiguousarray(np.asarray(vectors, dtype=np.float64))
    d = grid.dimension
    for name, arr in (("starts", a), ("vectors", r)):
        if arr.ndim != 2 or arr.shape[1] != d:
            raise ValueError(f"{name}: expected shape (n, {d}) for a {d}-D grid, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: all entries must be finite")
    if a.shape != r.shape:
        raise ValueError(f"vectors: shape {r.shape} does not match starts {a.shape}")
    lo, h, shape, per = grid._arrays()
    n = a.shape[0]
    counts = np.empty(n, np.int64)
    if n:
        _k.count_segment_cells(n, a, r, lo, h, shape, per, counts)
    offsets = _offsets(counts)
    cell = np.empty(int(offsets[-1]), np.int64)
    frac = np.empty(int(offsets[-1]))
    if n:
        _k.fill_segment_cells(n, a, r, lo, h, shape, per, offsets, cell, frac)
    seg = np.repeat(np.arange(n, dtype=np.int64), counts)
    keep = cell >= 0
    return SegmentFractions(grid, seg[keep], cell[keep], frac[keep])
