"""The free flights between a log's events, in one pass over the event rows (docs/fields.md,
"Estimators"): each row's incoming flight, each grain's last flight, and the check that the
log chains with the snapshots."""

from __future__ import annotations

import numpy as np

from .._numba import jit_kernel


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
