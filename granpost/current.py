"""Shear viscosity from the decay of the transverse momentum current (docs/pressure.md,
"Transverse-current viscosity").

The momentum current of a component ``b`` with a wave along another axis ``a``,

    j_b(k_n, t) = Σ_i m_i v_{i,b}(t) φ_n(r_{i,a}(t)),

with ``φ_n = exp(-i k_n r_a)``, ``k_n = 2π n / L_a``, along a periodic axis ``a`` and
``φ_n = cos(k_n (r_a - a_low))``, ``k_n = π n / L_a``, across smooth walls (walls that keep the
tangential velocity: no ``b`` momentum crosses them, the free-slip modes of the channel), is
transverse (``k ⟂ b``): no pressure gradient drives it, and hydrodynamics makes its
autocorrelation decay as ``C_n(τ)/C_n(0) = exp(-Γ_n τ)`` with ``Γ_n = η k_n² / ρ`` (``ρ`` the
mass density). ``b`` is a periodic axis, so that its momentum is conserved. Each mode's rate is
measured from the integral of its normalised autocorrelation up to the lag ``τ*`` where it
first falls below ``cut``, with the exponential's tail beyond ``τ*`` added:
``Γ = (1 - C(τ*)/C(0)) / ∫_0^τ* C/C(0) dτ``. The apparent viscosity ``η(k_n) = ρ Γ_n / k_n²``
falls with ``k`` (the fluid's memory), so the first few modes are extrapolated to ``k → 0``
with ``η(k) = η_0 / (1 + ξ² k²)`` (a straight line in ``1/η`` against ``k²``, which is what
hard spheres measure: 1/η_k of 500 spheres at φ = 0.3 rises by 0.19 and 0.18 per unit k² over
the first three modes).

Unlike a per-cell Green–Kubo integral (which momentum conservation drives to zero in a cell
smaller than the box, docs/pressure.md), this is the viscosity of the whole box, or of the
channel between its walls (an average over its profile): a wave that resolves the viscosity is
as long as the box. Positions enter only through ``φ_n``; the volume kernel multiplies every
grain's term by the same ``G(kR)`` (docs/physics.md §8), which cancels in ``C_n(τ)/C_n(0)``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr

__all__ = ["transverse_current_viscosity", "viscosity_profile", "CurrentError"]

AXES = "xyz"


class CurrentError(ValueError):
    """A bad argument to :func:`transverse_current_viscosity` or :func:`viscosity_profile` (the
    message names it)."""


def _rate(c: np.ndarray, dt: float, cut: float) -> float:
    """Decay rate of one normalised autocorrelation: its integral to the first lag below
    ``cut`` (trapezoids), with the exponential tail beyond it."""
    c = c / c[0]
    below = np.flatnonzero(c < cut)
    if below.size == 0:
        return math.nan
    s = int(below[0])
    integral = dt * (c[: s + 1].sum() - 0.5 * (c[0] + c[s]))
    return float((1.0 - c[s]) / integral)


def _origin_blocks(j: np.ndarray, blocks: int, nlag: int) -> tuple[np.ndarray, np.ndarray]:
    """The lagged sums ``Σ_t Re[j(t + τ) j*(t)]`` split by the block of the time origin ``t``
    (the partner ``t + τ`` anywhere in the series), and their counts: summed over the blocks
    they are the whole series' correlation; leaving one block out, a jackknife sample."""
    n = j.shape[0]
    edges = np.linspace(0, n, blocks + 1).astype(int)
    sums, counts = [], []
    for b in range(blocks):
        a, e = edges[b], edges[b + 1]
        seg, y = j[a:e], j[a:]
        m = 1 << int(math.ceil(math.log2(max(len(y), nlag) + len(seg))))
        c = np.fft.ifft(np.fft.fft(y, n=m, axis=0) * np.conj(np.fft.fft(seg, n=m, axis=0)), axis=0)[:nlag].real
        sums.append(c)
        counts.append(np.maximum(np.minimum(e, n - np.arange(nlag)) - a, 0))
    return np.stack(sums), np.stack(counts)


def _jackknife_error(samples) -> np.ndarray | float:
    """The jackknife error of leave-one-block-out samples (first axis), those with a non-finite
    value left out: ``sqrt((B - 1)/B Σ (x_b - x̄)²)``."""
    x = np.asarray(samples, float)
    good = np.isfinite(x).all(axis=tuple(range(1, x.ndim))) if x.ndim > 1 else np.isfinite(x)
    x = x[good]
    if len(x) < 2:
        return np.full(x.shape[1:], math.nan) if x.ndim > 1 else math.nan
    B = len(x)
    return np.sqrt((B - 1) / B * ((x - x.mean(0)) ** 2).sum(0))


def _even_snapshots(src, snapshots: slice | None, blocks: int) -> tuple[np.ndarray, float]:
    """The snapshot indices selected by ``snapshots`` and their spacing in time, checked: at
    least 8 per block of time origins, evenly spaced."""
    ks = np.arange(len(src.times))[snapshots if snapshots is not None else slice(None)]
    if ks.size // blocks < 8:
        raise CurrentError(f"blocks: need blocks of at least 8 snapshots, got {blocks} blocks of {ks.size} snapshots")
    times = np.asarray(src.times)[ks]
    dt = float(np.diff(times).mean())
    if not np.allclose(np.diff(times), dt, rtol=1e-6, atol=1e-12):
        raise CurrentError(f"{src.name}: snapshots are not evenly spaced in time")
    return ks, dt


def _smooth_axes(src) -> list[bool]:
    """Per axis: periodic, or between walls that keep the tangential velocity on both faces
    (a third-party trajectory does not say: smooth walls, as LAMMPS's wall/gran without friction)."""
    walls = src.run.scene.walls if src.run is not None else None
    out = []
    for a in range(src.dimension):
        if src.periodic[a] or walls is None:
            out.append(True)
            continue
        faces = [walls.get(f"{AXES[a]}_{side}") for side in ("low", "high")]
        out.append(all(w is not None and w.tangential == "keep" for w in faces))
    return out


def _lorentzian(k2: np.ndarray, eta_k: np.ndarray, error: np.ndarray) -> tuple[float, float]:
    """``(η_0, ξ²)``: the apparent viscosities of the modes fitted by ``η(k) = η_0 / (1 + ξ² k²)``,
    a straight line ``1/η = 1/η_0 + (ξ²/η_0) k²`` with each mode weighted by its inverse variance."""
    ok = np.isfinite(eta_k) & np.isfinite(error) & (error > 0) & (eta_k > 0)
    if ok.sum() < 2:
        return math.nan, math.nan
    inv, inv_err = 1.0 / eta_k[ok], error[ok] / eta_k[ok] ** 2
    slope, intercept = np.polyfit(k2[ok], inv, 1, w=1.0 / inv_err)
    return float(1.0 / intercept), float(slope / intercept)


def _fit(k2: np.ndarray, eta_k: np.ndarray, error: np.ndarray) -> float:
    """``η_0``: the apparent viscosities of the modes extrapolated to ``k → 0`` (:func:`_lorentzian`)."""
    return _lorentzian(k2, eta_k, error)[0]


def transverse_current_viscosity(run, *, modes=(1, 2, 3, 4), blocks: int = 8, cut: float = 0.2,
                                 snapshots: slice | None = None, **options) -> xr.Dataset:
    """Shear viscosity of a box (or a channel) from its transverse momentum currents.

    Parameters
    ----------
    run : path, granpost.io.Run or MDAnalysis.Universe
        What :func:`granpost.coarse_grain` reads (``options`` as there). Snapshots should be
        closer than a tenth of the slowest mode's decay time ``ρ L² / (4π² η)``.
    modes : sequence of int
        The wave numbers ``n`` (``k_n = 2π n / L`` along a periodic axis, ``π n / L`` across
        walls) measured and extrapolated to ``k → 0``: at least 2.
    blocks : int
        The time origins are cut into this many blocks; the estimate is from the correlations
        of the whole series, its error the jackknife over the blocks (each left out in turn).
    cut : float
        Each mode's correlation is integrated until it falls below ``cut`` (0 < cut < 1).
    snapshots : slice, optional
        Snapshot indices used (default all).

    Returns
    -------
    xarray.Dataset
        ``eta_transverse`` (the ``k → 0`` viscosity) and ``eta_transverse_error``, per mode
        ``eta_k`` and ``decay_rate`` with their ``*_error``, and ``correlation``, each mode's
        ``C_n(τ)/C_n(0)`` (dims ``mode``, ``lag``).
    """
    from .coarse import registry
    from .coarse.source import open_source

    src = open_source(run, **options)
    d = src.dimension
    modes = np.asarray(modes)
    if modes.ndim != 1 or modes.size < 2 or not np.all(modes == np.round(modes)) or np.any(modes < 1):
        raise CurrentError(f"modes: must be at least two positive whole numbers, got {modes.tolist()!r}")
    modes = np.unique(modes.astype(int))
    if not (isinstance(blocks, (int, np.integer)) and blocks >= 2):
        raise CurrentError(f"blocks: must be a whole number of at least 2, got {blocks!r}")
    if not (0.0 < cut < 1.0):
        raise CurrentError(f"cut: must lie between 0 and 1, got {cut!r}")
    # momentum components b along periodic axes (conserved); waves along any other axis that is
    # periodic or has smooth walls on both faces (free slip for b)
    ok = _smooth_axes(src)
    pairs = [(a, b) for b in range(d) if src.periodic[b] for a in range(d) if a != b and ok[a]]
    if not pairs:
        raise CurrentError(f"{src.name}: no transverse current: it needs a periodic axis for the momentum "
                           f"and another axis, periodic or between smooth walls, for the wave "
                           f"(periodic = {src.periodic})")
    # the longest waves: the axis (or axes) of the longest period, 2 L across walls
    span = {a: float(src.box[a]) * (1.0 if src.periodic[a] else 2.0) for a, _ in pairs}
    longest = max(span.values())
    pairs = [(a, b) for a, b in pairs if span[a] == longest]
    k = 2.0 * math.pi * modes / longest
    ks, dt = _even_snapshots(src, snapshots, blocks)
    rho = float(src.mass.sum()) / float(np.prod(src.box))
    # the currents, one (time, mode, pair) array, read in batches of snapshots
    j = np.empty((ks.size, modes.size, len(pairs)), np.complex128)
    batch = max(1, (1 << 24) // max(src.n * modes.size, 1))
    for s in range(0, ks.size, batch):
        pos, vel = src.block(ks[s:s + batch])
        for p, (a, b) in enumerate(pairs):
            r = pos[:, None, :, a]
            phase = (np.exp(-1j * k[None, :, None] * r) if src.periodic[a]
                     else np.cos(k[None, :, None] * r) + 0j)  # (t, mode, grain)
            j[s:s + batch, :, p] = np.einsum("tmi,ti->tm", phase, src.mass[None, :] * vel[:, :, b])
    # the correlation of the whole series (lags up to half of it, averaged over the pairs), and
    # its jackknife samples: the same with the time origins of one block left out
    nlag = ks.size // 2
    sums, counts = _origin_blocks(j, blocks, nlag)
    sums = sums.mean(-1)  # (block, lag, mode)
    total, n_total = sums.sum(0), counts.sum(0)
    c_all = total / n_total[:, None]
    c_jack = [(total - sums[i]) / np.maximum(n_total - counts[i], 1)[:, None] for i in range(blocks)]
    lag = np.arange(nlag) * dt

    def rates(c):
        return np.array([_rate(c[:, m], dt, cut) for m in range(modes.size)])

    rate = rates(c_all)
    rate_j = np.array([rates(c) for c in c_jack])
    eta_k = rho * rate / (k * k)
    eta_k_j = rho * rate_j / (k * k)
    rate_err = np.array([_jackknife_error(rate_j[:, m]) for m in range(modes.size)])
    eta_k_err = np.array([_jackknife_error(eta_k_j[:, m]) for m in range(modes.size)])
    eta0 = _fit(k * k, eta_k, eta_k_err)
    eta0_err = float(_jackknife_error([_fit(k * k, e, eta_k_err) for e in eta_k_j]))
    if np.isnan(rate).any():
        slow = modes[np.isnan(rate)].tolist()
        warnings.warn(f"{src.name}: the correlation of mode(s) {slow} does not fall below cut = {cut} within "
                      f"{lag[-1]:.3g} time units (half the run); use a longer run", stacklevel=2)
    unit_eta = registry.units(registry.VARIABLES["eta_box"], d)
    mode_c = {"mode": ("mode", modes, {"long_name": "wave number index n (k = 2 pi n / L)"}),
              "k": ("mode", k, {"units": "1/diameter", "long_name": "wave number"}),
              "lag": ("lag", lag, {"units": "time", "long_name": "lag"})}
    pairs_s = ", ".join(f"j_{AXES[b]}(k_{AXES[a]}, {'periodic' if src.periodic[a] else 'walls'})"
                        for a, b in pairs)
    return xr.Dataset(
        {
            "eta_transverse": xr.DataArray(eta0, attrs={
                "units": unit_eta, "long_name": "shear viscosity, transverse current extrapolated to k = 0"}),
            "eta_transverse_error": xr.DataArray(eta0_err, attrs={
                "units": unit_eta, "long_name": "jackknife error of eta_transverse (blocks of time origins)"}),
            "eta_k": xr.DataArray(eta_k, dims=("mode",), attrs={
                "units": unit_eta, "long_name": "apparent viscosity rho Gamma_n / k_n^2"}),
            "eta_k_error": xr.DataArray(eta_k_err, dims=("mode",), attrs={"units": unit_eta,
                                                                          "long_name": "jackknife error of eta_k"}),
            "decay_rate": xr.DataArray(rate, dims=("mode",), attrs={
                "units": "1/time", "long_name": "decay rate Gamma_n of the current's autocorrelation"}),
            "decay_rate_error": xr.DataArray(rate_err, dims=("mode",), attrs={
                "units": "1/time", "long_name": "jackknife error of decay_rate"}),
            "correlation": xr.DataArray(c_all.T / c_all[0][:, None], dims=("mode", "lag"), attrs={
                "units": "1", "long_name": "normalised autocorrelation C_n(lag)/C_n(0)"}),
        },
        coords=mode_c,
        attrs={"currents": pairs_s, "mass_density": rho, "blocks": blocks, "cut": cut,
               "snapshots_used": ks.size, "snapshot_interval": dt,
               "method": "docs/pressure.md, Transverse-current viscosity"},
    )


# --------------------------------------------------------------------------------------------
# The viscosity profile η(y) (docs/pressure.md, "Viscosity profile")
# --------------------------------------------------------------------------------------------
def _profile_basis(y: np.ndarray, L: float, modes: int, periodic: bool):
    """The momentum modes across the profile axis, without the constant: ``cos(π n y / L)``,
    ``n = 1..modes``, between walls; ``cos`` and ``sin`` of ``2π n y / L`` along a periodic axis.
    Returns the functions, their derivatives (both ``(function, *y.shape)``), their wave numbers
    and their signs under the mirror ``y → L - y``."""
    f, df, k, sign = [], [], [], []
    for n in range(1, modes + 1):
        if periodic:
            q = 2.0 * math.pi * n / L
            c, s = np.cos(q * y), np.sin(q * y)
            f += [c, s]
            df += [-q * s, q * c]
            k += [q, q]
            sign += [1.0, -1.0]
        else:
            q = math.pi * n / L
            f.append(np.cos(q * y))
            df.append(-q * np.sin(q * y))
            k.append(q)
            sign.append(-1.0 if n % 2 else 1.0)
    return np.stack(f), np.stack(df), np.array(k), np.array(sign)


def _matrix_origin_blocks(a: np.ndarray, blocks: int, nlag: int) -> tuple[np.ndarray, np.ndarray]:
    """``Σ_t a(t + τ) a(t)ᵀ`` for ``τ < nlag``, summed over the components (last axis of ``a``,
    shape ``(time, function, component)``), split by the block of the time origin ``t`` (the
    partner anywhere in the series), and the counts: :func:`_origin_blocks` for a matrix."""
    n, nf, _ = a.shape
    edges = np.linspace(0, n, blocks + 1).astype(int)
    sums = np.zeros((blocks, nlag, nf, nf))
    counts = np.zeros((blocks, nlag), np.int64)
    for b in range(blocks):
        lo, hi = edges[b], edges[b + 1]
        for tau in range(nlag):
            e = min(hi, n - tau)
            if e <= lo:
                continue
            x, y = a[lo + tau:e + tau], a[lo:e]
            sums[b, tau] = np.einsum("tnc,tmc->nm", x, y)
            counts[b, tau] = e - lo
    return sums, counts


def _sola(kernels: np.ndarray, targets: np.ndarray, dy: float, variance: np.ndarray, smoothing: float) -> np.ndarray:
    """Optimally localised averages: for each target ``T_r(y)`` (unit integral), the
    coefficients ``α`` of the kernels ``K_e(y)`` whose combination ``A_r = Σ_e α_e K_e``
    minimises ``∫ (A_r - T_r)² dy / ∫ T_r² dy + smoothing · Σ_e α_e² variance_e`` (the misfit
    of the window plus the estimate's variance, both relative) under ``∫ A_r = 1``.
    Returns ``α``, (target, kernel)."""
    gram = kernels @ kernels.T * dy
    integral = kernels.sum(1) * dy
    out = []
    for t in targets:
        scale = float((t * t).sum() * dy)
        m = np.block([[gram / scale + smoothing * np.diag(variance), integral[:, None]],
                      [integral[None, :], np.zeros((1, 1))]])
        rhs = np.concatenate([kernels @ t * dy / scale, [1.0]])
        out.append(np.linalg.lstsq(m, rhs, rcond=None)[0][:-1])
    return np.array(out)


def _profile_amplitudes(src, ks: np.ndarray, a_ax: int, comps: list[int], modes: int,
                        periodic: bool) -> tuple[np.ndarray, np.ndarray]:
    """The modes' amplitudes ``a_f(t) = Σ_i m_i v_{i,b} φ_f(r_{i,a})`` (time, function, component
    ``b``; their time mean removed) at snapshots ``ks``, and the mass matrix ``G~``: the mean of
    ``Σ_i m_i φ_f φ_g`` with the constant (the total momentum, conserved) eliminated,
    ``G~ = G - g gᵀ / M``, ``g_f = <Σ_i m_i φ_f>``."""
    L = float(src.box[a_ax])
    nf = modes * (2 if periodic else 1)
    amp = np.empty((ks.size, nf, len(comps)))
    gram, g0 = np.zeros((nf, nf)), np.zeros(nf)
    batch = max(1, (1 << 23) // max(src.n * nf, 1))
    for s in range(0, ks.size, batch):
        pos, vel = src.block(ks[s:s + batch])
        f, _, _, _ = _profile_basis(pos[:, :, a_ax], L, modes, periodic)  # (function, t, grain)
        amp[s:s + batch] = np.einsum("fti,tic->tfc", f, src.mass[None, :, None] * vel[:, :, comps])
        gram += np.einsum("fti,gti,i->fg", f, f, src.mass)
        g0 += np.einsum("fti,i->f", f, src.mass)
    gram, g0 = gram / ks.size, g0 / ks.size
    amp -= amp.mean(0)
    return amp, gram - np.outer(g0, g0) / float(src.mass.sum())


def _reach(a: np.ndarray, i: int, step: int, periodic: bool, dy: float) -> float:
    """How far from its peak ``i`` the lobe of ``a`` stays above half the peak, one way
    (``step`` = ±1; linear between grid points; to the wall, or around a periodic axis)."""
    n, half = len(a), 0.5 * a[i]
    j = i
    for steps in range(n):
        nj = j + step
        if not periodic and not (0 <= nj < n):
            return steps * dy  # the lobe reaches the wall
        nj %= n
        if a[nj] < half:
            return (steps + (a[j] - half) / (a[j] - a[nj])) * dy
        j = nj
    return n * dy


def _windows(kernels: np.ndarray, y: np.ndarray, L: float, periodic: bool):
    """Each window's peak (the position of its maximum), the full width at half maximum of its
    main lobe, and the fraction of its weight ``∫|A|`` farther than that width from the peak (its
    side lobes); distances wrap around along a periodic axis."""
    dy = float(y[1] - y[0])
    centre, width, outside = [], [], []
    for a in kernels:
        i = int(np.argmax(a))
        w = min(_reach(a, i, 1, periodic, dy) + _reach(a, i, -1, periodic, dy), L)
        dist = np.abs(y - y[i])
        if periodic:
            dist = np.minimum(dist, L - dist)
        weight = np.abs(a)
        centre.append(float(y[i]))
        width.append(float(w))
        outside.append(float(weight[dist > w].sum() / weight.sum()))
    return np.array(centre), np.array(width), np.array(outside)


def _profile_estimate(amp: np.ndarray, mass_matrix: np.ndarray, dt: float, L: float, section: float,
                      modes: int, periodic: bool, rows: int, blocks: int, cut: float, smoothing: float,
                      mirror: bool, extrapolate: bool, name: str = "run") -> dict:
    """The profile from the modes' amplitudes ``amp`` (time, function, component; mean removed)
    and the mass matrix ``G~`` (function, function): the rate matrix ``R = D I⁻¹`` with the
    columns ``D e_g = (C(0) - C(τ_g)) e_g`` and ``I e_g = ∫_0^τ_g C(τ) e_g dτ`` (trapezoids), each
    mode's window ``τ_g`` where its autocorrelation falls below ``cut`` (exact for
    ``C(τ) = exp(-Rτ) C(0)``), ``S = R G~``, and each row's optimally localised average of ``S``'s entries."""
    n_t, _, n_c = amp.shape
    _, _, k, sign = _profile_basis(np.zeros(1), L, modes, periodic)
    nf = k.size
    # each mode's window: the lag tau_g where its autocorrelation first falls below `cut`
    nmax = n_t // 2
    m2 = 1 << int(math.ceil(math.log2(2 * n_t)))
    spec = np.fft.rfft(amp, n=m2, axis=0)
    auto = np.fft.irfft(np.abs(spec) ** 2, n=m2, axis=0)[:nmax].sum(2) / (n_t - np.arange(nmax))[:, None]
    lags = np.empty(nf, int)
    for g in range(nf):
        below = np.flatnonzero(auto[:, g] / auto[0, g] < cut)
        if below.size == 0:
            raise CurrentError(f"{name}: the correlation of mode {g + 1} (k = {k[g]:.3g}) does not fall below cut = "
                               f"{cut} within {(nmax - 1) * dt:.3g} time units (half the run); use a longer run or a "
                               f"larger cut")
        lags[g] = below[0]
    # the trapezoids overestimate the integral of exp(-Γτ) by x coth x - 1 ≈ x²/3, x = Γ dt / 2,
    # with Γ dt ≈ -ln(cut) / τ_g for a mode that falls to `cut` in τ_g intervals
    x = -math.log(cut) / (2.0 * max(int(lags.min()), 1))
    if x / math.tanh(x) - 1.0 > 0.01:
        warnings.warn(f"{name}: the fastest mode decays to cut = {cut} within {lags.min()} snapshot interval(s): its "
                      f"rate is biased by about {100 * (x / math.tanh(x) - 1):.0f} %; use closer snapshots",
                      stacklevel=3)
    lag = int(lags.max())
    sums, counts = _matrix_origin_blocks(amp, blocks, lag + 1)
    # the kernels of the entries n <= m, and the rows' targets, on a fine grid
    ny = max(40 * rows, 400)
    dy = L / ny
    yg = (np.arange(ny) + 0.5) * dy
    _, dfg, _, _ = _profile_basis(yg, L, modes, periodic)
    iu = np.triu_indices(nf)
    kern = section * (dfg[:, None, :] * dfg[None, :, :])[iu]  # (entry, y)
    edges = np.linspace(0.0, L, rows + 1)
    targets = np.array([((yg >= edges[r]) & (yg < edges[r + 1])) / (edges[r + 1] - edges[r]) for r in range(rows)])
    diag_norm = np.array([section * (dfg[n] ** 2).sum() * dy for n in range(nf)])
    par = np.ones(nf) if not mirror else sign

    def rate_matrix(c_sum, n_sum):
        c = c_sum / np.maximum(n_sum, 1)[:, None, None] / n_c
        c = 0.5 * (c + c.transpose(0, 2, 1))  # time reversal: C(τ) = C(τ)ᵀ
        g = mass_matrix
        if mirror:
            c = 0.5 * (c + par[:, None] * c * par[None, :])
            g = 0.5 * (g + par[:, None] * g * par[None, :])
        # column by column: the integral of C(τ) e_g to τ_g is R⁻¹ (C(0) - C(τ_g)) e_g
        cum = dt * (np.cumsum(c, 0) - 0.5 * (c[0] + c))  # trapezoids from 0 to each lag
        cols = np.arange(nf)
        integral = cum[lags, :, cols].T
        drop = c[0] - c[lags, :, cols].T
        smat = drop @ np.linalg.inv(integral) @ g
        return 0.5 * (smat + smat.T)

    total, n_total = sums.sum(0), counts.sum(0)
    smat = rate_matrix(total, n_total)
    smat_j = np.array([rate_matrix(total - sums[b], n_total - counts[b]) for b in range(blocks)])

    eta_mode = np.diag(smat) / diag_norm
    mode_err = _jackknife_error(np.diagonal(smat_j, axis1=1, axis2=2) / diag_norm)
    xi2, xi2_err = 0.0, 0.0
    if extrapolate:
        # the fluid's memory: a mode's viscosity falls with k as eta_0 / (1 + xi^2 k^2). Along a
        # periodic axis the cos and sin modes of one n together weigh every y alike (their
        # profile average), and their line 1/eta(k) against k^2 gives xi^2; each entry is then
        # taken to k -> 0 with the factor 1 + xi^2 (k_f^2 + k_g^2) / 2 (exact for a uniform fluid)
        step = 2 if periodic else 1

        def xi2_of(sm):
            em = np.diag(sm) / diag_norm
            pair = em.reshape(-1, step).mean(1)
            return _lorentzian(k[::step] ** 2, pair, mode_err.reshape(-1, step).mean(1))[1]

        xi2 = xi2_of(smat)
        xi2_j = np.array([xi2_of(sj) for sj in smat_j])
        xi2_err = float(_jackknife_error(xi2_j))
        if not np.isfinite(xi2):
            raise CurrentError(f"{name}: extrapolate: the modes' viscosities cannot be fitted to k -> 0 (it needs "
                               f"two wave numbers with finite errors: modes >= 2, or extrapolate=False)")
        kk = k[:, None] ** 2 + k[None, :] ** 2
        smat = smat * (1.0 + 0.5 * xi2 * kk)
        smat_j = smat_j * (1.0 + 0.5 * xi2_j[:, None, None] * kk)
    # the rows' windows, trading their misfit against the estimate's variance relative to the
    # mean viscosity (entries with a mirror-odd parity are zero by construction: no variance)
    variance = _jackknife_error(smat_j[:, iu[0], iu[1]]) ** 2 / max(float(np.mean(eta_mode)), 1e-300) ** 2
    alpha = _sola(kern, targets, dy, variance, smoothing)
    avg_kernel = alpha @ kern  # (row, y)
    eta = alpha @ smat[iu]
    eta_err = _jackknife_error([alpha @ sj[iu] for sj in smat_j])  # the windows held fixed
    centre, width, outside = _windows(avg_kernel, yg, L, periodic)
    return {"eta": eta, "eta_err": eta_err, "kernel": avg_kernel, "centre": centre, "width": width, "outside": outside,
            "eta_mode": eta_mode, "mode_err": mode_err, "y": yg, "edges": edges, "lag": lag, "lags": lags, "k": k,
            "xi2": xi2, "xi2_err": xi2_err}


def viscosity_profile(run, *, axis: str | None = None, modes: int | None = None, rows: int = 19,
                      blocks: int = 8, cut: float = 0.5, smoothing: float = 1.0, mirror: bool = False,
                      extrapolate: bool = True, snapshots: slice | None = None, **options) -> xr.Dataset:
    """The shear viscosity profile ``η(y)`` across a box or a channel, from the decay of its
    transverse momentum modes (docs/pressure.md, "Viscosity profile").

    The momentum ``p_b`` along a periodic axis ``b`` varies across the profile axis ``a``; its
    modes ``a_n(t) = Σ_i m_i v_{i,b} φ_n(r_{i,a})`` decay as ``da/dt = -S G⁻¹ a`` with the mass
    matrix ``G_nm = <Σ_i m_i φ_n φ_m>`` and ``S_nm = A_⟂ ∫ η(y) φ_n'(y) φ_m'(y) dy`` (Navier–Stokes
    with ``η(y)``, ``A_⟂`` the box's section across ``a``). ``S`` is measured from the modes'
    correlation matrix ``C(τ)``; each row's ``η`` is the combination of its entries whose
    kernel ``A_r(y) = Σ α φ_n' φ_m'`` is closest to the row (``averaging_kernel``, with
    ``∫ A_r = 1``): the estimate is ``∫ A_r(y) η(y) dy``, an average of ``η`` over a known window.

    Parameters
    ----------
    run : path, granpost.io.Run or MDAnalysis.Universe
        What :func:`granpost.coarse_grain` reads (``options`` as there).
    axis : {"x", "y", "z"}, optional
        The profile's axis: periodic, or between walls that keep the tangential velocity.
        Default: the last such axis with walls, else the last axis.
    modes : int, optional
        Wave numbers ``n = 1..modes``: ``cos(π n y / L)`` between walls (default 6), ``cos`` and
        ``sin`` of ``2π n y / L`` along a periodic axis (default 3). More modes resolve finer rows
        at more noise; the row kernels show what is resolved.
    rows : int
        Rows of equal height across the axis.
    blocks : int
        Blocks of time origins for the jackknife errors.
    cut : float
        Each mode's correlations are integrated up to the lag where its normalised
        autocorrelation first falls below ``cut`` (0 < cut < 1).
    smoothing : float
        Weight of each row estimate's variance (relative to the mean viscosity squared) against
        its kernel's misfit to the row (relative to the row's own norm), ≥ 0: larger gives
        wider windows and smaller errors.
    mirror : bool
        Average the system with its mirror image ``y → L - y`` (a scene symmetric about its
        middle, e.g. equal walls): halves the noise of the symmetric part.
    extrapolate : bool
        Take the modes to ``k → 0`` with ``η(k) = η_0 / (1 + ξ² k²)`` before the rows are formed
        (default). Along a periodic axis the ``cos`` and ``sin`` modes of each wave number give
        the profile's mean ``η(k)`` and so ``ξ²``. Between walls each mode weighs the profile
        differently, so the fitted ``ξ²`` also carries the profile's shape: measured 0.34 in the
        thesis's channel and 0.38 in a uniform one, against 0.22-0.30 on the periodic box
        (docs/pressure.md). Without it the rows come out 8-20 % low.
    snapshots : slice, optional
        Snapshot indices used (default all).

    Returns
    -------
    xarray.Dataset
        ``eta_profile`` and ``eta_profile_error`` per ``row``; ``averaging_kernel`` (``row``,
        ``position``), and per row its peak ``kernel_centre``, the width of its main lobe
        ``kernel_width`` (at half maximum) and ``kernel_outside``, the fraction of its weight
        beyond that width (side lobes); ``eta_mode``, each mode's
        ``S_nn / (A_⟂ ∫ φ_n'² dy)`` (an average of ``η`` weighted by ``φ_n'²``), with its error.
    """
    from .coarse import registry
    from .coarse.source import open_source

    src = open_source(run, **options)
    d = src.dimension
    ok = _smooth_axes(src)
    if axis is None:
        walled = [a for a in range(d) if ok[a] and not src.periodic[a]]
        a_ax = walled[-1] if walled else d - 1
    else:
        if axis not in AXES[:d]:
            raise CurrentError(f"axis: must be one of {list(AXES[:d])}, got {axis!r}")
        a_ax = AXES.index(axis)
    if not ok[a_ax]:
        raise CurrentError(f"axis: {AXES[a_ax]} has walls that do not keep the tangential velocity "
                           f"(momentum along them is not conserved); the profile needs a periodic axis or smooth walls")
    comps = [b for b in range(d) if b != a_ax and src.periodic[b]]
    if not comps:
        raise CurrentError(f"{src.name}: no momentum component is conserved across {AXES[a_ax]}: the profile needs "
                           f"another, periodic axis (periodic = {src.periodic})")
    periodic = bool(src.periodic[a_ax])
    if modes is None:
        modes = 3 if periodic else 6
    if not (isinstance(modes, (int, np.integer)) and modes >= 1):
        raise CurrentError(f"modes: must be a whole number of at least 1, got {modes!r}")
    if not (isinstance(rows, (int, np.integer)) and rows >= 1):
        raise CurrentError(f"rows: must be a whole number of at least 1, got {rows!r}")
    if not (isinstance(blocks, (int, np.integer)) and blocks >= 2):
        raise CurrentError(f"blocks: must be a whole number of at least 2, got {blocks!r}")
    if not (0.0 < cut < 1.0):
        raise CurrentError(f"cut: must lie between 0 and 1, got {cut!r}")
    if not (np.isfinite(smoothing) and smoothing >= 0):
        raise CurrentError(f"smoothing: must be a finite number ≥ 0, got {smoothing!r}")
    ks, dt = _even_snapshots(src, snapshots, blocks)
    L = float(src.box[a_ax])
    section = float(np.prod(src.box)) / L
    amp, mass_matrix = _profile_amplitudes(src, ks, a_ax, comps, modes, periodic)
    est = _profile_estimate(amp, mass_matrix, dt, L, section, modes, periodic, rows, blocks, cut, smoothing,
                            mirror, bool(extrapolate), src.name)
    eta, eta_err, avg_kernel, centre, width = (est[x] for x in ("eta", "eta_err", "kernel", "centre", "width"))
    outside = est["outside"]
    eta_mode, mode_err, yg, edges, lag = (est[x] for x in ("eta_mode", "mode_err", "y", "edges", "lag"))
    unit_eta = registry.units(registry.VARIABLES["eta_box"], d)
    ax_name = AXES[a_ax]
    fn = [f"cos {n}" for n in range(1, modes + 1)] if not periodic else \
        [f"{w} {n}" for n in range(1, modes + 1) for w in ("cos", "sin")]
    return xr.Dataset(
        {
            "eta_profile": xr.DataArray(eta, dims=("row",), attrs={
                "units": unit_eta, "long_name": f"shear viscosity averaged over each row's kernel (profile along {ax_name})"}),
            "eta_profile_error": xr.DataArray(eta_err, dims=("row",), attrs={
                "units": unit_eta, "long_name": "jackknife error of eta_profile (blocks of time origins)"}),
            "averaging_kernel": xr.DataArray(avg_kernel, dims=("row", "position"), attrs={
                "units": "1/diameter", "long_name": "the window each row's eta averages over (unit integral)"}),
            "kernel_centre": xr.DataArray(centre, dims=("row",), attrs={
                "units": "diameter", "long_name": "peak of the averaging kernel"}),
            "kernel_width": xr.DataArray(width, dims=("row",), attrs={
                "units": "diameter", "long_name": "full width at half maximum of the averaging kernel's main lobe"}),
            "kernel_outside": xr.DataArray(outside, dims=("row",), attrs={
                "units": "1", "long_name": "fraction of the kernel's weight |A| farther than its width from its peak"}),
            "eta_mode": xr.DataArray(eta_mode, dims=("function",), attrs={
                "units": unit_eta, "long_name": "each mode's eta, averaged over the profile with weight phi_n'^2"}),
            "eta_mode_error": xr.DataArray(mode_err, dims=("function",), attrs={
                "units": unit_eta, "long_name": "jackknife error of eta_mode"}),
        },
        coords={
            "row": ("row", 0.5 * (edges[:-1] + edges[1:]), {"units": "diameter", "long_name": f"row centre ({ax_name})"}),
            "row_bounds": (("row", "bound"), np.stack([edges[:-1], edges[1:]], 1), {"units": "diameter"}),
            "position": ("position", yg, {"units": "diameter", "long_name": f"position across the profile ({ax_name})"}),
            "function": ("function", fn, {"long_name": "mode"}),
            "k": ("function", est["k"], {"units": "1/diameter", "long_name": "wave number"}),
        },
        attrs={"axis": ax_name, "momentum": ",".join(AXES[b] for b in comps), "modes": modes, "cut": cut,
               "correlation_time": lag * dt, "smoothing": smoothing,
               "extrapolate": int(bool(extrapolate)), "xi2": est["xi2"], "xi2_error": est["xi2_err"],
               "mirror": int(mirror), "blocks": blocks,
               "snapshots_used": ks.size, "snapshot_interval": dt,
               "method": "docs/pressure.md, Viscosity profile"},
    )
