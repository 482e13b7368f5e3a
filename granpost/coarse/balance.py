"""Exact per-cell balance terms of mass, momentum and energy over one interval
(docs/fields.md, "Estimators"; thesis 2.12, 2.17, 2.25, 3.1, 6.15, 6.21, 6.26).

On every interval ``[t_n, t_{n+1}]`` between snapshots and per cell:

* ``*_change``: the change of the cell total (``ΔM``, ``ΔP``, ``ΔK``);
* ``*_collision`` and ``*_wall``: every pair collision / wall event of the interval,
  ``Σ_k Σ_a δ_a Δx_a I_c(r_a(t_k))``;
* ``*_flux``: the advection through the cell walls, ``∫ Σ δ_i x_i (v_i · H_c) dt``;
* ``*_gravity``: the work/impulse of gravity on the cell's content.

Two estimators of the time integrals: ``euler`` (the thesis's: ``Δt`` times the
integrand at ``t_n``) and ``exact``: between events every grain flies freely and
``v · H_c = dI_c/dt``, so each flux is a sum over free-flight segments of exact
differences of ``I_c`` and ``change − Σ terms`` is round-off.  Under gravity the flights
are parabolas; integrating by parts, ``∫ v dI = [v I] + g ẑ ∫ I dt``, and ``∫ I dt``
(which the gravity term also needs) is a 3-point Gauss–Legendre sum on each segment —
it appears with opposite signs in the flux and gravity terms, so the residual stays
round-off while their split carries the quadrature error.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Grid, wrap
from ..geometry.grid import _max_span
from .eventlog import EventRows, Flights
from .._kernels.scatter import end_sums, event_terms
from ._arrays import _floats, _ints
from .fields import Frame, cell_sum
from .plan import Plan
from .source import Source
from .stack import cell_shift, cell_times, n_cells, overlaps, particle_times, replica_blocks

__all__ = ["interval_balance", "row_terms"]

#: Gauss–Legendre points of ``∫ I_c dt`` along a parabolic flight
GRAVITY_NODES = 3


def _ez(d):
    e = np.zeros(d)
    e[-1] = 1.0
    return e


#: :func:`row_terms` parts: collision and wall terms, the exact flux's event terms, the elastic
#: parts of the collision terms, the thesis's collisional stress
COLLISIONS, EXACT_FLUX, ELASTIC, THESIS_STRESS = 1, 2, 4, 8


def row_terms(src: Source, grid: Grid, rows: EventRows, flights: Flights | None, want: int) -> dict[str, np.ndarray]:
    """Per-cell sums over the cells each event row's grain overlaps at its event, in one pass
    (``want``: the parts, an or of :data:`COLLISIONS`, :data:`EXACT_FLUX`, :data:`ELASTIC`,
    :data:`THESIS_STRESS`; see :func:`granpost._kernels.scatter.event_terms`, which computes
    the overlaps as it goes and stores none).

    Returns ``CP``, ``CK`` (pair collisions), ``FP``, ``FK`` (walls), ``XP``, ``XK`` (exact
    flux), ``MP``, ``MK`` (elastic parts), ``TP``, ``TPe`` (thesis stress and its elastic
    part), zero where not asked for or without events.
    """
    d, nc = src.dimension, n_cells(src, grid)
    out = dict(CP=np.zeros((nc, d)), CK=np.zeros(nc), FP=np.zeros((nc, d)), FK=np.zeros(nc), XP=np.zeros((nc, d)),
               XK=np.zeros(nc), MP=np.zeros((nc, d)), MK=np.zeros(nc), TP=np.zeros((nc, d, d)),
               TPe=np.zeros((nc, d, d)))
    if rows is None or not rows.size or not want:
        return out
    if want & EXACT_FLUX and flights is None:
        raise ValueError("flights: the exact flux needs the flights (eventlog.chain)")
    g = float(src.gravity) if want & EXACT_FLUX else 0.0  # only the flights feel it
    pv = flights.prev_v if flights is not None else rows.vb
    pt = flights.prev_t if flights is not None else rows.time
    f = np.ascontiguousarray
    particle = f(rows.particle, dtype=np.int64)
    rad = f(src.radius[particle], dtype=np.float64)
    lo, h, shape, per = grid._arrays()
    nq = 1 + 2 * d if want & THESIS_STRESS else 1
    event_terms(rows.size, replica_blocks(src, particle), _max_span(float(rad.max()), h), nq,
                f(rows.position, dtype=np.float64), particle,
                cell_shift(src, grid, particle), rad, lo, h, shape, per,
                f(rows.wall, dtype=np.int64), f(src.density), f(rows.vb), f(rows.va), f(rows.dv_el), f(pv), f(pt),
                f(rows.time), g, float(d), int(want), out["CP"], out["CK"], out["FP"], out["FK"], out["XP"],
                out["XK"], out["MP"], out["MK"], out["TP"], out["TPe"])
    return out


def interval_balance(plan: Plan, src: Source, grid: Grid, A: Frame, B: Frame, rows: EventRows,
                     flights: Flights | None,
                     terms: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Balance terms of the interval from ``A`` to ``B`` (registry names, flat cells).

    ``flights``: :func:`~granpost.coarse.eventlog.chain` of ``rows`` (needed by the exact
    estimator); ``terms``: :func:`row_terms` of them with at least
    :data:`COLLISIONS` (and :data:`EXACT_FLUX` for the exact estimator), when the caller has them.
    """
    d, nc, g = src.dimension, n_cells(src, grid), src.gravity
    dt = cell_times(grid, B.t) - cell_times(grid, A.t)  # per cell when stacked
    dtv = dt[:, None] if np.ndim(dt) else dt
    out: dict[str, np.ndarray] = {}
    fa, fb = A.volume, B.volume
    out["mass_change"] = fb.mass - fa.mass
    out["momentum_change"] = fb.momentum - fa.momentum
    out["energy_change"] = fb.kinetic_energy - fa.kinetic_energy

    if terms is None:
        terms = row_terms(src, grid, rows, flights, COLLISIONS | (EXACT_FLUX if plan.exact else 0))
    C_P, C_K, F_P, F_K = terms["CP"], terms["CK"], terms["FP"], terms["FK"]
    out["momentum_collision"], out["energy_collision"] = C_P, C_K
    if src.walls:
        out["momentum_wall"], out["energy_wall"] = F_P, F_K

    if plan.exact:
        _exact(src, grid, A, B, rows, terms, flights, out)
    if plan.euler:
        suffix = "_euler" if plan.estimator == "both" else ""
        out["mass_flux" + suffix] = dt * fa.flux_mass
        out["momentum_flux" + suffix] = dtv * fa.flux_momentum
        out["energy_flux" + suffix] = dt * fa.flux_energy
        if g:
            gp = np.zeros((nc, d))
            gp[:, d - 1] = -g * dt * fa.mass
            out["momentum_gravity" + suffix] = gp
            out["energy_gravity" + suffix] = -g * dt * fa.vz_mass
        _residuals(out, suffix)
    if plan.exact:
        _residuals(out, "")
    return out


def _residuals(out, suffix):
    """``change − Σ terms`` of each balance, for the estimator named by ``suffix``."""
    names = ("mass", "momentum", "energy")
    if "potential_energy_change" in out and not suffix:
        names += ("potential_energy",)
    for name in names:
        r = out[f"{name}_change"] - out[f"{name}_flux{suffix}"]  # then subtracted in place, in order
        if name == "potential_energy":
            r -= out["potential_energy_gravity"]
        elif name != "mass":
            r -= out[f"{name}_collision"]
            if f"{name}_wall" in out:
                r -= out[f"{name}_wall"]
            if f"{name}_gravity{suffix}" in out:
                r -= out[f"{name}_gravity{suffix}"]
        out[f"{name}_residual{suffix}"] = r


def _exact(src: Source, grid: Grid, A: Frame, B: Frame, rows: EventRows, terms, fl: Flights, out):
    """Flux terms as sums over free-flight segments of exact differences of I."""
    d, nc, g = src.dimension, n_cells(src, grid), src.gravity
    delta = src.density
    flux_P = np.zeros((nc, d))
    flux_K = np.zeros(nc)
    flux_M = np.zeros(nc)
    # a segment's ΔI contributes v_seg (I_end − I_start): at an event row the segment
    # ending there brings +v_in I, the one starting there −v_out I (row_terms, EXACT_FLUX)
    flux_P += terms["XP"]
    flux_K += terms["XK"]
    # the ends of the interval: −v(t_n) I(t_n) for the first segment, +v_end I(t_{n+1})
    # for the last (v_end from the log's last velocity, carried to t_{n+1})
    v_end = fl.last_v - (g * (particle_times(src, B.t) - fl.last_t))[:, None] * _ez(d) if g else fl.last_v
    Ma, Pa, Ka = _end_sums(A.overlaps, delta, A.vel, nc, d)
    Mb, Pb, Kb = _end_sums(B.overlaps, delta, v_end, nc, d)
    flux_M += Mb - Ma
    flux_P += Pb - Pa
    flux_K += Kb - Ka
    if g:
        # ∫ v dI = [v I] + g ẑ ∫ I dt and ∫ (v²/2) dI = [(v²/2) I] + g ∫ v_z I dt
        Q, Qz = _gravity_quadrature(src, grid, B, rows, fl)
        flux_P[:, d - 1] += g * Q
        flux_K += g * Qz
        gp = np.zeros((nc, d))
        gp[:, d - 1] = -g * Q
        out["momentum_gravity"] = gp
        out["energy_gravity"] = -g * Qz
        # potential energy U_c = g Σ δ (z I + K_z) depends on positions only, which are
        # continuous: the segment sum of [U] telescopes to ΔU, and the exchange with
        # the kinetic energy is +g ∫ Σ δ v_z I dt
        dU = B.volume.potential_energy - A.volume.potential_energy
        out["potential_energy_change"] = dU
        out["potential_energy_gravity"] = g * Qz
        out["potential_energy_flux"] = dU - g * Qz
    out["mass_flux"], out["momentum_flux"], out["energy_flux"] = flux_M, flux_P, flux_K


def _end_sums(ov, delta, vel, nc: int, d: int):
    """``Σ δ I``, ``Σ δ I v`` and ``Σ δ I v²/2`` per cell over the stored pairs ``ov`` of one end
    of the interval, the grains' velocities ``vel`` (one pass: :func:`~granpost._kernels.scatter.end_sums`)."""
    M, P, K = np.zeros(nc), np.zeros((nc, d)), np.zeros(nc)
    end_sums(_ints(ov.cell), _ints(ov.particle), _floats(ov.volume), _floats(delta), _floats(vel), M, P, K)
    return M, P, K


def _gravity_quadrature(src: Source, grid: Grid, B: Frame, rows: EventRows, fl: Flights):
    """``Σ_i δ_i ∫ I_c dt`` and ``Σ_i δ_i ∫ v_z I_c dt`` over every parabolic segment."""
    d, nc, g, n = src.dimension, n_cells(src, grid), src.gravity, src.n
    # segments: (start time, start position, start velocity, end time, particle); the
    # event rows' incoming flights, then the last flight of each particle, to t_{n+1}
    t0 = np.concatenate([fl.prev_t, fl.last_t])
    r0 = np.concatenate([fl.prev_r, fl.last_r])
    v0 = np.concatenate([fl.prev_v, fl.last_v])
    t1 = np.concatenate([rows.time, particle_times(src, B.t)])
    p = np.concatenate([rows.particle, np.arange(n)])
    nodes, weights = np.polynomial.legendre.leggauss(GRAVITY_NODES)
    Q = np.zeros(nc)
    Qz = np.zeros(nc)
    h = t1 - t0
    for x, wq in zip(nodes, weights):
        s = 0.5 * (x + 1.0) * h
        r = r0 + v0 * s[:, None]
        r[:, d - 1] -= 0.5 * g * s * s
        vz = v0[:, d - 1] - g * s
        ov = overlaps(src, grid, wrap(r, src.box, src.periodic), p, "volume")
        k = ov.particle
        ww = 0.5 * wq * h[k] * src.density[p[k]] * ov.volume
        Q += cell_sum(ov.cell, ww, nc)
        Qz += cell_sum(ov.cell, ww * vz[k], nc)
    return Q, Qz


