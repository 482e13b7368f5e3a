"""Cell fields at a snapshot (granpost/coarse/fields.py) against brute-force quadrature (tests/naive.py)."""

from __future__ import annotations

import numpy as np

from granpost.coarse import CoarseGrain, Source
from tests import naive


def _source(pos, vel, box, periodic, R=0.5, m=1.0):
    n, d = pos.shape
    return Source(name="hand-made", dimension=d, box=np.asarray(box, float), periodic=tuple(periodic),
                  radius=np.full(n, R), mass=np.full(n, m), gravity=0.0, walls=not all(periodic),
                  times=np.zeros(1), read_frame=lambda _k: (pos.copy(), vel.copy()), run=None)


def test_cell_fields_against_quadrature():
    # five discs on a 3 x 2 grid of a 3 x 2 box: across cell walls, in a corner, across
    # the periodic x boundary, one wholly inside a cell
    pos = np.array([[1.0, 0.7], [1.9, 1.05], [0.2, 1.4], [2.5, 0.5], [1.5, 1.5]])
    vel = np.array([[1.0, -0.5], [0.3, 0.2], [-1.2, 0.7], [0.0, 2.0], [0.5, 0.5]])
    src = _source(pos, vel, (3.0, 2.0), (True, False))
    ds = CoarseGrain(src, (3, 2), "fields").run(progress=False).results
    # the disc across x = 0 contributes on both sides: the reference sums its two images
    images = np.concatenate([pos, pos[[2]] + [3.0, 0.0]])
    vimg = np.concatenate([vel, vel[[2]]])
    edges = [np.linspace(0, 3, 4), np.linspace(0, 2, 3)]
    M, P, K, N = naive.cell_fields(images, vimg, 0.5, 1.0, edges)
    # the quadrature of disc_box is exact to about 1e-10 of a disc's area
    tol = 1e-8
    np.testing.assert_allclose(ds.mass.isel(time=0).values, M, atol=tol)
    np.testing.assert_allclose(ds.momentum.isel(time=0).values, P, atol=tol)
    np.testing.assert_allclose(ds.kinetic_energy.isel(time=0).values, K, atol=tol)
    np.testing.assert_allclose(ds.number.isel(time=0).values, N, atol=tol)
    # point kernel: each disc wholly in the cell of its centre
    dp = CoarseGrain(src, (3, 2), "fields", kernel="point").run(progress=False).results
    cell = np.floor(pos / [1.0, 1.0]).astype(int)
    Mp = np.zeros((3, 2))
    for ix, iy in cell:
        Mp[ix, iy] += 1.0
    np.testing.assert_array_equal(dp.mass_point.isel(time=0).values, Mp)
