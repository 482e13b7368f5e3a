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

__all__ = ["derived", "derived_parts", "error_measures"]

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


def _snapshot_kinetic_pressure(ds, d, Ac, out, meta):
    """``<Σ δ (v - U)(v - U) I>/A_c`` from the snapshots alone (any trajectory): the trapezoid
    time means of the lab-frame flux, the mass and the momentum densities, about the cell's
    time-mean velocity ``U`` (the same trapezoid weights make it the interval mean of
    ``pressure_kinetic_flow`` where the event log gives that)."""
    F = ds.sizes["time"]
    if F < 2:
        return
    w = np.ones(F)
    w[0] = w[-1] = 0.5
    w = xr.DataArray(w / w.sum(), dims="time")
    # per-snapshot sums over grains, finite in every cell: plain sums (skipna's NaN masks
    # cost as much as the sums on a long run)
    flux = (ds["momentum_flux_kinetic_snapshot"] * w).sum("time", skipna=False)
    g = (ds["momentum"] * w).sum("time", skipna=False) / Ac
    rho = (ds["mass"] * w).sum("time", skipna=False) / Ac
    U = ds["velocity_time_mean"]
    U2, g2 = U.rename(component="component2"), g.rename(component="component2")
    kin = (flux - U * g2 - g * U2 + rho * U * U2).transpose(*[x for x in flux.dims])
    out["pressure_kinetic_flow_mean"] = kin.assign_attrs(meta("pressure_kinetic_flow_mean"))
    out["p_kinetic_flow_mean"] = (_diag(kin, d) / d).assign_attrs(meta("p_kinetic_flow_mean"))


def _pressures(ds, d, Ac, Vg, out, meta):
    n = None
    if "number_time_mean" in ds:
        n = ds["number_time_mean"] / Ac
        phi = n * Vg
        ref = transport.henderson(phi) if d == 2 else transport.carnahan_starling(phi)
        out["eos_reference"] = ref.assign_attrs(meta("eos_reference", eos="Henderson H(phi)" if d == 2
                                                     else "Carnahan-Starling"))
    # a variable read from a file is read whole (compute) before its diagonal is taken: a
    # lazily read component is a strided read, several times slower than the whole variable
    out["p_kinetic"] = (_diag(ds["pressure_kinetic_mean"].compute(), d) / d).assign_attrs(meta("p_kinetic"))
    # the kinetic stress about the time-mean flow U of each cell, the one a pressure gauge
    # (and the equation of state) sees: <Σ δ (v - U)(v - U) I>/A_c
    if "momentum_flux_kinetic" in ds and "velocity_time_mean" in ds:
        kin = _about_flow(ds["momentum_flux_kinetic"], ds["velocity_time_mean"], ds["momentum_density_mean"],
                          ds["mass_density_mean"])
        out["pressure_kinetic_flow"] = kin.assign_attrs(meta("pressure_kinetic_flow"))
    else:
        kin = ds["pressure_kinetic_mean"]
    for name in ("thesis", "ik", "ik_volume"):
        key = f"pressure_collisional_{name}"
        if key not in ds:
            continue
        coll = ds[key].compute()
        tot = kin + coll
        out[f"pressure_total_{name}"] = tot.assign_attrs(meta(f"pressure_total_{name}"))
        out[f"p_{name}"] = (_diag(tot, d) / d).assign_attrs(meta(f"p_{name}"))
        if n is not None and "T2" in ds:
            # p/(n T) = 1 + p_col/(n T): the kinetic part of the equation of state is n T2,
            # the kinetic pressure about the time-mean flow (the thesis's P_kin, 3.16, is
            # taken about the instantaneous cell mean and is n T1 on average)
            pc = _diag(coll, d).mean("interval") / d
            out[f"eos_{name}"] = (1.0 + pc / (n * ds["T2"])).assign_attrs(meta(f"eos_{name}"))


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


def _viscosities(ds, d, h, periodic, Ac, Vg, m, D, out, meta):
    cdims = [f"cell_{AXES[a]}" for a in range(d)]
    u = ds["velocity_time_mean"]
    grad = {}
    for a in range(2):
        for b in range(2):
            grad[a, b] = _gradient(u.isel(component=a), cdims[b], h[b], periodic[b])  # d u_a / d x_b
    T = ds["T2"]
    dt = float((ds["interval_end"] - ds["interval_start"]).mean()) if "interval_end" in ds else 1.0
    for name in ("thesis", "ik"):
        key = f"pressure_total_{name}"
        tot = out.get(key, ds.get(key))
        if tot is None:
            continue
        Pm = tot.mean("interval")
        pxx, pyy = Pm.isel(component=0, component2=0), Pm.isel(component=1, component2=1)
        pxy = Pm.isel(component=0, component2=1) + Pm.isel(component=1, component2=0)
        out[f"eta_d1_{name}"] = ((pxx - pyy) / (2 * (grad[1, 1] - grad[0, 0]))).assign_attrs(meta(f"eta_d1_{name}"))
        out[f"eta_d2_{name}"] = (-pxy / (2 * (grad[0, 1] + grad[1, 0]))).assign_attrs(meta(f"eta_d2_{name}"))
        series = 0.5 * (tot.isel(component=0, component2=1) + tot.isel(component=1, component2=0))
        corr = transport.thesis_correlations(series.transpose("interval", *cdims).values)
        for est, half in (("unbiased", False), ("biased", False), ("covariance", True)):
            gk = transport.green_kubo(corr[est], dt, kappa=0.5, half_first=half)
            eta = Ac / T.transpose(*cdims).values * gk
            out[f"eta_gk_{est}_{name}"] = xr.DataArray(eta, dims=cdims, attrs=meta(f"eta_gk_{est}_{name}"))
        if d == 3:
            # 7.26: every off-diagonal component on its own (the box is not isotropic: gravity, plates)
            for a, b in ((0, 1), (1, 0), (2, 0), (2, 1), (0, 2), (1, 2)):
                x = tot.isel(component=a, component2=b).transpose("interval", *cdims).values
                for est, fn, half in (("unbiased", transport.autocorr_thesis_unbiased, False),
                                      ("covariance", transport.autocov_fft, True)):
                    gk = transport.green_kubo(fn(x), dt, kappa=0.5, half_first=half)
                    key = f"eta_gk_component_{est}_{name}_{AXES[a]}{AXES[b]}"
                    out[key] = xr.DataArray(Ac / T.transpose(*cdims).values * gk, dims=cdims, attrs=meta(key))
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


#: what the viscosities read of a Dataset besides the total pressures: small (per cell or
#: per interval), so :func:`derived_parts` loads them before its first part
_VISCOSITY_INPUTS = ("velocity_time_mean", "T2", "interval_start", "interval_end", "number_time_mean",
                     "box_stress_integral", "box_collisions", "pressure_total_thesis", "pressure_total_ik")


def derived_parts(ds: xr.Dataset, threads: int = 1) -> Iterator[xr.Dataset]:
    """The variables :func:`derived` adds, in two parts: the totals, the scalar pressures, the
    kinetic pressure and heat flux about the flow first, then the viscosities.

    ``ds`` is read only until the first part is returned: the caller may then close it (and
    write the first part into its file) while the second is computed; with ``threads`` of 2
    or more, the viscosities' correlations (FFTs, in numpy without the GIL) are computed in a
    second thread from then on.

    Parameters
    ----------
    ds : xarray.Dataset
        A coarse-grained Dataset (also after :func:`granpost.combine`).
    threads : int
        Threads (1 or 2 are used).

    Yields
    ------
    xarray.Dataset
        Two Datasets of in-memory variables.
    """
    q = ds.attrs.get("quantities", "").split(",")
    d = int(ds.attrs.get("dimension", 2))
    h = [float(x) for x in np.atleast_1d(ds.attrs.get("cell_size", [1.0] * d))]
    Ac = float(np.prod(h))
    periodic = [bool(p) for p in np.atleast_1d(ds.attrs.get("periodic", [0] * d))]
    m = float(ds.attrs.get("mean_grain_mass", 1.0))
    Vg = float(ds.attrs.get("grain_volume", math.pi / 4))
    D = float(ds.attrs.get("grain_diameter", 1.0))

    def meta(name, **fill):
        return registry.attrs(name, d, **fill)

    p = {}
    if "pressure_kinetic_mean" in ds:
        _pressures(ds, d, Ac, Vg, p, meta)
    viscosities = None
    if "viscosity" in q and "velocity_time_mean" in ds:
        small = ds[[k for k in _VISCOSITY_INPUTS if k in ds.variables and k not in p]].load()
        small.attrs = dict(ds.attrs)

        def viscosities():
            v = dict(p)  # the viscosities use the total pressures
            _viscosities(small, d, h, periodic, Ac, Vg, m, D, v, meta)
            return {k: x for k, x in v.items() if k not in p}

    pool = later = None
    if viscosities is not None and threads >= 2:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(1)
        later = pool.submit(viscosities)
    try:
        flow = {}
        if all(k in ds for k in ("momentum_flux_kinetic_snapshot", "mass", "momentum", "velocity_time_mean")):
            _snapshot_kinetic_pressure(ds, d, Ac, flow, meta)
        if "energy_flux_kinetic" in ds and "velocity_time_mean" in ds:
            _heat_flux(ds, flow, meta)
        yield xr.Dataset({**p, **flow})
        if later is not None:
            yield xr.Dataset(later.result())
        elif viscosities is not None:
            yield xr.Dataset(viscosities())
        else:
            yield xr.Dataset()
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def derived(ds: xr.Dataset, only_new: bool = False, threads: int = 1) -> xr.Dataset:
    """Totals, scalar pressures, the equation-of-state comparison and the viscosities.

    Parameters
    ----------
    ds : xarray.Dataset
        A coarse-grained Dataset (also after :func:`granpost.combine`).
    only_new : bool
        Return only the derived variables.
    threads : int
        With 2 or more, the viscosities' correlations are computed in a second thread while
        this one computes the kinetic pressure and heat flux about the flow
        (:func:`derived_parts`): numpy releases the GIL in its array loops and FFTs. The
        values are the same.

    Returns
    -------
    xarray.Dataset
        ``ds`` with the derived variables (recomputed where ``ds`` had them), or those alone.
    """
    first, second = derived_parts(ds, threads)
    new = xr.merge([first, second], combine_attrs="override")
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
