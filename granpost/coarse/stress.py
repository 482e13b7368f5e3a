"""Per-cell pressure tensors, heat flux and the box's integrated stress over one interval
(docs/pressure.md; thesis 3.5–3.18, 6.34–6.41, chapter 8, appendix B).

Every tensor is cell-integrated here (``Σ ... I_c`` or ``Σ ... ℓ_c``);
:func:`interval_stress` divides by the cell's area/volume and the interval.
"""

from __future__ import annotations

import numpy as np

from .._kernels.scatter import line_of_centres_tensors, segment_terms
from .._kernels.snapshots import contact_velocity
from ..geometry import Grid
from ..geometry.grid import _max_span
from ..scene import FACES
from .balance import COLLISIONS, ELASTIC, THESIS_STRESS, row_terms
from .eventlog import Collisions, EventRows, Flights
from ._arrays import _floats, _ints
from .fields import Frame, VolumeFields
from .plan import Plan
from .source import Source
from .stack import cell_shift, cell_times, n_cells, particle_times, replica_blocks, replica_ends, replica_of

__all__ = ["collisional", "wall_pressure", "flight_stress", "interval_stress", "IK_VOLUME_NODES"]

#: Gauss–Legendre nodes of the volume-kernel line-of-centres weight ∫_0^1 I_c(r_j + s r_ij)/V ds
IK_VOLUME_NODES = 6


def collisional(coll: Collisions, rows: EventRows | None, src: Source, grid: Grid,
                fields_at_start: VolumeFields | None, want, nodes: int = IK_VOLUME_NODES,
                terms: dict | None = None) -> dict:
    """Cell-integrated collisional stresses (and heat flux) of one interval's collisions.

    Parameters
    ----------
    coll : Collisions
        The interval's pair collisions.
    rows : EventRows or None
        Their participants (the thesis definition needs them).
    src : Source
    grid : Grid
    fields_at_start : VolumeFields or None
        Fields at the interval's start (the heat flux's local mean velocity).
    want : set of str
        Any of ``"thesis"``, ``"ik"``, ``"ik_volume"``, ``"heat"``.
    nodes : int
        Gauss–Legendre nodes of the volume-kernel line-of-centres weight.
    terms : dict, optional
        :func:`granpost.coarse.balance.row_terms` of the rows with :data:`THESIS_STRESS`
        (else computed here).

    Returns
    -------
    dict
        ``{name: (nc, d, d)}`` sums over collisions, not yet divided by ``A_c Δt``:
        ``thesis`` (3.10: ``-Σ_a (δ_a/d) Δv_a ⊗ K_c(r_a)``), ``ik`` (``Δp_i ⊗ r_ij ℓ_c``),
        ``ik_volume`` (``Δp_i ⊗ r_ij ∫_0^1 I_c(r_j + s r_ij)/V ds``), each with its elastic part
        (``*_elastic``); with ``heat`` also ``heat_ik`` (nc, d).
    """
    d = src.dimension
    nc = n_cells(src, grid)
    out = {}
    if "thesis" in want:
        if terms is None:
            terms = row_terms(src, grid, rows, None, THESIS_STRESS)
        out["thesis"], out["thesis_elastic"] = terms["TP"], terms["TPe"]
    if coll.n == 0:
        for name in ("ik", "ik_volume"):
            if name in want:
                out[name] = np.zeros((nc, d, d))
                out[name + "_elastic"] = np.zeros((nc, d, d))
        if "heat" in want:
            out["heat_ik"] = np.zeros((nc, d))
        return out
    # each collision's grain, its copy of the grid and the grid's arrays, for the kernels below
    gi = _ints(coll.i)
    shift = cell_shift(src, grid, gi)
    blocks = replica_blocks(src, gi)
    lo, h, shape, per = grid._arrays()
    if "ik" in want or "heat" in want:
        tau = np.zeros(coll.n)
        if "heat" in want:
            # energy carried from j to i, in the frame of the local mean velocity U at the
            # contact point: tau = (ΔE'_i - ΔE'_j)/2, ΔE'_a = Δp_a · ((v_a + v_a')/2 - U)
            # (docs/pressure.md)
            U = _local_velocity(coll, src, grid, fields_at_start)
            ci = 0.5 * (coll.vib + coll.via) - U
            cj = 0.5 * (coll.vjb + coll.vja) - U
            tau = 0.5 * (np.einsum("ka,ka->k", coll.dpi, ci) + np.einsum("ka,ka->k", coll.dpi, cj))
        # each segment's pieces in the cells it crosses (Amanatides–Woo), summed as they are walked
        rij = _floats(coll.rij)
        pieces = 1 + int(np.sum(np.floor(np.abs(rij).max(axis=0) / h) + 1))
        P, Pe, Q = np.zeros((nc, d, d)), np.zeros((nc, d, d)), np.zeros((nc, d))
        segment_terms(coll.n, blocks, pieces, _floats(coll.rj), rij, shift, _floats(coll.dpi), _floats(coll.dpi_el),
                      _floats(tau), lo, h, shape, per, (1 if "ik" in want else 0) | (2 if "heat" in want else 0),
                      P, Pe, Q)
        if "ik" in want:
            out["ik"], out["ik_elastic"] = P, Pe
        if "heat" in want:
            out["heat_ik"] = Q
    if "ik_volume" in want:
        P = np.zeros((nc, d, d))
        Pe = np.zeros((nc, d, d))
        s, w = np.polynomial.legendre.leggauss(nodes)
        line_of_centres_tensors(coll.n, blocks, _max_span(float(src.radius.max()), h),
                                _floats(coll.rj), _floats(coll.rij), gi, _floats(src.radius), _floats(src.volume),
                                _floats(coll.dpi), _floats(coll.dpi_el), 0.5 * (s + 1.0), 0.5 * w, lo, h, shape, per,
                                _floats(src.box), shift, P, Pe)
        out["ik_volume"], out["ik_volume_elastic"] = P, Pe
    return out


def _local_velocity(coll: Collisions, src: Source, grid: Grid, fields: VolumeFields):
    """Cell mean velocity at ``t_n`` of the cell holding each contact point
    (:func:`granpost._kernels.snapshots.contact_velocity`)."""
    out = np.empty((coll.n, src.dimension))
    lo, h, shape, per = grid._arrays()
    contact_velocity(_ints(coll.i), _ints(coll.j), _floats(coll.rj), _floats(coll.rij), _floats(src.radius), lo, h,
                     shape, per, int(src.grains), int(grid.n_cells), _floats(fields.number),
                     _floats(fields.number_velocity), out)
    return out


def wall_pressure(rows: EventRows, src: Source, grid: Grid, dt) -> dict[str, np.ndarray]:
    """Momentum delivered to each wall per unit time and length/area, resolved along the wall (8.9).

    Returns ``{face: array over the cells along the wall}``: ``Σ m Δv_n`` of the wall events
    whose contact point lies over each cell, divided by ``Δt`` and the cell's extent along the wall.
    Stacked intervals (``dt`` one per replica) give arrays with a leading replica axis.
    """
    d = src.dimension
    F = getattr(src, "replicas", 1)
    out = {}
    for f in range(2 * d):
        face = FACES[f]
        ax = f // 2
        if src.periodic[ax]:
            continue
        tang = [a for a in range(d) if a != ax]
        shape = tuple(grid.shape[a] for a in tang)
        size = int(np.prod(shape))
        full = (F,) + shape if F > 1 else shape
        sel = rows.wall == f + 1
        arr = np.zeros(full)
        if np.any(sel):
            side = 1.0 if f % 2 == 0 else -1.0  # the low wall pushes +n, the high wall -n
            dpn = side * src.mass[rows.particle[sel]] * (rows.va[sel, ax] - rows.vb[sel, ax])
            idx = grid.cell_index(rows.position[sel])[:, tang]
            flat = np.ravel_multi_index(tuple(idx.T), shape) + replica_of(src, rows.particle[sel]) * size
            arr = np.bincount(flat, weights=dpn, minlength=F * size).reshape(full)
        area = float(np.prod([grid.spacing[a] for a in tang]))
        dtw = np.asarray(dt, dtype=np.float64).reshape((-1,) + (1,) * len(shape)) if F > 1 else dt
        out[face] = arr / (area * dtw)
    return out


def flight_stress(B: Frame, rows: EventRows, fl: Flights, src: Source) -> np.ndarray:
    """``∫ Σ m v_α v_β dt`` over every free flight of the interval (exact; parabolas under gravity):
    ``(d, d)``, or ``(F, d, d)`` for ``F`` stacked intervals."""
    d, g, F = src.dimension, src.gravity, getattr(src, "replicas", 1)
    mass = src.mass
    t0 = np.concatenate([fl.prev_t, fl.last_t])
    t1 = np.concatenate([rows.time, particle_times(src, B.t)])
    v0 = np.concatenate([fl.prev_v, fl.last_v])
    m = np.concatenate([mass[rows.particle], mass])
    h = t1 - t0
    if F > 1:
        # each part's rows run replica after replica (the event rows by stacked grain, then
        # every stacked grain), so replica f's rows are one slice of each, in the mask's order
        ends_rows = replica_ends(replica_of(src, rows.particle), F)
        ends_last = replica_ends(replica_of(src, np.arange(src.n)), F) + rows.size
        out = []
        for f in range(F):
            k = np.r_[ends_rows[f]:ends_rows[f + 1], ends_last[f]:ends_last[f + 1]]
            out.append(_flight_sum(m[k], h[k], v0[k], g, d))
        return np.stack(out)
    return _flight_sum(m, h, v0, g, d)


def _flight_sum(m, h, v0, g, d):
    S = np.einsum("k,ka,kb->ab", m * h, v0, v0)
    if g:
        z = d - 1
        cross = np.einsum("k,ka->a", m * h * h, v0)  # ∫ v_a (-g s) ds summed: -g h²/2 v_a
        S[:, z] -= 0.5 * g * cross
        S[z, :] -= 0.5 * g * cross
        S[z, z] += g * g * float(np.sum(m * h**3)) / 3.0
    return S


def _collision_split(terms: dict[str, np.ndarray]):
    """The elastic/inelastic split of the collision terms of the balances (B.9/B.10, B.14/B.15):
    what an elastic collision would have given each grain (:func:`row_terms`, ``ELASTIC``),
    against what it got (``COLLISIONS``)."""
    return terms["MP"], terms["CP"], terms["MK"], terms["CK"]


def interval_stress(plan: Plan, src: Source, grid: Grid, A: Frame, B: Frame, coll: Collisions | None,
                    rows: EventRows | None, flights: Flights | None,
                    terms: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Pressure tensors, heat flux and the box's integrated stress of one interval (registry names).

    ``terms``: the event rows' :func:`~granpost.coarse.balance.row_terms` with
    ``COLLISIONS | ELASTIC | THESIS_STRESS``, when the caller has them; else they are computed
    here (with ``pressure``).
    """
    F = getattr(src, "replicas", 1)
    dt = cell_times(grid, B.t) - cell_times(grid, A.t)  # per cell when stacked
    dt3 = dt[:, None, None] if np.ndim(dt) else dt
    dt2 = dt[:, None] if np.ndim(dt) else dt
    Ac = grid.cell_volume
    fa, fb = A.volume, B.volume
    out = {}
    if plan.collisional:
        want = set()
        if plan.pressure:
            want |= {"thesis", "ik", "ik_volume"}
        if plan.heat_flux:
            want.add("heat")
        if plan.pressure and terms is None:
            terms = row_terms(src, grid, rows, None, COLLISIONS | ELASTIC | THESIS_STRESS)
        col = collisional(coll, rows, src, grid, fa, want, terms=terms)
        if plan.pressure:
            # the sums are this interval's own arrays: divided in place (no fresh memory to
            # fault in), the inelastic part first, from the undivided sums
            scale = Ac * dt3
            for name in ("thesis", "ik", "ik_volume"):
                total, elastic = col[name], col[name + "_elastic"]
                inelastic = total - elastic
                inelastic /= scale
                out[f"pressure_collisional_{name}_inelastic"] = inelastic
                out[f"pressure_collisional_{name}"] = _divided(total, scale)
                out[f"pressure_collisional_{name}_elastic"] = _divided(elastic, scale)
            mP, mP_all, mK, mK_all = _collision_split(terms)
            out["momentum_collision_elastic"] = mP
            out["momentum_collision_inelastic"] = mP_all - mP
            out["energy_collision_elastic"] = mK
            out["energy_collision_inelastic"] = mK_all - mK
            if src.walls:
                dtw = (np.asarray(B.t) - np.asarray(A.t)) if F > 1 else dt
                for face, arr in wall_pressure(rows, src, grid, dtw).items():
                    out[f"pressure_wall_{face}"] = arr
        if plan.heat_flux:
            out["heat_flux_collisional"] = _divided(col["heat_ik"], Ac * dt2)
        if plan.eta_box:
            S = flight_stress(B, rows, flights, src)
            if F > 1:
                rep = replica_of(src, coll.i)
                ends = replica_ends(rep, F)  # the collisions run in time order: interval after interval
                for f in range(F):
                    sel = slice(ends[f], ends[f + 1])
                    S[f] += np.einsum("ka,kb->ab", coll.dpi[sel], coll.rij[sel])
                out["box_collisions"] = np.bincount(rep, minlength=F).astype(float)
            else:
                S += np.einsum("ka,kb->ab", coll.dpi, coll.rij)
                out["box_collisions"] = np.array(float(coll.n))
            out["box_stress_integral"] = S
    if plan.pressure:
        out["pressure_kinetic_mean"] = _mean_density(fa.pressure_kinetic, fb.pressure_kinetic, Ac)
    if plan.pressure or plan.heat_flux:
        out["momentum_flux_kinetic"] = _mean_density(fa.lab_momentum_flux, fb.lab_momentum_flux, Ac)
        out["mass_density_mean"] = _mean_density(fa.mass, fb.mass, Ac)
        out["momentum_density_mean"] = _mean_density(fa.momentum, fb.momentum, Ac)
    if plan.heat_flux:
        out["heat_flux_kinetic_mean"] = _mean_density(fa.heat_flux_kinetic, fb.heat_flux_kinetic, Ac)
        out["energy_flux_kinetic"] = _mean_density(fa.lab_energy_flux, fb.lab_energy_flux, Ac)
        out["kinetic_energy_density_mean"] = _mean_density(fa.kinetic_energy, fb.kinetic_energy, Ac)
    return out


def _divided(x: np.ndarray, scale) -> np.ndarray:
    """``x / scale``, in ``x`` (an array of the caller's own)."""
    x /= scale
    return x


def _mean_density(a: np.ndarray, b: np.ndarray, volume: float) -> np.ndarray:
    """``0.5 * (a + b) / volume`` (the mean of an interval's two snapshots per unit volume),
    in one fresh array: the same operations in the same order."""
    out = a + b
    out *= 0.5
    out /= volume
    return out
