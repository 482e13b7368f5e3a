"""Transport coefficients from time series: autocorrelations, Green–Kubo, Einstein–Helfand,
and the hard-disc/hard-sphere equations of state (docs/pressure.md, "Viscosity").

These functions work on plain arrays (time along ``axis``) and know nothing of cells or
runs; :func:`granpost.coarse.derived` applies them to the coarse-grained stresses.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["autocov_fft", "autocorr_thesis_unbiased", "autocorr_thesis_biased", "green_kubo",
           "einstein_helfand", "henderson", "carnahan_starling", "enskog_viscosity",
           "running_green_kubo", "thesis_correlations"]


#: series transformed together by :func:`_lagged_sums`, at the least (about 2.5 MB of spectra at
#: 10^4 steps)
LAG_BLOCK = 16
#: bytes of spectra a block of :func:`_lagged_sums` may grow to beyond :data:`LAG_BLOCK` series:
#: short series go many at a time (20 intervals of 16^3 cells in one call instead of 256)
LAG_BLOCK_BYTES = 1 << 21


def _lagged_sums(y):
    """``S(τ) = Σ_{v < N-τ} y_v y_{v+τ}`` along axis 0, by zero-padded FFT.

    The padding is the shortest fast length (factors 2, 3, 5) of at least ``2N - 1``, enough
    for no lag to wrap around, and the transforms run along contiguous rows (each series
    copied once into a row): 2.5 times faster than a power of two along axis 0 for 10^4 steps
    of 361 cells, the same sums to round-off (8e-16 of their largest).

    :data:`LAG_BLOCK` series at a time, or as many as :data:`LAG_BLOCK_BYTES` of spectra hold,
    each block's spectra a few MB: the whole set at once
    made four temporaries of 30-60 MB, which a fresh process (a workflow job) maps and faults
    in, huge page by huge page with compaction: 1.0 s of system time of the 1.3 s the thesis's
    long run spent here.  Blocks give the same sums to round-off (9e-16 of the largest: the FFT's
    vector code takes the rows of a block in groups), docs/fields.md, "Stop 36"."""
    from scipy.fft import next_fast_len

    n = y.shape[0]
    m = next_fast_len(max(2 * n - 1, 1), real=True)
    series = y.reshape(n, math.prod(y.shape[1:]))  # (steps, series); also for none of either
    out = np.empty(series.shape)
    block = max(LAG_BLOCK, LAG_BLOCK_BYTES // (16 * (m // 2 + 1)))  # complex128 spectra of m // 2 + 1
    for a in range(0, series.shape[1], block):
        rows = np.ascontiguousarray(series[:, a:a + block].T)
        f = np.fft.rfft(rows, n=m, axis=-1)
        out[:, a:a + block] = np.fft.irfft(f * np.conj(f), n=m, axis=-1)[:, :n].T
    return out.reshape(y.shape)


def _pairs(n, ndim):
    """Each lag's number of pairs, ``N - τ``, shaped to divide sums of ``ndim`` dimensions."""
    return (n - np.arange(n)).reshape((n,) + (1,) * (ndim - 1))


def _per_pair(s, n, ndim):
    """Divide each lag's sum by its number of pairs, ``N - τ``."""
    return s / _pairs(n, ndim)


def autocov_fft(x, axis: int = 0) -> np.ndarray:
    """Mean-subtracted autocovariance by FFT.

    Parameters
    ----------
    x : array_like
        Series, time along ``axis`` (any other axes are independent series).
    axis : int
        The time axis.

    Returns
    -------
    numpy.ndarray
        ``C(τ) = (1/(N-τ)) Σ_v (x_v - x̄)(x_{v+τ} - x̄)``, same shape as ``x``.
    """
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    c = _per_pair(_lagged_sums(x - x.mean(axis=0)), x.shape[0], x.ndim)
    return np.moveaxis(c, 0, axis)


def autocorr_thesis_unbiased(x, axis: int = 0) -> np.ndarray:
    """The thesis's "unbiased" correlation (3.27), no mean subtracted, by FFT.

    Parameters
    ----------
    x : array_like
        Series, time along ``axis``.
    axis : int
        The time axis.

    Returns
    -------
    numpy.ndarray
        ``C(τ) = (1/(N-τ)) Σ_v P(v) P(v+τ)``, same shape as ``x``.
    """
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    c = _per_pair(_lagged_sums(x), x.shape[0], x.ndim)
    return np.moveaxis(c, 0, axis)


def autocorr_thesis_biased(x, axis: int = 0) -> np.ndarray:
    """The thesis's "biased" normalised correlation (3.28).

    Parameters
    ----------
    x : array_like
        Series, time along ``axis``.
    axis : int
        The time axis.

    Returns
    -------
    numpy.ndarray
        Mean-subtracted lagged sums divided by ``N`` and by the variance (a correlation
        coefficient, 1 at lag 0), same shape as ``x``.
    """
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    c = _lagged_sums(x - x.mean(axis=0)) / x.shape[0]
    var = c[0]
    c = c / np.where(var > 0, var, 1.0)
    return np.moveaxis(c, 0, axis)


def thesis_correlations(x) -> dict[str, np.ndarray]:
    """The three correlations of one set of series, the mean-subtracted lagged sums that two
    of them share computed once (two FFTs instead of three).

    Parameters
    ----------
    x : array_like
        Series, time along axis 0 (any other axes are independent series).

    Returns
    -------
    dict of numpy.ndarray
        ``"unbiased"``, ``"biased"`` and ``"covariance"``: :func:`autocorr_thesis_unbiased`,
        :func:`autocorr_thesis_biased` and :func:`autocov_fft` of ``x``, to the bit as each
        computes it.
    """
    x = np.asarray(x, float)
    n = x.shape[0]
    pairs = _pairs(n, x.ndim)
    unbiased = _lagged_sums(x)
    unbiased /= pairs  # in place: the values of _per_pair, one fresh array fewer
    centred = _lagged_sums(x - x.mean(axis=0))
    covariance = centred / pairs
    biased = centred
    biased /= n
    biased /= np.where(biased[0] > 0, biased[0], 1.0)
    return {"unbiased": unbiased, "biased": biased, "covariance": covariance}


def green_kubo(c, dt: float, kappa: float = 0.5, half_first: bool = False) -> np.ndarray:
    """Green–Kubo time integral of a correlation (thesis 3.25–3.26).

    Parameters
    ----------
    c : numpy.ndarray
        Correlation, lag along axis 0.
    dt : float
        Lag spacing (time).
    kappa : float
        Fraction of the series' length integrated over (the thesis's κ).
    half_first : bool
        Weight 1/2 at lag 0 (the trapezoidal rule).

    Returns
    -------
    numpy.ndarray
        ``Σ_{τ=0}^{κ N} C(τ) Δt``, the lag axis removed.
    """
    n = c.shape[0]
    m = int(kappa * n)
    s = c[: m + 1].sum(axis=0)
    if half_first:
        s = s - 0.5 * c[0]
    return s * dt


def running_green_kubo(series, dt: float, volume: float, T: float) -> np.ndarray:
    """The Green–Kubo viscosity integrated up to each lag, averaged over independent series.

    For interval means ``σ_n`` of a stress over a volume ``V`` (one series per cell),
    ``η(τ_m) = (V Δt / T) [C(0)/2 + Σ_{τ=1}^{m} C(τ)]`` with ``C`` the mean-subtracted
    autocovariance (:func:`autocov_fft`): the exact discrete form of the integral
    (docs/pressure.md), up to the lag ``τ_m = m Δt``. It rises to the viscosity over the stress's
    correlation time; where momentum leaves the volume (a cell smaller than the box) it then
    falls, and the mean subtraction alone takes the sum over every lag to zero.

    Parameters
    ----------
    series : array_like, shape (n,) or (n, k)
        Interval means, time along axis 0 (``k`` independent series, averaged).
    dt : float
        Interval length.
    volume : float
        The volume each series is the mean over.
    T : float
        Temperature (``k_B T``).

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``η`` at lags ``0, Δt, 2Δt, ...``.
    """
    x = np.asarray(series, float)
    if x.ndim == 1:
        x = x[:, None]
    c = autocov_fft(x.reshape(x.shape[0], -1)).mean(axis=1)
    return volume * dt / T * (np.cumsum(c) - 0.5 * c[0])


def einstein_helfand(A, dt: float, volume: float, T: float, window) -> tuple[float, np.ndarray, np.ndarray]:
    """Shear viscosity of the whole box from the exactly integrated stress (docs/pressure.md).

    With ``G(t) = Σ_{n < t/dt} A_n`` (each symmetrised off-diagonal component),
    ``η = (1/(2 V T)) d⟨[G(t0 + t) - G(t0)]²⟩/dt``: the mean square displacement is
    averaged over every time origin and the independent off-diagonal components, and
    its slope is fitted over the lags in ``window`` (the derivative, not MSD/t, so
    that the short-time offset does not bias it).

    Parameters
    ----------
    A : numpy.ndarray, shape (n, d, d)
        ``∫`` over interval ``n`` of the box's total stress times its volume
        (``Σ m v_α v_β dt + Σ_coll Δp_α r_β``).
    dt : float
        Interval length.
    volume : float
        Box area (2D) or volume (3D).
    T : float
        Temperature (``k_B T``).
    window : (float, float)
        Lags, in time units, over which the slope is fitted.

    Returns
    -------
    eta : float
    lags : numpy.ndarray
        Lag times.
    msd : numpy.ndarray
        ``⟨ΔG²⟩ / (2 V T)`` at each lag.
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
    """Henderson's hard-disc equation of state ``p/(nT) = (1 + φ²/8)/(1 - φ)²``.

    Parameters
    ----------
    phi : float or array_like
        Packing fraction.

    Returns
    -------
    float or array_like
        The compressibility factor, like ``phi``.
    """
    return (1 + phi**2 / 8) / (1 - phi) ** 2


def carnahan_starling(phi):
    """Carnahan–Starling hard-sphere equation of state ``(1 + φ + φ² - φ³)/(1 - φ)³``.

    Parameters
    ----------
    phi : float or array_like
        Packing fraction.

    Returns
    -------
    float or array_like
        The compressibility factor, like ``phi``.
    """
    return (1 + phi + phi**2 - phi**3) / (1 - phi) ** 3


def enskog_viscosity(phi, T, mass: float = 1.0, diameter: float = 1.0, dimension: int = 2):
    """Enskog's shear viscosity of elastic hard discs or spheres (docs/pressure.md, "Viscosity").

    2D (Gass, J. Chem. Phys. 54, 1898 (1971)): ``η_0 [1/χ + 2φ + (1 + 8/π) φ² χ]`` with
    ``η_0 = (1/(2σ)) sqrt(m T/π)`` and Henderson's contact value ``χ = (1 - 7φ/16)/(1 - φ)²``;
    3D (Chapman & Cowling, §16.41): ``η_0 [1/χ + (4/5)(4φ) + 0.7614 (4φ)² χ]`` with
    ``η_0 = (5/(16σ²)) sqrt(m T/π)`` and Carnahan–Starling's ``χ = (1 - φ/2)/(1 - φ)³``; both
    in the first Sonine approximation (the higher ones add 1.6 % in 3D).

    Parameters
    ----------
    phi, T : float, array_like or xarray.DataArray
        Packing fraction and temperature (``k_B T``), broadcast together.
    mass, diameter : float
    dimension : int

    Returns
    -------
    float, numpy.ndarray or xarray.DataArray
    """
    labelled = hasattr(phi, "dims") or hasattr(T, "dims")  # xarray objects keep their coordinates
    if not labelled:
        phi = np.asarray(phi, float)
        T = np.asarray(T, float)
    if dimension == 2:
        eta0 = 1.0 / (2.0 * diameter) * np.sqrt(mass * T / math.pi)
        chi = (1 - 7 * phi / 16) / (1 - phi) ** 2
        out = eta0 * (1 / chi + 2 * phi + (1 + 8 / math.pi) * phi**2 * chi)
    elif dimension == 3:
        eta0 = 5.0 / (16.0 * diameter**2) * np.sqrt(mass * T / math.pi)
        chi = (1 - phi / 2) / (1 - phi) ** 3
        b = 4 * phi
        out = eta0 * (1 / chi + 0.8 * b + 0.7614 * b * b * chi)
    else:
        raise ValueError(f"dimension: must be 2 or 3, got {dimension!r}")
    return out if labelled or out.ndim else out[()]
