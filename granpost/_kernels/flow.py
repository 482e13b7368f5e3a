"""Fluxes about the mean flow, per interval and cell, in one pass (docs/pressure.md, "Kinetic
pressure about the flow" and "Heat flux"): the derived step's largest arrays.

Each value is formed by the products and sums, in the order, of the xarray expressions they
replace, so they are the same bits; one pass over the inputs instead of a broadcast
temporary (laid out with the cells first and transposed back) per product.
"""

from __future__ import annotations

from .._numba import jit_kernel


@jit_kernel
def stress_about_flow(F, U, g, M, out):
    """``out = F - U g - g U + (M U) U`` for ``F`` (intervals, cells, d, d), the cells'
    velocities ``U`` (cells, d), the momentum ``g`` (intervals, cells, d) and the mass
    densities ``M`` (intervals, cells): ``((F_ab - U_a g_b) - g_a U_b) + (M U_a) U_b``."""
    n, c, d, _ = F.shape
    for i in range(n):
        for k in range(c):
            m = M[i, k]
            for a in range(d):
                ua = U[k, a]
                ga = g[i, k, a]
                mua = m * ua
                for b in range(d):
                    ub = U[k, b]
                    out[i, k, a, b] = ((F[i, k, a, b] - ua * g[i, k, b]) - ga * ub) + mua * ub


@jit_kernel
def heat_about_flow(E, S, U, P, K, M, out):
    """``out = E - K U - S·U + (U·P) U + (|U|²/2) P - ((|U|²/2) M) U`` for the energy flux
    ``E`` (intervals, cells, d), the momentum flux ``S`` (intervals, cells, d, d), the cells'
    velocities ``U`` (cells, d), the momentum ``P`` (intervals, cells, d), the kinetic energy
    ``K`` and the mass ``M`` densities (intervals, cells); each sum over a component runs from
    the first, as numpy's does."""
    n, c, d = E.shape
    for i in range(n):
        for k in range(c):
            up = U[k, 0] * P[i, k, 0]
            u2 = U[k, 0] * U[k, 0]
            for a in range(1, d):
                up += U[k, a] * P[i, k, a]
                u2 += U[k, a] * U[k, a]
            h = 0.5 * u2
            hm = h * M[i, k]
            kk = K[i, k]
            for a in range(d):
                ua = U[k, a]
                su = S[i, k, a, 0] * U[k, 0]
                for b in range(1, d):
                    su += S[i, k, a, b] * U[k, b]
                out[i, k, a] = ((((E[i, k, a] - kk * ua) - su) + up * ua) + h * P[i, k, a]) - hm * ua


@jit_kernel
def add_rows(acc, rows):
    """``acc += rows[0]``, then ``rows[1]``, ..., in row order, in place (``acc``: ``(m,)``,
    ``rows``: ``(n, m)``): a running sum continued row after row, as numpy's ``add.reduce``
    along a leading axis adds the rows of ``[acc, *rows]``, to the bit, without joining them
    into a new array first (the derived step's time sums, :meth:`Derivation.add`)."""
    for i in range(rows.shape[0]):
        for j in range(acc.shape[0]):
            acc[j] += rows[i, j]
