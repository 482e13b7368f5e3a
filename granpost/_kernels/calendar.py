"""The event calendar of the event loop, and the intrusive doubly linked lists it and the cell grid use."""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit_inline, jit_kernel
from .codes import INF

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
