"""Random numbers of the event loop: xoshiro256** (four uint64 of state, checkpointable)."""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit_inline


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
