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


@jit_kernel
def temperature_sums(N, mass, mom, ke, nv, start, samples, number, t1, ke2, vel):
    """Add the temperature terms of snapshots ``start:F`` of a block to the running sums, one
    snapshot after the other (docs/fields.md, "Temperatures"): per cell with ``N > 0``,
    ``samples += 1``, ``V = nv / N``, ``t1 += ((2k - (2V) P) + (V V) M) / N`` and ``ke2 += 2k / N``
    per component (``k`` the component's kinetic energy), ``vel += V``; ``number += N`` in every
    cell.  ``N``, ``mass``: ``(F, nc)``; ``mom``, ``ke``, ``nv``: ``(F, nc, d)``; the sums
    ``(nc,)`` or ``(nc, d)``.  The products and sums in the order of the numpy expressions of
    :meth:`granpost.coarse.temperature.TemperatureSums.add` before it (``tests/naive.py``): the
    same bits."""
    F, nc, d = mom.shape
    for f in range(start, F):
        for c in range(nc):
            n = N[f, c]
            number[c] += n
            if not n > 0.0:  # an empty cell adds 0 to the other sums
                continue
            samples[c] += 1.0
            m = mass[f, c]
            for a in range(d):
                V = nv[f, c, a] / n
                K2 = 2.0 * ke[f, c, a]
                t1[c, a] += ((K2 - 2.0 * V * mom[f, c, a]) + V * V * m) / n
                ke2[c, a] += K2 / n
                vel[c, a] += V


@jit_kernel
def contact_velocity(i, j, rj, rij, rad, lo, h, shape, periodic, grains, nc, N, nv, out):
    """The number-weighted mean velocity ``V_c = nv_c / N_c`` (0 in an empty cell) of the cell
    holding each collision's contact point ``r_j + (R_j / (R_i + R_j)) r_ij``, into ``out``
    (``(n, d)``): the cell as :meth:`granpost.geometry.Grid.cell_of` finds it (periodic axes
    wrap, the others clip), in the grid copy of grain ``j``'s replica (``j // grains``, ``nc``
    cells a copy; ``N``, ``nv`` over every copy)."""
    n, d = rj.shape
    for k in range(n):
        a = i[k]
        b = j[k]
        frac = rad[b] / (rad[a] + rad[b])
        c = 0
        for ax in range(d):
            x = rj[k, ax] + frac * rij[k, ax]
            q = int(math.floor((x - lo[ax]) / h[ax]))
            m = shape[ax]
            if periodic[ax]:
                q = q % m
            elif q < 0:
                q = 0
            elif q > m - 1:
                q = m - 1
            c = c * m + q
        c += (b // grains) * nc
        Nc = N[c]
        s = Nc if Nc > 0.0 else 1.0
        for ax in range(d):
            out[k, ax] = nv[c, ax] / s
