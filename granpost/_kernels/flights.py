"""The event rows of a log's interval, and the free flights between them, each in one pass
(docs/fields.md, "Estimators"): the rows of each grain in time order, each row's incoming
flight, each grain's last flight, and the check that the log chains with the snapshots."""

from __future__ import annotations

import numpy as np

from .._numba import jit_kernel


@jit_kernel
def pair_columns(i, j, pos_i, pos_j, vib, via, vjb, vja, mass, box, periodic, out_i, out_j, ri, rj, rij, dpi, dpi_el,
                 o_vib, o_via, o_vjb, o_vja):
    """The pair collisions among events ``i``, ``j`` (``j[e] >= 0``), in event order, in one
    pass: the grains, contact positions, velocities, the minimum-image ``r_ij = r_i - r_j``
    (``dx - L rint(dx / L)`` on periodic axes), ``Δp_i = m_i (v_i' - v_i)`` and the elastic
    ``Δp_el = (2 μ g) e`` with ``e = -r_ij / |r_ij|`` and ``g = (v_j - v_i) · e``, its products
    added in the order numpy's ``einsum`` adds them (``x0 y0 + x1 y1`` in 2D,
    ``(x0 y0 + x2 y2) + x1 y1`` in 3D).  One row per pair collision, each value formed as the
    numpy expressions on the gathered columns formed it (``min_image``, ``einsum``), to the bit."""
    d = pos_i.shape[1]
    c = 0
    for e in range(i.shape[0]):
        if j[e] < 0:
            continue
        a = i[e]
        b = j[e]
        out_i[c] = a
        out_j[c] = b
        r2 = 0.0
        for ax in range(d):
            ri[c, ax] = pos_i[e, ax]
            rj[c, ax] = pos_j[e, ax]
            dx = pos_i[e, ax] - pos_j[e, ax]
            if periodic[ax]:
                dx -= box[ax] * np.rint(dx / box[ax])
            rij[c, ax] = dx
            r2 = dx * dx if ax == 0 else r2 + dx * dx
            o_vib[c, ax] = vib[e, ax]
            o_via[c, ax] = via[e, ax]
            o_vjb[c, ax] = vjb[e, ax]
            o_vja[c, ax] = vja[e, ax]
            dpi[c, ax] = mass[a] * (via[e, ax] - vib[e, ax])
        r = np.sqrt(r2)
        for ax in range(d):  # the unit vector e, kept in dpi_el until it is scaled
            dpi_el[c, ax] = -rij[c, ax] / r
        g = 0.0
        for ax in range(0, d, 2):  # 3D: (x0 y0 + x2 y2) + x1 y1, as numpy's einsum adds them
            g += (vjb[e, ax] - vib[e, ax]) * dpi_el[c, ax]
        for ax in range(1, d, 2):
            g += (vjb[e, ax] - vib[e, ax]) * dpi_el[c, ax]
        w = 2.0 * (mass[a] * mass[b] / (mass[a] + mass[b])) * g
        for ax in range(d):
            dpi_el[c, ax] = w * dpi_el[c, ax]
        c += 1


@jit_kernel
def event_rows(t, i, j, pos_i, pos_j, vib, via, vjb, vja, dpi_el, mass, with_el, start, out_t, out_p, out_pos,
               out_vb, out_va, out_wall, out_dv):
    """One row per grain taking part in each event ``e`` (``i[e]``, and ``j[e]`` when ``j[e] >= 0``,
    a pair collision; else a wall ``-(face + 1)``), ordered by grain, then time, then event:
    ``np.lexsort((e, t, grain))`` of the rows.

    A counting sort by grain places the rows in event order (``start``: scratch, one more than
    the grains); where a grain's times fall (a log not in time order), its rows are moved back
    one by one to their place (stable: ties keep the event order).  Row values: the time, the
    grain, its contact position, velocities before and after, ``out_wall`` (0 for a pair, else
    ``face + 1``) and, with ``with_el``, the elastic velocity change ``dpi_el[c] / m_i`` and
    ``-dpi_el[c] / m_j`` of pair collision ``c`` (the ``c``-th pair event; zero otherwise).
    """
    E = t.shape[0]
    d = pos_i.shape[1]
    start[:] = 0
    for e in range(E):
        start[i[e] + 1] += 1
        if j[e] >= 0:
            start[j[e] + 1] += 1
    for q in range(1, start.shape[0]):
        start[q] += start[q - 1]
    c = 0
    for e in range(E):
        q = i[e]
        r = start[q]
        start[q] = r + 1
        out_t[r] = t[e]
        out_p[r] = q
        pair = j[e] >= 0
        out_wall[r] = 0 if pair else -j[e]
        for a in range(d):
            out_pos[r, a] = pos_i[e, a]
            out_vb[r, a] = vib[e, a]
            out_va[r, a] = via[e, a]
            out_dv[r, a] = dpi_el[c, a] / mass[q] if (pair and with_el) else 0.0
        if pair:
            q = j[e]
            r = start[q]
            start[q] = r + 1
            out_t[r] = t[e]
            out_p[r] = q
            out_wall[r] = 0
            for a in range(d):
                out_pos[r, a] = pos_j[e, a]
                out_vb[r, a] = vjb[e, a]
                out_va[r, a] = vja[e, a]
                out_dv[r, a] = -dpi_el[c, a] / mass[q] if with_el else 0.0
            c += 1
    for r in range(1, out_t.shape[0]):  # in time order already for a log written in order
        k = r
        while k > 0 and out_p[k - 1] == out_p[k] and out_t[k] < out_t[k - 1]:
            _swap_rows(k, out_t, out_p, out_pos, out_vb, out_va, out_wall, out_dv)
            k -= 1


@jit_kernel
def _swap_rows(k, out_t, out_p, out_pos, out_vb, out_va, out_wall, out_dv):
    """Rows ``k - 1`` and ``k`` of :func:`event_rows`' outputs exchanged."""
    out_t[k - 1], out_t[k] = out_t[k], out_t[k - 1]
    out_p[k - 1], out_p[k] = out_p[k], out_p[k - 1]
    out_wall[k - 1], out_wall[k] = out_wall[k], out_wall[k - 1]
    for a in range(out_pos.shape[1]):
        out_pos[k - 1, a], out_pos[k, a] = out_pos[k, a], out_pos[k - 1, a]
        out_vb[k - 1, a], out_vb[k, a] = out_vb[k, a], out_vb[k - 1, a]
        out_va[k - 1, a], out_va[k, a] = out_va[k, a], out_va[k - 1, a]
        out_dv[k - 1, a], out_dv[k, a] = out_dv[k, a], out_dv[k - 1, a]


@jit_kernel
def chain_rows(p, t, pos, vb, va, a_t, a_pos, a_vel, g, box, periodic, vel_tol, pos_tol, prev_t, prev_r, prev_v,
               last_t, last_r, last_v, bad, off):
    """Rows sorted by (grain ``p``, time ``t``); a grain's first row starts its flight at the
    snapshot (``a_t``, ``a_pos``, ``a_vel`` per grain), a later one at the grain's previous row.

    Fills ``prev_t``, ``prev_r``, ``prev_v`` (per row) and, for each grain with rows, its last
    row's ``last_t``, ``last_r``, ``last_v`` (the caller fills the others from the snapshot).
    ``bad[0]``: the first row whose velocity before differs from its incoming flight's end by
    more than ``vel_tol (1 + max|va|)``, ``bad[1]``: the first whose contact position lies off
    that flight by more than ``pos_tol (1 + max|va|)`` (minimum image on periodic axes), -1
    if none; ``off[0]``, ``off[1]``: by how much (a NaN counts as off).  The flight ends
    ``r + v s`` and ``v`` (``s`` its duration) with ``- g s²/2`` and ``- g s`` along the last
    axis, as ``numpy`` forms them.
    """
    m, d = pos.shape
    z = d - 1
    bad[0] = -1
    bad[1] = -1
    off[0] = 0.0
    off[1] = 0.0
    for k in range(m):
        q = p[k]
        if k == 0 or p[k - 1] != q:
            t0 = a_t[q]
            for ax in range(d):
                prev_r[k, ax] = a_pos[q, ax]
                prev_v[k, ax] = a_vel[q, ax]
        else:
            t0 = t[k - 1]
            for ax in range(d):
                prev_r[k, ax] = pos[k - 1, ax]
                prev_v[k, ax] = va[k - 1, ax]
        prev_t[k] = t0
        s = t[k] - t0
        ev = 0.0
        ep = 0.0
        sc = 0.0
        for ax in range(d):
            r0 = prev_r[k, ax]
            v0 = prev_v[k, ax]
            y = r0 + v0 * s
            vi = v0
            if g != 0.0 and ax == z:
                vi = v0 - g * s
                y = y - 0.5 * g * s * s
            e = abs(vb[k, ax] - vi)
            if not e <= ev:
                ev = e
            dx = pos[k, ax] - y
            if periodic[ax]:
                dx -= box[ax] * np.rint(dx / box[ax])
            e = abs(dx)
            if not e <= ep:
                ep = e
            a = abs(va[k, ax])
            if a > sc:
                sc = a
        scale = 1.0 + sc
        if bad[0] < 0 and not ev <= vel_tol * scale:
            bad[0] = k
            off[0] = ev
        if bad[1] < 0 and not ep <= pos_tol * scale:
            bad[1] = k
            off[1] = ep
        if k == m - 1 or p[k + 1] != q:
            last_t[q] = t[k]
            for ax in range(d):
                last_r[q, ax] = pos[k, ax]
                last_v[q, ax] = va[k, ax]
