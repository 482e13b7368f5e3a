"""Pressure tensors, heat flux and shear viscosity per cell (PHYSICS.md §5–§7).

Used by :func:`granpost.coarse_grain` for ``quantities=["pressure", "heat_flux",
"viscosity"]``; see docs/pressure.md for the definitions and the derivation of the
collisional heat flux.  Every tensor is cell-integrated here (``Σ ... I_c`` or
``Σ ... ℓ_c``) and divided by the cell's area/volume and the interval by the caller.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import grid_overlaps, grid_segments

#: Gauss–Legendre nodes of the volume-kernel line-of-centres weight ∫_0^1 I_c(r_j + s r_ij)/V ds
IK_VOLUME_NODES = 6


def _bincount_tensor(cell, a, b, w, nc):
    """``Σ w a_α b_β`` per cell: shape (nc, d, d)."""
    d = a.shape[1]
    out = np.empty((nc, d, d))
    for al in range(d):
        for be in range(d):
            out[:, al, be] = np.bincount(cell, weights=w * a[:, al] * b[:, be], minlength=nc)
    return out


def kinetic(ov, vel, delta, volume, nc, d):
    """Cell-integrated kinetic stress ``Σ δ C_α C_β I`` and heat flux ``Σ δ (C²/2) C I``.

    ``C_i = v_i - V_c`` with ``V_c`` the number-weighted cell mean (2.35) at this instant.
    """
    p = ov.particle
    nw = ov.volume / volume[p]
    N = np.bincount(ov.cell, weights=nw, minlength=nc)
    V = np.stack([np.bincount(ov.cell, weights=nw * vel[p, a], minlength=nc) for a in range(d)], -1)
    V = np.where((N > 0)[:, None], V / np.where(N > 0, N, 1.0)[:, None], 0.0)
    C = vel[p] - V[ov.cell]
    w = delta[p] * ov.volume
    P = _bincount_tensor(ov.cell, C, C, w, nc)
    c2 = 0.5 * np.einsum("ka,ka->k", C, C)
    Q = np.stack([np.bincount(ov.cell, weights=w * c2 * C[:, a], minlength=nc) for a in range(d)], -1)
    return P, Q, V


def wrap(pos, box, periodic):
    """Positions wrapped into the box along the periodic axes (a copy)."""
    out = pos.copy()
    for ax, per in enumerate(periodic):
        if per:
            out[:, ax] = np.mod(out[:, ax], box[ax])
    return out


def min_image(dx, box, periodic):
    """Minimum-image separations along the periodic axes (a copy)."""
    dx = dx.copy()
    for ax, per in enumerate(periodic):
        if per:
            dx[:, ax] -= box[ax] * np.round(dx[:, ax] / box[ax])
    return dx


def pair_collisions(ev, d, box, periodic, mass):
    """The pair collisions of an event chunk: ``r_i``, ``r_ij`` (minimum image), ``Δp_i``, elastic ``Δp_i``."""
    pair = ev["j"] >= 0
    i = ev["i"][pair].astype(np.int64)
    j = ev["j"][pair].astype(np.int64)
    ri = ev["position_i"][pair].reshape(-1, d)
    rj = ev["position_j"][pair].reshape(-1, d)
    rij = min_image(ri - rj, box, periodic)
    dpi = mass[i][:, None] * (ev["velocity_i_after"][pair] - ev["velocity_i_before"][pair]).reshape(-1, d)
    # the elastic part of the same collision (B.5, B.12): Δv_i = ((v_j - v_i)·e) e, e = r_ij/|r_ij|
    # pointing from j to i (equal masses; for unequal masses the reduced mass)
    e = -rij / np.linalg.norm(rij, axis=1)[:, None]  # from i to j
    g = np.einsum("ka,ka->k", (ev["velocity_j_before"][pair] - ev["velocity_i_before"][pair]).reshape(-1, d), e)
    mu = mass[i] * mass[j] / (mass[i] + mass[j])
    dpi_el = (2.0 * mu * g)[:, None] * e
    vib = ev["velocity_i_before"][pair].reshape(-1, d)
    via = ev["velocity_i_after"][pair].reshape(-1, d)
    vjb = ev["velocity_j_before"][pair].reshape(-1, d)
    vja = ev["velocity_j_after"][pair].reshape(-1, d)
    return dict(i=i, j=j, ri=ri, rj=rj, rij=rij, dpi=dpi, dpi_el=dpi_el, vib=vib, via=via, vjb=vjb, vja=vja)


def collisional(coll, rows, row_ov_moment, src, grid, A_fields, want, nodes=IK_VOLUME_NODES):
    """Cell-integrated collisional stresses (and heat flux) of one interval's collisions.

    Returns ``{name: (nc, d, d)}`` sums over collisions, not yet divided by ``A_c Δt``:
    ``thesis`` (3.10: ``-Σ_a (δ_a/d) Δv_a ⊗ K_c(r_a)``), ``ik`` (``Δp_i ⊗ r_ij ℓ_c``),
    ``ik_volume`` (``Δp_i ⊗ r_ij ∫_0^1 I_c(r_j + s r_ij)/V ds``), each with its elastic part
    (``*_elastic``); with ``heat_flux`` also ``heat_ik`` (nc, d).
    """
    d = src.dimension
    nc = grid.n_cells
    out = {}
    n = coll["i"].shape[0]
    if "thesis" in want:
        P = np.zeros((nc, d, d))
        Pe = np.zeros((nc, d, d))
        if row_ov_moment is not None and len(row_ov_moment):
            ov = row_ov_moment
            k = ov.particle
            pair = rows["wall"][k] == 0
            a = rows["particle"][k][pair]
            cell = ov.cell[pair]
            K = ov.moment[pair]
            dv = (rows["va"] - rows["vb"])[k][pair]
            dv_el = rows["dv_el"][k][pair]
            w = -src.density[a] / d
            P += _bincount_tensor(cell, dv, K, w, nc)
            Pe += _bincount_tensor(cell, dv_el, K, w, nc)
        out["thesis"], out["thesis_elastic"] = P, Pe
    if n == 0:
        for name in ("ik", "ik_volume"):
            if name in want:
                out[name] = np.zeros((nc, d, d))
                out[name + "_elastic"] = np.zeros((nc, d, d))
        if "heat" in want:
            out["heat_ik"] = np.zeros((nc, d))
        return out
    if "ik" in want or "heat" in want:
        seg = grid_segments(coll["rj"], coll["rij"], grid)
        k = seg.segment
        if "ik" in want:
            out["ik"] = _bincount_tensor(seg.cell, coll["dpi"][k], coll["rij"][k], seg.fraction, nc)
            out["ik_elastic"] = _bincount_tensor(seg.cell, coll["dpi_el"][k], coll["rij"][k], seg.fraction, nc)
        if "heat" in want:
            # energy carried from j to i, in the frame of the local mean velocity U at the
            # contact point: tau = (ΔE'_i - ΔE'_j)/2, ΔE'_a = Δp_a · ((v_a + v_a')/2 - U)
            # (docs/pressure.md)
            U = _local_velocity(coll, src, grid, A_fields)
            ci = 0.5 * (coll["vib"] + coll["via"]) - U
            cj = 0.5 * (coll["vjb"] + coll["vja"]) - U
            tau = 0.5 * (np.einsum("ka,ka->k", coll["dpi"], ci) + np.einsum("ka,ka->k", coll["dpi"], cj))
            out["heat_ik"] = np.stack([np.bincount(seg.cell, weights=seg.fraction * tau[k] * coll["rij"][k, a],
                                                   minlength=nc) for a in range(d)], -1)
    if "ik_volume" in want:
        P = np.zeros((nc, d, d))
        Pe = np.zeros((nc, d, d))
        s, w = np.polynomial.legendre.leggauss(nodes)
        s = 0.5 * (s + 1.0)
        w = 0.5 * w
        R = src.radius[coll["i"]]
        V = src.volume[coll["i"]]
        for sq, wq in zip(s, w):
            pts = wrap(coll["rj"] + sq * coll["rij"], src.box, src.periodic)
            ov = grid_overlaps(pts, R, grid, what="volume")
            k = ov.particle
            ww = wq * ov.volume / V[k]
            P += _bincount_tensor(ov.cell, coll["dpi"][k], coll["rij"][k], ww, nc)
            Pe += _bincount_tensor(ov.cell, coll["dpi_el"][k], coll["rij"][k], ww, nc)
        out["ik_volume"], out["ik_volume_elastic"] = P, Pe
    return out


def _local_velocity(coll, src, grid, A_fields):
    """Cell mean velocity at ``t_n`` of the cell holding each contact point."""
    d = src.dimension
    frac = src.radius[coll["j"]] / (src.radius[coll["i"]] + src.radius[coll["j"]])
    c = coll["rj"] + frac[:, None] * coll["rij"]
    idx = np.floor((c - np.asarray(grid.lo)) / grid.spacing).astype(np.int64)
    for ax in range(d):
        idx[:, ax] = np.mod(idx[:, ax], grid.shape[ax]) if src.periodic[ax] else np.clip(idx[:, ax], 0, grid.shape[ax] - 1)
    flat = np.ravel_multi_index(tuple(idx.T), grid.shape)
    N = A_fields["number"]
    V = A_fields["nv"] / np.where(N > 0, N, 1.0)[:, None]
    return V[flat]


def wall_pressure(rows, src, grid, mass, dt):
    """Momentum delivered to each wall per unit time and length/area, resolved along the wall (8.9).

    Returns ``{face: array over the cells along the wall}``: ``Σ m Δv_n`` of the wall events
    whose contact point lies over each cell, divided by ``Δt`` and the cell's extent along the wall.
    """
    from .scene import FACES

    d = src.dimension
    out = {}
    wall = rows["wall"]
    for f in range(2 * d):
        face = FACES[f]
        ax = f // 2
        if src.periodic[ax]:
            continue
        tang = [a for a in range(d) if a != ax]
        shape = tuple(grid.shape[a] for a in tang)
        sel = wall == f + 1
        arr = np.zeros(shape)
        if np.any(sel):
            side = 1.0 if f % 2 == 0 else -1.0  # the low wall pushes +n, the high wall -n
            dpn = side * mass[rows["particle"][sel]] * (rows["va"][sel, ax] - rows["vb"][sel, ax])
            pos = rows["position"][sel]
            idx = []
            for a in tang:
                k = np.floor((pos[:, a] - grid.lo[a]) / grid.spacing[a]).astype(np.int64)
                idx.append(np.mod(k, grid.shape[a]) if src.periodic[a] else np.clip(k, 0, grid.shape[a] - 1))
            flat = np.ravel_multi_index(tuple(idx), shape)
            arr = np.bincount(flat, weights=dpn, minlength=int(np.prod(shape))).reshape(shape)
        area = float(np.prod([grid.spacing[a] for a in tang]))
        out[face] = arr / (area * dt)
    return out


def flight_stress(A, B, rows, lt, lv, prev_t, prev_v, mass, g, d):
    """``∫ Σ m v_α v_β dt`` over every free flight of the interval (exact; parabolas under gravity)."""
    t0 = np.concatenate([prev_t, lt])
    t1 = np.concatenate([rows["time"], np.full(lt.shape[0], B.t)])
    v0 = np.concatenate([prev_v, lv])
    m = np.concatenate([mass[rows["particle"]], mass])
    h = t1 - t0
    S = np.einsum("k,ka,kb->ab", m * h, v0, v0)
    if g:
        z = d - 1
        cross = np.einsum("k,ka->a", m * h * h, v0)  # ∫ v_a (-g s) ds summed: -g h²/2 v_a
        S[:, z] -= 0.5 * g * cross
        S[z, :] -= 0.5 * g * cross
        S[z, z] += g * g * float(np.sum(m * h**3)) / 3.0
    return S


# ---------------------------------------------------------------- viscosity
def _lagged_sums(y):
    """``S(τ) = Σ_{v < N-τ} y_v y_{v+τ}`` along axis 0, by zero-padded FFT."""
    n = y.shape[0]
    m = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(y, n=m, axis=0)
    return np.fft.irfft(f * np.conj(f), n=m, axis=0)[:n]


def _per_pair(s, n, ndim):
    """Divide each lag's sum by its number of pairs, ``N - τ``."""
    return s / (n - np.arange(n)).reshape((n,) + (1,) * (ndim - 1))


def autocov_fft(x, axis=0):
    """Mean-subtracted autocovariance ``C(τ) = (1/(N-τ)) Σ_v (x_v - x̄)(x_{v+τ} - x̄)`` by FFT."""
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    c = _per_pair(_lagged_sums(x - x.mean(axis=0)), x.shape[0], x.ndim)
    return np.moveaxis(c, 0, axis)


def autocorr_thesis_unbiased(x, axis=0):
    """Thesis 3.27: ``C(τ) = (1/(N-τ)) Σ_v P(v) P(v+τ)`` (no mean subtracted), by FFT."""
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    c = _per_pair(_lagged_sums(x), x.shape[0], x.ndim)
    return np.moveaxis(c, 0, axis)


def autocorr_thesis_biased(x, axis=0):
    """Thesis 3.28: mean-subtracted, ``Σ`` divided by ``N`` and by the variance (a correlation coefficient)."""
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    c = _lagged_sums(x - x.mean(axis=0)) / x.shape[0]
    var = c[0]
    c = c / np.where(var > 0, var, 1.0)
    return np.moveaxis(c, 0, axis)


def green_kubo(c, dt, kappa=0.5, half_first=False):
    """``Σ_{τ=0}^{κ N} C(τ) Δt`` along axis 0 (``half_first``: weight 1/2 at τ = 0)."""
    n = c.shape[0]
    m = int(kappa * n)
    s = c[: m + 1].sum(axis=0)
    if half_first:
        s = s - 0.5 * c[0]
    return s * dt


def einstein_helfand(A, dt, volume, T, window):
    """Shear viscosity of the whole box from the exactly integrated stress (PHYSICS.md §6).

    ``A[n, α, β]``: ``∫`` over interval ``n`` of the box's total stress times its volume
    (``Σ m v_α v_β dt + Σ_coll Δp_α r_β``).  With ``G(t) = Σ_{n < t/dt} A_n`` (each
    symmetrised off-diagonal component), ``η = (1/(2 V T)) d⟨[G(t0 + t) - G(t0)]²⟩/dt``:
    the mean square displacement is averaged over every time origin and the independent
    off-diagonal components, and its slope is fitted over the lags in ``window`` (time
    units; the derivative, not MSD/t, so that the short-time offset does not bias it).
    Returns ``(eta, lags, msd / (2 V T))``.
    """
    n, d, _ = A.shape
    pairs = [(0, 1)] if d == 2 else [(0, 1), (0, 2), (1, 2)]
    series = np.stack([0.5 * (A[:, a, b] + A[:, b, a]) for a, b in pairs], -1)
    G = np.concatenate([np.zeros((1, len(pairs))), np.cumsum(series, axis=0)])
    hi_lag = max(2, min(n // 2, int(math.ceil(window[1] / dt))))
    lags = np.arange(1, hi_lag + 1)
    msd = np.empty(lags.size)
    for k, lag in enumerate(lags):
        dG = G[lag:] - G[:-lag]
        msd[k] = np.mean(dG * dG)
    scaled = msd / (2.0 * volume * T)
    t = lags * dt
    sel = (t >= window[0]) & (t <= window[1])
    if sel.sum() < 2:
        sel = np.zeros(t.size, bool)
        sel[-2:] = True
    slope = np.polyfit(t[sel], scaled[sel], 1)[0]
    return float(slope), t, scaled


def henderson(phi):
    return (1 + phi**2 / 8) / (1 - phi) ** 2


def carnahan_starling(phi):
    return (1 + phi + phi**2 - phi**3) / (1 - phi) ** 3
