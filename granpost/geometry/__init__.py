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

from .cell import (cell_integrals, first_moment, min_image, overlap_volume, particle_volume, segment_fraction,
                   surface_normal_integral, wrap)
from .grid import _grid_overlaps  # noqa: F401  (granpost.coarse calls it on validated arrays)
from .grid import CellOverlaps, Grid, SegmentFractions, grid_overlaps, grid_segments, iter_grid_overlaps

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
