"""The static structure factor with the point and the volume (Heaviside) kernel (thesis appendix C;
docs/physics.md §8).

``S^δ(k) = (1/N) <|Σ_j exp(-i k·r_j)|²>`` over snapshots (and its connected part, less
``|<Σ_j exp(-i k·r_j)>|²/N``, for a system with a mean profile), and with each grain's mass spread
over its disc or sphere ``S^Θ(k) = (1/N) <|Σ_j G(k R_j) exp(-i k·r_j)|²>``, where ``G`` is the
Fourier transform of a uniform disc or ball normalised to 1 at ``k = 0``:
``G_2D(x) = 2 J_1(x)/x``, ``G_3D(x) = 3 (sin x - x cos x)/x³`` (C.5, C.15). For equal radii
``S^Θ = G(kR)² S^δ``. The allowed wave vectors are ``k = 2π n/L`` along a periodic axis
(``n`` any integer) and ``k = π m/L`` across walls (``m >= 0``, C.21).

The sum over grains factorises per axis: ``exp(-i k·r) = Π_a exp(-i k_a r_a)``, so the amplitude
on the whole lattice of wave vectors is a product of per-axis phase tables (a matrix product in
2D), computed with BLAS, for all grains of one radius at once.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

__all__ = ["kernel_transform", "wavevector_axes", "structure_factor", "draw_structure", "StructureError"]


class StructureError(ValueError):
    """A bad argument to :func:`structure_factor` (the message names it)."""


def kernel_transform(x, dimension: int) -> np.ndarray:
    """``G_d(x)``, the Fourier transform of a uniform disc (d = 2) or ball (d = 3) of radius ``R``
    at ``x = k R``, normalised to ``G(0) = 1`` (C.5, C.15).

    Near 0 the Taylor series (``1 - x²/8 + x⁴/192`` in 2D, ``1 - x²/10 + x⁴/280`` in 3D) replaces
    the closed form, whose ``sin x - x cos x`` loses every digit there."""
    from scipy.special import j1

    x = np.abs(np.asarray(x, dtype=np.float64))
    small = x < 1e-2
    xs = np.where(small, 1.0, x)  # no division by 0 in the branch not taken
    if dimension == 2:
        out = np.where(small, 1 - x**2 / 8 + x**4 / 192, 2.0 * j1(xs) / xs)
    elif dimension == 3:
        out = np.where(small, 1 - x**2 / 10 + x**4 / 280, 3.0 * (np.sin(xs) - xs * np.cos(xs)) / xs**3)
    else:
        raise StructureError(f"dimension: must be 2 or 3, got {dimension!r}")
    return out


def wavevector_axes(box, periodic, kmax: float) -> list[np.ndarray]:
    """The allowed wave numbers per axis up to ``kmax``: ``2π n/L``, ``n`` in ``[-n_max, n_max]``
    along a periodic axis; ``π m/L``, ``m`` in ``[0, m_max]`` across walls (C.21)."""
    if not (np.isfinite(kmax) and kmax > 0):
        raise StructureError(f"kmax: must be a positive number, got {kmax!r}")
    axes = []
    for L, p in zip(box, periodic):
        step = (2.0 if p else 1.0) * math.pi / float(L)
        m = int(math.floor(kmax / step + 1e-12))
        axes.append(step * (np.arange(-m, m + 1) if p else np.arange(0, m + 1)))
    return axes


def _amplitudes(pos: np.ndarray, axes: list[np.ndarray]) -> np.ndarray:
    """``Σ_j exp(-i k·r_j)`` on the lattice of ``axes`` for each frame: ``pos`` (F, n, d) ->
    (F, n_x, n_y[, n_z]) complex."""
    tables = [np.exp(-1j * k[None, :, None] * pos[:, None, :, a]) for a, k in enumerate(axes)]  # (F, n_a, n)
    if len(axes) == 2:
        return tables[0] @ np.swapaxes(tables[1], 1, 2)
    ex, ey, ez = tables
    out = np.empty((pos.shape[0], len(axes[0]), len(axes[1]), len(axes[2])), np.complex128)
    for c in range(len(axes[2])):
        out[..., c] = (ex * ez[:, c:c + 1, :]) @ np.swapaxes(ey, 1, 2)
    return out


def structure_factor(run, kmax: float = 2 * math.pi, *, snapshots: slice | None = None, bins=None,
                     block: int = 64, progress: bool = False, **options) -> xr.Dataset:
    """Static structure factor with the point and the volume kernel.

    Parameters
    ----------
    run : path, granpost.io.Run or MDAnalysis.Universe
        What :func:`granpost.coarse_grain` reads (a run file, a LAMMPS dump, a Universe; the
        ``options`` as there: ``dimension``, ``box``, ``periodic``, ``diameter``, ``mass``, ``dt``).
    kmax : float
        The largest ``|k|`` (default ``2π``: one wavelength per diameter of 1).
    snapshots : slice, optional
        Snapshot indices to average over (default all).
    bins : int or array, optional
        Shells of ``|k|`` for the radial averages: edges, or a count (default: shells as wide
        as the smallest lattice spacing, from 0 to ``kmax``).
    block : int
        Snapshots per batch.
    progress : bool
        Show a progress bar (silent when not on a terminal).

    Returns
    -------
    xarray.Dataset
        ``S_point`` and ``S_volume`` on the lattice of allowed wave vectors (dims ``k_x``,
        ``k_y`` [, ``k_z``]; the ``k = 0`` entry is the mean of ``N``, not a structure factor,
        and is set to NaN); ``S_point_connected``, ``S_volume_connected``, the same less
        ``|<ρ_k>|²/N``, the part of a mean profile (walls, gravity: it dominates the small ``k``
        across walls); their shell averages ``S_*_shell`` over
        ``k`` (with ``vectors``, the wave vectors per shell, and ``k_mean``), and ``G``, the
        kernel transform at each shell's ``k_mean`` for the mean radius.
    """
    from tqdm.auto import tqdm

    from .coarse.source import open_source

    src = open_source(run, **options)
    d = src.dimension
    axes = wavevector_axes(src.box, src.periodic, kmax)
    n_frames = len(src.times)
    ks = np.arange(n_frames)[snapshots if snapshots is not None else slice(None)]
    if ks.size == 0:
        raise StructureError(f"snapshots: {snapshots!r} selects no snapshot of the {n_frames}")
    if not (isinstance(block, (int, np.integer)) and block >= 1):
        raise StructureError(f"block: must be a positive whole number, got {block!r}")
    grids = np.meshgrid(*axes, indexing="ij")
    kmod = np.sqrt(sum(g * g for g in grids))
    radii, group = np.unique(src.radius, return_inverse=True)
    weights = [kernel_transform(kmod * R, d) for R in radii]
    s_point = np.zeros(kmod.shape)
    s_volume = np.zeros(kmod.shape)
    mean_point = np.zeros(kmod.shape, np.complex128)  # <Σ_j e^{-ik.r_j}>: the mean profile's transform
    mean_volume = np.zeros(kmod.shape, np.complex128)
    n = src.n
    bar = tqdm(total=ks.size, desc=f"{src.name} S(k)", unit="snapshot", disable=None if progress else True)
    try:
        for b0 in range(0, ks.size, block):
            pos, _ = src.block(ks[b0:b0 + block])
            total = np.zeros((pos.shape[0],) + kmod.shape, np.complex128)
            smeared = np.zeros_like(total)
            for g, w in enumerate(weights):
                a = _amplitudes(pos[:, group == g] if len(radii) > 1 else pos, axes)
                total += a
                smeared += w * a
            s_point += (np.abs(total) ** 2).sum(0)
            s_volume += (np.abs(smeared) ** 2).sum(0)
            mean_point += total.sum(0)
            mean_volume += smeared.sum(0)
            bar.update(pos.shape[0])
    finally:
        bar.close()
    s_point /= n * ks.size
    s_volume /= n * ks.size
    mean_point /= ks.size
    mean_volume /= ks.size
    c_point = s_point - np.abs(mean_point) ** 2 / n
    c_volume = s_volume - np.abs(mean_volume) ** 2 / n
    origin = tuple(int(np.argmin(np.abs(k))) for k in axes)
    for arr in (s_point, s_volume, c_point, c_volume):
        arr[origin] = np.nan
    # shells of |k|
    dk = min(float(np.diff(k).min()) for k in axes if len(k) > 1) if any(len(k) > 1 for k in axes) else kmax
    if bins is None:
        edges = np.arange(0.0, kmax + dk, dk)
    elif np.ndim(bins) == 0:
        edges = np.linspace(0.0, kmax, int(bins) + 1)
    else:
        edges = np.asarray(bins, np.float64)
    inside = (kmod > 0) & (kmod <= kmax)
    idx = np.digitize(kmod[inside], edges) - 1
    nb = len(edges) - 1
    ok = (idx >= 0) & (idx < nb)
    counts = np.bincount(idx[ok], minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        shell = {name: np.bincount(idx[ok], weights=arr[inside][ok], minlength=nb) / counts
                 for name, arr in (("S_point_shell", s_point), ("S_volume_shell", s_volume),
                                   ("S_point_connected_shell", c_point), ("S_volume_connected_shell", c_volume))}
        k_mean = np.bincount(idx[ok], weights=kmod[inside][ok], minlength=nb) / counts
    mean_radius = float(src.radius.mean())
    dims = ("k_x", "k_y", "k_z")[:d]
    unit = "sigma-1"
    coords = {dim: (dim, k, {"long_name": f"wave number along {dim[-1]} "
                             f"({'2 pi n / L' if p else 'pi m / L (walls)'})", "units": unit})
              for dim, k, p in zip(dims, axes, src.periodic)}
    coords["k"] = ("k", 0.5 * (edges[:-1] + edges[1:]), {"long_name": "shell centre |k|", "units": unit})
    ds = xr.Dataset({
        "S_point": (dims, s_point, {"long_name": "structure factor, point kernel: (1/N)<|sum_j exp(-i k.r_j)|^2>",
                                    "units": "1"}),
        "S_volume": (dims, s_volume, {"long_name": "structure factor, volume kernel: "
                                      "(1/N)<|sum_j G(k R_j) exp(-i k.r_j)|^2>", "units": "1"}),
        "S_point_connected": (dims, c_point, {"long_name": "connected structure factor, point kernel: "
                                              "(1/N)(<|rho_k|^2> - |<rho_k>|^2), the mean profile's part removed",
                                              "units": "1"}),
        "S_volume_connected": (dims, c_volume, {"long_name": "connected structure factor, volume kernel",
                                                "units": "1"}),
        "S_point_connected_shell": ("k", shell["S_point_connected_shell"],
                                    {"long_name": "S_point_connected averaged over the shell's wave vectors",
                                     "units": "1"}),
        "S_volume_connected_shell": ("k", shell["S_volume_connected_shell"],
                                     {"long_name": "S_volume_connected averaged over the shell's wave vectors",
                                      "units": "1"}),
        "S_point_shell": ("k", shell["S_point_shell"], {"long_name": "S_point averaged over the shell's wave vectors",
                                                        "units": "1"}),
        "S_volume_shell": ("k", shell["S_volume_shell"], {"long_name": "S_volume averaged over the shell's wave "
                                                          "vectors", "units": "1"}),
        "k_mean": ("k", k_mean, {"long_name": "mean |k| of the shell's wave vectors", "units": unit}),
        "vectors": ("k", counts, {"long_name": "allowed wave vectors in the shell", "units": "1"}),
        "G": ("k", kernel_transform(k_mean * mean_radius, d),
              {"long_name": f"G_{d}D(k R) at the shell's mean |k|, R the mean radius", "units": "1"}),
    }, coords=coords)
    ds.attrs.update(title=f"granpost structure factor of {src.name}", dimension=d, snapshots=int(ks.size),
                    particles=n, mean_radius=mean_radius, kmax=float(kmax),
                    references="thesis appendix C (C.5, C.15, C.21); docs/physics.md §8",
                    units="reduced: diameter, grain mass, k_B T_ref")
    return ds


def draw_structure(datasets: dict, png):
    """One panel per system (``{title: dataset of structure_factor}``): the connected S(k) shell
    averages with the point and the volume kernel, and ``G(kR)² S^δ`` for equal radii."""
    from pathlib import Path

    from .figures.draw import _save, _subplots

    n = len(datasets)
    fig, axes = _subplots(1, n, figsize=(5.5 * n, 4), squeeze=False)
    joined = {}
    for ax, (tag, (title, ds)) in zip(axes[0], zip("abcdef", datasets.items())):
        k = ds.k_mean.values
        ok = np.isfinite(k)
        ax.plot(k[ok], ds.S_point_connected_shell.values[ok], label="S^delta (point kernel)")
        ax.plot(k[ok], ds.S_volume_connected_shell.values[ok], label="S^Theta (volume kernel)")
        ax.plot(k[ok], (ds.G.values ** 2 * ds.S_point_connected_shell.values)[ok], ":", color="k", lw=0.9,
                label="G(kR)^2 S^delta")
        ax.axhline(1.0, color="0.6", lw=0.6)
        # log scale: the volume kernel's G(kR)^2 takes S two decades down past the first peak
        ax.set_yscale("log", nonpositive="mask")
        ax.set(xlabel="|k| (1/diameter)", ylabel="S(k), connected", title=f"({tag}) {title}")
        ax.legend(fontsize=7)
        for name in ("S_point_connected_shell", "S_volume_connected_shell", "k_mean", "G", "vectors"):
            joined[f"{name}_{tag}"] = (f"k_{tag}", ds[name].values, ds[name].attrs)
    data = xr.Dataset(joined)
    data.attrs["systems"] = "; ".join(f"({t}) {title}" for t, title in zip("abcdef", datasets))
    caption = ("Static structure factor, connected part, averaged over shells of |k| on the allowed wave vectors "
               "(2 pi n/L along periodic axes, pi m/L across walls, C.21), with the point and the volume kernel: "
               + data.attrs["systems"] + ".")
    _save(fig, Path(png), data, caption, "Structure factor, point and volume kernel")
    return Path(png)
