"""Cell geometry kernels (docs/physics.md §2) against closed forms, references and identities.

Tolerances:
* closed forms and identities: 1e-12 relative to the particle's V (or R^{d-1}, R^{d+1}
  for H, K): the kernels are closed forms too, so only round-off separates them
  (a few ulps of terms of size V, times the handful of terms in an inclusion-exclusion);
* quadrature references (tests/naive.py): 1e-10, from the quadrature's own 1e-13
  request with some slack for the kinks it integrates across;
* finite differences for H = grad I: step 1e-5 R, truncation h^2/6 |I'''| stays below
  2e-6 R^{d-1} when no plane or vertex is within 1e-3 R of tangency (I''' ~ delta^{-3/2}),
  round-off eps V / h ~ 1e-10.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import naive
from granpost import geometry as G
from tests.conftest import compiled_and_interpreted

ROUND = 1e-12
QUAD = 1e-10


def vol(R, d):
    return math.pi * R * R if d == 2 else 4.0 / 3.0 * math.pi * R**3


BIG = 10.0


# ------------------------------------------------------------- thesis closed forms
def I2c(d, R):
    return R * R * (math.acos(d / R) - d / R * math.sqrt(1 - (d / R) ** 2))


@pytest.mark.parametrize("d", [0.0, 0.1, 0.37, 0.49, 0.5])
def test_thesis_two_piece_split(d):
    R = 0.5
    I = G.overlap_volume([0.0, 0.0], R, [d, -BIG], [BIG, BIG])
    assert I == pytest.approx(I2c(d, R), rel=ROUND, abs=ROUND * R * R)
    # the other side: the rest of the disc
    I_rest = G.overlap_volume([0.0, 0.0], R, [-BIG, -BIG], [d, BIG])
    assert I + I_rest == pytest.approx(math.pi * R * R, rel=ROUND)


@pytest.mark.parametrize("d1,d2", [(0.3, 0.45), (0.4, 0.4), (0.0, 0.5), (0.36, 0.36)])
def test_thesis_three_piece_split(d1, d2):
    # the vertex (d1, d2) lies outside the disc: three pieces, the one holding the centre
    R = 0.5
    assert d1 * d1 + d2 * d2 >= R * R
    I3 = G.overlap_volume([0.0, 0.0], R, [-BIG, -BIG], [d1, d2])
    assert I3 == pytest.approx(math.pi * R * R - I2c(d1, R) - I2c(d2, R), rel=ROUND)


@pytest.mark.parametrize("d1,d2", [(0.1, 0.2), (0.0, 0.0), (0.3, 0.35), (0.05, 0.49)])
def test_thesis_four_piece_split_and_arc(d1, d2):
    R = 0.5
    s1, s2 = math.sqrt(1 - (d1 / R) ** 2), math.sqrt(1 - (d2 / R) ** 2)
    I4 = 0.5 * R * R * (2 * d1 * d2 / R**2 - d1 / R * s1 - d2 / R * s2 + math.acos(d1 / R) - math.asin(d2 / R))
    I, H, _ = G.cell_integrals([0.0, 0.0], R, [d1, d2], [BIG, BIG])
    assert I == pytest.approx(I4, rel=ROUND, abs=ROUND * R * R)
    # eq. 2.13, fig. 2.7: the cell's left wall at distance d1 left of the centre, its
    # bottom wall d2 above it
    _, H, _ = G.cell_integrals([0.0, 0.0], R, [-d1, d2], [BIG, BIG])
    expect = [math.sqrt(R * R - d1 * d1) - d2, d1 + math.sqrt(R * R - d2 * d2)]
    np.testing.assert_allclose(H, expect, rtol=0, atol=ROUND * R)


@pytest.mark.parametrize("d", [0.0, 0.2, 0.45])
def test_thesis_half_plane_moment(d):
    # eq. 3.9: the piece x < d has K_x = -(2/3)(R^2 - d^2)^{3/2}, K_y = 0
    R = 0.5
    K = G.first_moment([0.0, 0.0], R, [-BIG, -BIG], [d, BIG])
    np.testing.assert_allclose(K, [-2 / 3 * (R * R - d * d) ** 1.5, 0.0], rtol=0, atol=ROUND * R**3)


def test_thesis_three_cell_moment_table():
    # Table "division 3 celdas" after eq. 3.9: a vertical wall at x = d1 and, on its
    # right only, a horizontal wall d2 below the centre; the cap below that wall lies
    # wholly right of x = d1 (so cell III holds nothing).
    R, d1, d2 = 1.0, -0.6, 0.9
    assert math.sqrt(R * R - d2 * d2) < -d1
    s1, s2 = (R * R - d1 * d1) ** 1.5, (R * R - d2 * d2) ** 1.5
    c = [0.0, 0.0]
    cells = {
        "I": ([-BIG, -d2], [d1, BIG]),
        "II": ([d1, -d2], [BIG, BIG]),
        "III": ([-BIG, -BIG], [d1, -d2]),
        "IV": ([d1, -BIG], [BIG, -d2]),
    }
    table = {"I": (-2 / 3 * s1, 0), "II": (2 / 3 * s1, 2 / 3 * s2), "III": (0, 0), "IV": (0, -2 / 3 * s2)}
    for name, (lo, hi) in cells.items():
        np.testing.assert_allclose(G.first_moment(c, R, lo, hi), table[name], rtol=0, atol=ROUND, err_msg=name)


@pytest.mark.parametrize("d1,d2", [(0.2, 0.3), (-0.25, 0.4), (0.1, -0.6), (0.0, 0.0)])
def test_thesis_four_cell_moment_table(d1, d2):
    # Table "division 4 celdas" after eq. 3.9, vertex at signed offsets (d1, d2).
    # The K_x column holds for I = {x<d1,y<d2}, II = {x>d1,y<d2}, III = {x<d1,y>d2},
    # IV = {x>d1,y>d2}.  The printed K_y column is that of the point-reflected
    # division (I <-> IV, II <-> III): with the labels of the K_x column it breaks
    # the x <-> y symmetry of cells I and IV, so it cannot describe the same cells.
    # Our K agrees with the quadrature reference (test_against_quadrature_2d).
    R = 1.0
    s1, s2 = (R * R - d1 * d1) ** 1.5, (R * R - d2 * d2) ** 1.5
    A = lambda sgn: 3 * d2 * R * R - 3 * d1 * d1 * d2 - d2**3 + sgn * 2 * s1  # noqa: E731
    B = lambda sgn: 3 * d1 * R * R - 3 * d1 * d2 * d2 - d1**3 + sgn * 2 * s2  # noqa: E731
    Kx = {"I": -A(1) / 6, "II": A(1) / 6, "III": A(-1) / 6, "IV": -A(-1) / 6}
    Ky = {"I": -B(-1) / 6, "II": B(1) / 6, "III": B(-1) / 6, "IV": -B(1) / 6}
    quad = {
        "I": ([-BIG, -BIG], [d1, d2]),
        "II": ([d1, -BIG], [BIG, d2]),
        "III": ([-BIG, d2], [d1, BIG]),
        "IV": ([d1, d2], [BIG, BIG]),
    }
    reflected = {"I": "IV", "II": "III", "III": "II", "IV": "I"}
    for name, (lo, hi) in quad.items():
        K = G.first_moment([0.0, 0.0], R, lo, hi)
        assert K[0] == pytest.approx(Kx[name], abs=ROUND), name
        assert K[1] == pytest.approx(Ky[reflected[name]], abs=ROUND), name


@pytest.mark.parametrize("d", [-0.5, -0.2, 0.0, 0.31, 0.5])
def test_thesis_sphere_cap(d):
    # eq. 6.6: the part of a sphere below a plane at height d
    R = 0.5
    I = G.overlap_volume([0.0, 0.0, 0.0], R, [-BIG, -BIG, -BIG], [BIG, BIG, d])
    expect = math.pi * R**3 / 3 * (2 - d / R) * (1 + d / R) ** 2
    assert I == pytest.approx(expect, rel=ROUND, abs=ROUND * R**3)
    # and the 3D half-space moment: K_z = -∫ (s^2 - rho^2)/2 over the cut disc = -pi s^4/4
    K = G.first_moment([0.0, 0.0, 0.0], R, [-BIG, -BIG, -BIG], [BIG, BIG, d])
    np.testing.assert_allclose(K, [0, 0, -math.pi * (R * R - d * d) ** 2 / 4], rtol=0, atol=ROUND * R**4)


# ----------------------------------------------------------- quadrature reference
def random_cases(d, n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        R = rng.uniform(0.1, 1.0)
        c = rng.uniform(-1, 1, d)
        size = rng.choice([0.05, 0.2, 1.0, 3.0]) * R * rng.uniform(0.5, 2.0, d)
        lo = c + rng.uniform(-1.5, 1.0, d) * R
        if k % 4 == 1:  # centre on a cell wall
            lo[0] = c[0]
        if k % 4 == 2:  # centre on a cell corner
            lo[:] = c - size
        if k % 4 == 3:  # a wall exactly tangent
            lo[-1] = c[-1] + R
        out.append((c, R, lo, lo + size))
    return out


@pytest.mark.parametrize("case", random_cases(2, 80, 1))
def test_against_quadrature_2d(case):
    c, R, lo, hi = case
    I, H, K = G.cell_integrals(c, R, lo, hi)
    Iq, Kq = naive.disc_box(c, R, lo, hi)
    Hq = naive.disc_box_normal(c, R, lo, hi)
    assert abs(I - Iq) <= QUAD * R**2
    np.testing.assert_allclose(H, Hq, rtol=0, atol=QUAD * R)
    np.testing.assert_allclose(K, Kq, rtol=0, atol=QUAD * R**3)


@pytest.mark.parametrize("case", random_cases(3, 12, 2))
def test_against_quadrature_3d(case):
    c, R, lo, hi = case
    I, H, K = G.cell_integrals(c, R, lo, hi)
    Iq, Kq = naive.sphere_box(c, R, lo, hi)
    Hq = naive.sphere_box_normal(c, R, lo, hi)
    assert abs(I - Iq) <= QUAD * R**3
    np.testing.assert_allclose(H, Hq, rtol=0, atol=QUAD * R**2)
    np.testing.assert_allclose(K, Kq, rtol=0, atol=QUAD * R**4)


# ----------------------------------------------------------------- identities
coord = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)


@st.composite
def particles_on_grid(draw):
    d = draw(st.sampled_from([2, 3]))
    R = draw(st.floats(0.2, 1.0))
    # cells from a fifth of a diameter to three diameters
    h = np.array([draw(st.floats(0.4 * R, 6.0 * R)) for _ in range(d)])
    periodic = tuple(draw(st.booleans()) for _ in range(d))
    centre = np.array([draw(coord) for _ in range(d)])
    lo = np.array([draw(coord) for _ in range(d)])
    shape = []
    for ax in range(d):
        if periodic[ax]:
            n = draw(st.integers(max(1, math.ceil(2 * R / h[ax]) + 1), 8))
        else:
            # cover the particle on this axis, with a cell to spare at each end (a grid
            # boundary tangent to the particle within round-off would cut a sliver off)
            k0 = math.floor((centre[ax] - R - lo[ax]) / h[ax]) - 1 - draw(st.integers(0, 1))
            lo[ax] += k0 * h[ax]
            n = math.floor((centre[ax] + R - lo[ax]) / h[ax]) + 2 + draw(st.integers(0, 1))
        shape.append(n)
    grid = G.Grid(tuple(lo), tuple(lo + h * np.array(shape)), tuple(shape), periodic)
    return grid, centre, R


@settings(deadline=None)
@given(particles_on_grid())
def test_tiling_sums(case):
    grid, c, R = case
    d = grid.dimension
    ov = G.grid_overlaps(c[None, :], R, grid)
    # a cut within round-off of tangency may give a piece of either sign at round-off level
    assert np.all(ov.volume >= -ROUND * vol(R, d))
    assert abs(ov.volume.sum() - vol(R, d)) <= ROUND * vol(R, d)
    np.testing.assert_allclose(ov.normal.sum(axis=0), 0.0, atol=ROUND * R ** (d - 1) * len(ov))
    np.testing.assert_allclose(ov.moment.sum(axis=0), 0.0, atol=ROUND * R ** (d + 1) * len(ov))
    # the first moment of the pieces about the origin adds up to the particle's: sum(K + r I) = V r
    r_i = c
    np.testing.assert_allclose(
        (ov.moment + ov.volume[:, None] * r_i).sum(axis=0), vol(R, d) * r_i, atol=ROUND * (1 + np.abs(r_i).max()) * vol(R, d) * len(ov)
    )


def _margins_ok(c, R, lo, hi, margin):
    d = len(c)
    for ax in range(d):
        for p in (lo[ax], hi[ax]):
            if abs(abs(p - c[ax]) - R) < margin:
                return False
    for mask in range(1 << d):
        v = np.array([hi[ax] if (mask >> ax) & 1 else lo[ax] for ax in range(d)])
        if abs(np.linalg.norm(v - c) - R) < margin:
            return False
        # edges (3D): distance from the centre to the line of an edge
        if d == 3:
            for ax in range(3):
                other = [a for a in range(3) if a != ax]
                if abs(math.hypot(*(v[other] - c[other])) - R) < margin:
                    return False
    return True


@settings(deadline=None)
@given(
    st.sampled_from([2, 3]),
    st.floats(0.2, 1.0),
    st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
    st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
    st.lists(st.floats(0.1, 2.0), min_size=3, max_size=3),
)
def test_normal_is_gradient_of_volume(d, R, c, lo, size):
    c, lo = np.array(c[:d]), np.array(lo[:d])
    hi = lo + np.array(size[:d])
    assume(_margins_ok(c, R, lo, hi, 1e-3 * R))
    step = 1e-5 * R
    H = G.surface_normal_integral(c, R, lo, hi)
    for ax in range(d):
        e = np.zeros(d)
        e[ax] = step
        fd = (G.overlap_volume(c + e, R, lo, hi) - G.overlap_volume(c - e, R, lo, hi)) / (2 * step)
        assert abs(fd - H[ax]) <= 2e-6 * R ** (d - 1), (ax, fd, H[ax])


@settings(deadline=None)
@given(
    st.sampled_from([2, 3]),
    st.lists(coord, min_size=3, max_size=3),
    st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3),
    st.lists(st.integers(1, 7), min_size=3, max_size=3),
)
def test_segment_fractions_sum_to_one(d, a, r, shape):
    grid = G.Grid((-1.0,) * d, (2.0,) * d, tuple(shape[:d]), (True,) * d)
    a, r = np.array(a[:d]), np.array(r[:d])
    seg = G.grid_segments(a[None], r[None], grid)
    assert np.all(seg.fraction > 0)  # pieces are differences of increasing crossing parameters
    assert abs(seg.fraction.sum() - 1.0) <= 1e-13


def test_segment_fractions_against_scalar_and_naive():
    rng = np.random.default_rng(4)
    grid = G.Grid((0.0, 0.0, 0.0), (3.0, 2.0, 2.5), (6, 4, 5), (False,) * 3)
    a = rng.uniform(0.95, 1.05, (30, 3))  # with |r| < 0.9 the segment stays in the grid
    r = rng.uniform(-1, 1, (30, 3)) * 0.9
    seg = G.grid_segments(a, r, grid)
    for k in range(30):
        rows = seg.segment == k
        assert seg.fraction[rows].sum() == pytest.approx(1.0, abs=1e-13)
        for cell, f in zip(seg.cell[rows], seg.fraction[rows]):
            lo, hi = grid.cell_box(cell)
            assert f == pytest.approx(G.segment_fraction(a[k], a[k] + r[k], lo, hi), abs=1e-12)
        lo, hi = grid.cell_box(seg.cell[rows][0])
        # error of the midpoint count: at most one sample per crossing of the box
        assert G.segment_fraction(a[k], a[k] + r[k], lo, hi) == pytest.approx(
            naive.segment_fraction(a[k], a[k] + r[k], lo, hi), abs=2e-6
        )


def test_segment_edge_cases():
    lo, hi = [0.0, 0.0], [1.0, 1.0]
    assert G.segment_fraction([0.5, 0.5], [0.5, 0.5], lo, hi) == 1.0
    assert G.segment_fraction([-1.0, 0.5], [2.0, 0.5], lo, hi) == pytest.approx(1 / 3)
    assert G.segment_fraction([2.0, 2.0], [3.0, 3.0], lo, hi) == 0.0
    grid = G.Grid((0.0, 0.0), (1.0, 1.0), (4, 4), (True, True))
    seg = G.grid_segments([[0.1, 0.1]], [[0.0, 0.0]], grid)
    assert seg.fraction.tolist() == [1.0] and seg.cell.tolist() == [0]
    # across the periodic wall: half on each side
    seg = G.grid_segments([[0.9, 0.1]], [[0.2, 0.0]], grid)
    assert sorted(seg.cell.tolist()) == [0, 12]
    np.testing.assert_allclose(seg.fraction, [0.5, 0.5], atol=1e-15)


# ------------------------------------------------------------ grid vs scalar
@pytest.mark.parametrize("d,cells,R", [(2, (7, 5), 0.5), (2, (30, 30), 0.5), (3, (4, 5, 3), 0.5), (3, (12, 12, 12), 0.5)])
def test_grid_against_scalar(d, cells, R):
    rng = np.random.default_rng(d * 100 + cells[0])
    box = np.array([6.0, 5.0, 4.0][:d])
    periodic = (True, False, True)[:d]
    grid = G.Grid.from_box(box, cells, periodic)
    pos = rng.uniform(0, box, (40, d))
    pos[0, 0] = 0.0  # on the periodic wall
    pos[1] = grid.edges(0)[2], grid.edges(1)[1], *([grid.edges(2)[1]] if d == 3 else [])  # on a vertex
    ov = G.grid_overlaps(pos, R, grid)
    h = grid.spacing
    for k in range(len(ov)):
        i, cell = ov.particle[k], ov.cell[k]
        lo, hi = grid.cell_box(cell)
        tot = np.zeros(2 * d + 1)
        # sum over the periodic images that can reach the cell
        shifts = [[0.0] if not periodic[ax] else [-box[ax], 0.0, box[ax]] for ax in range(d)]
        for s in np.array(np.meshgrid(*shifts)).reshape(d, -1).T:
            I, H, K = G.cell_integrals(pos[i] + s, R, lo, hi)
            tot += np.concatenate([[I], H, K])
        got = np.concatenate([[ov.volume[k]], ov.normal[k], ov.moment[k]])
        np.testing.assert_allclose(got, tot, rtol=0, atol=ROUND)
    # every pair with a positive overlap is listed once
    assert len(np.unique(ov.particle * grid.n_cells + ov.cell)) == len(ov)
    # the particle whose centre lies outside the non-periodic axis's range loses the outside part only
    full = np.isclose(np.bincount(ov.particle, ov.volume, minlength=40), vol(R, d), rtol=ROUND)
    inside = np.all((pos[:, 1:2] - R >= 0) & (pos[:, 1:2] + R <= box[1]), axis=1)
    assert np.all(full[inside])
    assert h.shape == (d,)


def test_grid_chunks_and_partial_integrals():
    rng = np.random.default_rng(7)
    grid = G.Grid.from_box((10.0, 10.0, 10.0), (7, 7, 7), (True, True, True))
    pos = rng.uniform(0, 10, (500, 3))
    full = G.grid_overlaps(pos, 0.5, grid)
    parts = list(G.iter_grid_overlaps(pos, 0.5, grid, chunk=128))
    assert len(parts) == 4
    np.testing.assert_array_equal(np.concatenate([p.particle for p in parts]), full.particle)
    np.testing.assert_array_equal(np.concatenate([p.volume for p in parts]), full.volume)
    only = G.grid_overlaps(pos, 0.5, grid, what="volume")
    np.testing.assert_array_equal(only.volume, full.volume)
    assert only.normal.shape == (len(full), 0)
    hv = G.grid_overlaps(pos, 0.5, grid, what=["volume", "normal"])
    np.testing.assert_array_equal(hv.normal, full.normal)
    # number field: sum of I/V per cell, summed over the grid = N
    n = full.cell_sum(np.full(500, 1 / vol(0.5, 3)))
    assert n.shape == (7, 7, 7) and n.sum() == pytest.approx(500, rel=1e-12)


@pytest.mark.parametrize("periodic", [(True, False), (False, True), (True, True)])
def test_disc_two_by_two_path_against_the_per_cell_routine(periodic):
    """The 2D cell routine takes a path of its own for a disc spanning two cells by two
    (``_kernels.geometry._two_by_two``, and ``_two_by_two_moments`` with ``H`` and ``K``),
    the general path (the vertex table) for wider spans.  Every (disc, cell) pair of a grid is
    checked against the independent per-cell routine (``cell_integrals``: one box's eight
    corner functions), for discs at random, on grid lines and vertices, touching lines from
    either side, in cells about a diameter wide (most spans two by two) and wider; the area
    alone gives the same cells in the same order as the full table, and a sample of areas
    is checked against the quadrature of tests/naive.py.

    Tolerances: against the per-cell routine, ROUND as in :func:`test_grid_against_scalar`
    (a vertex offset ``lo + k h - x`` carries the rounding of positions of size ``L``, which a
    half-chord's square root amplifies near a tangent line: 3e-14 for ``H`` here, in the
    general path as much as in the two-by-two one).  The sums over a disc's cells telescope
    (``Σ I = πR²``, ``Σ H = Σ K = 0``) with a few roundings at the scale of each column's
    largest term: 32 ulps of ``2πR²`` for ``I`` and of ``2R`` (``R³``) for ``H`` (``K``)."""
    R = 0.5
    ulps = 32 * np.finfo(float).eps
    tol = ulps * 2 * math.pi * R * R
    rng = np.random.default_rng(11)
    spans = []
    for cells, box in (((19, 19), (20.0, 20.0)), ((7, 9), (20.0, 20.0)), ((40, 3), (20.0, 6.0))):
        grid = G.Grid.from_box(box, cells, periodic)
        h = grid.spacing
        pos = rng.uniform(0, box, (600, 2))
        xs, ys = grid.edges(0), grid.edges(1)
        special = []
        for x in xs[1:4]:
            for y in ys[1:4]:
                special += [(x, y), (x + R, y), (x - R, y + 1e-12), (x + R * (1 + 1e-15), y + 0.3),
                            (x, y - R), (np.nextafter(x + R, 0.0), y + h[1] / 2), (x + 1e-300, y - 1e-300)]
        pos = np.concatenate([pos, np.array(special)])
        inside = np.ones(len(pos), bool)
        for ax in range(2):
            if not periodic[ax]:
                inside &= (pos[:, ax] >= R) & (pos[:, ax] <= box[ax] - R)
        pos = pos[inside]
        area = G.grid_overlaps(pos, R, grid, what="volume")
        table = G.grid_overlaps(pos, R, grid)
        # a touch within round-off has I = 0: dropped with the area alone, kept where H is not 0
        a, t = area.volume != 0, table.volume != 0
        assert a.all() and (~t).sum() <= 2 * len(special)
        np.testing.assert_array_equal(area.particle, table.particle[t])
        np.testing.assert_array_equal(area.cell, table.cell[t])
        np.testing.assert_allclose(area.volume, table.volume[t], rtol=0, atol=tol)
        # every disc's areas add up to the disc (the telescoping sum of docs/geometry.md)
        np.testing.assert_allclose(np.bincount(area.particle, area.volume), math.pi * R * R, rtol=0, atol=tol)
        got = np.column_stack([table.volume, table.normal, table.moment])
        want = np.zeros_like(got)
        for k in range(len(table)):
            lo, hi = grid.cell_box(table.cell[k])
            c = pos[table.particle[k]].copy()
            for ax in range(2):  # the image of the disc that reaches the cell
                if periodic[ax]:
                    c[ax] += box[ax] * np.round(((lo[ax] + hi[ax]) / 2 - c[ax]) / box[ax])
            I, H, K = G.cell_integrals(c, R, lo, hi)
            want[k] = I, *H, *K
        np.testing.assert_allclose(got, want, rtol=0, atol=ROUND)
        for col, scale in ((table.normal, 2 * R), (table.moment, R**3)):
            for ax in range(2):
                np.testing.assert_allclose(np.bincount(table.particle, col[:, ax]), 0.0, rtol=0, atol=ulps * scale)
        for k in rng.choice(len(area), 20, replace=False):
            lo, hi = grid.cell_box(area.cell[k])
            c = pos[area.particle[k]].copy()
            for ax in range(2):
                if periodic[ax]:
                    c[ax] += box[ax] * np.round(((lo[ax] + hi[ax]) / 2 - c[ax]) / box[ax])
            assert area.volume[k] == pytest.approx(naive.disc_box(c, R, lo, hi)[0], abs=1e-10)
        spans += [(len(np.unique(table.cell[table.particle == i] // cells[1])),
                   len(np.unique(table.cell[table.particle == i] % cells[1]))) for i in range(len(pos))]
    assert (2, 2) in spans and (3, 2) in spans  # discs spanning two cells by two, and more, are among them


@pytest.mark.parametrize("periodic", [(True, True, False), (False, False, False)])
def test_sphere_inside_one_cell_path_against_the_per_cell_routine(periodic):
    """A sphere that no grid plane cuts (every offset clipped to ``±R``) takes a path of its own
    in the 3D cell routine (``_kernels.geometry._inside_one_cell``): one row, the whole sphere
    and its ``H``, ``K`` at the top vertex.  Spheres well inside their cells, touching one,
    two or three of a cell's planes from inside (exactly at ``R``, and an ulp inside), and
    crossing a plane by an ulp (the general path), on a grid periodic or not; every (sphere,
    cell) pair is checked against the independent per-cell routine (``cell_integrals``) at
    ROUND (:func:`test_grid_against_scalar`), a sphere that no plane cuts has exactly one cell,
    and every sphere's volumes add up to the sphere (32 ulps of ``2 V``, as in the 2D test)."""
    R = 0.5
    box = np.array([12.0, 10.0, 9.0])
    grid = G.Grid.from_box(box, (5, 4, 3), periodic)
    h, V = grid.spacing, 4.0 / 3.0 * math.pi * R**3
    rng = np.random.default_rng(3)
    cell = rng.integers(0, (5, 4, 3), (300, 3))
    pos = (cell + 0.5) * h + rng.uniform(-1, 1, (300, 3)) * (h / 2 - R)  # inside a cell
    lo = cell[:40] * h
    touch = []
    for k in range(40):  # a sphere touching one, two or three of its cell's lower planes
        c = lo[k] + h / 2
        m = k % 3 + 1
        c[:m] = lo[k][:m] + R
        touch.append(c)
        touch.append(np.nextafter(c, c + 1))  # an ulp inside
        cut = c.copy()
        cut[0] = np.nextafter(lo[k][0] + R, 0.0)  # crossing the plane by an ulp: two cells
        touch.append(cut)
    pos = np.concatenate([pos, np.array(touch)])
    ov = G.grid_overlaps(pos, R, grid)
    count = np.bincount(ov.particle, minlength=len(pos))
    offsets = pos - np.floor(pos / h) * h
    clear = np.all((offsets >= R) & (h - offsets >= R), axis=1)  # no plane cuts the sphere
    assert clear[:300].all() and clear.sum() >= 300 + 40
    assert np.all(count[clear] == 1) and np.all(ov.volume[clear[ov.particle]] == V)
    got = np.column_stack([ov.volume, ov.normal, ov.moment])
    want = np.zeros_like(got)
    for k in range(len(ov)):
        c_lo, c_hi = grid.cell_box(ov.cell[k])
        I, H, K = G.cell_integrals(pos[ov.particle[k]], R, c_lo, c_hi)
        want[k] = I, *H, *K
    np.testing.assert_allclose(got, want, rtol=0, atol=ROUND)
    np.testing.assert_allclose(np.bincount(ov.particle, ov.volume), V, rtol=0, atol=32 * np.finfo(float).eps * 2 * V)


@pytest.mark.parametrize("s", [0.5, 1e-3, 7.0])
def test_disc_line_angle_is_atan2_to_an_ulp(s):
    """A grid line's angle in the 2D cell routine (``_kernels.integrals._disc_line``: ``atan``
    of ``w / u``, shifted by ``π`` for ``u < 0``) against ``math.atan2(w, u)`` (the formula it
    replaced): within one ulp of the angle, on lines across the whole disc and at its edges
    (through the centre, ``±0``, touching, one ulp inside), and the same area formula."""
    from granpost._kernels.integrals import _disc_line

    rng = np.random.default_rng(2)
    e = np.concatenate([rng.uniform(-s, s, 20_000), s * np.array([0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300]),
                        np.nextafter(s, 0.0) * np.array([1.0, -1.0]), s * rng.uniform(-1, 1, 200) * 1e-9,
                        s * (1 - rng.uniform(0, 1e-9, 200)), -s * (1 - rng.uniform(0, 1e-9, 200))])
    for x in e:
        w, t, A = _disc_line(float(x), s)
        u, a = -float(x), abs(float(x))
        w_ref = math.sqrt((s - a) * (s + a)) if a < s else 0.0
        t_ref = math.atan2(w_ref, u) if a < s else (math.pi if u < 0 else 0.0)
        assert w == w_ref
        assert abs(t - t_ref) <= np.spacing(t_ref), (x, t, t_ref)
        assert 0.0 <= t <= math.pi
        assert A == s * s * t - u * w


def test_angle_is_atan2_to_an_ulp():
    """``_kernels.integrals._angle`` (fdlibm's arc tangent without branches, for vector loops)
    against ``math.atan2(w, u)`` for ``w >= 0``: within one ulp, on ratios ``w / |u|`` over 40
    decades, on each side of the reduction's breakpoints (7/16, 11/16, 19/16, 39/16), and at
    ``u = ±0``, ``w = 0``."""
    from granpost._kernels.integrals import _angle

    rng = np.random.default_rng(5)
    u = rng.choice([-1.0, 1.0], 30_000) * 10.0 ** rng.uniform(-20, 20, 30_000)
    w = np.abs(u) * 10.0 ** rng.uniform(-20, 20, 30_000)
    bp = np.array([7 / 16, 11 / 16, 19 / 16, 39 / 16])
    near = (bp * (1 + rng.uniform(-1e-6, 1e-6, (500, 4)))).ravel()
    t = np.concatenate([bp, np.nextafter(bp, 0), np.nextafter(bp, 9), near])
    sign = rng.choice([-1.0, 1.0], t.size)
    u = np.concatenate([u, sign * 0.7, [0.0, -0.0, 1.0, -1.0, 0.0, -0.0]])
    w = np.concatenate([w, t * 0.7, [1.0, 1.0, 0.0, 0.0, 1e-300, 3.0]])
    for wi, ui in zip(w.tolist(), u.tolist()):
        got, want = _angle(wi, ui), math.atan2(wi, ui)
        assert abs(got - want) <= np.spacing(want), (wi, ui, got, want)


@pytest.mark.parametrize("periodic", [(True, True), (False, True)])
def test_vector_areas_equal_the_scalar_two_by_two_and_quadrature(periodic):
    """The discs whose span is at most two cells by two, in one vector loop
    (``_kernels.geometry.two_by_two_areas`` after ``_two_by_two_span``): the areas and touches
    of the scalar ``_two_by_two`` to the bit (the same inlined code, so the fields without
    stored pairs are the pairs' sums to the bit), with the half-chords that give
    ``_two_by_two_moments``'s ``H`` and ``K``; the quadrature's areas of the four cells (QUAD);
    each disc's four cells (on a one-cell axis the second column or row is named as the first,
    with area 0 and untouched)."""
    from granpost._kernels import geometry as K

    rng = np.random.default_rng(6)
    lo, h, shape = np.array([0.5, -1.0]), np.array([1.3, 1.1]), np.array([5, 4])
    per = np.array(periodic)
    n = 400
    R = rng.uniform(0.3, 0.8, n)  # spans of one, two and three cells on each axis
    c = lo + rng.uniform(-0.5, 1.0, (n, 2)) * shape * h
    spans = [K._two_by_two_span(c[i, 0], c[i, 1], R[i], lo, h, shape, per) for i in range(n)]
    ok = np.array([s[0] for s in spans])
    assert 0.2 < ok.mean() < 0.95  # the sample holds both kinds of disc
    ex, ey = np.array([s[1] for s in spans]), np.array([s[2] for s in spans])
    I, touch, W = np.empty((4, n)), np.empty((4, n), np.bool_), np.empty((2, n))
    K.two_by_two_areas(ex, ey, R, I, touch, W)
    one_cell = np.zeros(2, int)
    for i in np.flatnonzero(ok):
        x0 = int(math.floor((c[i, 0] - R[i] - lo[0]) / h[0]))
        y0 = int(math.floor((c[i, 1] - R[i] - lo[1]) / h[1]))
        # a one-cell axis: the disc's far edge short of the cell's (QUAD-free: offsets of >= 1e-9)
        wide = [x0 + 1 - (c[i, 0] + R[i] - lo[0]) / h[0] > 1e-9, y0 + 1 - (c[i, 1] + R[i] - lo[1]) / h[1] > 1e-9]
        one_cell += wide
        got = K._two_by_two(c[i, 0], c[i, 1], R[i], lo[0], lo[1], h[0], h[1], x0, y0)
        assert got[0]
        assert tuple(I[:, i]) == got[1:5] and tuple(touch[:, i]) == got[5:9]
        # the normal integrals and first moments from the stored half-chords: _two_by_two_moments's
        a, b = K._clip(ex[i], R[i]), K._clip(ey[i], R[i])
        moments = K._two_by_two_moments(c[i, 0], c[i, 1], R[i], lo[0], lo[1], h[0], h[1], x0, y0)
        assert moments[:9] == got and K._two_by_two_hk(a, b, R[i], W[0, i], W[1, i]) == moments[9:]
        for k, (a, b) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
            cell_lo = lo + np.array([x0 + a, y0 + b]) * h
            assert I[k, i] == pytest.approx(naive.disc_box(c[i], R[i], cell_lo, cell_lo + h)[0], abs=QUAD)
            cell = spans[i][3 + k]
            if (a and wide[0]) or (b and wide[1]):  # beyond a one-cell axis: area 0 (above), untouched
                assert not touch[k, i]
                a, b = (0 if wide[0] else a), (0 if wide[1] else b)
            assert cell == (x0 + a) % shape[0] * shape[1] + (y0 + b) % shape[1]
    assert one_cell.min() > 10  # the sample holds one-cell axes of both kinds


def test_pure_python_matches_compiled():
    """The kernels run unchanged as plain Python (NUMBA_DISABLE_JIT=1, for coverage)."""
    code = (
        "import json, numpy as np; from granpost import geometry as G;"
        "rng=np.random.default_rng(3);"
        "g2=G.Grid.from_box((4.,4.),(5,3),(True,False)); g3=G.Grid.from_box((3.,3.,3.),(4,4,2),(True,True,False));"
        "a=G.grid_overlaps(rng.uniform(0,4,(6,2)),0.5,g2); b=G.grid_overlaps(rng.uniform(0,3,(6,3)),0.4,g3);"
        "s=G.grid_segments(rng.uniform(0,3,(4,3)),rng.uniform(-1,1,(4,3)),g3);"
        "print(json.dumps([a.volume.tolist(),a.moment.tolist(),b.volume.tolist(),b.normal.tolist(),s.fraction.tolist()]))"
    )
    for x, y in zip(*compiled_and_interpreted(code)):
        np.testing.assert_allclose(np.array(x), np.array(y), rtol=0, atol=1e-14)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "args,match",
    [
        (([0, 0], 0.5, [1, 0], [1, 1]), "lo/hi: the box is empty on axis 0"),
        (([0, 0], 0.0, [0, 0], [1, 1]), "radius: must be positive"),
        (([0, 0], -1, [0, 0], [1, 1]), "radius: must be positive"),
        (([0, float("nan")], 0.5, [0, 0], [1, 1]), "center: coordinates must be finite"),
        (([0, 0], 0.5, [0, -np.inf], [1, 1]), "lo: coordinates must be finite"),
        (([0, 0, 0, 0], 0.5, [0] * 4, [1] * 4), "center: dimension must be 2 or 3"),
        (([0, 0], 0.5, [0, 0, 0], [1, 1, 1]), "lo: expected 2 components"),
        (([0, 0], "big", [0, 0], [1, 1]), "radius: expected a number"),
    ],
)
def test_bad_scalar_input(args, match):
    for f in (G.overlap_volume, G.surface_normal_integral, G.first_moment):
        with pytest.raises(ValueError, match=match):
            f(*args)


def test_bad_grid_input():
    with pytest.raises(ValueError, match="shape: the grid must be 2- or 3-dimensional"):
        G.Grid((0,), (1,), (3,), (True,))
    with pytest.raises(ValueError, match="shape: axis 1 needs a positive whole number"):
        G.Grid((0, 0), (1, 1), (3, 0), (True, True))
    with pytest.raises(ValueError, match="lo/hi: the box is empty on axis 1"):
        G.Grid((0, 1), (1, 1), (3, 3), (True, True))
    grid = G.Grid.from_box((4.0, 4.0), (4, 4), (True, True))
    with pytest.raises(ValueError, match=r"centers: expected shape \(n, 2\)"):
        G.grid_overlaps(np.zeros((3, 3)), 0.5, grid)
    with pytest.raises(ValueError, match="centers: row 1 is not finite"):
        G.grid_overlaps([[0, 0], [np.nan, 1]], 0.5, grid)
    with pytest.raises(ValueError, match="radii: must be positive and finite, entry 0"):
        G.grid_overlaps([[0, 0]], [-0.5], grid)
    with pytest.raises(ValueError, match="radii: expected a number or shape"):
        G.grid_overlaps([[0, 0]], [0.5, 0.5], grid)
    with pytest.raises(ValueError, match="radii: a particle is wider than the periodic axis"):
        G.grid_overlaps([[0, 0]], 3.0, grid)
    with pytest.raises(ValueError, match="what: unknown integral 'mass'"):
        G.grid_overlaps([[0, 0]], 0.5, grid, what="mass")
    with pytest.raises(ValueError, match="vectors: shape"):
        G.grid_segments([[0, 0]], [[0, 0], [1, 1]], grid)


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="inspects compiled kernels")
def test_parallel_switch_and_serial_builds_cache_apart():
    """GRANPOST_NUMBA_PARALLEL=0 gives serial kernels even when a parallel build is cached (the
    serial build has a name of its own, so the cache cannot hand back the parallel one); small
    calls run on one thread (the serial build, or the parallel one limited to one thread), and
    both settings give the same pairs."""
    code = ("import json, numpy as np; from granpost._kernels import geometry as k; from granpost import geometry as G;"
            "p = np.random.default_rng(1).uniform(0, 20, (6000, 2));"
            "g = G.Grid.from_box((20.0, 20.0), (19, 19), (True, False));"
            "a = G.grid_overlaps(p, 0.5, g); b = G.grid_overlaps(p[:50], 0.5, g);"
            "print(json.dumps([k.count_cells.parallel.targetoptions.get('parallel', False),"
            " k.count_cells.serial.py_func.__qualname__, len(a), float(a.volume.sum()), len(b)]))")
    outs = []
    for flag in ("1", "0"):
        env = dict(os.environ, GRANPOST_NUMBA_PARALLEL=flag)
        res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        outs.append(json.loads(res.stdout))
    (par_on, name_on, n_on, v_on, small_on), (par_off, name_off, n_off, v_off, small_off) = outs
    assert par_on is True
    assert par_off is False
    assert name_on == name_off == "count_cells__serial"
    assert (n_on, v_on, small_on) == (n_off, v_off, small_off)


def _cells_on_one_thread(pos, rad, grid):
    """count_cells and fill_cells in a thread of serial_only: its thread count, the counts, and
    the pairs from the serial build and from the call (the build it picks)."""
    import numba

    import granpost._numba as nb
    from granpost._kernels import geometry as k
    from granpost.geometry.grid import _max_span, _offsets

    nb.serial_only()
    n = len(rad)
    lo, h, shape, per = grid._arrays()
    counts = np.empty(n, np.int64)
    k.count_cells(n, pos, rad, lo, h, shape, per, counts)
    offsets = _offsets(counts)
    span = _max_span(float(rad.max()), h)
    pairs = []
    for call in (k.fill_cells.serial, lambda *a: k.fill_cells(n, *a)):
        cell, val = np.empty(offsets[-1], np.int64), np.empty((offsets[-1], 5))
        call(pos, rad, lo, h, shape, per, offsets, span, cell, val)
        pairs.append((cell, val))
    return numba.get_num_threads(), counts, pairs


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="runs the compiled builds")
def test_one_thread_runs_the_parallel_build_with_the_serial_builds_values():
    """A kernel call that must stay on its thread (below PARALLEL_MIN_ITEMS, or in a thread of
    serial_only) runs the parallel build limited to one thread where the threading layer lets
    several threads launch kernels at once: it gives the serial build's pairs to the bit, a
    serial_only thread keeps one thread for itself, and the caller's thread count is restored."""
    from concurrent.futures import ThreadPoolExecutor

    import numba

    import granpost._numba as nb
    from granpost._kernels import geometry as k

    if not nb.one_thread_parallel():
        pytest.skip(f"threading layer {numba.threading_layer()!r} runs the serial builds")
    rng = np.random.default_rng(5)
    grid = G.Grid.from_box((12.0, 9.0), (7, 5), (True, False))
    lo, h, shape, per = grid._arrays()
    before = numba.get_num_threads()
    for n in (40, 3000):  # below and above the threshold
        pos = rng.uniform(0, (12.0, 9.0), (n, 2))
        rad = rng.uniform(0.3, 0.9, n)
        counts = np.empty(n, np.int64)
        k.count_cells.serial(pos, rad, lo, h, shape, per, counts)
        with ThreadPoolExecutor(1) as pool:
            threads, counted, (serial, picked) = pool.submit(_cells_on_one_thread, pos, rad, grid).result()
        assert threads == 1
        np.testing.assert_array_equal(counted, counts)
        for a, b in zip(serial, picked):
            np.testing.assert_array_equal(a, b)
        small = np.empty(40, np.int64)
        k.count_cells(40, pos[:40], rad[:40], lo, h, shape, per, small)  # below the threshold, this thread
        np.testing.assert_array_equal(small, counts[:40])
        assert numba.get_num_threads() == before
