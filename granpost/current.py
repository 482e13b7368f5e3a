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

__all__ = ["transverse_current_viscosity", "CurrentError"]

AXES = "xyz"


class CurrentError(ValueError):
    """A bad argument to :func:`transverse_current_viscosity` (the message names it)."""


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


def _fit(k2: np.ndarray, eta_k: np.ndarray, error: np.ndarray) -> float:
    """``η_0``: the apparent viscosities of the modes extrapolated to ``k → 0`` with
    ``η(k) = η_0 / (1 + ξ² k²)``, a straight line ``1/η = 1/η_0 + (ξ²/η_0) k²`` fitted with each
    mode weighted by its inverse variance."""
    ok = np.isfinite(eta_k) & np.isfinite(error) & (error > 0) & (eta_k > 0)
    if ok.sum() < 2:
        return math.nan
    inv, inv_err = 1.0 / eta_k[ok], error[ok] / eta_k[ok] ** 2
    return float(1.0 / np.polyfit(k2[ok], inv, 1, w=1.0 / inv_err)[1])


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
    walls = src.run.scene.walls if src.run is not None else None

    def smooth(a):
        if walls is None:  # a third-party trajectory does not say: smooth walls, as LAMMPS's wall/gran without friction
            return True
        faces = [walls.get(f"{AXES[a]}_{side}") for side in ("low", "high")]
        return all(w is not None and w.tangential == "keep" for w in faces)

    pairs = [(a, b) for b in range(d) if src.periodic[b] for a in range(d)
             if a != b and (src.periodic[a] or smooth(a))]
    if not pairs:
        raise CurrentError(f"{src.name}: no transverse current: it needs a periodic axis for the momentum "
                           f"and another axis, periodic or between smooth walls, for the wave "
                           f"(periodic = {src.periodic})")
    # the longest waves: the axis (or axes) of the longest period, 2 L across walls
    span = {a: float(src.box[a]) * (1.0 if src.periodic[a] else 2.0) for a, _ in pairs}
    longest = max(span.values())
    pairs = [(a, b) for a, b in pairs if span[a] == longest]
    k = 2.0 * math.pi * modes / longest
    ks = np.arange(len(src.times))[snapshots if snapshots is not None else slice(None)]
    if ks.size // blocks < 8:
        raise CurrentError(f"blocks: need blocks of at least 8 snapshots, got {blocks} blocks of {ks.size} snapshots")
    times = np.asarray(src.times)[ks]
    dt = float(np.diff(times).mean())
    if not np.allclose(np.diff(times), dt, rtol=1e-6, atol=1e-12):
        raise CurrentError(f"{src.name}: snapshots are not evenly spaced in time")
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

    def jack_err(samples):
        x = np.asarray(samples, float)
        good = np.isfinite(x).all(axis=tuple(range(1, x.ndim))) if x.ndim > 1 else np.isfinite(x)
        x = x[good]
        if len(x) < 2:
            return np.full(x.shape[1:], math.nan) if x.ndim > 1 else math.nan
        B = len(x)
        return np.sqrt((B - 1) / B * ((x - x.mean(0)) ** 2).sum(0))

    rate = rates(c_all)
    rate_j = np.array([rates(c) for c in c_jack])
    eta_k = rho * rate / (k * k)
    eta_k_j = rho * rate_j / (k * k)
    rate_err = np.array([jack_err(rate_j[:, m]) for m in range(modes.size)])
    eta_k_err = np.array([jack_err(eta_k_j[:, m]) for m in range(modes.size)])
    eta0 = _fit(k * k, eta_k, eta_k_err)
    eta0_err = float(jack_err([_fit(k * k, e, eta_k_err) for e in eta_k_j]))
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
