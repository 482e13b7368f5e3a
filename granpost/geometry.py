"""Exact cell geometry of discs and spheres (docs/physics.md §2, docs/geometry.md).

Four integrals of a particle of radius ``R`` centred at ``r_i`` against an
axis-aligned measurement cell ``c = [lo, hi]``:

``overlap_volume``
    ``I_c = ∫_c Θ(R - |r - r_i|) dr``, the part of the particle's area (2D) or
    volume (3D) inside the cell;
``surface_normal_integral``
    ``H_c = ∫_{∂B ∩ c} n dS``, the outward normal over the part of the particle's
    surface inside the cell; ``H_c = ∇_{r_i} I_c``;
``first_moment``
    ``K_c = ∫_c (r - r_i) Θ dr``;
``segment_fraction``
    the fraction of a segment inside the cell (the line-of-centres stress).

All are closed forms (no quadrature), for any cell size and any position,
including cells smaller than the particle.  :func:`grid_overlaps` and
:func:`grid_segments` evaluate them for arrays of particles on a regular
:class:`Grid` (periodic axes wrapped) and return a sparse list of
(particle, cell) pairs; sums over the cells of a grid telescope, so
``Σ_c I_c = V_i`` and ``Σ_c H_c = Σ_c K_c = 0`` hold to round-off.

Example
-------
>>> from granpost import geometry
>>> geometry.overlap_volume([0.5, 0.5], 0.5, [0.0, 0.0], [1.0, 1.0])  # whole disc
0.7853981633974483
>>> round(geometry.overlap_volume([0.0, 0.5], 0.5, [0.0, 0.0], [1.0, 1.0]), 12)  # half
0.392699081699
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ._kernels import geometry as _k

__all__ = [
    "CellOverlaps",
    "Grid",
    "SegmentFractions",
    "cell_integrals",
    "first_moment",
    "grid_overlaps",
    "grid_segments",
    "iter_grid_overlaps",
    "min_image",
    "overlap_volume",
    "particle_volume",
    "segment_fraction",
    "surface_normal_integral",
    "wrap",
]


# ----------------------------------------------------------------- validation
def _vector(value, name: str, dim: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a vector of numbers, got {value!r}") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D vector, got shape {arr.shape}")
    if dim is None and arr.shape[0] not in (2, 3):
        raise ValueError(f"{name}: dimension must be 2 or 3, got {arr.shape[0]}")
    if dim is not None and arr.shape[0] != dim:
        raise ValueError(f"{name}: expected {dim} components (the dimension of `center`), got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: coordinates must be finite, got {arr.tolist()}")
    return arr


def _radius(value, name: str = "radius") -> float:
    try:
        r = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(r) or r <= 0.0:
        raise ValueError(f"{name}: must be positive and finite, got {r}")
    return r


def _box(lo, hi, dim: int, names=("lo", "hi")) -> tuple[np.ndarray, np.ndarray]:
    lo = _vector(lo, names[0], dim)
    hi = _vector(hi, names[1], dim)
    bad = np.nonzero(lo >= hi)[0]
    if bad.size:
        ax = int(bad[0])
        raise ValueError(f"{names[0]}/{names[1]}: the box is empty on axis {ax} ({names[0]}={lo[ax]} >= {names[1]}={hi[ax]})")
    return lo, hi


# ------------------------------------------------------------- scalar kernels
def particle_volume(radius: float, dimension: int) -> float:
    """Area (2D) or volume (3D) of a particle of the given radius.

    Parameters
    ----------
    radius : float
        Positive radius.
    dimension : int
        2 or 3.

    Returns
    -------
    float
        ``π R²`` or ``4/3 π R³``.
    """
    r = _radius(radius)
    if dimension == 2:
        return math.pi * r * r
    if dimension == 3:
        return 4.0 / 3.0 * math.pi * r**3
    raise ValueError(f"dimension: must be 2 or 3, got {dimension!r}")


def cell_integrals(center, radius, lo, hi) -> tuple[float, np.ndarray, np.ndarray]:
    """``(I, H, K)`` of one particle against the box ``[lo, hi]`` in one pass (docs/geometry.md).

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    volume : float
        ``I_c``, the part of the particle inside the box (thesis 2.4, 6.6).
    normal : numpy.ndarray, shape (d,)
        ``H_c``, the outward normal over its surface inside the box (2.11, 2.13).
    moment : numpy.ndarray, shape (d,)
        ``K_c``, the first moment of the part inside (3.8, 3.9).
    """
    c = _vector(center, "center")
    r = _radius(radius)
    lo, hi = _box(lo, hi, c.shape[0])
    d = c.shape[0]
    out = np.empty(2 * d + 1)
    _k.box_integrals(c, r, lo, hi, out)
    return float(out[0]), out[1 : 1 + d].copy(), out[1 + d :].copy()


def overlap_volume(center, radius, lo, hi) -> float:
    """Area (2D) or volume (3D) of the disc/sphere inside the box ``[lo, hi]`` (``I_c``, thesis 2.4, 6.6).

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    float
    """
    return cell_integrals(center, radius, lo, hi)[0]


def surface_normal_integral(center, radius, lo, hi) -> np.ndarray:
    """``H_c``: the outward normal integrated over the particle's surface inside the box (2.11).

    ``H_c = ∇_center I_c``, so the overlap changes at the rate ``v · H_c``.

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    numpy.ndarray, shape (d,)
    """
    return cell_integrals(center, radius, lo, hi)[1]


def first_moment(center, radius, lo, hi) -> np.ndarray:
    """``K_c = ∫_box (r - center) Θ(R - |r - center|) dr``, the first moment of the part inside (3.8).

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    numpy.ndarray, shape (d,)
    """
    return cell_integrals(center, radius, lo, hi)[2]


def segment_fraction(a, b, lo, hi) -> float:
    """Fraction of the segment ``a → b`` inside the closed box ``[lo, hi]``.

    A segment of zero length counts as fully inside (1.0) or outside (0.0).

    Parameters
    ----------
    a, b : array_like, shape (d,)
        The segment's ends.
    lo, hi : array_like, shape (d,)
        Corners of the box.

    Returns
    -------
    float
        In ``[0, 1]``.
    """
    a = _vector(a, "a")
    b = _vector(b, "b", a.shape[0])
    lo, hi = _box(lo, hi, a.shape[0])
    r = b - a
    if not np.any(r):
        return float(np.all((a >= lo) & (a <= hi)))
    return float(_k.segment_box_fraction(a, r, lo, hi))


def wrap(positions, box, periodic) -> np.ndarray:
    """Positions wrapped into ``[0, box)`` along the periodic axes (a copy).

    Parameters
    ----------
    positions : numpy.ndarray, shape (n, d)
    box : sequence of float, length d
    periodic : sequence of bool, length d

    Returns
    -------
    numpy.ndarray, shape (n, d)
    """
    out = np.array(positions, dtype=np.float64)
    for ax, per in enumerate(periodic):
        if per:
            out[:, ax] = np.mod(out[:, ax], box[ax])
    return out


def min_image(separations, box, periodic) -> np.ndarray:
    """Minimum-image separations along the periodic axes (a copy).

    Parameters
    ----------
    separations : numpy.ndarray, shape (n, d)
    box : sequence of float, length d
    periodic : sequence of bool, length d

    Returns
    -------
    numpy.ndarray, shape (n, d)
    """
    dx = np.array(separations, dtype=np.float64)
    for ax, per in enumerate(periodic):
        if per:
            dx[:, ax] -= box[ax] * np.round(dx[:, ax] / box[ax])
    return dx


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
        # cells per axis: at most floor(2R/h) + 2, plus one at each end where the
        # kernel widens the span against rounding (_span)
        max_span = int(np.max(np.floor(2 * rad.max() / h))) + 4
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
