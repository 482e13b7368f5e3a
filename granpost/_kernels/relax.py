"""Overlaps pushed apart: a disordered hard-particle configuration at any packing fraction below
random close packing, from uniform random positions (``initial.kind: disordered``)."""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit


@jit
def push_apart(pos, box, periodic, lo, hi, sigma, slack, max_sweeps):
    """Sweep over overlapping pairs (cell lists of side >= ``sigma``), moving both members apart
    along their line of centres to a separation ``sigma (1 + slack)`` (Gauss–Seidel), until a
    whole sweep finds no pair closer than ``sigma (1 + 4e-9)``.  Positions stay in
    ``[lo, hi]`` along wall axes and wrap along periodic ones.  Returns the sweeps used, or -1
    if ``max_sweeps`` did not suffice.  A sweep that moves nothing used cell lists built from
    the final positions, so its verdict is exact.
    """
    n, d = pos.shape
    ncell = np.empty(d, np.int64)
    clen = np.empty(d)
    total = 1
    for k in range(d):
        ncell[k] = max(1, int(box[k] / sigma))
        clen[k] = box[k] / ncell[k]
        total *= ncell[k]
    head = np.empty(total, np.int64)
    nxt = np.empty(n, np.int64)
    test = sigma * (1.0 + 4e-9)
    target = sigma * (1.0 + slack)
    cand = np.empty((d, 3), np.int64)
    ncand = np.empty(d, np.int64)
    idx = np.empty(d, np.int64)
    dx = np.empty(d)
    for sweep in range(max_sweeps):
        head[:] = -1
        for i in range(n):
            c = 0
            for k in range(d):
                q = min(max(int(pos[i, k] / clen[k]), 0), ncell[k] - 1)
                c = c * ncell[k] + q
            nxt[i] = head[c]
            head[c] = i
        moved = 0
        for i in range(n):
            for k in range(d):
                q = min(max(int(pos[i, k] / clen[k]), 0), ncell[k] - 1)
                if ncell[k] < 3:  # every cell along the axis, each once
                    ncand[k] = ncell[k]
                    for m in range(ncell[k]):
                        cand[k, m] = m
                else:
                    m = 0
                    for o in range(-1, 2):
                        v = q + o
                        if periodic[k]:
                            v %= ncell[k]
                        elif v < 0 or v >= ncell[k]:
                            continue
                        cand[k, m] = v
                        m += 1
                    ncand[k] = m
            combos = 1
            for k in range(d):
                combos *= ncand[k]
            for t in range(combos):
                rem = t
                for k in range(d - 1, -1, -1):
                    idx[k] = cand[k, rem % ncand[k]]
                    rem //= ncand[k]
                c = 0
                for k in range(d):
                    c = c * ncell[k] + idx[k]
                j = head[c]
                while j >= 0:
                    if j > i:
                        r2 = 0.0
                        for k in range(d):
                            x = pos[j, k] - pos[i, k]
                            if periodic[k]:
                                x -= box[k] * math.floor(x / box[k] + 0.5)
                            dx[k] = x
                            r2 += x * x
                        if r2 < test * test:
                            r = math.sqrt(r2)
                            if r < 1e-12 * sigma:  # coincident: any direction
                                for k in range(d):
                                    dx[k] = 0.0
                                dx[0] = 1.0
                                r = 1.0
                                gap = target
                            else:
                                gap = target - r
                            for k in range(d):
                                step = 0.5 * gap * dx[k] / r
                                pos[i, k] = _place(pos[i, k] - step, box[k], periodic[k], lo[k], hi[k])
                                pos[j, k] = _place(pos[j, k] + step, box[k], periodic[k], lo[k], hi[k])
                            moved += 1
                    j = nxt[j]
        if moved == 0:
            return sweep + 1
    return -1


@jit
def _place(x, L, periodic, lo, hi):
    if periodic:
        x -= L * math.floor(x / L)
        if x >= L:
            x = 0.0
        return x
    return min(max(x, lo), hi)
