"""Event-driven dynamics of smooth inelastic hard discs/spheres (numba kernels).

Private module: plain arrays in, plain arrays out; :mod:`granpost.engine`
checks inputs, owns the arrays and calls these functions.

Design (see ``docs/generator.md``):

* delayed states: particle ``i`` stores ``pos[i]``, ``vel[i]`` valid at its own
  time ``tp[i]``; it is advanced only when an event touches it;
* neighbour lists with a shell: ``i`` and ``j`` are neighbours when their shell
  centres ``cpos`` are closer than ``sigma_ij + 2 shell``; a particle that may
  leave the sphere of radius ``shell`` about its centre schedules a *shell*
  event that rebuilds its list from a cell grid of the shell centres;
* one scheduled event per particle (its earliest) in an event calendar;
  an event with a partner stores the partner's collision counter, so events
  made stale by a later collision of the partner are dropped lazily;
* walls: per face ``f = 2 axis + side`` (side 0 low, 1 high) a kind
  (0 periodic, 1 hard, 2 thermal); gravity ``-g`` along the last axis makes
  wall flights parabolic and the shell test conservative (pair motion stays
  straight).

``box`` and ``periodic`` are tuples (not arrays): the dimension ``d = len(box)``
is then a compile-time constant, so every loop over axes unrolls and numba
compiles one specialised kernel per dimension.

Every float operation that decides an event's time is plain IEEE arithmetic
(no fastmath), so a run is bit-for-bit reproducible.
"""

from __future__ import annotations

import math


import numpy as np

from .._numba import jit_inline, jit_kernel

INF = np.inf

EV_NONE = 0
EV_PAIR = 1
EV_WALL = 2
EV_SHELL = 3

WALL_PERIODIC = 0
WALL_HARD = 1
WALL_THERMAL = 2

# status codes returned by run_events
ST_REACHED = 0  # next event lies beyond t_stop
ST_LOG_FULL = 1  # the event-log buffer is full
ST_MAX_EVENTS = 2  # the per-call event budget is spent
ST_NBR_OVERFLOW = 3  # a neighbour list ran out of capacity

# indices into the int64 ``stats`` array
S_PAIR = 0  # pair collisions
S_WALL = 1  # wall collisions
S_SHELL = 2  # neighbour-list rebuilds
S_STALE = 3  # stale events dropped
S_EVENTS = 4  # all events processed
S_ERRPART = 5  # particle whose list overflowed
S_TC = 6  # collisions made elastic by the TC model
N_STATS = 7


# --------------------------------------------------------------------------
# random numbers: xoshiro256** (state is four uint64, checkpointable)
# --------------------------------------------------------------------------
@jit_inline
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@jit_inline
def rng_next(s):
    result = _rotl(s[1] * np.uint64(5), 7) * np.uint64(9)
    t = s[1] << np.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@jit_inline
def rng_uniform(s):
    """Uniform deviate in (0, 1]."""
    return float((rng_next(s) >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740992.0)


@jit_inline
def rng_normal(s):
    u1 = rng_uniform(s)
    u2 = rng_uniform(s)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


# --------------------------------------------------------------------------
# doubly linked lists in flat arrays: heads first[c], links nxt[i] / prv[i], and
# where[i] the list i is in (-1: none). The cell grid of the neighbour lists and the
# calendar's buckets both use them.
# --------------------------------------------------------------------------
@jit_inline
def _list_push(first, nxt, prv, where, i, c):
    """Put i at the head of list c."""
    where[i] = c
    h = first[c]
    nxt[i] = h
    prv[i] = -1
    if h >= 0:
        prv[h] = i
    first[c] = i


@jit_inline
def _list_remove(first, nxt, prv, where, i):
    """Take i out of its list."""
    c = where[i]
    p = prv[i]
    n = nxt[i]
    if p >= 0:
        nxt[p] = n
    else:
        first[c] = n
    if n >= 0:
        prv[n] = p
    where[i] = -1


# --------------------------------------------------------------------------
# event calendar (Paul 2007): a small binary heap (the "tree") holds the events of
# the current time bucket and earlier; later buckets are unsorted doubly linked
# lists, and events beyond the last bucket wait in an overflow list. Inserting,
# removing and rescheduling cost O(1) but for the few events in the tree.
#
# queue = (heap, hpos, qbin, qnext, qprev, qhead, qint, qflt):
#   heap[:size], hpos[i]   the tree, an indexed binary min-heap keyed on key[i]
#   qbin[i]                where i waits: Q_TREE, a bucket slot 0..nb-1, or nb (overflow)
#   qnext, qprev, qhead    the lists (qhead[nb] is the overflow list)
#   qint = [cur, size, next_scan, n_listed]: cur is the bucket the tree covers
#          (buckets counted from t0), next_scan the bucket at which the overflow is
#          next sorted into the lists, n_listed the number of events in bucket lists
#   qflt = [t0, width]
# --------------------------------------------------------------------------
Q_TREE = -1
Q_CUR = 0
Q_SIZE = 1
Q_SCAN = 2
Q_LISTED = 3
_Q_FAR = 1 << 62  # bucket of events at infinity (never leave the overflow)


@jit_inline
def _bucket(t, qflt):
    x = (t - qflt[0]) / qflt[1]
    if x < 0.0:
        return -1
    if x < 4.0e18:
        return int(math.floor(x))
    if t < INF:
        # finite but beyond the range of buckets (a system that cooled by many orders
        # of magnitude since the width was set): the last bucket, sorted by the tree
        return _Q_FAR - 1
    return _Q_FAR


@jit_inline
def _tree_up(heap, hpos, key, k):
    p = heap[k]
    kp = key[p]
    while k > 0:
        parent = (k - 1) >> 1
        q = heap[parent]
        if key[q] <= kp:
            break
        heap[k] = q
        hpos[q] = k
        k = parent
    heap[k] = p
    hpos[p] = k


@jit_inline
def _tree_down(heap, hpos, key, k, n):
    p = heap[k]
    kp = key[p]
    while True:
        c = 2 * k + 1
        if c >= n:
            break
        if c + 1 < n and key[heap[c + 1]] < key[heap[c]]:
            c += 1
        q = heap[c]
        if kp <= key[q]:
            break
        heap[k] = q
        hpos[q] = k
        k = c
    heap[k] = p
    hpos[p] = k


@jit_inline
def _tree_fix(heap, hpos, key, k, n):
    """Restore the heap order at slot k after its key changed."""
    if k > 0 and key[heap[(k - 1) >> 1]] > key[heap[k]]:
        _tree_up(heap, hpos, key, k)
    else:
        _tree_down(heap, hpos, key, k, n)


@jit_inline
def _tree_push(heap, hpos, qbin, qint, key, i):
    k = qint[Q_SIZE]
    qint[Q_SIZE] = k + 1
    heap[k] = i
    hpos[i] = k
    qbin[i] = Q_TREE
    _tree_up(heap, hpos, key, k)


@jit_inline
def _q_insert(queue, key, i, ab):
    """Schedule i, whose event falls in bucket ``ab``."""
    heap, hpos, qbin, qnext, qprev, qhead, qint, qflt = queue
    nb = qhead.shape[0] - 1
    cur = qint[Q_CUR]
    if ab <= cur:
        _tree_push(heap, hpos, qbin, qint, key, i)
    elif ab < cur + nb:
        _list_push(qhead, qnext, qprev, qbin, i, ab & (nb - 1))
        qint[Q_LISTED] += 1
    else:
        _list_push(qhead, qnext, qprev, qbin, i, nb)


@jit_inline
def queue_update(queue, key, i):
    """Reschedule particle i after ``key[i]`` (its event time) changed."""
    heap, hpos, qbin, qnext, qprev, qhead, qint, qflt = queue
    nb = qhead.shape[0] - 1
    where = qbin[i]
    ab = _bucket(key[i], qflt)
    if where == Q_TREE:
        n = qint[Q_SIZE]
        if ab <= qint[Q_CUR]:
            _tree_fix(heap, hpos, key, hpos[i], n)
            return
        k = hpos[i]
        n -= 1
        qint[Q_SIZE] = n
        if k != n:
            last = heap[n]
            heap[k] = last
            hpos[last] = k
            _tree_fix(heap, hpos, key, k, n)
    else:
        _list_remove(qhead, qnext, qprev, qbin, i)
        if where < nb:
            qint[Q_LISTED] -= 1
    _q_insert(queue, key, i, ab)


@jit_inline
def queue_top(queue, key):
    """The particle with the earliest event, or -1 if every event lies at infinity."""
    heap, hpos, qbin, qnext, qprev, qhead, qint, qflt = queue
    nb = qhead.shape[0] - 1
    while qint[Q_SIZE] == 0:
        if qint[Q_LISTED] == 0:
            # only the overflow is left: jump to its earliest bucket
            m = _Q_FAR
            i = qhead[nb]
            while i >= 0:
                ab = _bucket(key[i], qflt)
                if ab < m:
                    m = ab
                i = qnext[i]
            if m == _Q_FAR:
                return -1
            qint[Q_CUR] = m - 1
            qint[Q_SCAN] = m
        cur = qint[Q_CUR] + 1
        qint[Q_CUR] = cur
        if cur >= qint[Q_SCAN]:
            # sort the overflow events that now fall within nb buckets into the lists
            i = qhead[nb]
            while i >= 0:
                nx = qnext[i]
                ab = _bucket(key[i], qflt)
                if ab < cur + nb:
                    _list_remove(qhead, qnext, qprev, qbin, i)
                    _list_push(qhead, qnext, qprev, qbin, i, ab & (nb - 1))
                    qint[Q_LISTED] += 1
                i = nx
            qint[Q_SCAN] = cur + nb
        # the bucket's events go into the tree
        slot = cur & (nb - 1)
        i = qhead[slot]
        qhead[slot] = -1
        while i >= 0:
            nx = qnext[i]
            _tree_push(heap, hpos, qbin, qint, key, i)
            qint[Q_LISTED] -= 1
            i = nx
    return heap[0]


@jit_kernel
def queue_build(queue, key, t, per_bucket):
    """Schedule every particle; buckets hold ``per_bucket`` events on average."""
    heap, hpos, qbin, qnext, qprev, qhead, qint, qflt = queue
    n = key.shape[0]
    nb = qhead.shape[0] - 1
    # mean time ahead of the finite events: about n events fall within it
    s = 0.0
    m = 0
    for i in range(n):
        if key[i] < INF:
            s += key[i] - t
            m += 1
    horizon = s / m if m > 0 and s > 0.0 else 1.0
    qflt[0] = t
    qflt[1] = per_bucket * horizon / max(n, 1)
    qhead[:] = -1
    qint[Q_CUR] = 0
    qint[Q_SIZE] = 0
    qint[Q_SCAN] = nb
    qint[Q_LISTED] = 0
    for i in range(n):
        _q_insert(queue, key, i, _bucket(key[i], qflt))


#: events per calendar bucket on average (measured: 3 is within noise of the best
#: in 2D and 3D; 8 and 16 cost 3-5 %)
QUEUE_PER_BUCKET = 3.0


def queue_arrays(n: int):
    """Arrays of an event calendar for n particles: the bucket lists span about
    three mean event horizons (later events wait in the overflow list)."""
    nb = 16
    while nb < 3 * n / QUEUE_PER_BUCKET:
        nb *= 2
    return (np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.int64),
            np.full(n, -1, np.int64), np.full(n, -1, np.int64), np.full(nb + 1, -1, np.int64),
            np.zeros(4, np.int64), np.zeros(2))


# --------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------
@jit_inline
def _min_image(dx, length, periodic):
    # positions stay within a shell of the box, so |dx| < 1.5 L and one shift suffices
    if periodic:
        if dx > 0.5 * length:
            dx -= length
        elif dx < -0.5 * length:
            dx += length
    return dx


@jit_inline
def _advance(pos, vel, tp, i, t, g, d):
    """Move particle ``i`` to time ``t`` (parabola along the last axis)."""
    dt = t - tp[i]
    if dt != 0.0:
        for k in range(d):
            pos[i, k] += vel[i, k] * dt
        if g != 0.0:
            pos[i, d - 1] -= 0.5 * g * dt * dt
            vel[i, d - 1] -= g * dt
        tp[i] = t


@jit_inline
def _cell_index(cpos, i, box, ncell, clen):
    d = len(box)
    idx = 0
    stride = 1
    for k in range(d):
        c = int(math.floor(cpos[i, k] / clen[k]))
        if c < 0:
            c = 0
        elif c >= ncell[k]:
            c = ncell[k] - 1
        idx += c * stride
        stride *= ncell[k]
    return idx


@jit_inline
def _nbr_remove(nbr, nnbr, j, i):
    """Remove ``i`` from the list of ``j`` (order does not matter)."""
    n = nnbr[j]
    for k in range(n):
        if nbr[j, k] == i:
            nbr[j, k] = nbr[j, n - 1]
            nnbr[j] = n - 1
            return


# --------------------------------------------------------------------------
# event prediction
# --------------------------------------------------------------------------
@jit_inline
def _state_at(pos, vel, tp, i, t, g, d):
    """Position and velocity of particle i at time t, as 3-tuples (zero beyond d)."""
    dt = t - tp[i]
    x0 = pos[i, 0] + vel[i, 0] * dt
    x1 = pos[i, 1] + vel[i, 1] * dt
    v0 = vel[i, 0]
    v1 = vel[i, 1]
    x2 = 0.0
    v2 = 0.0
    if d == 3:
        x2 = pos[i, 2] + vel[i, 2] * dt
        v2 = vel[i, 2]
    if g != 0.0:
        if d == 3:
            x2 -= 0.5 * g * dt * dt
            v2 -= g * dt
        else:
            x1 -= 0.5 * g * dt * dt
            v1 -= g * dt
    return (x0, x1, x2), (v0, v1, v2)


@jit_inline
def _pair_time(xi, vi, ri, pos, vel, tp, rad, box, periodic, j, t, g, horizon):
    """Absolute time of the next contact of a particle at ``xi``, ``vi`` (its state
    at t, radius ``ri``) with particle j, or inf; also inf when the contact cannot
    come before ``horizon``.

    Under gravity both states are taken at t, so the relative motion is a straight
    line (gravity acts on both alike).
    """
    d = len(box)
    xj, vj = _state_at(pos, vel, tp, j, t, g, d)
    b = 0.0
    dr2 = 0.0
    for k in range(d):
        dx = _min_image(xj[k] - xi[k], box[k], periodic[k])
        b += dx * (vj[k] - vi[k])
        dr2 += dx * dx
    sig = ri + rad[j]
    c = dr2 - sig * sig
    if c <= 0.0:
        # in contact (or overlapping by round-off): collide now if approaching
        return t if b < 0.0 else INF
    # the contact time c / (-b + sqrt(b^2 - dv2 c)) is at least c / (-2b) when b < 0.
    # One test drops receding pairs (b >= 0: the right side is <= 0 < c) and those
    # whose contact cannot come before the horizon, without a square root or
    # division, and with one branch instead of two (receding is a coin toss, and
    # mispredicted). The margin 1e-10 covers the rounding of both sides, so no
    # event changes; b = 0 with an infinite horizon gives nan (false) and falls
    # through to disc < 0.
    if c > -2.0 * b * (horizon - t) * (1.0 + 1e-10):
        return INF
    dv2 = 0.0  # only for the few pairs left
    for k in range(d):
        dv2 += (vj[k] - vi[k]) * (vj[k] - vi[k])
    disc = b * b - dv2 * c
    if disc <= 0.0:
        return INF
    return t + c / (-b + math.sqrt(disc))


@jit_inline
def _wall_time(pos, vel, tp, rad, box, wkind, i, g):
    """Earliest wall contact of particle i: (absolute time, face)."""
    d = len(box)
    best = INF
    face = -1
    for k in range(d):
        if wkind[2 * k] == WALL_PERIODIC:
            continue
        x = pos[i, k]
        v = vel[i, k]
        lo = rad[i]
        hi = box[k] - rad[i]
        if k == d - 1 and g != 0.0:
            # floor: x + v s - g s^2/2 = lo, the later (positive) root
            c = x - lo
            if c < 0.0:
                c = 0.0
            sq = math.sqrt(v * v + 2.0 * g * c)
            if v >= 0.0:
                s = (v + sq) / g
            else:
                s = 2.0 * c / (sq - v)
            if s < best:
                best = s
                face = 2 * k
            # ceiling: reached only if the apex is above it
            if v > 0.0:
                c2 = hi - x
                if c2 <= 0.0:
                    s2 = 0.0
                    if s2 < best:
                        best = s2
                        face = 2 * k + 1
                else:
                    disc = v * v - 2.0 * g * c2
                    if disc >= 0.0:
                        s2 = 2.0 * c2 / (v + math.sqrt(disc))
                        if s2 < best:
                            best = s2
                            face = 2 * k + 1
        else:
            if v < 0.0:
                s = (lo - x) / v
                if s < 0.0:
                    s = 0.0
                if s < best:
                    best = s
                    face = 2 * k
            elif v > 0.0:
                s = (hi - x) / v
                if s < 0.0:
                    s = 0.0
                if s < best:
                    best = s
                    face = 2 * k + 1
    return tp[i] + best, face


@jit_inline
def _shell_time(pos, vel, tp, cpos, i, shell, g, d):
    """Time by which particle i may leave its shell (exact without gravity)."""
    b = 0.0
    v2 = 0.0
    c = 0.0
    for k in range(d):
        dx = pos[i, k] - cpos[i, k]
        b += dx * vel[i, k]
        v2 += vel[i, k] * vel[i, k]
        c += dx * dx
    if g == 0.0:
        if v2 == 0.0:
            return INF
        c -= shell * shell
        if c >= 0.0:
            return tp[i]
        disc = b * b - v2 * c
        if b <= 0.0:
            s = (-b + math.sqrt(disc)) / v2
        else:
            s = -c / (b + math.sqrt(disc))
        return tp[i] + s
    # |dx + v s - g s^2/2 e| <= |dx| + |v| s + g s^2/2: conservative bound
    room = shell - math.sqrt(c)
    if room <= 0.0:
        return tp[i]
    vn = math.sqrt(v2)
    return tp[i] + 2.0 * room / (vn + math.sqrt(v2 + 2.0 * g * room))


@jit_inline
def predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic, wkind,
            ev_time, ev_type, ev_partner, ev_pcount, shell, g):
    """Schedule particle i's earliest event (prediction made at time t)."""
    best, face = _wall_time(pos, vel, tp, rad, box, wkind, i, g)
    typ = EV_WALL if face >= 0 else EV_NONE
    partner = face
    pcount = 0
    ts = _shell_time(pos, vel, tp, cpos, i, shell, g, len(box))
    if ts < best:
        best = ts
        typ = EV_SHELL
        partner = -1
    xi, vi = _state_at(pos, vel, tp, i, t, g, len(box))
    ri = rad[i]
    for k in range(nnbr[i]):
        j = nbr[i, k]
        tc = _pair_time(xi, vi, ri, pos, vel, tp, rad, box, periodic, j, t, g, best)
        if tc < best:
            best = tc
            typ = EV_PAIR
            partner = j
            pcount = counter[j]
    if best < t:
        best = t
    ev_time[i] = best
    ev_type[i] = typ
    ev_partner[i] = partner
    ev_pcount[i] = pcount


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
def rebuild_all(t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic, wkind,
                ncell, clen, cfirst, cnext, cprev, cof, ev_time, ev_type, ev_partner,
                ev_pcount, queue, shell, g):
    """Synchronise every particle to time t, rebuild all lists, predict all events.

    Returns False when a neighbour list overflows.
    """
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
    for i in range(n):
        if not _scan_cells(i, cpos, rad, box, periodic, ncell, clen, cfirst, cnext, nbr,
                           nnbr, shell, rmax, True):
            return False
    for i in range(n):
        predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic, wkind,
                ev_time, ev_type, ev_partner, ev_pcount, shell, g)
    queue_build(queue, ev_time, t, QUEUE_PER_BUCKET)
    return True


# --------------------------------------------------------------------------
# collision rules
# --------------------------------------------------------------------------
@jit_inline
def _collide_pair(i, j, pos, vel, mass, box, periodic, alpha, virial, dx):
    """Smooth inelastic collision (PHYSICS.md section 9). Returns False if receding.

    ``dx`` is scratch space of length 3.
    """
    d = len(box)
    r2 = 0.0
    b = 0.0
    for k in range(d):
        dx[k] = _min_image(pos[j, k] - pos[i, k], box[k], periodic[k])
        r2 += dx[k] * dx[k]
    for k in range(d):
        b += (vel[j, k] - vel[i, k]) * dx[k]
    if b >= 0.0:
        return False
    # Delta v_i = (1 + alpha) m_j/(m_i + m_j) ((v_j - v_i).e) e, e = (r_j - r_i)/|r_j - r_i|
    f = (1.0 + alpha) * b / r2 / (mass[i] + mass[j])
    for k in range(d):
        dvi = f * mass[j] * dx[k]
        vel[i, k] += dvi
        vel[j, k] -= f * mass[i] * dx[k]
        # collisional virial: m_i Delta v_i (x) r_ij, r_ij = r_i - r_j = -dx
        for l in range(d):
            virial[k, l] -= mass[i] * dvi * dx[l]
    return True


@jit_inline
def _collide_wall(i, face, vel, mass, wkind, wtemp, walpha, wdiffuse, rng, elastic, wall_impulse):
    d = vel.shape[1]
    k = face // 2
    inward = 1.0 if face % 2 == 0 else -1.0
    v_before = vel[i, k]
    kind = wkind[face]
    if kind == WALL_THERMAL:
        # outgoing normal speed from the flux Maxwellian (m/T) v exp(-m v^2 / 2T)
        vel[i, k] = inward * math.sqrt(-2.0 * wtemp[face] / mass[i] * math.log(rng_uniform(rng)))
        if wdiffuse[face]:
            s = math.sqrt(wtemp[face] / mass[i])
            for l in range(d):
                if l != k:
                    vel[i, l] = s * rng_normal(rng)
    else:
        a = 1.0 if elastic else walpha[face]
        vel[i, k] = -a * v_before
    # momentum delivered to the wall (outward normal component is positive)
    wall_impulse[face] += -inward * mass[i] * (vel[i, k] - v_before)


@jit_inline
def _log(lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja, t, i, j, pos, vel, vib, vjb,
         box, periodic):
    n = lc[0]
    d = len(box)
    ltime[n] = t
    li[n] = i
    lj[n] = j
    for k in range(d):
        x = pos[i, k]
        if periodic[k]:
            x -= box[k] * math.floor(x / box[k])
        lri[n, k] = x
        lvib[n, k] = vib[k]
        lvia[n, k] = vel[i, k]
        if j >= 0:
            y = pos[j, k]
            if periodic[k]:
                y -= box[k] * math.floor(y / box[k])
            lrj[n, k] = y
            lvjb[n, k] = vjb[k]
            lvja[n, k] = vel[j, k]
        else:
            lrj[n, k] = np.nan
            lvjb[n, k] = np.nan
            lvja[n, k] = np.nan
    lc[0] = n + 1


# --------------------------------------------------------------------------
# the event loop
# --------------------------------------------------------------------------
@jit_kernel
def run_events(t_stop, max_events, tnow, pos, vel, tp, rad, mass, last, cpos, counter,
               nbr, nnbr, box, periodic, wkind, wtemp, walpha, wdiffuse, ncell, clen,
               cfirst, cnext, cprev, cof, ev_time, ev_type, ev_partner, ev_pcount,
               queue, rng, fpar, stats, virial, wall_impulse, work, log_on, lc, ltime, li,
               lj, lri, lrj, lvib, lvia, lvjb, lvja):
    """Process events in time order up to ``t_stop`` (exclusive of later events).

    ``fpar = [alpha, tc, g, shell]``; ``tnow`` is a length-1 array holding the
    time of the last processed event; ``work`` is (3, 3) scratch space (the loop
    allocates nothing: it is compiled without numba's reference counting).
    Returns a status code ``ST_*``.
    """
    alpha = fpar[0]
    tc = fpar[1]
    g = fpar[2]
    shell = fpar[3]
    rmax = _largest(rad)
    d = len(box)
    cap_log = ltime.shape[0]
    vib = work[0]  # velocities before the event, for the log
    vjb = work[1]
    scratch = work[2]
    done = 0
    while True:
        if done >= max_events:
            return ST_MAX_EVENTS
        if log_on and lc[0] >= cap_log:
            return ST_LOG_FULL
        i = queue_top(queue, ev_time)
        if i < 0:  # no particle has an event (all at rest, nothing in reach)
            tnow[0] = t_stop
            return ST_REACHED
        t = ev_time[i]
        if t > t_stop:
            return ST_REACHED
        typ = ev_type[i]
        tnow[0] = t
        done += 1
        stats[S_EVENTS] += 1
        if typ == EV_PAIR:
            j = ev_partner[i]
            if ev_pcount[i] != counter[j]:
                stats[S_STALE] += 1
                predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                        wkind, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
                queue_update(queue, ev_time, i)
                continue
            _advance(pos, vel, tp, i, t, g, d)
            _advance(pos, vel, tp, j, t, g, d)
            for k in range(d):
                vib[k] = vel[i, k]
                vjb[k] = vel[j, k]
            a = alpha
            if tc > 0.0 and (t - last[i] < tc or t - last[j] < tc):
                a = 1.0
                stats[S_TC] += 1
            if _collide_pair(i, j, pos, vel, mass, box, periodic, a, virial, scratch):
                stats[S_PAIR] += 1
                counter[i] += 1
                counter[j] += 1
                last[i] = t
                last[j] = t
                if log_on:
                    _log(lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja, t, i, j,
                         pos, vel, vib, vjb, box, periodic)
            else:
                stats[S_STALE] += 1
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, i)
            predict(j, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, j)
        elif typ == EV_WALL:
            face = ev_partner[i]
            _advance(pos, vel, tp, i, t, g, d)
            for k in range(d):
                vib[k] = vel[i, k]
            k = face // 2
            outward = vel[i, k] < 0.0 if face % 2 == 0 else vel[i, k] > 0.0
            if outward:
                elastic = tc > 0.0 and t - last[i] < tc
                if elastic:
                    stats[S_TC] += 1
                _collide_wall(i, face, vel, mass, wkind, wtemp, walpha, wdiffuse, rng,
                              elastic, wall_impulse)
                stats[S_WALL] += 1
                counter[i] += 1
                last[i] = t
                if log_on:
                    _log(lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja, t, i,
                         -(face + 1), pos, vel, vib, vjb, box, periodic)
            else:
                stats[S_STALE] += 1
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, i)
        else:
            # EV_SHELL (EV_NONE, no event at all, lies at infinity: queue_top never
            # returns it, and t > t_stop above)
            _advance(pos, vel, tp, i, t, g, d)
            stats[S_SHELL] += 1
            if not _rebuild_one(i, pos, rad, cpos, box, periodic, ncell, clen, cfirst,
                                cnext, cprev, cof, nbr, nnbr, shell, rmax):
                stats[S_ERRPART] = i
                return ST_NBR_OVERFLOW
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, i)


@jit_kernel
def positions_at(t, pos, vel, tp, box, periodic, g, out_pos, out_vel):
    """Positions (wrapped into the box) and velocities of all particles at time t."""
    n = pos.shape[0]
    d = len(box)
    for i in range(n):
        dt = t - tp[i]
        for k in range(d):
            x = pos[i, k] + vel[i, k] * dt
            v = vel[i, k]
            if g != 0.0 and k == d - 1:
                x -= 0.5 * g * dt * dt
                v -= g * dt
            if periodic[k]:
                x -= box[k] * math.floor(x / box[k])
                if x >= box[k]:
                    x = 0.0
            out_pos[i, k] = x
            out_vel[i, k] = v
