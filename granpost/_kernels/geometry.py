"""Grid kernels: the (particle, cell) pairs of a grid with their exact integrals, and the
fractions of segments in cells. The integrals themselves are in :mod:`.integrals`."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._numba import jit, jit_inline, jit_kernel, jit_parallel
from .integrals import (PI, _chord_below, _clip, _corner3, _disc_line, _disc_vertex, _parabola_below,  # noqa: F401
                        _vertex3, _vertex_sum, _vertex_volumes3, box_integrals)

# --------------------------------------------------------------- grid kernels
@jit
def _span(c, R, lo, h, n, periodic):
    k0 = int(math.floor((c - R - lo) / h))
    k1 = int(math.floor((c + R - lo) / h))
    # the outer vertices must lie at or beyond the particle as the fill pass
    # computes their offsets, or a sliver (and its H, ~sqrt of the sliver's
    # height) falls outside every cell: widen by a cell where rounding says so
    if (lo + k0 * h) - c > -R:
        k0 -= 1
    if (lo + (k1 + 1) * h) - c < R:
        k1 += 1
    if not periodic:
        k0 = max(k0, 0)
        k1 = min(k1, n - 1)
    return k0, k1


@jit
def _gap(c, a, b):
    """Distance from ``c`` to the interval ``[a, b]`` along one axis."""
    if c < a:
        return a - c
    if c > b:
        return c - b
    return 0.0


@jit
def _wrap(k, n, periodic):
    """Cell ``k`` of an axis of ``n`` cells, wrapped where it is periodic: ``k % n``, without
    the integer division for a cell inside the grid (where it changes nothing)."""
    if periodic and (k < 0 or k >= n):
        return k % n
    return k


@jit_parallel
def count_cells(pos, rad, lo, h, shape, periodic, counts):
    """Number of cells each particle touches (the touching test of the fill pass)."""
    N, d = pos.shape
    nblk = max(1, min(256, N // 64))  # as fill_cells: the scratch allocated once per block
    for blk in prange(nblk):
        k0 = np.empty(d, np.int64)
        k1 = np.empty(d, np.int64)
        for i in range(blk * N // nblk, (blk + 1) * N // nblk):
            counts[i] = _count_one(pos, rad, i, lo, h, shape, periodic, k0, k1)


@jit_inline
def _count_one(pos, rad, i, lo, h, shape, periodic, k0, k1):
    """Cells particle ``i`` touches (``k0``, ``k1``: scratch for its span).  A disc whose span is
    two cells by two counts the touches :func:`two_by_two_areas` gives it, from the same
    offsets (:func:`_two_by_two_span`, :func:`_four_touches`), which are the rows the fill pass
    writes for it (:func:`_fill_discs`): with the inlining 23 ns a disc instead of 70-76."""
    d = pos.shape[1]
    R = rad[i]
    R2 = R * R
    if d == 2:
        ok, ea, eb, c00, c01, c10, c11 = _two_by_two_span(pos[i, 0], pos[i, 1], R, lo, h, shape, periodic)
        if ok:
            n00, n01, n10, n11 = _four_touches(_clip(ea, R), _clip(eb, R), R)
            return int(n00) + int(n01) + int(n10) + int(n11)
    for ax in range(d):
        k0[ax], k1[ax] = _span(pos[i, ax], R, lo[ax], h[ax], shape[ax], periodic[ax])
    cnt = 0
    if d == 2:
        for kx in range(k0[0], k1[0] + 1):
            gx = _gap(pos[i, 0], lo[0] + kx * h[0], lo[0] + (kx + 1) * h[0])
            for ky in range(k0[1], k1[1] + 1):
                gy = _gap(pos[i, 1], lo[1] + ky * h[1], lo[1] + (ky + 1) * h[1])
                if gx * gx + gy * gy < R2:
                    cnt += 1
    else:
        for kx in range(k0[0], k1[0] + 1):
            gx = _gap(pos[i, 0], lo[0] + kx * h[0], lo[0] + (kx + 1) * h[0])
            for ky in range(k0[1], k1[1] + 1):
                gy = _gap(pos[i, 1], lo[1] + ky * h[1], lo[1] + (ky + 1) * h[1])
                for kz in range(k0[2], k1[2] + 1):
                    gz = _gap(pos[i, 2], lo[2] + kz * h[2], lo[2] + (kz + 1) * h[2])
                    if gx * gx + gy * gy + gz * gz < R2:
                        cnt += 1
    return cnt


@jit_inline
def _disc_cells(cx, cy, R, lo, h, shape, periodic, nq, lines, vert, out_cell, out_val, row):
    """The cells the disc at ``(cx, cy)`` of radius ``R`` touches, with their integrals, written
    from row ``row`` on (``nq`` columns ``[I, Hx, Hy, Kx, Ky][:nq]``, as :func:`fill_cells`);
    returns the next row.

    Each grid line's values are computed once (:func:`~.integrals._disc_line`: one square root
    and one ``atan2`` for a line through the disc, none for a line clipped to its edge), each
    vertex's from its two lines (:func:`~.integrals._disc_vertex`; ``H`` and ``K`` are
    polynomials of the half-chords), and each cell's by inclusion–exclusion of its four vertices,
    so the sums over cells telescope.  A span of at most two cells by two whose outer lines miss
    the disc takes :func:`_two_by_two_rows` (one corner, no tables; a one-cell axis as a
    two-cell one whose middle line, the span's far edge, is clipped to the disc's edge).
    Scratch: ``lines`` ``(2, 4, nv)`` (offset, half-chord, angle, area per axis and line),
    ``vert`` ``nv * nv * nq``.
    """
    nv = lines.shape[2]
    x0, x1 = _span(cx, R, lo[0], h[0], shape[0], periodic[0])
    y0, y1 = _span(cy, R, lo[1], h[1], shape[1], periodic[1])
    nx = x1 - x0 + 1
    ny = y1 - y0 + 1
    if nx <= 0 or ny <= 0:
        return row
    # a one-cell axis only where its far edge misses the disc (not a span clipped at a wall)
    if nx <= 2 and ny <= 2 and lo[0] + (x1 + 1) * h[0] - cx >= R and lo[1] + (y1 + 1) * h[1] - cy >= R:
        r = _two_by_two_rows(cx, cy, R, lo, h, shape, periodic, nq, x0, y0, x1, y1, out_cell, out_val, row)
        if r >= 0:
            return r
    for v in range(nx + 1):
        e = _clip(lo[0] + (x0 + v) * h[0] - cx, R)
        lines[0, 0, v] = e
        lines[0, 1, v], lines[0, 2, v], lines[0, 3, v] = _disc_line(e, R)
    for v in range(ny + 1):
        e = _clip(lo[1] + (y0 + v) * h[1] - cy, R)
        lines[1, 0, v] = e
        lines[1, 1, v], lines[1, 2, v], lines[1, 3, v] = _disc_line(e, R)
    for vx in range(nx + 1):
        a = lines[0, 0, vx]
        wa = lines[0, 1, vx]
        for vy in range(ny + 1):
            b = lines[1, 0, vy]
            base = (vx * nv + vy) * nq
            if a <= -R or b <= -R:  # the quadrant below-left of the vertex misses the disc
                for q in range(nq):
                    vert[base + q] = 0.0
                continue
            wb = lines[1, 1, vy]
            vert[base] = _disc_vertex(a, b, R, wa, lines[0, 2, vx], lines[0, 3, vx], wb, lines[1, 2, vy],
                                      lines[1, 3, vy])
            if nq > 1:
                vert[base + 1] = -_chord_below(b, wa)
                vert[base + 2] = -_chord_below(a, wb)
            if nq > 3:
                vert[base + 3] = -_parabola_below(b, wa)
                vert[base + 4] = -_parabola_below(a, wb)
    R2 = R * R
    for i in range(nx):
        gx = _gap(0.0, lines[0, 0, i], lines[0, 0, i + 1])
        for j in range(ny):
            gy = _gap(0.0, lines[1, 0, j], lines[1, 0, j + 1])
            if gx * gx + gy * gy < R2:
                out_cell[row] = _wrap(x0 + i, shape[0], periodic[0]) * shape[1] + _wrap(y0 + j, shape[1], periodic[1])
                v00 = (i * nv + j) * nq
                v10 = v00 + nv * nq
                for q in range(nq):
                    out_val[row, q] = vert[v10 + nq + q] - vert[v00 + nq + q] - vert[v10 + q] + vert[v00 + q]
                row += 1
    return row


@jit_kernel
def _two_by_two_rows(cx, cy, R, lo, h, shape, periodic, nq, x0, y0, x1, y1, out_cell, out_val, row):
    """:func:`_disc_cells` for a disc whose span ``x0..x1``, ``y0..y1`` is at most two cells by
    two (:func:`_two_by_two`, or :func:`_two_by_two_moments` with more than the area): its rows
    from ``row`` on, the cells in the order of the general path (x outer, y inner); returns the
    next row, or -1 where an outer line of the span cuts the disc (a non-periodic edge: the
    general path then).  On a one-cell axis (``x1 == x0``) the middle line is the span's far
    edge, clipped to the disc's edge: the second column's areas are 0 and untouched, so it
    writes no row (its cell is named ``x0``, inside the grid either way).  Compiled on its own
    and without reference counting, so the kernels that inline :func:`_disc_cells` grow by a call."""
    kx0 = _wrap(x0, shape[0], periodic[0]) * shape[1]
    kx1 = _wrap(x1, shape[0], periodic[0]) * shape[1]
    ky0 = _wrap(y0, shape[1], periodic[1])
    ky1 = _wrap(y1, shape[1], periodic[1])
    if nq == 1:
        ok, i00, i01, i10, i11, n00, n01, n10, n11 = _two_by_two(cx, cy, R, lo[0], lo[1], h[0], h[1], x0, y0)
        if not ok:
            return -1
        row = _area_row(out_cell, out_val, row, n00, kx0 + ky0, i00)
        row = _area_row(out_cell, out_val, row, n01, kx0 + ky1, i01)
        row = _area_row(out_cell, out_val, row, n10, kx1 + ky0, i10)
        return _area_row(out_cell, out_val, row, n11, kx1 + ky1, i11)
    (ok, i00, i01, i10, i11, n00, n01, n10, n11, hx00, hx01, hx10, hx11, hy00, hy01, hy10, hy11, kx00, kx01,
     kx10, kx11, ky00, ky01, ky10, ky11) = _two_by_two_moments(cx, cy, R, lo[0], lo[1], h[0], h[1], x0, y0)
    if not ok:
        return -1
    row = _moment_row(out_cell, out_val, row, nq, n00, kx0 + ky0, i00, hx00, hy00, kx00, ky00)
    row = _moment_row(out_cell, out_val, row, nq, n01, kx0 + ky1, i01, hx01, hy01, kx01, ky01)
    row = _moment_row(out_cell, out_val, row, nq, n10, kx1 + ky0, i10, hx10, hy10, kx10, ky10)
    return _moment_row(out_cell, out_val, row, nq, n11, kx1 + ky1, i11, hx11, hy11, kx11, ky11)


@jit_inline
def _area_row(out_cell, out_val, row, keep, cell, I):
    """Row ``row``: ``cell`` and its area ``I``, if ``keep`` (the disc touches the cell); the next row."""
    if not keep:
        return row
    out_cell[row] = cell
    out_val[row, 0] = I
    return row + 1


@jit_inline
def _moment_row(out_cell, out_val, row, nq, keep, cell, I, Hx, Hy, Kx, Ky):
    """Row ``row``: ``cell`` and its ``nq`` columns of ``[I, Hx, Hy, Kx, Ky]``, if ``keep``; the next row."""
    if not keep:
        return row
    out_cell[row] = cell
    out_val[row, 0] = I
    out_val[row, 1] = Hx
    out_val[row, 2] = Hy
    if nq > 3:
        out_val[row, 3] = Kx
        out_val[row, 4] = Ky
    return row + 1


@jit_inline
def _middle_lines(cx, cy, R, lox, loy, hx, hy, x0, y0):
    """The middle line of each axis of a span of two cells by two: ``(ok, a, b, w_a, θ_a, A_a,
    w_b, θ_b, A_b)``, the clipped offsets and their :func:`~.integrals._disc_line` values;
    ``ok`` is False where an outer line of the span cuts the disc (a non-periodic edge)."""
    # one return (the values computed either way): an inlined function returning its tuple
    # from several places cost several times its arithmetic (_two_by_two_span)
    ok = (lox + x0 * hx - cx <= -R) & (loy + y0 * hy - cy <= -R) & (lox + (x0 + 2) * hx - cx >= R) & \
        (loy + (y0 + 2) * hy - cy >= R)
    a = _clip(lox + (x0 + 1) * hx - cx, R)
    b = _clip(loy + (y0 + 1) * hy - cy, R)
    wa, ta, Aa = _disc_line(a, R)
    wb, tb, Ab = _disc_line(b, R)
    return ok, a, b, wa, ta, Aa, wb, tb, Ab


@jit_inline
def _four_areas(a, b, R, wa, ta, Aa, wb, tb, Ab):
    """The four cells' areas from the middle lines (:func:`_middle_lines`) and whether the disc
    touches each: ``(I_00, I_01, I_10, I_11, touches_00, ..., touches_11)``."""
    miss = (a <= -R) | (b <= -R)  # not `or`: no branch, so a loop of these stays vector code
    V = 0.0 if miss else _disc_vertex(a, b, R, wa, ta, Aa, wb, tb, Ab)
    R2 = R * R
    n00, n01, n10, n11 = _four_touches(a, b, R)
    return (V, Aa - V, Ab - V, (R2 * PI - Aa - Ab) + V, n00, n01, n10, n11)


@jit_inline
def _four_touches(a, b, R):
    """Whether the disc touches each of the four cells of a two-by-two span, from its middle
    lines' clipped offsets (:func:`_four_areas`): ``(touches_00, touches_01, touches_10,
    touches_11)``, the general path's gap test."""
    R2 = R * R
    gx0 = -a if a < 0.0 else 0.0  # _gap(0, -R, a) and _gap(0, a, R)
    gx1 = a if a > 0.0 else 0.0
    gy0 = -b if b < 0.0 else 0.0
    gy1 = b if b > 0.0 else 0.0
    return gx0 * gx0 + gy0 * gy0 < R2, gx0 * gx0 + gy1 * gy1 < R2, gx1 * gx1 + gy0 * gy0 < R2, gx1 * gx1 + gy1 * gy1 < R2


@jit
def _two_by_two(cx, cy, R, lox, loy, hx, hy, x0, y0):
    """The areas of the four cells of a disc whose span is two cells by two, the area alone:
    ``(ok, I_00, I_01, I_10, I_11, touches_00, ..., touches_11)``, cell ``(i, j)`` being
    ``(x0 + i, y0 + j)``; ``ok`` is False where an outer line of the span cuts the disc (a
    non-periodic edge), and :func:`_disc_cells` then takes its general path.

    Only the middle line of each axis crosses the disc, so of the span's nine vertices only the
    middle one is a corner (:func:`~.integrals._disc_vertex`): a vertex on an outer line left
    or below is 0, one on the right or the top line is the area below or left of the other
    line (:func:`~.integrals._disc_line`'s ``A``), and the top right one is the disc.  The
    inclusion–exclusion of the general path then reduces to ``I_00 = V``, ``I_01 = A_x - V``,
    ``I_10 = A_y - V``, ``I_11 = (πR² - A_x - A_y) + V``: the same values to round-off, with
    two square roots and two arc tangents, no tables, and compiled on its own (scalars in and
    out, so the kernels that inline :func:`_disc_cells` grow by a call, not by this body).
    The touching test is the general path's, on the same clipped offsets."""
    ok, a, b, wa, ta, Aa, wb, tb, Ab = _middle_lines(cx, cy, R, lox, loy, hx, hy, x0, y0)
    i00, i01, i10, i11, n00, n01, n10, n11 = _four_areas(a, b, R, wa, ta, Aa, wb, tb, Ab)
    return ok, i00, i01, i10, i11, n00, n01, n10, n11


@jit_inline
def _two_by_two_hk(a, b, R, wa, wb):
    """The normal integrals ``H`` and first moments ``K`` of the four cells of a two-by-two
    span from its middle lines (clipped offsets ``a``, ``b``, half-chords ``w_a``, ``w_b``):
    ``(Hx_00, Hx_01, Hx_10, Hx_11, Hy_.., Kx_.., Ky_..)``.  The vertex values are those of the
    general path (:func:`_disc_cells`): at the middle vertex ``H_x = -chord below b`` of the
    middle x line's chord, ``K_x`` the same with the parabola, and the same for ``y``; on the
    right line (half-chord 0) ``H_x`` and ``K_x`` vanish and ``H_y``, ``K_y`` are those of the
    whole chord of the middle y line; on the top line the same with the axes swapped; 0 at the
    top right and on the left and bottom lines."""
    miss = (a <= -R) | (b <= -R)  # the middle vertex misses the disc: H and K 0 there
    vx = 0.0 if miss else -_chord_below(b, wa)
    vy = 0.0 if miss else -_chord_below(a, wb)
    mx = 0.0 if miss else -_parabola_below(b, wa)
    my = 0.0 if miss else -_parabola_below(a, wb)
    Hx = _chord_below(R, wa)  # the whole chords and their parabolas (minus the outer vertices' values)
    Hy = _chord_below(R, wb)
    Kx = _parabola_below(R, wa)
    Ky = _parabola_below(R, wb)
    return (vx, -Hx - vx, -vx, Hx + vx, vy, -vy, -Hy - vy, Hy + vy,
            mx, -Kx - mx, -mx, Kx + mx, my, -my, -Ky - my, Ky + my)


@jit
def _two_by_two_moments(cx, cy, R, lox, loy, hx, hy, x0, y0):
    """:func:`_two_by_two` with the normal integrals ``H`` and first moments ``K`` of the four
    cells (:func:`_two_by_two_hk`): ``(ok, I_00, I_01, I_10, I_11, touches_00, ..., touches_11,
    Hx_00, ..., Hx_11, Hy_.., Kx_.., Ky_..)``."""
    ok, a, b, wa, ta, Aa, wb, tb, Ab = _middle_lines(cx, cy, R, lox, loy, hx, hy, x0, y0)
    i00, i01, i10, i11, n00, n01, n10, n11 = _four_areas(a, b, R, wa, ta, Aa, wb, tb, Ab)
    (hx00, hx01, hx10, hx11, hy00, hy01, hy10, hy11, kx00, kx01, kx10, kx11, ky00, ky01, ky10,
     ky11) = _two_by_two_hk(a, b, R, wa, wb)
    return (ok, i00, i01, i10, i11, n00, n01, n10, n11, hx00, hx01, hx10, hx11, hy00, hy01, hy10, hy11, kx00, kx01,
            kx10, kx11, ky00, ky01, ky10, ky11)


@jit_inline
def _two_by_two_span(cx, cy, R, lo, h, shape, periodic):
    """Whether the disc at ``(cx, cy)`` takes :func:`_two_by_two` (its span at most two cells by
    two, no outer line of the span cutting it: :func:`_disc_cells`'s test), and then its middle
    lines' offsets (not clipped) and its four cells ``(x0 + i, y0 + j)`` in the order
    ``00, 01, 10, 11``: ``(ok, e_x, e_y, c_00, c_01, c_10, c_11)``.  On a one-cell axis the
    second column (row) is named as the first (:func:`_two_by_two_rows`): its areas are 0 and
    it is not touched.  The first pass of :func:`two_by_two_areas`."""
    x0, x1 = _span(cx, R, lo[0], h[0], shape[0], periodic[0])
    y0, y1 = _span(cy, R, lo[1], h[1], shape[1], periodic[1])
    # one return, the conditions as `&` of bools: with early returns of the tuple this
    # took 56 ns per disc against 7.5 (numba inlines each return's tuple)
    ok = (x1 >= x0) & (x1 - x0 <= 1) & (y1 >= y0) & (y1 - y0 <= 1)
    ok &= (lo[0] + x0 * h[0] - cx <= -R) & (lo[1] + y0 * h[1] - cy <= -R) & (lo[0] + (x1 + 1) * h[0] - cx >= R) & \
        (lo[1] + (y1 + 1) * h[1] - cy >= R)  # no outer line cuts the disc (as _middle_lines)
    kx0 = _wrap(x0, shape[0], periodic[0]) * shape[1]
    kx1 = _wrap(x1, shape[0], periodic[0]) * shape[1]
    ky0 = _wrap(y0, shape[1], periodic[1])
    ky1 = _wrap(y1, shape[1], periodic[1])
    return (ok, lo[0] + (x0 + 1) * h[0] - cx, lo[1] + (y0 + 1) * h[1] - cy, kx0 + ky0, kx0 + ky1, kx1 + ky0,
            kx1 + ky1)


@jit_inline
def _batch_span(j, cx, cy, R, lo, h, shape, periodic, nr, two, ex, ey, kc):
    """Entry ``j`` of a batch for :func:`two_by_two_areas`: the disc's radius and
    :func:`_two_by_two_span` (whether it is a two-by-two disc, its middle lines' offsets, its
    four cells) into ``nr``, ``two``, ``ex``, ``ey``, ``kc``."""
    ok, a, b, c00, c01, c10, c11 = _two_by_two_span(cx, cy, R, lo, h, shape, periodic)
    nr[j] = R
    two[j] = ok
    ex[j] = a
    ey[j] = b
    kc[0, j] = c00
    kc[1, j] = c01
    kc[2, j] = c10
    kc[3, j] = c11


@jit_kernel
def two_by_two_areas(ex, ey, rad, I, touch, W):
    """The four cells' areas ``I[:, k]`` and touches ``touch[:, k]`` of discs ``k`` whose middle
    lines lie at offsets ``ex[k]``, ``ey[k]`` (:func:`_two_by_two_span`), and the lines'
    half-chords ``W[:, k]`` (for :func:`_two_by_two_hk`): :func:`_two_by_two`'s values to the
    bit (the same inlined code), in one loop without branches or calls, which compiles to vector
    code (several discs per instruction; docs/geometry.md).  ``I``, ``touch``: ``(4, n)``, rows
    in the order ``00, 01, 10, 11``; ``W``: ``(2, n)``.

    The normal integrals and first moments stay out of this loop: with their 16 more rows of
    output it no longer compiles to vector code (LLVM's runtime checks that the outputs do not
    overlap grow with the square of their count)."""
    for k in range(ex.shape[0]):
        R = rad[k]
        a = _clip(ex[k], R)
        b = _clip(ey[k], R)
        wa, ta, Aa = _disc_line(a, R)
        wb, tb, Ab = _disc_line(b, R)
        i00, i01, i10, i11, n00, n01, n10, n11 = _four_areas(a, b, R, wa, ta, Aa, wb, tb, Ab)
        I[0, k] = i00
        I[1, k] = i01
        I[2, k] = i10
        I[3, k] = i11
        touch[0, k] = n00
        touch[1, k] = n01
        touch[2, k] = n10
        touch[3, k] = n11
        W[0, k] = wa
        W[1, k] = wb


@jit_inline
def _batched_rows(j, R, nq, ex, ey, kc, I4, touch, W, cell, val, row):
    """The rows of :func:`_disc_cells` (``nq`` columns, from row ``row`` on) of disc ``j`` of a
    batch through :func:`two_by_two_areas`, as :func:`_two_by_two_rows` writes them; returns the
    next row."""
    if nq == 1:
        m = _area_row(cell, val, row, touch[0, j], kc[0, j], I4[0, j])
        m = _area_row(cell, val, m, touch[1, j], kc[1, j], I4[1, j])
        m = _area_row(cell, val, m, touch[2, j], kc[2, j], I4[2, j])
        return _area_row(cell, val, m, touch[3, j], kc[3, j], I4[3, j])
    (hx00, hx01, hx10, hx11, hy00, hy01, hy10, hy11, kx00, kx01, kx10, kx11, ky00, ky01, ky10,
     ky11) = _two_by_two_hk(_clip(ex[j], R), _clip(ey[j], R), R, W[0, j], W[1, j])
    m = _moment_row(cell, val, row, nq, touch[0, j], kc[0, j], I4[0, j], hx00, hy00, kx00, ky00)
    m = _moment_row(cell, val, m, nq, touch[1, j], kc[1, j], I4[1, j], hx01, hy01, kx01, ky01)
    m = _moment_row(cell, val, m, nq, touch[2, j], kc[2, j], I4[2, j], hx10, hy10, kx10, ky10)
    return _moment_row(cell, val, m, nq, touch[3, j], kc[3, j], I4[3, j], hx11, hy11, kx11, ky11)


#: discs whose spans and areas go through one vector pass together (:func:`two_by_two_areas`)
BATCH = 32


@jit
def batch_scratch(m):
    """Scratch for a batch of ``m`` discs through :func:`two_by_two_areas`: ``(nr, ex, ey, two,
    kc, I4, touch, W)`` (radii, middle-line offsets and flags of :func:`_batch_span`; four rows
    of cells, areas and touches; two of half-chords), allocated by the caller of a kernel
    compiled without reference counting.  The inputs start finite (radius 1, offsets 0), so a
    short batch's unused tail computes harmless values."""
    return (np.ones(m), np.zeros(m), np.zeros(m), np.zeros(m, np.bool_), np.zeros((4, m), np.int64),
            np.empty((4, m)), np.empty((4, m), np.bool_), np.empty((2, m)))


@jit_kernel
def _fill_discs(i0, i1, pos, rad, lo, h, shape, periodic, offsets, nq, lines, vert, out_cell, out_val, nr, ex, ey, two,
                kc, I4, touch, W):
    """:func:`fill_cells`'s rows of discs ``i0:i1``, :data:`BATCH` at a time: their spans
    (:func:`_two_by_two_span`), the two-by-two ones' values in one vector pass
    (:func:`two_by_two_areas`, :func:`_batched_rows`), the others through :func:`_disc_cells`:
    the same rows to the bit.  Scratch as :func:`_disc_cells`'s and ``nr``, ``ex``, ``ey``, ``two``
    of ``BATCH``, ``kc``, ``I4``, ``touch`` of four rows of as many, ``W`` two."""
    for b0 in range(i0, i1, BATCH):
        b1 = min(b0 + BATCH, i1)
        for i in range(b0, b1):
            _batch_span(i - b0, pos[i, 0], pos[i, 1], rad[i], lo, h, shape, periodic, nr, two, ex, ey, kc)
        two_by_two_areas(ex, ey, nr, I4, touch, W)  # a short last batch recomputes old rows
        for i in range(b0, b1):
            j = i - b0
            if two[j]:
                _batched_rows(j, rad[i], nq, ex, ey, kc, I4, touch, W, out_cell, out_val, offsets[i])
            else:
                _disc_cells(pos[i, 0], pos[i, 1], rad[i], lo, h, shape, periodic, nq, lines, vert, out_cell, out_val,
                            offsets[i])


@jit
def _scratch(d, nv, nq):
    """Per-worker scratch of :func:`_particle_cells` (``nv``: vertices per axis, ``nq`` columns)."""
    k0 = np.empty(d, np.int64)
    k1 = np.empty(d, np.int64)
    ex = np.empty((d, nv))
    # vertex values, flat: [((vx * nv + vy) * nv + vz) * nq + q] (vz = 0 in 2D)
    vert = np.empty(nv * nv * (nv if d == 3 else 1) * nq)
    tmp = np.empty(nq)
    if d == 3:
        cap = np.empty((3, nv))
        edge = np.empty((3, nv, nv))
        wc = np.empty((nv, nv, nv))
        vol = np.empty((nv, nv, nv))
    else:
        cap = np.empty((0, 0))
        edge = np.empty((2, 4, nv))  # 2D: each grid line's values (_disc_cells's ``lines``)
        wc = np.empty((0, 0, 0))
        vol = np.empty((0, 0, 0))
    return k0, k1, ex, vert, tmp, cap, edge, wc, vol


@jit
def cell_scratch(d, max_span, nq):
    """Scratch for calls of :func:`_particle_cells` (or, in 2D, :func:`_disc_cells` on its
    ``[6]``, ``[3]``) writing from row 0: its tuple and the rows ``cell``, ``val`` (``nq``
    columns) of one particle.  Allocated by the caller of a kernel compiled without reference
    counting (``_numba.jit_kernel``), which then allocates nothing."""
    rows = max_span**d
    return _scratch(d, max_span + 1, nq), np.empty(rows, np.int64), np.empty((rows, nq))


@jit_inline
def _cell3(k0, cx, cy, cz, shape, periodic):
    """The flat index of cell ``(cx, cy, cz)`` of a 3D span starting at cell ``k0``, wrapped on
    the periodic axes."""
    kx = _wrap(k0[0] + cx, shape[0], periodic[0])
    ky = _wrap(k0[1] + cy, shape[1], periodic[1])
    kz = _wrap(k0[2] + cz, shape[2], periodic[2])
    return (kx * shape[1] + ky) * shape[2] + kz


@jit_inline
def _inside_one_cell(k0, R, shape, periodic, nq, tmp, out_cell, out_val, row):
    """:func:`_particle_cells` for a sphere inside one cell (no grid plane cuts it: every
    offset clipped to ``±R``): of the cell's eight vertices only the top one, ``(R, R, R)``,
    is not 0, so its row is that vertex's values (the whole sphere, and its ``H``, ``K``),
    less the seven zeros in the general path's order: the same bits, without the vertex tables."""
    out_cell[row] = _cell3(k0, 0, 0, 0, shape, periodic)
    v = 4.0 / 3.0 * PI * R**3
    out_val[row, 0] = (v - 0.0 - 0.0 - 0.0) + 0.0 + 0.0 + 0.0 - 0.0
    if nq > 1:
        _vertex3(R, R, R, R, nq, tmp, False)
        for q in range(1, nq):
            out_val[row, q] = (tmp[q] - 0.0 - 0.0 - 0.0) + 0.0 + 0.0 + 0.0 - 0.0
    return row + 1


@jit_inline
def _two_cell_axis(c, R, lo, h, n, periodic):
    """One axis of :func:`_sphere_in_two`: ``(ok, k0, e, cut)``, the first cell of the sphere's
    span ``k0``, and whether a grid plane cuts it (``cut``) at offset ``e`` from its centre
    (that of the general path's inner vertex, ``lo + k h - c``, the same bits); ``ok`` where the
    span is at most two cells (``h ≥ 2R`` and not cut on both sides) inside the grid on an
    axis that is not periodic.  One ``return`` (docs/geometry.md)."""
    k = int(math.floor((c - lo) / h))
    el = lo + k * h - c
    eu = lo + (k + 1) * h - c
    low = el > -R
    up = eu < R
    cut = low or up
    k0 = k - 1 if low else k
    beyond = (not periodic) and (k0 < 0 or k0 + (1 if cut else 0) >= n)
    ok = h >= 2.0 * R and not (low and up) and not beyond
    return ok, k0, el if low else eu, cut


@jit_inline
def _two_cell_offset(v, n, e, R):
    """The offset of vertex ``v`` of an axis of :func:`_sphere_in_two` (``n`` cells): ``−R``,
    the cut's ``e``, ``R``, as the general path clips them."""
    return -R if v == 0 else (R if v == n else e)


@jit_inline
def _sphere_in_two(cx, cy, cz, R, lo, h, shape, periodic, vol, out_cell, out_val, row):
    """:func:`_particle_cells`'s rows for a sphere whose span is at most two cells on every
    axis (one grid plane or none per axis): the cells and their volumes (column 0; the caller
    adds ``H`` and ``K``), the next row returned; -1 where the span is wider (the general path
    then).

    The general path's values to the bit, without its tables: of a span's 27 (or 12, 18)
    vertices only those with no offset at ``−R`` (at most 8) have a volume, and of the pieces
    only the caps, edges and corner of the cutting planes' offsets are read
    (:func:`~.integrals._vertex_sum`, the general path's sum); each cell is then the general path's eight-term difference, and
    a cell is written where the general path writes one (its gap from the centre below ``R``),
    in the same order.  The pipeline benchmark's 32 000 spheres on 16^3 cells, one thread:
    docs/fields.md, "Stop 42"."""
    okx, kx, ex, cutx = _two_cell_axis(cx, R, lo[0], h[0], shape[0], periodic[0])
    oky, ky, ey, cuty = _two_cell_axis(cy, R, lo[1], h[1], shape[1], periodic[1])
    okz, kz, ez, cutz = _two_cell_axis(cz, R, lo[2], h[2], shape[2], periodic[2])
    if not (okx and oky and okz):
        return -1
    R2 = R * R
    full = 4.0 / 3.0 * PI * R**3
    ux, uy, uz = abs(ex), abs(ey), abs(ez)
    # the pieces at the cuts' offsets, as _vertex_volumes3 forms them
    capx = PI * (R - ux) ** 2 * (2.0 * R + ux) / 3.0 if cutx and ux < R else 0.0
    capy = PI * (R - uy) ** 2 * (2.0 * R + uy) / 3.0 if cuty and uy < R else 0.0
    capz = PI * (R - uz) ** 2 * (2.0 * R + uz) / 3.0 if cutz and uz < R else 0.0
    qxy = 2.0 * _corner3(0.0, ux, uy, R) if cutx and cuty and ux * ux + uy * uy < R2 else 0.0
    qxz = 2.0 * _corner3(0.0, ux, uz, R) if cutx and cutz and ux * ux + uz * uz < R2 else 0.0
    qyz = 2.0 * _corner3(0.0, uy, uz, R) if cuty and cutz and uy * uy + uz * uz < R2 else 0.0
    w = _corner3(ux, uy, uz, R) if cutx and cuty and cutz and ux * ux + uy * uy + uz * uz < R2 else 0.0
    nx = 2 if cutx else 1
    ny = 2 if cuty else 1
    nz = 2 if cutz else 1
    for vx in range(nx + 1):
        a = _two_cell_offset(vx, nx, ex, R)
        for vy in range(ny + 1):
            b = _two_cell_offset(vy, ny, ey, R)
            for vz in range(nz + 1):
                if vx == 0 or vy == 0 or vz == 0:
                    vol[vx, vy, vz] = 0.0
                    continue
                vol[vx, vy, vz] = _vertex_sum(a, b, _two_cell_offset(vz, nz, ez, R), R, full, capx, capy, capz, qxy,
                                              qxz, qyz, w)
    for ix in range(nx):
        gx = _gap(0.0, _two_cell_offset(ix, nx, ex, R), _two_cell_offset(ix + 1, nx, ex, R))
        for iy in range(ny):
            gy = _gap(0.0, _two_cell_offset(iy, ny, ey, R), _two_cell_offset(iy + 1, ny, ey, R))
            for iz in range(nz):
                gz = _gap(0.0, _two_cell_offset(iz, nz, ez, R), _two_cell_offset(iz + 1, nz, ez, R))
                if gx * gx + gy * gy + gz * gz < R2:
                    out_cell[row] = _cell3((kx, ky, kz), ix, iy, iz, shape, periodic)
                    out_val[row, 0] = (vol[ix + 1, iy + 1, iz + 1] - vol[ix, iy + 1, iz + 1]
                                       - vol[ix + 1, iy, iz + 1] - vol[ix + 1, iy + 1, iz] + vol[ix, iy, iz + 1]
                                       + vol[ix, iy + 1, iz] + vol[ix + 1, iy, iz] - vol[ix, iy, iz])
                    row += 1
    return row


@jit_inline
def _particle_cells(pos, i, R, lo, h, shape, periodic, nq, nv, scratch, out_cell, out_val, row):
    """The cells particle ``i`` (at ``pos[i]``, radius ``R``) touches, with their integrals,
    written from row ``row`` on (``nq`` columns as :func:`fill_cells`); returns the next row.

    Inlined into its four callers: as a call it took every array of its arguments and of the
    scratch tuple as separate struct fields, reference-counted them, and cost more than a sphere
    inside one cell itself (32 000 spheres on 16^3 cells, one thread: 181-202 ns per sphere
    inside one cell as a call, 48 ns inlined; docs/fields.md, "Stop 42")."""
    d = pos.shape[1]
    k0, k1, ex, vert, tmp, cap, edge, wc, vol = scratch
    if d == 2:
        return _disc_cells(pos[i, 0], pos[i, 1], R, lo, h, shape, periodic, nq, edge, vert, out_cell, out_val, row)
    # a span of at most two cells per axis: its volumes from _sphere_in_two (column 0) whatever
    # the columns, so that they do not depend on what else is computed; H and K below
    fast = _sphere_in_two(pos[i, 0], pos[i, 1], pos[i, 2], R, lo, h, shape, periodic, vol, out_cell, out_val, row)
    if fast >= 0 and nq == 1:
        return fast
    q0 = 1 if fast >= 0 else 0  # the first column the vertex tables give
    R2 = R * R
    for ax in range(d):
        k0[ax], k1[ax] = _span(pos[i, ax], R, lo[ax], h[ax], shape[ax], periodic[ax])
        for v in range(k1[ax] - k0[ax] + 2):
            ex[ax, v] = _clip(lo[ax] + (k0[ax] + v) * h[ax] - pos[i, ax], R)
    nx = k1[0] - k0[0] + 1
    ny = k1[1] - k0[1] + 1
    nz = k1[2] - k0[2] + 1
    if nx <= 0 or ny <= 0 or nz <= 0:
        return row
    if nx == 1 and ny == 1 and nz == 1 and ex[0, 0] == -R and ex[1, 0] == -R and ex[2, 0] == -R and \
            ex[0, 1] == R and ex[1, 1] == R and ex[2, 1] == R:
        return _inside_one_cell(k0, R, shape, periodic, nq, tmp, out_cell, out_val, row)
    if q0 == 0:
        _vertex_volumes3(ex, nx + 1, ny + 1, nz + 1, R, cap, edge, wc, vol)
    # with the volume alone each cell comes straight from the vertex volumes; else they are
    # copied into the vertex table beside H and K
    for vx in range(nx + 1 if nq > 1 else 0):
        for vy in range(ny + 1):
            for vz in range(nz + 1):
                base = ((vx * nv + vy) * nv + vz) * nq
                vert[base] = vol[vx, vy, vz] if q0 == 0 else 0.0
                if ex[0, vx] <= -R or ex[1, vy] <= -R or ex[2, vz] <= -R:  # _vertex3's zeros, without the call
                    for q in range(1, nq):
                        vert[base + q] = 0.0
                    continue
                _vertex3(ex[0, vx], ex[1, vy], ex[2, vz], R, nq, tmp, False)
                for q in range(1, nq):
                    vert[base + q] = tmp[q]
    for cx in range(nx):
        gx = _gap(0.0, ex[0, cx], ex[0, cx + 1])
        for cy in range(ny):
            gy = _gap(0.0, ex[1, cy], ex[1, cy + 1])
            for cz in range(nz):
                gz = _gap(0.0, ex[2, cz], ex[2, cz + 1])
                if gx * gx + gy * gy + gz * gz < R2:
                    out_cell[row] = _cell3(k0, cx, cy, cz, shape, periodic)
                    if nq == 1:  # the eight terms below, in their order, on the volumes themselves
                        out_val[row, 0] = (vol[cx + 1, cy + 1, cz + 1] - vol[cx, cy + 1, cz + 1]
                                           - vol[cx + 1, cy, cz + 1] - vol[cx + 1, cy + 1, cz] + vol[cx, cy, cz + 1]
                                           + vol[cx, cy + 1, cz] + vol[cx + 1, cy, cz] - vol[cx, cy, cz])
                        row += 1
                        continue
                    sx = nv * nv * nq
                    sy = nv * nq
                    v000 = ((cx * nv + cy) * nv + cz) * nq
                    for q in range(q0, nq):
                        v = v000 + q
                        out_val[row, q] = (
                            vert[v + sx + sy + nq]
                            - vert[v + sy + nq]
                            - vert[v + sx + nq]
                            - vert[v + sx + sy]
                            + vert[v + nq]
                            + vert[v + sy]
                            + vert[v + sx]
                            - vert[v]
                        )
                    row += 1
    # the touching test above uses the clipped offsets; it agrees with the
    # count pass, which uses the unclipped ones (clipping at ±R keeps a
    # gap below R unchanged and one at or beyond R at or beyond R)
    return row


@jit_parallel
def fill_cells(pos, rad, lo, h, shape, periodic, offsets, max_span, out_cell, out_val):
    """Every (particle, cell) pair with ``out_val[:, 0] = I``, ``[1:1+d] = H``,
    ``[1+d:] = K``; the rows of particle ``i`` are ``offsets[i]:offsets[i+1]``.
    ``out_val`` has 1, ``1 + d`` or ``1 + 2d`` columns: only those are computed.

    Work is split in blocks of particles so that each block allocates its vertex
    scratch once.
    """
    N, d = pos.shape
    nq = out_val.shape[1]
    nv = max_span + 1
    # blocks of at least 64 particles (each allocates its scratch once), at most 256
    nblk = max(1, min(256, N // 64))
    for blk in prange(nblk):
        scratch = _scratch(d, nv, nq)
        lines = scratch[6]
        vert = scratch[3]
        i0, i1 = blk * N // nblk, (blk + 1) * N // nblk
        if d == 2:  # one call per block, without reference counting
            nr, ex, ey, two, kc, I4, touch, W = batch_scratch(BATCH)
            _fill_discs(i0, i1, pos, rad, lo, h, shape, periodic, offsets, nq, lines, vert, out_cell, out_val, nr, ex,
                        ey, two, kc, I4, touch, W)
            continue
        _fill_spheres(i0, i1, pos, rad, lo, h, shape, periodic, offsets, nq, nv, scratch, out_cell, out_val)


@jit_kernel
def _fill_spheres(i0, i1, pos, rad, lo, h, shape, periodic, offsets, nq, nv, scratch, out_cell, out_val):
    """:func:`fill_cells`'s rows of spheres ``i0:i1`` (:func:`_particle_cells`), one call per
    block, compiled without reference counting: called from the parallel kernel itself, each
    sphere's call took its array arguments' references (about 30 ns a call, as
    :func:`_count_one` took before it was inlined)."""
    for i in range(i0, i1):
        _particle_cells(pos, i, rad[i], lo, h, shape, periodic, nq, nv, scratch, out_cell, out_val, offsets[i])


# ------------------------------------------------------------------ segments
@jit
def segment_box_fraction(a, r, lo, hi):
    """Fraction of the segment ``a → a + r`` inside the closed box (Liang–Barsky)."""
    t0 = 0.0
    t1 = 1.0
    for ax in range(a.shape[0]):
        if r[ax] == 0.0:
            if a[ax] < lo[ax] or a[ax] > hi[ax]:
                return 0.0
            continue
        ta = (lo[ax] - a[ax]) / r[ax]
        tb = (hi[ax] - a[ax]) / r[ax]
        if ta > tb:
            ta, tb = tb, ta
        t0 = max(t0, ta)
        t1 = min(t1, tb)
    return max(t1 - t0, 0.0)


@jit_inline
def _walk(a, r, i, lo, h, shape, periodic, row, out_cell, out_frac, write, idx, tnext, step):
    """Walk segment ``i`` through the grid (Amanatides–Woo) from row ``row``.

    Returns the number of rows it uses; with ``write`` it fills them (cell -1 for
    a piece outside a non-periodic grid).  The count pass and the fill pass run
    this same walk, so they agree to the last bit.  ``idx``, ``step`` (int) and
    ``tnext`` (float): scratch of ``d`` entries.
    """
    d = a.shape[1]
    for ax in range(d):
        idx[ax] = int(math.floor((a[i, ax] - lo[ax]) / h[ax]))
        if r[i, ax] > 0.0:
            step[ax] = 1
            tnext[ax] = (lo[ax] + (idx[ax] + 1) * h[ax] - a[i, ax]) / r[i, ax]
        elif r[i, ax] < 0.0:
            step[ax] = -1
            tnext[ax] = (lo[ax] + idx[ax] * h[ax] - a[i, ax]) / r[i, ax]
        else:
            step[ax] = 0
            tnext[ax] = np.inf
    used = 0
    tprev = 0.0
    while True:
        m = 0
        for ax in range(1, d):
            if tnext[ax] < tnext[m]:
                m = ax
        t = min(tnext[m], 1.0)
        if t > tprev:
            if write:
                flat = 0
                inside = True
                for ax in range(d):
                    k = idx[ax]
                    if periodic[ax]:
                        k = k % shape[ax]
                    elif k < 0 or k >= shape[ax]:
                        inside = False
                    flat = flat * shape[ax] + k
                out_cell[row + used] = flat if inside else -1
                out_frac[row + used] = t - tprev
            used += 1
            tprev = t
        if tnext[m] >= 1.0:
            break
        idx[m] += step[m]
        if step[m] > 0:
            tnext[m] = (lo[m] + (idx[m] + 1) * h[m] - a[i, m]) / r[i, m]
        else:
            tnext[m] = (lo[m] + idx[m] * h[m] - a[i, m]) / r[i, m]
    return used


@jit_parallel
def count_segment_cells(a, r, lo, h, shape, periodic, counts):
    """Rows each segment needs: one per piece between plane crossings."""
    N, d = a.shape
    nblk = max(1, min(256, N // 64))  # as fill_cells: the scratch allocated once per block
    for blk in prange(nblk):
        dummy_c = np.empty(0, np.int64)
        dummy_f = np.empty(0)
        idx, step, tnext = np.empty(d, np.int64), np.empty(d, np.int64), np.empty(d)
        for i in range(blk * N // nblk, (blk + 1) * N // nblk):
            counts[i] = _walk(a, r, i, lo, h, shape, periodic, 0, dummy_c, dummy_f, False, idx, tnext, step)


@jit_parallel
def fill_segment_cells(a, r, lo, h, shape, periodic, offsets, out_cell, out_frac):
    """Fill the rows ``offsets[i]:offsets[i+1]`` of each segment ``i``."""
    N, d = a.shape
    nblk = max(1, min(256, N // 64))
    for blk in prange(nblk):
        idx, step, tnext = np.empty(d, np.int64), np.empty(d, np.int64), np.empty(d)
        for i in range(blk * N // nblk, (blk + 1) * N // nblk):
            _walk(a, r, i, lo, h, shape, periodic, offsets[i], out_cell, out_frac, True, idx, tnext, step)
