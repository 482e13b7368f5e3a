"""Quantities derived from a coarse-grained Dataset: scalar pressures, the equation-of-state
comparison, the heat flux about the mean flow and the viscosities (docs/pressure.md;
thesis 3.13, 3.15, 3.23–3.28, 4.19–4.21), and the thesis's error measures (4.7–4.9).

They are computed from the Dataset alone, so they are the same after
:func:`granpost.combine` as for a whole run.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import xarray as xr

from .. import transport
from .._kernels import flow
from . import registry
from .errors import CoarseGrainError

__all__ = ["BLOCK_BYTES", "derived", "derived_blocks", "error_measures"]

AXES = "xyz"


def _diag(t, d):
    return sum(t.isel(component=a, component2=a) for a in range(d))


def _gradient(u, axis_dim, h, periodic):
    """Centred differences of ``u`` along a cell dimension (periodic: wrapped; else one-sided at the ends)."""
    if periodic:
        return (u.roll({axis_dim: -1}, roll_coords=False) - u.roll({axis_dim: 1}, roll_coords=False)) / (2 * h)
    ax = u.get_axis_num(axis_dim)
    if u.sizes[axis_dim] < 2:
        return xr.zeros_like(u)
    return u.copy(data=np.gradient(u.values, h, axis=ax))


def _per_cell(da, dims):
    """``da``'s values laid out as ``dims``, the cell dimensions in one (contiguous)."""
    v = np.ascontiguousarray(da.transpose(*dims).values)
    cells = [k for k, x in enumerate(dims) if x.startswith("cell_")]
    return v.reshape(v.shape[: cells[0]] + (math.prod(v.shape[cells[0]: cells[-1] + 1]),) + v.shape[cells[-1] + 1:])


def _about_flow(F, U, g, M):
    """``F - U g - g U + M U U`` per interval and cell (the flux ``F`` about the cell's time-mean
    velocity ``U``; ``g`` the momentum, ``M`` the mass densities), as a DataArray laid out as
    ``F``: :func:`granpost._kernels.flow.stress_about_flow`, the same bits as the xarray
    expression ``F - U*g2 - g*U2 + M*U*U2`` in a tenth of its time."""
    out = np.empty(F.shape)
    flow.stress_about_flow(_per_cell(F, F.dims), _per_cell(U, (*F.dims[1:-2], "component")),
                           _per_cell(g, F.dims[:-1]), _per_cell(M, F.dims[:-2]),
                           out.reshape((F.shape[0], math.prod(F.shape[1:-2])) + F.shape[-2:]))
    return xr.DataArray(out, dims=F.dims, coords=F.coords)


#: bytes of float64 in a block of the derived step over a file: the per-interval variables are
#: computed and written a block of intervals at a time (the per-snapshot time means a block of
#: snapshots), the widest variable of a block, a stress tensor per cell, about this size.  The
#: step then holds a few blocks and the stress series the viscosities need, not every
#: per-interval variable whole (a long run on many cells would not fit in memory), and reuses
#: its memory from block to block (docs/fields.md, "Several cores")
BLOCK_BYTES = 1 << 24


def _blocks(ds: xr.Dataset, dim: str, names, block_bytes: float) -> list[slice]:
    """Consecutive slices covering ``dim``, of about ``block_bytes`` of float64 of the widest of
    the variables ``names`` (present in ``ds``); one slice when ``block_bytes`` is infinite."""
    n = ds.sizes.get(dim, 0)
    if n == 0:
        return []
    if math.isinf(block_bytes):
        return [slice(0, n)]
    widest = max((ds[k].size // n for k in names if k in ds.variables and dim in ds[k].dims), default=1)
    rows = max(1, int(block_bytes) // (8 * max(widest, 1)))
    return [slice(a, min(a + rows, n)) for a in range(0, n, rows)]


def _snapshot_kinetic_pressure(ds, d, Ac, out, meta, block_bytes):
    """``<Σ δ (v - U)(v - U) I>/A_c`` from the snapshots alone (any trajectory): the trapezoid
    time means of the lab-frame flux, the mass and the momentum densities, about the cell's
    time-mean velocity ``U`` (the same trapezoid weights make it the interval mean of
    ``pressure_kinetic_flow`` where the event log gives that), summed a block of snapshots at a
    time."""
    F = ds.sizes["time"]
    if F < 2:
        return
    w = np.ones(F)
    w[0] = w[-1] = 0.5
    w = xr.DataArray(w / w.sum(), dims="time")
    names = ("momentum_flux_kinetic_snapshot", "momentum", "mass")
    flux = g = rho = 0.0
    for sl in _blocks(ds, "time", names, block_bytes):
        # per-snapshot sums over grains, finite in every cell: plain sums (skipna's NaN masks
        # cost as much as the sums on a long run)
        blk, ws = ds[list(names)].isel(time=sl), w.isel(time=sl)
        flux = flux + (blk["momentum_flux_kinetic_snapshot"] * ws).sum("time", skipna=False)
        g = g + (blk["momentum"] * ws).sum("time", skipna=False)
        rho = rho + (blk["mass"] * ws).sum("time", skipna=False)
    g, rho = g / Ac, rho / Ac
    U = ds["velocity_time_mean"]
    U2, g2 = U.rename(component="component2"), g.rename(component="component2")
    kin = (flux - U * g2 - g * U2 + rho * U * U2).transpose(*[x for x in flux.dims])
    out["pressure_kinetic_flow_mean"] = kin.assign_attrs(meta("pressure_kinetic_flow_mean"))
    out["p_kinetic_flow_mean"] = (_diag(kin, d) / d).assign_attrs(meta("p_kinetic_flow_mean"))


def _interval_pressures(blk, d, names, out, meta):
    """The per-interval pressures of a block of intervals ``blk`` (kinetic, about the flow,
    totals and their scalars) into ``out``; returns the collisional tensors of ``names``."""
    # a variable read from a file is read whole (compute) before its diagonal is taken: a
    # lazily read component is a strided read, several times slower than the whole variable
    kin = blk["pressure_kinetic_mean"].compute()
    out["p_kinetic"] = (_diag(kin, d) / d).assign_attrs(meta("p_kinetic"))
    # the kinetic stress about the time-mean flow U of each cell, the one a pressure gauge
    # (and the equation of state) sees: <Σ δ (v - U)(v - U) I>/A_c
    if "momentum_flux_kinetic" in blk and "velocity_time_mean" in blk:
        kin = _about_flow(blk["momentum_flux_kinetic"], blk["velocity_time_mean"], blk["momentum_density_mean"],
                          blk["mass_density_mean"])
        out["pressure_kinetic_flow"] = kin.assign_attrs(meta("pressure_kinetic_flow"))
    colls = {}
    for name in names:
        coll = colls[name] = blk[f"pressure_collisional_{name}"].compute()
        tot = kin + coll
        out[f"pressure_total_{name}"] = tot.assign_attrs(meta(f"pressure_total_{name}"))
        out[f"p_{name}"] = (_diag(tot, d) / d).assign_attrs(meta(f"p_{name}"))
    return colls


def _heat_flux(ds, out, meta):
    # the kinetic heat flux about the cell's time-mean velocity U:
    # Σ δ (|v-U|²/2)(v-U) I = E3 - K U - S·U + (U·P) U + (U²/2) P - (U²/2) M U
    # _kernels.flow.heat_about_flow: the products and sums, in order, of the xarray expression
    # E3 - K*U - SU + UP*U + 0.5*U2*P - 0.5*U2*M*U (the same bits), in one pass; a cell whose
    # U is NaN (never visited) is NaN either way
    E3 = ds["energy_flux_kinetic"]
    cells = E3.dims[1:-1]
    qk = np.empty(E3.shape)
    flow.heat_about_flow(_per_cell(E3, E3.dims), _per_cell(ds["momentum_flux_kinetic"], (*E3.dims, "component2")),
                         _per_cell(ds["velocity_time_mean"], (*cells, "component")),
                         _per_cell(ds["momentum_density_mean"], E3.dims),
                         _per_cell(ds["kinetic_energy_density_mean"], E3.dims[:-1]),
                         _per_cell(ds["mass_density_mean"], E3.dims[:-1]), qk.reshape(E3.shape[0], math.prod(E3.shape[1:-1]), E3.shape[-1]))
    out["heat_flux_kinetic_flow"] = xr.DataArray(qk, dims=E3.dims, coords=E3.coords).assign_attrs(
        meta("heat_flux_kinetic_flow"))
    if "heat_flux_collisional" in ds:
        out["heat_flux_total"] = (out["heat_flux_kinetic_flow"] + ds["heat_flux_collisional"]).assign_attrs(
            meta("heat_flux_total"))


def _pairs(d):
    """The off-diagonal stress components the viscosities read: ``(x, y), (y, x)`` in 2D, all
    six in 3D (7.26)."""
    return ((0, 1), (1, 0)) if d == 2 else ((0, 1), (1, 0), (2, 0), (2, 1), (0, 2), (1, 2))


def _viscosity_of(name, Pm, off, grad, T, cdims, Ac, dt, d, meta):
    """The viscosities from one estimator's total pressure: ``Pm`` its interval mean per cell,
    ``off[a, b]`` its off-diagonal series (``(interval, *cells)`` arrays)."""
    out = {}
    pxx, pyy = Pm.isel(component=0, component2=0), Pm.isel(component=1, component2=1)
    pxy = Pm.isel(component=0, component2=1) + Pm.isel(component=1, component2=0)
    out[f"eta_d1_{name}"] = ((pxx - pyy) / (2 * (grad[1, 1] - grad[0, 0]))).assign_attrs(meta(f"eta_d1_{name}"))
    out[f"eta_d2_{name}"] = (-pxy / (2 * (grad[0, 1] + grad[1, 0]))).assign_attrs(meta(f"eta_d2_{name}"))
    corr = transport.thesis_correlations(0.5 * (off[0, 1] + off[1, 0]))
    for est, half in (("unbiased", False), ("biased", False), ("covariance", True)):
        gk = transport.green_kubo(corr[est], dt, kappa=0.5, half_first=half)
        out[f"eta_gk_{est}_{name}"] = xr.DataArray(Ac / T * gk, dims=cdims, attrs=meta(f"eta_gk_{est}_{name}"))
    if d == 3:
        # 7.26: every off-diagonal component on its own (the box is not isotropic: gravity, plates)
        for a, b in _pairs(d):
            for est, fn, half in (("unbiased", transport.autocorr_thesis_unbiased, False),
                                  ("covariance", transport.autocov_fft, True)):
                gk = transport.green_kubo(fn(off[a, b]), dt, kappa=0.5, half_first=half)
                key = f"eta_gk_component_{est}_{name}_{AXES[a]}{AXES[b]}"
                out[key] = xr.DataArray(Ac / T * gk, dims=cdims, attrs=meta(key))
    return out


def _viscosities(ds, d, h, periodic, Ac, Vg, m, D, totals, out, meta, threads):
    """The viscosities into ``out``; ``totals[name] = (Pm, off)`` as :func:`_viscosity_of` reads
    them, one estimator in a second thread where ``threads`` ≥ 2 (numpy's FFTs release the GIL)."""
    cdims = [f"cell_{AXES[a]}" for a in range(d)]
    u = ds["velocity_time_mean"]
    grad = {}
    for a in range(2):
        for b in range(2):
            grad[a, b] = _gradient(u.isel(component=a), cdims[b], h[b], periodic[b])  # d u_a / d x_b
    T = ds["T2"]
    Tv = T.transpose(*cdims).values
    dt = float((ds["interval_end"] - ds["interval_start"]).mean()) if "interval_end" in ds else 1.0
    jobs = [(name, Pm, off, grad, Tv, cdims, Ac, dt, d, meta) for name, (Pm, off) in totals.items()]
    if threads >= 2 and len(jobs) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1) as pool:
            later = pool.submit(_viscosity_of, *jobs[-1])
            for job in jobs[:-1]:
                out.update(_viscosity_of(*job))
            out.update(later.result())
    else:
        for job in jobs:
            out.update(_viscosity_of(*job))
    if d == 2:
        out["eta_theory"] = (1.0 / (2.0 * D) * np.sqrt(m * T / math.pi)).assign_attrs(meta("eta_theory"))
    else:  # Chapman-Enskog, first order, hard spheres
        out["eta_theory"] = (5.0 / (16.0 * D * D) * np.sqrt(m * T / math.pi)).assign_attrs(meta("eta_theory"))
    if "number_time_mean" in ds:  # Enskog at each cell's time-mean packing fraction and T2
        phi = ds["number_time_mean"] * Vg / Ac
        out["eta_enskog"] = transport.enskog_viscosity(phi, T, m, D, d).assign_attrs(meta("eta_enskog"))
    if "box_stress_integral" in ds and all(periodic):
        A = ds["box_stress_integral"].values
        Tk = float(ds.attrs["kinetic_temperature"])
        n_part = int(ds.attrs["particles"])
        n_coll = float(ds["box_collisions"].sum())
        tau = n_part * dt * A.shape[0] / max(2.0 * n_coll, 1.0)  # mean free time
        window = (5.0 * tau, 20.0 * tau)
        eta, lags, eta_t = transport.einstein_helfand(A, dt, float(ds.attrs["box_volume"]), Tk, window=window)
        out["eta_box"] = xr.DataArray(eta, attrs=dict(meta("eta_box"), mean_free_time=tau, lag_window=list(window)))
        out["helfand_msd"] = xr.DataArray(eta_t, dims=("lag",), coords={"lag": ("lag", lags, {
            "units": "time", "long_name": "lag"})}, attrs=meta("helfand_msd"))


#: the per-interval inputs of :func:`derived_blocks` (its blocks are sized by the widest)
_INTERVAL_INPUTS = ("pressure_kinetic_mean", "momentum_flux_kinetic", "momentum_density_mean", "mass_density_mean",
                    "energy_flux_kinetic", "kinetic_energy_density_mean", "heat_flux_collisional",
                    "pressure_collisional_thesis", "pressure_collisional_ik", "pressure_collisional_ik_volume",
                    "pressure_total_thesis", "pressure_total_ik")


def derived_blocks(ds: xr.Dataset, threads: int = 1,
                   block_bytes: float | None = None) -> Iterator[tuple[slice | None, xr.Dataset]]:
    """The variables :func:`derived` adds: the per-interval ones a block of intervals at a
    time, then the per-cell ones (the equation of state, the snapshot time means, the
    viscosities).

    Each block's values are those of the whole at once (every per-interval variable is
    computed interval by interval); the per-cell means are sums over the blocks, the same to
    round-off.  ``ds`` is read until the last Dataset is yielded, from the thread that
    iterates (each block's inputs once).

    Parameters
    ----------
    ds : xarray.Dataset
        A coarse-grained Dataset (also after :func:`granpost.combine`), in memory or opened
        lazily from a file.
    threads : int
        With 2 or more, a block is computed in a second thread while the caller handles the
        one before (writes it) and the next is read, and the two estimators' viscosities
        (FFTs, in numpy without the GIL) are computed side by side.
    block_bytes : float, optional
        About this many bytes of float64 of the widest per-interval variable in a block
        (default :data:`BLOCK_BYTES`); ``math.inf``: every interval in one block.

    Yields
    ------
    (slice, xarray.Dataset)
        The intervals of a block and its per-interval variables, in order, then
        ``(None, Dataset)`` of the per-cell variables.
    """
    q = ds.attrs.get("quantities", "").split(",")
    d = int(ds.attrs.get("dimension", 2))
    h = [float(x) for x in np.atleast_1d(ds.attrs.get("cell_size", [1.0] * d))]
    Ac = float(np.prod(h))
    periodic = [bool(p) for p in np.atleast_1d(ds.attrs.get("periodic", [0] * d))]
    m = float(ds.attrs.get("mean_grain_mass", 1.0))
    Vg = float(ds.attrs.get("grain_volume", math.pi / 4))
    D = float(ds.attrs.get("grain_diameter", 1.0))
    cdims = [f"cell_{AXES[a]}" for a in range(d)]
    if block_bytes is None:
        block_bytes = BLOCK_BYTES

    def meta(name, **fill):
        return registry.attrs(name, d, **fill)

    has_kin = "pressure_kinetic_mean" in ds
    names = [x for x in ("thesis", "ik", "ik_volume") if has_kin and f"pressure_collisional_{x}" in ds]
    heat = "energy_flux_kinetic" in ds and "velocity_time_mean" in ds
    # the viscosities' estimators: the totals computed here, or those ds has
    visc = "viscosity" in q and "velocity_time_mean" in ds
    viscous = [x for x in ("thesis", "ik") if visc and (x in names or f"pressure_total_{x}" in ds)]
    # the small per-cell inputs, read once (not again for every block)
    small = [k for k in ("velocity_time_mean",) if k in ds.variables]
    base = ds.assign({k: ds[k].load() for k in small})
    n = ds.sizes.get("interval", 0)
    coll_sum, tot_sum, off = {}, {}, {x: {ab: np.empty((n, *(ds.sizes[c] for c in cdims))) for ab in _pairs(d)}
                                       for x in viscous}

    def block(sl, blk):
        out = {}
        colls = _interval_pressures(blk, d, names, out, meta) if has_kin else {}
        for x, coll in colls.items():
            # summed in float64 (a file stores the collisional tensors in float32: summed as
            # stored over 10^4 intervals, their mean was off by 3e-6)
            part = _diag(coll.astype(float, copy=False), d).sum("interval", skipna=False)
            coll_sum[x] = part if x not in coll_sum else coll_sum[x] + part
        for x in viscous:
            tot = out[f"pressure_total_{x}"] if x in names else blk[f"pressure_total_{x}"]
            part = tot.sum("interval", skipna=False)
            tot_sum[x] = part if x not in tot_sum else tot_sum[x] + part
            for a, b in _pairs(d):
                off[x][a, b][sl] = tot.isel(component=a, component2=b).transpose("interval", *cdims).values
        if heat:
            _heat_flux(blk, out, meta)
        return sl, xr.Dataset(out)

    # each block's inputs are read here, once each (the thread the caller writes from: HDF5
    # is called from one thread only); with threads >= 2 a block is computed in a second
    # thread while the caller writes the one before and this thread reads the next
    pool = None
    if threads >= 2:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(1)
    try:
        pending = None
        inputs = [k for k in _INTERVAL_INPUTS if k in ds.variables]
        for sl in _blocks(ds, "interval", _INTERVAL_INPUTS, block_bytes) if has_kin or heat or viscous else []:
            blk = base[[*inputs, *small]].isel(interval=sl).load()
            if pool is None:
                yield block(sl, blk)
                continue
            computing = pool.submit(block, sl, blk)  # one worker: the blocks in order
            if pending is not None:
                yield pending.result()
            pending = computing
        if pending is not None:
            yield pending.result()
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    cells = {}
    if "number_time_mean" in ds and has_kin:
        nd = ds["number_time_mean"] / Ac
        phi = nd * Vg
        ref = transport.henderson(phi) if d == 2 else transport.carnahan_starling(phi)
        cells["eos_reference"] = ref.assign_attrs(meta("eos_reference", eos="Henderson H(phi)" if d == 2
                                                       else "Carnahan-Starling"))
        if "T2" in ds:
            for x in names:
                # p/(n T) = 1 + p_col/(n T): the kinetic part of the equation of state is n T2,
                # the kinetic pressure about the time-mean flow (the thesis's P_kin, 3.16, is
                # taken about the instantaneous cell mean and is n T1 on average)
                pc = coll_sum[x] / n / d
                cells[f"eos_{x}"] = (1.0 + pc / (nd * ds["T2"])).assign_attrs(meta(f"eos_{x}"))
    if all(k in ds for k in ("momentum_flux_kinetic_snapshot", "mass", "momentum", "velocity_time_mean")):
        _snapshot_kinetic_pressure(base, d, Ac, cells, meta, block_bytes)
    if visc:
        inputs = [k for k in ("velocity_time_mean", "T2", "interval_start", "interval_end", "number_time_mean",
                              "box_stress_integral", "box_collisions") if k in ds.variables]
        v = base[inputs].load()  # the flow velocity is loaded already
        v.attrs = dict(ds.attrs)
        _viscosities(v, d, h, periodic, Ac, Vg, m, D, {x: (tot_sum[x] / n, off[x]) for x in viscous}, cells,
                     meta, threads)
    yield None, xr.Dataset(cells)


def derived(ds: xr.Dataset, only_new: bool = False, threads: int = 1) -> xr.Dataset:
    """Totals, scalar pressures, the equation-of-state comparison and the viscosities.

    Parameters
    ----------
    ds : xarray.Dataset
        A coarse-grained Dataset (also after :func:`granpost.combine`).
    only_new : bool
        Return only the derived variables.
    threads : int
        With 2 or more, the two estimators' viscosities are computed in two threads
        (:func:`derived_blocks`): numpy releases the GIL in its FFTs. The values are the same.

    Returns
    -------
    xarray.Dataset
        ``ds`` with the derived variables (recomputed where ``ds`` had them), or those alone.
    """
    new = xr.merge([part for _, part in derived_blocks(ds, threads, block_bytes=math.inf)],
                   combine_attrs="override")
    if only_new:
        return new
    # recomputed from the (possibly combined) inputs: the new values replace old ones
    stale = [v for v in list(new.data_vars) + list(new.coords) if v in ds.variables and v not in ds.dims]
    return xr.merge([ds.drop_vars(stale), new], combine_attrs="override")


def error_measures(a: xr.DataArray, b: xr.DataArray, dim: str = "interval") -> xr.Dataset:
    """The thesis's error measures between two series (4.7–4.9), per cell and averaged.

    Parameters
    ----------
    a, b : xarray.DataArray
        The two series, both with the dimension ``dim``.
    dim : str
        The dimension the means run over.

    Returns
    -------
    xarray.Dataset
        ``Er = mean|A − B|``, ``Er2 = mean(|A| − |B|)`` (its sign says which side is
        smaller), ``ECM = sqrt(mean((A − B)²))``; the ``*_mean`` variables average them
        over every other dimension (the cells).
    """
    if dim not in a.dims or dim not in b.dims:
        raise CoarseGrainError(f"dim: both series need the dimension {dim!r} (they have {a.dims} and {b.dims})")
    er = np.abs(a - b).mean(dim)
    er2 = (np.abs(a) - np.abs(b)).mean(dim)
    ecm = np.sqrt(((a - b) ** 2).mean(dim))
    units = a.attrs.get("units", "")
    ds = xr.Dataset({"Er": er, "Er2": er2, "ECM": ecm})
    for k in list(ds.data_vars):
        ds[f"{k}_mean"] = ds[k].mean()
    for k, long in (("Er", "mean absolute difference (4.7)"), ("Er2", "mean difference of magnitudes (4.8)"),
                    ("ECM", "root mean square difference (4.9)")):
        ds[k].attrs.update(units=units, long_name=long)
        ds[f"{k}_mean"].attrs.update(units=units, long_name=long + ", averaged over cells")
    return ds
