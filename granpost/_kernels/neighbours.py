"""Neighbour lists with a shell, built from a cell grid of the shell centres."""

from __future__ import annotations

import math


from .._numba import jit_inline, jit_kernel
from .calendar import QUEUE_PER_BUCKET, _list_push, _list_remove, queue_build
from .codes import INF, PC_COUNT
from .memory import prefetch
from .predict import _advance, _cell_index, _min_image, _nbr_remove, predict

# --------------------------------------------------------------------------
# neighbour lists
# --------------------------------------------------------------------------
@jit_inline
def _cell_range(x, clen, nc, periodic):
    """Cell of coordinate x, the range of neighbour-cell offsets (no duplicates), and
    the distances from x to the lower and upper faces of its cell (0 when the
    offsets do not tell the two sides apart)."""
    c = int(math.floor(x / clen))
    if c < 0:
        c = 0
    elif c >= nc:
        c = nc - 1
    if nc == 1:
        return c, 0, 0, 0.0, 0.0
    if periodic and nc == 2:
        return c, 0, 1, 0.0, 0.0
    return c, -1, 1, max(0.0, x - c * clen), max(0.0, (c + 1) * clen - x)


@jit_inline
def _face_gap(a, glo, ghi):
    """Distance along one axis from a point to the neighbour cell at offset a."""
    return glo if a < 0 else (ghi if a > 0 else 0.0)


@jit_inline
def _scan_cells(i, cpos, rad, box, periodic, ncell, clen, cfirst, cnext, nbr, nnbr,
                shell, rmax, only_greater):
    """Add the neighbours of i (by shell centres) to both lists.

    Neighbour cells farther from i than the largest reach (``rmax`` is the largest
    radius) are skipped: in 3D about a quarter of the 27.
    Returns False when a list would overflow.
    """
    d = len(box)
    cap = nbr.shape[1]
    far = rad[i] + rmax + 2.0 * shell
    far2 = far * far * (1.0 + 1e-9)  # margin: the rounding of the cell faces
    c0i, lo0, hi0, glo0, ghi0 = _cell_range(cpos[i, 0], clen[0], ncell[0], periodic[0])
    c1i, lo1, hi1, glo1, ghi1 = _cell_range(cpos[i, 1], clen[1], ncell[1], periodic[1])
    if d == 3:
        c2i, lo2, hi2, glo2, ghi2 = _cell_range(cpos[i, 2], clen[2], ncell[2],
                                                periodic[d - 1])
    else:
        c2i, lo2, hi2, glo2, ghi2 = 0, 0, 0, 0.0, 0.0
    nc0 = ncell[0]
    nc1 = ncell[1]
    nc2 = ncell[2] if d == 3 else 1
    for a in range(lo0, hi0 + 1):
        c0 = c0i + a
        if c0 < 0 or c0 >= nc0:
            if not periodic[0]:
                continue
            c0 = (c0 + nc0) % nc0
        g0 = _face_gap(a, glo0, ghi0)
        for bb in range(lo1, hi1 + 1):
            c1 = c1i + bb
            if c1 < 0 or c1 >= nc1:
                if not periodic[1]:
                    continue
                c1 = (c1 + nc1) % nc1
            g1 = _face_gap(bb, glo1, ghi1)
            g01 = g0 * g0 + g1 * g1
            if g01 >= far2:
                continue
            for cc in range(lo2, hi2 + 1):
                g2 = _face_gap(cc, glo2, ghi2)
                if g01 + g2 * g2 >= far2:
                    continue
                c2 = c2i + cc
                if d == 3 and (c2 < 0 or c2 >= nc2):
                    if not periodic[d - 1]:
                        continue
                    c2 = (c2 + nc2) % nc2
                j = cfirst[c0 + nc0 * (c1 + nc1 * c2)]
                while j >= 0:
                    if j != i and (not only_greater or j > i):
                        r2 = 0.0
                        for k in range(d):
                            dx = _min_image(cpos[j, k] - cpos[i, k], box[k], periodic[k])
                            r2 += dx * dx
                        reach = rad[i] + rad[j] + 2.0 * shell
                        if r2 < reach * reach:
                            if nnbr[i] >= cap or nnbr[j] >= cap:
                                return False
                            nbr[i, nnbr[i]] = j
                            nnbr[i] += 1
                            nbr[j, nnbr[j]] = i
                            nnbr[j] += 1
                    j = cnext[j]
    return True


@jit_inline
def _largest(a):
    """max(a) without numba's runtime (np.max iterates with it)."""
    m = -INF
    for x in a:
        m = max(m, x)
    return m


@jit_inline
def _wrap(pos, i, box, periodic):
    d = len(box)
    for k in range(d):
        if periodic[k]:
            x = pos[i, k]
            if x < 0.0 or x >= box[k]:
                x -= box[k] * math.floor(x / box[k])
                if x >= box[k]:
                    x = 0.0
                pos[i, k] = x


@jit_inline
def _rebuild_one(i, pos, rad, cpos, box, periodic, ncell, clen, cfirst, cnext, cprev, cof,
                 nbr, nnbr, shell, rmax):
    d = len(box)
    for k in range(nnbr[i]):  # the old neighbours' lists at once (memory.py)
        prefetch(nbr, nbr[i, k])
        prefetch(nnbr, nbr[i, k])
    for k in range(nnbr[i]):
        _nbr_remove(nbr, nnbr, nbr[i, k], i)
    nnbr[i] = 0
    _wrap(pos, i, box, periodic)
    for k in range(d):
        cpos[i, k] = pos[i, k]
    _list_remove(cfirst, cnext, cprev, cof, i)
    _list_push(cfirst, cnext, cprev, cof, i, _cell_index(cpos, i, box, ncell, clen))
    return _scan_cells(i, cpos, rad, box, periodic, ncell, clen, cfirst, cnext, nbr, nnbr,
                       shell, rmax, False)


@jit_kernel
def rebuild_all(t, box, periodic, state, cells, events, wkind, wvib, shell, g):
    """Synchronise every particle to time t, rebuild all lists, predict all events.

    ``state``, ``cells``, ``events``: the tuples of :func:`granpost._kernels.ed.run_events`.
    Returns False when a neighbour list overflows.
    """
    _tnow, pos, vel, tp, rad, _mass, _last, counter = state
    cpos, nbr, nnbr, ncell, clen, cfirst, cnext, cprev, cof = cells
    ev_time, ev_type, ev_partner, ev_pcount, queue, pcache = events
    n = pos.shape[0]
    d = len(box)
    for i in range(n):
        _advance(pos, vel, tp, i, t, g, d)
        tp[i] = t
        _wrap(pos, i, box, periodic)
        for k in range(d):
            cpos[i, k] = pos[i, k]
    cfirst[:] = -1
    for i in range(n):
        _list_push(cfirst, cnext, cprev, cof, i, _cell_index(cpos, i, box, ncell, clen))
    nnbr[:] = 0
    rmax = _largest(rad)
    for i in range(pcache.shape[0]):
        pcache[i, PC_COUNT] = -1.0  # predict every plate contact afresh (a resumed run then repeats this one)
    for i in range(n):
        if not _scan_cells(i, cpos, rad, box, periodic, ncell, clen, cfirst, cnext, nbr,
                           nnbr, shell, rmax, True):
            return False
    for i in range(n):
        predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic, wkind, wvib, pcache,
                ev_time, ev_type, ev_partner, ev_pcount, shell, g)
    queue_build(queue, ev_time, t, QUEUE_PER_BUCKET)
    return True
