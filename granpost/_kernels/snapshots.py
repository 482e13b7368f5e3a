"""One pass over a block of snapshots before the cell kernels (docs/fields.md, "Centre of
mass"): positions wrapped into the box, the sums of the centre of mass, the kinetic energy and
the walls' check, each formed as the numpy code it replaces forms it (``np.mod``'s remainder,
the grains summed in their order), without the temporaries of one numpy pass per quantity.
"""

from __future__ import annotations

import math

from .._numba import jit_inline, jit_kernel
from .integrals import PI


@jit_inline
def _mod(x, L):
    """``np.mod(x, L)``: Python's float ``%``, which numba forms as CPython and numpy do (the
    remainder of ``fmod`` moved into ``[0, L)`` for ``L > 0``, ``+0.0`` for a zero remainder;
    ``tests/test_fields.py`` checks the bits against ``np.mod``).  A value inside ``(0, L)`` is
    its own remainder (``fmod`` is exact), and takes no ``fmod``: most wrapped positions are."""
    if 0.0 < x < L:
        return x
    return x % L


@jit_inline
def _cap(dist, R, d):
    """Part of a grain of radius ``R`` beyond a plane at distance ``dist < R`` from its centre
    (docs/fields.md, 4.6): a circular segment (2D) or a spherical cap (3D)."""
    u = min(max(dist / R, -1.0), 1.0)
    if d == 2:
        return R * R * (math.acos(u) - u * math.sqrt(1 - u * u))
    return PI * R**3 * (1 - u) ** 2 * (2 + u) / 3.0


@jit_kernel
def prepare_block(pos, vel, box, periodic, rad, mass, density, inside_tol, slack, out, lab, caps, ke, beyond):
    """Per snapshot ``f`` of ``pos``, ``vel`` ``(F, n, d)``:

    * ``out[f]``: the positions wrapped into ``[0, L)`` on the periodic axes (``np.mod``);
    * ``lab[f, a] = Σ_i m_i x_ia`` over the wrapped positions, in grain order;
    * ``caps[f, a] = Σ_i δ_i cap(x_ia) - Σ_i δ_i cap(L_a - x_ia)`` on a periodic axis (the parts
      of the grains beyond ``x = 0`` and ``x = L``, which lie across the boundary; 0 elsewhere);
    * ``ke[f] = ½ Σ_i Σ_a (m_i v_ia) v_ia``;
    * ``beyond[f]``: whether a grain reaches beyond a wall of a non-periodic axis by more than
      ``inside_tol R + slack[a]`` (``max(R - x, x + R - L)``).
    """
    F, n, d = pos.shape
    for f in range(F):
        k = 0.0
        for i in range(n):
            m = mass[i]
            for a in range(d):
                v = vel[f, i, a]
                k += (m * v) * v
        ke[f] = 0.5 * k
        bad = False
        for a in range(d):
            L = box[a]
            s = 0.0
            if periodic[a]:
                lo = 0.0
                hi = 0.0
                for i in range(n):
                    x = _mod(pos[f, i, a], L)
                    out[f, i, a] = x
                    s += mass[i] * x
                    R = rad[i]
                    if x < R:
                        lo += density[i] * _cap(x, R, d)
                    if L - x < R:
                        hi += density[i] * _cap(L - x, R, d)
                caps[f, a] = lo - hi
            else:
                for i in range(n):
                    x = pos[f, i, a]
                    out[f, i, a] = x
                    s += mass[i] * x
                    R = rad[i]
                    if max(R - x, x + R - L) > inside_tol * R + slack[a]:
                        bad = True
                caps[f, a] = 0.0
            lab[f, a] = s
        beyond[f] = bad
