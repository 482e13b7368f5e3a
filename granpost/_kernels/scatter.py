"""Per-cell sums of per-row values in one pass (the coarse-graining's reductions).

Each kernel adds row ``k`` into its cell ``cell[k]`` in row order, with the product formed
left to right, as ``numpy.bincount`` does with the weights ``w * a * b``: the sums are
``bincount``'s to the bit, without its temporaries and one pass per component.
"""

from __future__ import annotations

import math

import numpy as np

from numba import prange

from .._numba import jit_inline, jit_kernel, jit_parallel
from .geometry import (BATCH, _batch_span, _batched_rows, _disc_cells, _particle_cells, _walk, batch_scratch,
                       cell_scratch, two_by_two_areas)

#: the dimensions the inlined per-row helpers are compiled for: each call site sits under
#: ``if d == 2`` and hands them ``d`` as a literal 2 or 3, so their loops over axes have a
#: constant length (unrolled) and their column offsets are constants; a kernel's own
#: ``d = pos.shape[1]`` is a run-time value to numba.  The products and their order are
#: unchanged: the same bits (thermal-walls-4800 fields: 87 -> 68 ns per disc, docs/fields.md).
LITERAL_D = (2, 3)


@jit_kernel
def scatter_vectors(cell, w, vec, out):
    """``out[cell[k], a] += w[k] * vec[k, a]``; ``out`` is ``(nc, d)``, zeroed by the caller."""
    d = vec.shape[1]
    for k in range(cell.shape[0]):
        c = cell[k]
        for a in range(d):
            out[c, a] += w[k] * vec[k, a]


@jit_kernel
def scatter_tensor(cell, a, b, w, out):
    """``out[cell[k], α, β] += w[k] * a[k, α] * b[k, β]``; ``out`` is ``(nc, d, d)``, zeroed."""
    d = a.shape[1]
    for k in range(cell.shape[0]):
        c = cell[k]
        for al in range(d):
            wa = w[k] * a[k, al]
            for be in range(d):
                out[c, al, be] += wa * b[k, be]


@jit_inline
def _add_outer(P, Pe, c, w, dpi, dpi_el, r, k, d):
    """``P[c] += (w Δp) ⊗ r`` and ``Pe[c] += (w Δp_el) ⊗ r`` of collision ``k``, each product
    formed as ``cell_tensor`` forms it.  ``d``: the dimension, a literal 2 or 3 at each call
    (:data:`LITERAL_D`)."""
    for al in range(d):
        w1 = w * dpi[k, al]
        w2 = w * dpi_el[k, al]
        for be in range(d):
            P[c, al, be] += w1 * r[k, be]
            Pe[c, al, be] += w2 * r[k, be]


@jit_inline
def _node_cell(cr, wv, acc_cell, acc_w, na, e):
    """Add ``wv`` to the weight of cell ``cr`` in a collision's cells (``acc_cell[:na]``,
    ``acc_w``), appending it if new; ``e``: the entry after the last one matched (a node's cells
    mostly follow the previous node's in the same order: tried first).  Returns ``(na, e)``."""
    if e >= na or acc_cell[e] != cr:
        e = 0
        while e < na and acc_cell[e] != cr:
            e += 1
        if e == na:
            acc_cell[e] = cr
            acc_w[e] = 0.0
            na += 1
    acc_w[e] += wv
    return na, e + 1


@jit_inline
def _node_position(rj, rij, c, s, k, periodic, box):
    """Axis ``k`` of the point ``r_j + s r_ij`` of collision ``c``, wrapped on a periodic axis."""
    y = rj[c, k] + s * rij[c, k]
    if periodic[k] and (y < 0.0 or y >= box[k]):  # inside the box the wrap changes nothing
        y = y - box[k] * math.floor(y / box[k])
        if y >= box[k]:
            y = 0.0
    return y


#: collisions whose line-of-centres nodes go through one vector pass together (2D)
NODE_BATCH = 32


@jit_kernel
def _line_of_centres_rows(c0, c1, rj, rij, grain, rad, vol, dpi, dpi_el, nodes, weights, lo, h, shape, periodic, box,
                          shift, scratch, cell, val, x, acc_cell, acc_w, P, Pe, nx, ny, nr, ex, ey, two, kc, I4, touch,
                          W):
    """The volume-kernel Irving–Kirkwood sums of a set of collisions, in one pass.

    For collision ``c`` (grain ``grain[c]``, ``r_j`` = ``rj[c]``, ``r_ij`` = ``rij[c]``) and each
    Gauss–Legendre node ``s`` (weight ``w``): the cells of a disc/sphere of the grain's radius at
    ``r_j + s r_ij`` (wrapped on periodic axes) with their ``I_c``; each cell's weight
    ``W_c = Σ_s w I_c / V`` is summed over the nodes first (in node order, ``acc_cell``, ``acc_w``:
    scratch for the cells of every node), then ``P[c', α, β] += (W_c Δp_α) r_β`` (``Pe`` with the
    elastic ``Δp``), ``c' = c + shift[c]``, cells in the order the nodes first reach them.
    Nothing is stored per (collision, cell) pair.  Collisions ``c0:c1``, on ``scratch``, ``cell``,
    ``val`` (:func:`~granpost._kernels.geometry.cell_scratch` with one column) and ``x`` (``(1, d)``).

    In 2D the nodes of :data:`NODE_BATCH` collisions at a time go through
    :func:`~granpost._kernels.geometry.two_by_two_areas` (one vector loop; scratch ``nx``, ``ny``,
    ``nr``, ``ex``, ``ey``, ``two`` of ``NODE_BATCH`` times the nodes, ``kc``, ``I4``, ``touch``
    four rows of as many, ``W`` two), a node whose disc spans another shape through
    :func:`~granpost._kernels.geometry._disc_cells`: the same cells and values as one node at a
    time, to the bit.
    """
    d = rj.shape[1]
    nv = scratch[2].shape[1]
    lines = scratch[6]
    vert = scratch[3]
    nn = nodes.shape[0]
    if d == 2:
        for b0 in range(c0, c1, NODE_BATCH):
            b1 = min(b0 + NODE_BATCH, c1)
            j = 0
            for c in range(b0, b1):
                R = rad[grain[c]]
                for q in range(nn):
                    px = _node_position(rj, rij, c, nodes[q], 0, periodic, box)
                    py = _node_position(rj, rij, c, nodes[q], 1, periodic, box)
                    nx[j] = px
                    ny[j] = py
                    _batch_span(j, px, py, R, lo, h, shape, periodic, nr, two, ex, ey, kc)
                    j += 1
            two_by_two_areas(ex, ey, nr, I4, touch, W)  # a short last batch recomputes old rows
            j = 0
            for c in range(b0, b1):
                V = vol[grain[c]]
                na = 0
                for q in range(nn):
                    e = 0
                    if two[j]:
                        for k in range(4):
                            if touch[k, j]:
                                na, e = _node_cell(kc[k, j], weights[q] * I4[k, j] / V, acc_cell, acc_w, na, e)
                    else:
                        m = _disc_cells(nx[j], ny[j], nr[j], lo, h, shape, periodic, 1, lines, vert, cell, val, 0)
                        for r in range(m):
                            na, e = _node_cell(cell[r], weights[q] * val[r, 0] / V, acc_cell, acc_w, na, e)
                    j += 1
                for e in range(na):
                    _add_outer(P, Pe, acc_cell[e] + shift[c], acc_w[e], dpi, dpi_el, rij, c, 2)
        return
    for c in range(c0, c1):
        g = grain[c]
        R = rad[g]
        V = vol[g]
        na = 0
        for q in range(nn):
            for k in range(3):
                x[0, k] = _node_position(rj, rij, c, nodes[q], k, periodic, box)
            m = _particle_cells(x, 0, R, lo, h, shape, periodic, 1, nv, scratch, cell, val, 0)
            e = 0
            for r in range(m):
                na, e = _node_cell(cell[r], weights[q] * val[r, 0] / V, acc_cell, acc_w, na, e)
        for e in range(na):
            _add_outer(P, Pe, acc_cell[e] + shift[c], acc_w[e], dpi, dpi_el, rij, c, 3)


@jit_kernel
def _segment_rows(i0, i1, a, r, shift, dpi, dpi_el, tau, lo, h, shape, periodic, want, idx, tnext, step, cell, frac,
                  P, Pe, Q):
    """The Irving–Kirkwood sums over the pieces of the collisions' line-of-centres segments, in
    one pass: nothing is stored per (segment, cell) piece.

    Segment ``i`` runs from ``a[i]`` to ``a[i] + r[i]``; its pieces (the walk of
    :func:`~granpost._kernels.geometry._walk`, fraction ``ℓ``, pieces outside a non-periodic grid
    dropped) in cell ``c + shift[i]``: with ``want & 1``, ``P[c, α, β] += ℓ dpi_α r_β`` and ``Pe``
    with ``dpi_el``; with ``want & 2``, ``Q[c, α] += ℓ τ r_α`` (``τ = tau[i]``).  Each cell adds
    its pieces in segment order, the products formed as ``cell_tensor``/``cell_sums`` form them
    on the stored pieces (:func:`granpost.geometry.grid_segments`): the same sums to the bit.
    Segments ``i0:i1``; scratch: ``idx``, ``step`` (int) and ``tnext`` of ``d`` entries, ``cell``,
    ``frac`` of at least the pieces of the longest segment.
    """
    d = a.shape[1]
    for i in range(i0, i1):
        m = _walk(a, r, i, lo, h, shape, periodic, 0, cell, frac, True, idx, tnext, step)
        if d == 2:
            _segment_pieces(i, m, cell, frac, r, shift, dpi, dpi_el, tau, want, P, Pe, Q, 2)
        else:
            _segment_pieces(i, m, cell, frac, r, shift, dpi, dpi_el, tau, want, P, Pe, Q, 3)


@jit_inline
def _segment_pieces(i, m, cell, frac, r, shift, dpi, dpi_el, tau, want, P, Pe, Q, d):
    """Segment ``i``'s ``m`` walked pieces added into ``P``, ``Pe``, ``Q`` (:func:`_segment_rows`);
    ``d`` a literal (:data:`LITERAL_D`)."""
    for j in range(m):
        c = cell[j]
        if c < 0:
            continue
        c += shift[i]
        f = frac[j]
        if want & 1:
            _add_outer(P, Pe, c, f, dpi, dpi_el, r, i, d)
        if want & 2:
            w = f * tau[i]
            for al in range(d):
                Q[c, al] += w * r[i, al]


@jit_inline
def _row_values(k, rv, particle, wall, density, vb, va, dv_el, prev_v, prev_t, time, g, d_div, want, d):
    """Event row ``k``'s factors of its terms in every cell (:func:`_row_cell_terms`), into
    ``rv`` (16 entries): ``Δv = va - vb`` at ``[0:d]`` and ``Δk`` at 3 (want & 1),
    ``v_in - v_out`` at ``[4:4+d]`` and ``(v_in² - v_out²)/2`` at 7 (want & 2), the elastic
    ``Δk`` at 11 (want & 4, pairs), the thesis stress's ``(-δ/d) Δv`` at ``[12:12+d]`` and
    ``(-δ/d) Δv_el`` at ``[8:8+d]`` (want & 8, pairs).  Each formed once per row as the per-cell code formed it in every cell, so every
    product ``w x`` has the same bits; the cells' sums no longer reload the row's velocities
    after each store.  ``d``: the dimension, a literal (:data:`LITERAL_D`)."""
    z = d - 1
    if want & 1:
        s_a = 0.0
        s_b = 0.0
        for ax in range(d):
            s_a += va[k, ax] * va[k, ax]
            s_b += vb[k, ax] * vb[k, ax]
            rv[ax] = va[k, ax] - vb[k, ax]
        rv[3] = 0.5 * (s_a - s_b)
    if want & 2:
        s_in = 0.0
        s_out = 0.0
        for ax in range(d):
            vi = prev_v[k, ax]
            if g != 0.0 and ax == z:
                vi = vi - g * (time[k] - prev_t[k])
            vo = va[k, ax]
            rv[4 + ax] = vi - vo
            s_in += vi * vi
            s_out += vo * vo
        rv[7] = 0.5 * s_in - 0.5 * s_out
    if wall[k] == 0 and (want & 4):
        s_e = 0.0
        s_b = 0.0
        for ax in range(d):
            ve = vb[k, ax] + dv_el[k, ax]
            s_e += ve * ve
            s_b += vb[k, ax] * vb[k, ax]
        rv[11] = 0.5 * (s_e - s_b)
    if wall[k] == 0 and (want & 8):
        wt = -density[particle[k]] / d_div
        for al in range(d):
            rv[12 + al] = wt * (va[k, al] - vb[k, al])
            rv[8 + al] = wt * dv_el[k, al]


@jit_inline
def _row_cell_terms(c, k, val, r, rv, particle, wall, density, dv_el, want, CP, CK, FP, FK, XP, XK, MP, MK, TP, TPe,
                    d):
    """Add event row ``k``'s terms in cell ``c`` (its grain's ``I_c`` is ``val[r, 0]``, its first
    moments ``val[r, 1 + d:]``; its factors ``rv`` from :func:`_row_values`): the products formed
    as the per-variable numpy expressions formed them.  See :func:`event_terms`.  ``d``: the
    dimension, a literal (:data:`LITERAL_D`)."""
    mq = 1 + d
    a = particle[k]
    w = density[a] * val[r, 0]
    pair = wall[k] == 0
    if want & 1:
        if pair:
            for ax in range(d):
                CP[c, ax] += w * rv[ax]
            CK[c] += w * rv[3]
        else:
            for ax in range(d):
                FP[c, ax] += w * rv[ax]
            FK[c] += w * rv[3]
    if want & 2:
        for ax in range(d):
            XP[c, ax] += w * rv[4 + ax]
        XK[c] += w * rv[7]
    if pair and (want & 4):
        for ax in range(d):
            MP[c, ax] += w * dv_el[k, ax]
        MK[c] += w * rv[11]
    if pair and (want & 8):
        for al in range(d):
            w1 = rv[12 + al]
            w2 = rv[8 + al]
            for be in range(d):
                TP[c, al, be] += w1 * val[r, mq + be]
                TPe[c, al, be] += w2 * val[r, mq + be]


@jit_kernel
def _event_rows(k0, k1, pos, particle, shift, rad, lo, h, shape, periodic, scratch, cell, val, wall, density, vb, va,
                dv_el, prev_v, prev_t, time, g, d_div, want, CP, CK, FP, FK, XP, XK, MP, MK, TP, TPe, rv, nr, ex, ey,
                two, kc, I4, touch, W):
    """The per-cell sums over the cells each event row's grain overlaps at its event, in one
    pass: nothing is stored per (row, cell) pair.

    Event row ``k``: grain ``particle[k]`` (radius ``rad[k]``) at ``pos[k]``, wall number
    ``wall[k]`` (0 for a pair collision); its cells (:func:`~granpost._kernels.geometry._particle_cells`
    with the ``nq`` columns of ``val``, 1 or ``1 + 2d`` for the first moments ``K_c``, on
    ``scratch``, ``cell``, ``val`` from :func:`~granpost._kernels.geometry.cell_scratch`) moved by
    ``shift[k]`` (the grain's copy of the grid).  Per (row, cell), ``w = δ I``, ``Δv = va - vb``,
    ``Δk = (va² - vb²)/2``; ``want``: 1 the collision and wall terms (``CP``, ``CK``: pairs;
    ``FP``, ``FK``: walls; ``Σ w Δv``, ``Σ w Δk``), 2 the exact flux's event terms (``XP``,
    ``XK``: ``Σ w (v_in - v_out)``, ``Σ w (v_in² - v_out²)/2``, ``v_in`` the flight ending at the
    event under gravity ``g``), 4 the elastic parts (``MP``, ``MK``: ``Σ w Δv_el``,
    ``Σ w ((vb + Δv_el)² - vb²)/2``, pairs), 8 the thesis's collisional stress (``TP``, ``TPe``:
    ``Σ (-δ/d) Δv ⊗ K``, ``Σ (-δ/d) Δv_el ⊗ K``, pairs; needs ``nq = 1 + 2d``).

    Each cell adds its rows in row order and a row's cells in the order the overlap routine
    gives them, the order of the stored (row, cell) pairs of ``grid_overlaps`` (a pair whose
    every integral is 0, a touch within round-off, is skipped as they drop it): the sums are
    those of the stored pairs to the bit.  Rows ``k0:k1``.

    In 2D the rows go :data:`~granpost._kernels.geometry.BATCH` at a time through
    :func:`~granpost._kernels.geometry.two_by_two_areas` (one vector loop; scratch ``nr``, ``ex``,
    ``ey``, ``two`` of ``BATCH`` rows, ``kc``, ``I4``, ``touch`` four rows of as many, ``W`` two),
    their ``H`` and ``K`` from :func:`~granpost._kernels.geometry._two_by_two_hk`: the cells and
    values of :func:`~granpost._kernels.geometry._disc_cells`, to the bit.  ``rv``: 16 entries
    of scratch for a row's factors (:func:`_row_values`).
    """
    d = pos.shape[1]
    nq = val.shape[1]
    nv = scratch[2].shape[1]
    lines = scratch[6]
    vert = scratch[3]
    for k in range(k0, k1):
        R = rad[k]
        if d == 2:
            j = (k - k0) % BATCH
            if j == 0:  # the next batch's spans and areas
                for jj in range(min(BATCH, k1 - k)):
                    kk = k + jj
                    _batch_span(jj, pos[kk, 0], pos[kk, 1], rad[kk], lo, h, shape, periodic, nr, two, ex, ey, kc)
                two_by_two_areas(ex, ey, nr, I4, touch, W)  # a short last batch recomputes old rows
            if two[j]:
                m = _batched_rows(j, R, nq, ex, ey, kc, I4, touch, W, cell, val, 0)
            else:
                m = _disc_cells(pos[k, 0], pos[k, 1], R, lo, h, shape, periodic, nq, lines, vert, cell, val, 0)
        else:
            m = _particle_cells(pos, k, R, lo, h, shape, periodic, nq, nv, scratch, cell, val, 0)
        if d == 2:
            _row_cells(k, m, cell, val, shift, rv, particle, wall, density, vb, va, dv_el, prev_v, prev_t, time, g,
                       d_div, want, CP, CK, FP, FK, XP, XK, MP, MK, TP, TPe, 2)
        else:
            _row_cells(k, m, cell, val, shift, rv, particle, wall, density, vb, va, dv_el, prev_v, prev_t, time, g,
                       d_div, want, CP, CK, FP, FK, XP, XK, MP, MK, TP, TPe, 3)


@jit_inline
def _row_cells(k, m, cell, val, shift, rv, particle, wall, density, vb, va, dv_el, prev_v, prev_t, time, g, d_div,
               want, CP, CK, FP, FK, XP, XK, MP, MK, TP, TPe, d):
    """Event row ``k``'s terms in its ``m`` cells (``cell``, ``val``; :func:`_event_rows`), its
    factors formed at its first cell with a value (:func:`_row_values`); ``d`` a literal
    (:data:`LITERAL_D`)."""
    nq = val.shape[1]
    have = False
    for r in range(m):
        nonzero = False
        for q in range(nq):
            if val[r, q] != 0.0:
                nonzero = True
        if not nonzero:
            continue
        if not have:
            _row_values(k, rv, particle, wall, density, vb, va, dv_el, prev_v, prev_t, time, g, d_div, want, d)
            have = True
        _row_cell_terms(cell[r] + shift[k], k, val, r, rv, particle, wall, density, dv_el, want, CP, CK, FP, FK, XP,
                        XK, MP, MK, TP, TPe, d)


@jit_inline
def _add_grain(acc, c, f, i, I, vel, density, volume, d):
    """Grain ``i``'s part ``I`` of cell ``c`` added to the row ``acc[c]`` of one snapshot's sums
    (:func:`volume_fields`: mass, number, then ``d`` columns each of momentum, kinetic energy
    and number velocity); ``d`` a literal (:data:`LITERAL_D`)."""
    w = density[i] * I
    nw = I / volume[i]
    acc[c, 0] += w
    acc[c, 1] += nw
    hw = 0.5 * w
    for a in range(d):
        v = vel[f, i, a]
        acc[c, 2 + a] += w * v
        acc[c, 2 + d + a] += hw * (v * v)
        acc[c, 2 + 2 * d + a] += nw * v


@jit_kernel
def _snapshot_fields(pos, vel, f, rad, density, volume, lo, h, shape, periodic, scratch, cell, val, nr, ex, ey, two,
                     kc, I4, touch, W, acc, mass, mom, ke, num, numvel):
    """:func:`volume_fields` of snapshot ``f``, on the scratch of
    :func:`~granpost._kernels.geometry.cell_scratch` (one column), ``acc`` ``(nc, 2 + 3 d)``
    (one row of sums per cell, in one or two cache lines: five output arrays updated grain by
    grain cost 1.4 times as much) and, in 2D, that of
    :func:`~granpost._kernels.geometry.two_by_two_areas` (``nr``, ``ex``, ``ey``, ``two``: ``(n,)``;
    ``kc``, ``I4``, ``touch``: ``(4, n)``; ``W``: ``(2, n)``).

    In 2D the discs whose span is at most two cells by two (nearly all of them with cells about
    a diameter wide) take three passes: their spans, their areas in one vector loop, then every
    grain's sums in grain order (the others through :func:`_disc_cells`)."""
    n, d = pos.shape[1], pos.shape[2]
    nv = scratch[2].shape[1]
    lines = scratch[6]
    vert = scratch[3]
    nc, nq = acc.shape
    for c in range(nc):
        for q in range(nq):
            acc[c, q] = 0.0
    if d == 2:
        for i in range(n):
            _batch_span(i, pos[f, i, 0], pos[f, i, 1], rad[i], lo, h, shape, periodic, nr, two, ex, ey, kc)
        two_by_two_areas(ex, ey, nr, I4, touch, W)
    for i in range(n):
        if d == 2 and two[i]:
            for k in range(4):
                if touch[k, i] and I4[k, i] != 0.0:  # a touch within round-off: the stored pairs drop it
                    _add_grain(acc, kc[k, i], f, i, I4[k, i], vel, density, volume, 2)
            continue
        if d == 2:
            m = _disc_cells(pos[f, i, 0], pos[f, i, 1], rad[i], lo, h, shape, periodic, 1, lines, vert, cell, val, 0)
        else:
            m = _particle_cells(pos[f], i, rad[i], lo, h, shape, periodic, 1, nv, scratch, cell, val, 0)
        for r in range(m):
            if val[r, 0] == 0.0:  # a touch within round-off: the stored pairs drop it
                continue
            if d == 2:
                _add_grain(acc, cell[r], f, i, val[r, 0], vel, density, volume, 2)
            else:
                _add_grain(acc, cell[r], f, i, val[r, 0], vel, density, volume, 3)
    if d == 2:
        _store_fields(acc, f, mass, mom, ke, num, numvel, 2)
    else:
        _store_fields(acc, f, mass, mom, ke, num, numvel, 3)


@jit_inline
def _store_fields(acc, f, mass, mom, ke, num, numvel, d):
    """Snapshot ``f``'s rows of sums (:func:`_snapshot_fields`) into the outputs; ``d`` a literal
    (:data:`LITERAL_D`)."""
    for c in range(acc.shape[0]):
        mass[f, c] = acc[c, 0]
        num[f, c] = acc[c, 1]
        for a in range(d):
            mom[f, c, a] = acc[c, 2 + a]
            ke[f, c, a] = acc[c, 2 + d + a]
            numvel[f, c, a] = acc[c, 2 + 2 * d + a]


@jit_parallel
def volume_fields(pos, vel, rad, density, volume, lo, h, shape, periodic, max_span, mass, mom, ke, num, numvel):
    """The volume-kernel fields of ``F`` snapshots without storing the (grain, cell) pairs.

    ``pos``, ``vel``: ``(F, n, d)``; per snapshot ``f`` and cell ``c``: ``mass[f, c] = Σ δ I``,
    ``mom[f, c] = Σ δ I v``, ``ke[f, c] = Σ (δ I / 2) v²`` per component, ``num[f, c] = Σ I / V``,
    ``numvel[f, c] = Σ (I / V) v`` (every output written).  Each cell adds its grains in grain
    order with the products formed as :func:`granpost.coarse.fields._volume_fields` forms them,
    so the fields are those of the stored pairs to the bit; snapshots run in parallel (their
    cells are disjoint), each through :func:`_snapshot_fields` (no reference counting in its loop).
    """
    F, n, d = pos.shape
    m = n if d == 2 else 0
    nc = mass.shape[1]
    for f in prange(F):
        scratch, cell, val = cell_scratch(d, max_span, 1)
        nr, ex, ey, two, kc, I4, touch, W = batch_scratch(m)
        acc = np.empty((nc, 2 + 3 * d))
        _snapshot_fields(pos, vel, f, rad, density, volume, lo, h, shape, periodic, scratch, cell, val, nr, ex, ey, two,
                         kc, I4, touch, W, acc, mass, mom, ke, num, numvel)


@jit_parallel
def event_terms(bounds, max_span, nq, pos, particle, shift, rad, lo, h, shape, periodic, wall, density, vb, va, dv_el,
                prev_v, prev_t, time, g, d_div, want, CP, CK, FP, FK, XP, XK, MP, MK, TP, TPe):
    """:func:`_event_rows` (see there) of the rows in blocks ``bounds[b]:bounds[b + 1]`` side by
    side: each block a run of whole intervals (replicas), whose cells no other block touches, so
    every cell's sums are those of one pass in row order to the bit.  ``nq`` columns."""
    d = pos.shape[1]
    for b in prange(bounds.shape[0] - 1):
        scratch, cell, val = cell_scratch(d, max_span, nq)
        nr, ex, ey, two, kc, I4, touch, W = batch_scratch(BATCH if d == 2 else 0)
        _event_rows(bounds[b], bounds[b + 1], pos, particle, shift, rad, lo, h, shape, periodic, scratch, cell, val,
                    wall, density, vb, va, dv_el, prev_v, prev_t, time, g, d_div, want, CP, CK, FP, FK, XP, XK, MP,
                    MK, TP, TPe, np.zeros(16), nr, ex, ey, two, kc, I4, touch, W)


@jit_parallel
def line_of_centres_tensors(bounds, max_span, rj, rij, grain, rad, vol, dpi, dpi_el, nodes, weights, lo, h, shape,
                            periodic, box, shift, P, Pe):
    """:func:`_line_of_centres_rows` (see there) of the collisions in blocks
    ``bounds[b]:bounds[b + 1]`` side by side (runs of whole intervals, as :func:`event_terms`)."""
    d = rj.shape[1]
    for b in prange(bounds.shape[0] - 1):
        scratch, cell, val = cell_scratch(d, max_span, 1)
        x = np.empty((1, d))
        k = nodes.shape[0] * cell.shape[0]
        m = NODE_BATCH * nodes.shape[0] if d == 2 else 0
        nr, ex, ey, two, kc, I4, touch, W = batch_scratch(m)
        _line_of_centres_rows(bounds[b], bounds[b + 1], rj, rij, grain, rad, vol, dpi, dpi_el, nodes, weights, lo, h,
                              shape, periodic, box, shift, scratch, cell, val, x, np.empty(k, np.int64), np.empty(k),
                              P, Pe, np.zeros(m), np.zeros(m), nr, ex, ey, two, kc, I4, touch, W)


@jit_parallel
def segment_terms(bounds, pieces, a, r, shift, dpi, dpi_el, tau, lo, h, shape, periodic, want, P, Pe, Q):
    """:func:`_segment_rows` (see there) of the segments in blocks ``bounds[b]:bounds[b + 1]``
    side by side (runs of whole intervals, as :func:`event_terms`); ``pieces``: at least the
    pieces of the longest segment."""
    d = a.shape[1]
    for b in prange(bounds.shape[0] - 1):
        idx, tnext, step = np.empty(d, np.int64), np.empty(d), np.empty(d, np.int64)
        _segment_rows(bounds[b], bounds[b + 1], a, r, shift, dpi, dpi_el, tau, lo, h, shape, periodic, want, idx,
                      tnext, step, np.empty(pieces, np.int64), np.empty(pieces), P, Pe, Q)


@jit_kernel
def pair_fields(bounds, n, cell, particle, vol, vel, density, volume, want, mass, mom, ke, num, numvel, acc, Vc, P, Q,
                M, E):
    """The volume-kernel fields of stored (grain, cell) pairs, and their kinetic stresses, in two
    passes over each snapshot's pairs.

    Snapshot ``f``'s pairs are ``bounds[f]:bounds[f + 1]`` (the pairs run grain after grain, and
    the block's grains snapshot after snapshot: grain ``f n + i``).  Pair ``k``: cell
    ``cell[k]`` of the snapshot's grid, grain ``g = particle[k] - f n`` (its density and volume),
    velocity ``vel[particle[k]]``, ``I = vol[k]``; ``w = δ I``, ``n = I / V``.  First pass:
    ``mass = Σ w``, ``mom = Σ w v``, ``ke = Σ (w/2) v²`` per component, ``num = Σ n``,
    ``numvel = Σ n v`` and, with ``want & 1``, ``M = Σ w v ⊗ v``, with ``want & 2``,
    ``E = Σ w (v²/2) v``.  Then ``Vc`` (scratch, ``(nc, d)``) is each cell's number-weighted mean
    velocity (0 in an empty cell) and, with ``want & 1``, ``C = v - Vc``: ``P = Σ w C ⊗ C``,
    ``Q = Σ w (C²/2) C`` (3.15, 3.16).  A snapshot's sums go into ``acc`` (scratch, ``(nc,
    2 + 5d + 2d²)``: one row per cell, in the caches), then into every cell ``f nc + c`` of the
    outputs (no output needs zeroing; ``M``, ``P``, ``Q`` are only written with ``want & 1``,
    ``E`` with ``want & 2``).  Each cell adds its pairs in order, the products formed as
    ``cell_sum``/``cell_sums``/``cell_tensor`` form them on the same rows: the same bits as
    five separate arrays updated pair by pair (``tests/naive.py::pair_fields``).  Each snapshot
    through :func:`_pair_snapshot` with ``d`` a literal (:data:`LITERAL_D`)."""
    d = vel.shape[1]
    for f in range(bounds.shape[0] - 1):
        if d == 2:
            _pair_snapshot(f, bounds, n, cell, particle, vol, vel, density, volume, want, mass, mom, ke, num, numvel,
                           acc, Vc, P, Q, M, E, 2)
        else:
            _pair_snapshot(f, bounds, n, cell, particle, vol, vel, density, volume, want, mass, mom, ke, num, numvel,
                           acc, Vc, P, Q, M, E, 3)


@jit_inline
def _pair_snapshot(f, bounds, n, cell, particle, vol, vel, density, volume, want, mass, mom, ke, num, numvel, acc, Vc,
                   P, Q, M, E, d):
    """Snapshot ``f`` of :func:`pair_fields`."""
    nc = acc.shape[0]
    width = acc.shape[1]
    oK = 2 + d
    oV = 2 + 2 * d
    oM = 2 + 3 * d
    oE = oM + d * d
    oP = oE + d
    oQ = oP + d * d
    k0 = bounds[f]
    k1 = bounds[f + 1]
    first = f * n
    for c in range(nc):
        for q in range(width):
            acc[c, q] = 0.0
    for k in range(k0, k1):
        c = cell[k]
        i = particle[k]
        g = i - first
        w = density[g] * vol[k]
        nw = vol[k] / volume[g]
        acc[c, 0] += w
        acc[c, 1] += nw
        hw = 0.5 * w
        for a in range(d):
            v = vel[i, a]
            acc[c, 2 + a] += w * v
            acc[c, oK + a] += hw * (v * v)
            acc[c, oV + a] += nw * v
        if want & 1:
            for al in range(d):
                wa = w * vel[i, al]
                for be in range(d):
                    acc[c, oM + al * d + be] += wa * vel[i, be]
        if want & 2:
            e = 0.0
            for a in range(d):
                e += vel[i, a] * vel[i, a]
            we = w * (0.5 * e)
            for a in range(d):
                acc[c, oE + a] += we * vel[i, a]
    if want & 1:
        for c in range(nc):
            N = acc[c, 1]
            for a in range(d):
                Vc[c, a] = acc[c, oV + a] / N if N > 0 else 0.0
        for k in range(k0, k1):
            c = cell[k]
            i = particle[k]
            w = density[i - first] * vol[k]
            c2 = 0.0
            for a in range(d):
                C = vel[i, a] - Vc[c, a]
                c2 += C * C
            wc = w * (0.5 * c2)
            for al in range(d):
                Ca = vel[i, al] - Vc[c, al]
                wa = w * Ca
                for be in range(d):
                    acc[c, oP + al * d + be] += wa * (vel[i, be] - Vc[c, be])
                acc[c, oQ + al] += wc * Ca
    for c in range(nc):
        o = f * nc + c
        mass[o] = acc[c, 0]
        num[o] = acc[c, 1]
        for a in range(d):
            mom[o, a] = acc[c, 2 + a]
            ke[o, a] = acc[c, oK + a]
            numvel[o, a] = acc[c, oV + a]
        if want & 1:
            for al in range(d):
                for be in range(d):
                    M[o, al, be] = acc[c, oM + al * d + be]
                    P[o, al, be] = acc[c, oP + al * d + be]
                Q[o, al] = acc[c, oQ + al]
        if want & 2:
            for a in range(d):
                E[o, a] = acc[c, oE + a]


@jit_kernel
def end_sums(cell, particle, vol, density, vel, M, P, K):
    """Per cell, the sums over stored (grain, cell) pairs of ``w = δ I``, ``w v`` and
    ``(w / 2) v²`` (``v = vel[particle[k]]``, ``I = vol[k]``): the exact balance's terms at an
    interval's ends (docs/fields.md, "Estimators").  Each cell adds its pairs in order, the
    products formed as ``cell_sum`` forms them from ``δ I``, ``δ I v_a`` and
    ``δ I · 0.5 · (v · v)`` (outputs zeroed by the caller)."""
    n = cell.shape[0]
    d = vel.shape[1]
    for k in range(n):
        c = cell[k]
        i = particle[k]
        w = density[i] * vol[k]
        M[c] += w
        vv = 0.0
        for a in range(d):
            v = vel[i, a]
            P[c, a] += w * v
            vv += v * v
        K[c] += w * 0.5 * vv
