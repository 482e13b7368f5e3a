"""Per-cell sums of per-row values in one pass (the coarse-graining's reductions).

Each kernel adds row ``k`` into its cell ``cell[k]`` in row order, with the product formed
left to right, as ``numpy.bincount`` does with the weights ``w * a * b``: the sums are
``bincount``'s to the bit, without its temporaries and one pass per component.
"""

from __future__ import annotations

import math

import numpy as np

from numba import prange

from .._numba import jit, jit_kernel, jit_parallel
from .geometry import _clip, _gap, _particle_cells, _scratch, _span, _wrap
from .integrals import _above2_area, _line2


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


@jit
def _disc_cells2(cx, cy, R, lo, h, shape, periodic, ex, ey, hx, hy, vert, cell, val):
    """:func:`~granpost._kernels.geometry._particle_cells` of one disc in 2D with ``I`` alone
    (``val[:, 0]``), on scratch given by the caller (``ex``, ``ey``: the grid lines' offsets,
    ``hx``, ``hy``: ``(3, nv)``, their values of :func:`~granpost._kernels.integrals._line2`,
    ``vert``: ``nv x nv`` vertex values): the same
    cells in the same order and the same bits, without the general kernel's bookkeeping: the
    line-of-centres weight 0.43 -> 0.31-0.33 s and the fields-only kernel 10-30 % faster on the
    thesis system.  Called directly, not from ``_particle_cells``: dispatching there on
    ``nq == 1`` with the scratch's rows as views gave the same bits at 0.47 s (the views' reference
    counts per call); with the moments the general routine measured the faster.  Returns the
    number of cells."""
    nv = ex.shape[0]
    x0, x1 = _span(cx, R, lo[0], h[0], shape[0], periodic[0])
    y0, y1 = _span(cy, R, lo[1], h[1], shape[1], periodic[1])
    nx = x1 - x0 + 1
    ny = y1 - y0 + 1
    if nx <= 0 or ny <= 0:
        return 0
    for v in range(nx + 1):
        ex[v] = _clip(lo[0] + (x0 + v) * h[0] - cx, R)
        hx[0, v], hx[1, v], hx[2, v] = _line2(ex[v], R)
    for v in range(ny + 1):
        ey[v] = _clip(lo[1] + (y0 + v) * h[1] - cy, R)
        hy[0, v], hy[1, v], hy[2, v] = _line2(ey[v], R)
    for vx in range(nx + 1):
        a = ex[vx]
        for vy in range(ny + 1):
            b = ey[vy]
            if a <= -R or b <= -R:
                vert[vx * nv + vy] = 0.0
            else:
                vert[vx * nv + vy] = _above2_area(-a, -b, R, hx[0, vx], hy[0, vy], hx[1, vx], hy[1, vy], hy[2, vy])
    m = 0
    R2 = R * R
    for i in range(nx):
        gx = _gap(0.0, ex[i], ex[i + 1])
        for j in range(ny):
            gy = _gap(0.0, ey[j], ey[j + 1])
            if gx * gx + gy * gy < R2:
                cell[m] = _wrap(x0 + i, shape[0], periodic[0]) * shape[1] + _wrap(y0 + j, shape[1], periodic[1])
                v00 = i * nv + j
                v10 = v00 + nv
                val[m, 0] = vert[v10 + 1] - vert[v00 + 1] - vert[v10] + vert[v00]
                m += 1
    return m


@jit
def line_of_centres_tensors(rj, rij, grain, rad, vol, dpi, dpi_el, nodes, weights, lo, h, shape, periodic, box,
                            shift, max_span, P, Pe):
    """The volume-kernel Irving–Kirkwood sums of a set of collisions, in one pass.

    For collision ``c`` (grain ``grain[c]``, ``r_j`` = ``rj[c]``, ``r_ij`` = ``rij[c]``) and each
    Gauss–Legendre node ``s`` (weight ``w``): the cells of a disc/sphere of the grain's radius at
    ``r_j + s r_ij`` (wrapped on periodic axes) with their ``I_c``, and
    ``P[c', α, β] += w I_c / V Δp_α r_β`` (``Pe`` with the elastic ``Δp``), ``c' = c + shift[c]``.
    Nothing is stored per (collision, cell) pair.
    """
    n, d = rj.shape
    nv = max_span + 1
    scratch = _scratch(d, nv, 1)
    rows = max_span**d
    cell = np.empty(rows, np.int64)
    val = np.empty((rows, 1))
    x = np.empty((1, d))
    ex, ey, hx, hy, vert = np.empty(nv), np.empty(nv), np.empty((3, nv)), np.empty((3, nv)), np.empty(nv * nv)
    for c in range(n):
        g = grain[c]
        R = rad[g]
        V = vol[g]
        for q in range(nodes.shape[0]):
            for k in range(d):
                y = rj[c, k] + nodes[q] * rij[c, k]
                if periodic[k]:
                    y = y - box[k] * math.floor(y / box[k])
                    if y >= box[k]:
                        y = 0.0
                x[0, k] = y
            if d == 2:
                m = _disc_cells2(x[0, 0], x[0, 1], R, lo, h, shape, periodic, ex, ey, hx, hy, vert, cell, val)
            else:
                m = _particle_cells(x, 0, R, lo, h, shape, periodic, 1, nv, scratch, cell, val, 0)
            for r in range(m):
                ww = weights[q] * val[r, 0] / V
                cc = cell[r] + shift[c]
                for al in range(d):
                    w1 = ww * dpi[c, al]
                    w2 = ww * dpi_el[c, al]
                    for be in range(d):
                        P[cc, al, be] += w1 * rij[c, be]
                        Pe[cc, al, be] += w2 * rij[c, be]


@jit_kernel
def event_row_terms(cell, row, vol, moment, particle, wall, density, vb, va, dv_el, prev_v, prev_t, time, g, d_div,
                    want, CP, CK, FP, FK, XP, XK, MP, MK, TP, TPe):
    """The per-cell sums over the cell overlaps of the grains at their events, in one pass.

    Overlap row ``r``: cell ``cell[r]``, event row ``k = row[r]`` (grain ``particle[k]``, wall
    number ``wall[k]``, 0 for a pair collision), ``I = vol[r]``, first moments ``moment[r]``;
    ``w = δ I``, ``Δv = va - vb``, ``Δk = (va² - vb²)/2``.  ``want``: 1 the collision and wall
    terms (``CP``, ``CK``: pairs; ``FP``, ``FK``: walls; ``Σ w Δv``, ``Σ w Δk``), 2 the exact
    flux's event terms (``XP``, ``XK``: ``Σ w (v_in - v_out)``, ``Σ w (v_in² - v_out²)/2``, ``v_in``
    the flight ending at the event under gravity ``g``), 4 the elastic parts (``MP``, ``MK``:
    ``Σ w Δv_el``, ``Σ w ((vb + Δv_el)² - vb²)/2``, pairs), 8 the thesis's collisional stress
    (``TP``, ``TPe``: ``Σ (-δ/d) Δv ⊗ K``, ``Σ (-δ/d) Δv_el ⊗ K``, pairs).  Each product is
    formed as the per-variable numpy expressions did, and each cell adds its rows in order.
    """
    d = vb.shape[1]
    z = d - 1
    for r in range(cell.shape[0]):
        c = cell[r]
        k = row[r]
        a = particle[k]
        w = density[a] * vol[r]
        pair = wall[k] == 0
        if want & 1:
            s_a = 0.0
            s_b = 0.0
            for ax in range(d):
                s_a += va[k, ax] * va[k, ax]
                s_b += vb[k, ax] * vb[k, ax]
            dk = 0.5 * (s_a - s_b)
            if pair:
                for ax in range(d):
                    CP[c, ax] += w * (va[k, ax] - vb[k, ax])
                CK[c] += w * dk
            else:
                for ax in range(d):
                    FP[c, ax] += w * (va[k, ax] - vb[k, ax])
                FK[c] += w * dk
        if want & 2:
            s_in = 0.0
            s_out = 0.0
            for ax in range(d):
                vi = prev_v[k, ax]
                if g != 0.0 and ax == z:
                    vi = vi - g * (time[k] - prev_t[k])
                vo = va[k, ax]
                XP[c, ax] += w * (vi - vo)
                s_in += vi * vi
                s_out += vo * vo
            XK[c] += w * (0.5 * s_in - 0.5 * s_out)
        if pair and (want & 4):
            s_e = 0.0
            s_b = 0.0
            for ax in range(d):
                ve = vb[k, ax] + dv_el[k, ax]
                s_e += ve * ve
                s_b += vb[k, ax] * vb[k, ax]
                MP[c, ax] += w * dv_el[k, ax]
            MK[c] += w * (0.5 * (s_e - s_b))
        if pair and (want & 8):
            wt = -density[a] / d_div
            for al in range(d):
                w1 = wt * (va[k, al] - vb[k, al])
                w2 = wt * dv_el[k, al]
                for be in range(d):
                    TP[c, al, be] += w1 * moment[r, be]
                    TPe[c, al, be] += w2 * moment[r, be]


@jit_parallel
def volume_fields(pos, vel, rad, density, volume, lo, h, shape, periodic, max_span, mass, mom, ke, num, numvel):
    """The volume-kernel fields of ``F`` snapshots without storing the (grain, cell) pairs.

    ``pos``, ``vel``: ``(F, n, d)``; per snapshot ``f`` and cell ``c``: ``mass[f, c] = Σ δ I``,
    ``mom[f, c] = Σ δ I v``, ``ke[f, c] = Σ (δ I / 2) v²`` per component, ``num[f, c] = Σ I / V``,
    ``numvel[f, c] = Σ (I / V) v`` (outputs zeroed by the caller).  Each cell adds its grains in
    grain order with the products formed as :func:`granpost.coarse.fields._volume_fields` forms
    them, so the fields are those of the stored pairs to the bit; snapshots run in parallel
    (their cells are disjoint).
    """
    F, n, d = pos.shape
    nv = max_span + 1
    rows = max_span**d
    for f in prange(F):
        scratch = _scratch(d, nv, 1)
        cell = np.empty(rows, np.int64)
        val = np.empty((rows, 1))
        ex, ey, hx, hy, vert = np.empty(nv), np.empty(nv), np.empty((3, nv)), np.empty((3, nv)), np.empty(nv * nv)
        p = pos[f]
        for i in range(n):
            if d == 2:
                m = _disc_cells2(p[i, 0], p[i, 1], rad[i], lo, h, shape, periodic, ex, ey, hx, hy, vert, cell, val)
            else:
                m = _particle_cells(p, i, rad[i], lo, h, shape, periodic, 1, nv, scratch, cell, val, 0)
            w = 0.0
            for r in range(m):
                I = val[r, 0]
                if I == 0.0:  # a touch within round-off: the stored pairs drop it
                    continue
                c = cell[r]
                w = density[i] * I
                nw = I / volume[i]
                mass[f, c] += w
                num[f, c] += nw
                hw = 0.5 * w
                for a in range(d):
                    v = vel[f, i, a]
                    mom[f, c, a] += w * v
                    ke[f, c, a] += hw * (v * v)
                    numvel[f, c, a] += nw * v
