"""Per-cell sums of per-row values in one pass (the coarse-graining's reductions).

Each kernel adds row ``k`` into its cell ``cell[k]`` in row order, with the product formed
left to right, as ``numpy.bincount`` does with the weights ``w * a * b``: the sums are
``bincount``'s to the bit, without its temporaries and one pass per component.
"""

from __future__ import annotations

from .._numba import jit_kernel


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


@jit_kernel
def scatter_tensor_pair_at(cell, idx, a1, a2, b, w, out1, out2):
    """Two tensors over the same rows, the factors gathered through ``idx``:
    ``out1[cell[r], α, β] += w[r] * a1[idx[r], α] * b[idx[r], β]`` and the same with ``a2``
    into ``out2`` (``cell_tensor`` of ``a1[idx]``, ``a2[idx]``, ``b[idx]``, to the bit)."""
    d = b.shape[1]
    for r in range(cell.shape[0]):
        c = cell[r]
        k = idx[r]
        for al in range(d):
            w1 = w[r] * a1[k, al]
            w2 = w[r] * a2[k, al]
            for be in range(d):
                out1[c, al, be] += w1 * b[k, be]
                out2[c, al, be] += w2 * b[k, be]
