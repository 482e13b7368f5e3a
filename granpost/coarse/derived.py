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

__all__ = ["BLOCK_BYTES", "Derivation", "derived", "derived_blocks", "error_measures"]

AXES = "xyz"


def _gradient(u: np.ndarray, ax: int, h: float, periodic: bool) -> np.ndarray:
    """Centred differences of ``u`` along its cell axis ``ax`` (periodic: wrapped; else one-sided
    at the ends; zero along an axis of one cell)."""
    if periodic:
        return (np.roll(u, -1, axis=ax) - np.roll(u, 1, axis=ax)) / (2 * h)
    if u.shape[ax] < 2:
        return np.zeros_like(u)
    return np.gradient(u, h, axis=ax)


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


def _trace(t: np.ndarray, d: int) -> np.ndarray:
    """``t_00 + t_11 (+ t_22)`` of tensors ``t`` (``(..., d, d)``), summed from 0 (as Python's
    ``sum`` over the components sums: the same bits)."""
    s = 0
    for a in range(d):
        s = s + t[..., a, a]
    return s


def _cells_flat(x: np.ndarray, n_cell_dims: int, lead: int = 1) -> np.ndarray:
    """``x`` contiguous, its ``n_cell_dims`` cell axes after the ``lead`` leading ones merged in one."""
    x = np.ascontiguousarray(x)
    sh = x.shape
    return x.reshape(sh[:lead] + (math.prod(sh[lead : lead + n_cell_dims]),) + sh[lead + n_cell_dims:])


def _stress_about_flow(F, U, g, M):
    """``F - U g - g U + M U U`` per interval and cell (the flux ``F``, ``(interval, *cells, d,
    d)``, about the cells' time-mean velocity ``U``, ``(*cells, d)``; ``g`` the momentum, ``M``
    the mass densities): :func:`granpost._kernels.flow.stress_about_flow`, the same bits as
    the xarray expression ``F - U*g2 - g*U2 + M*U*U2`` in a tenth of its time."""
    k = F.ndim - 3
    out = np.empty(F.shape)
    flow.stress_about_flow(_cells_flat(F, k), _cells_flat(U, k, 0), _cells_flat(g, k), _cells_flat(M, k),
                           out.reshape((F.shape[0], math.prod(F.shape[1:-2])) + F.shape[-2:]))
    return out


def _heat_about_flow(E3, S, U, P, K, M):
    """The kinetic heat flux about the cell's time-mean velocity ``U``:
    ``Σ δ (|v-U|²/2)(v-U) I = E3 - K U - S·U + (U·P) U + (U²/2) P - (U²/2) M U``
    (:func:`granpost._kernels.flow.heat_about_flow`: the products and sums, in order, of the
    xarray expression ``E3 - K*U - SU + UP*U + 0.5*U2*P - 0.5*U2*M*U``, the same bits, in one
    pass; a cell whose ``U`` is NaN, never visited, is NaN either way).  ``E3``: ``(interval,
    *cells, d)``, ``S`` the momentum flux, ``P`` the momentum, ``K`` the kinetic energy and ``M``
    the mass densities."""
    k = E3.ndim - 2
    qk = np.empty(E3.shape)
    flow.heat_about_flow(_cells_flat(E3, k), _cells_flat(S, k), _cells_flat(U, k, 0), _cells_flat(P, k),
                         _cells_flat(K, k), _cells_flat(M, k),
                         qk.reshape(E3.shape[0], math.prod(E3.shape[1:-1]), E3.shape[-1]))
    return qk


def _pairs(d):
    """The off-diagonal stress components the viscosities read: ``(x, y), (y, x)`` in 2D, all
    six in 3D (7.26)."""
    return ((0, 1), (1, 0)) if d == 2 else ((0, 1), (1, 0), (2, 0), (2, 1), (0, 2), (1, 2))


def _viscosity_of(name, Pm, off, grad, T, Ac, dt, d, label):
    """The viscosities from one estimator's total pressure: ``Pm`` its interval mean per cell
    (``(*cells, d, d)``), ``off[a, b]`` its off-diagonal series (``(interval, *cells)``), ``grad[a,
    b]`` the gradients ``∂u_a/∂x_b`` of the time-mean flow and ``T`` the temperature per cell;
    ``label(values, name)`` makes a variable of per-cell values.  As xarray's arithmetic did, a
    cell with no gradient or no temperature gives inf or NaN without a warning."""
    with np.errstate(all="ignore"):  # per thread: this may run in a second one
        return _viscosity_terms(name, Pm, off, grad, T, Ac, dt, d, label)


def _viscosity_terms(name, Pm, off, grad, T, Ac, dt, d, label):
    out = {}
    pxx, pyy = Pm[..., 0, 0], Pm[..., 1, 1]
    pxy = Pm[..., 0, 1] + Pm[..., 1, 0]
    out[f"eta_d1_{name}"] = label((pxx - pyy) / (2 * (grad[1, 1] - grad[0, 0])), f"eta_d1_{name}")
    out[f"eta_d2_{name}"] = label(-pxy / (2 * (grad[0, 1] + grad[1, 0])), f"eta_d2_{name}")
    corr = transport.thesis_correlations(0.5 * (off[0, 1] + off[1, 0]))
    for est, half in (("unbiased", False), ("biased", False), ("covariance", True)):
        gk = transport.green_kubo(corr[est], dt, kappa=0.5, half_first=half)
        out[f"eta_gk_{est}_{name}"] = label(Ac / T * gk, f"eta_gk_{est}_{name}")
    if d == 3:
        # 7.26: every off-diagonal component on its own (the box is not isotropic: gravity, plates)
        for a, b in _pairs(d):
            for est, fn, half in (("unbiased", transport.autocorr_thesis_unbiased, False),
                                  ("covariance", transport.autocov_fft, True)):
                gk = transport.green_kubo(fn(off[a, b]), dt, kappa=0.5, half_first=half)
                key = f"eta_gk_component_{est}_{name}_{AXES[a]}{AXES[b]}"
                out[key] = label(Ac / T * gk, key)
    return out


def _viscosities(ds, d, h, periodic, Ac, Vg, m, D, totals, out, label, meta, threads):
    """The viscosities into ``out``; ``totals[name] = (Pm, off)`` as :func:`_viscosity_of` reads
    them, one estimator in a second thread where ``threads`` ≥ 2 (numpy's FFTs release the GIL).

    The arithmetic is numpy's on the cells' values (``label`` makes them variables): xarray's
    own work per operation on arrays of a few hundred cells (aligning their coordinates) was
    most of the time of the per-cell step."""
    cdims = [f"cell_{AXES[a]}" for a in range(d)]
    u = ds["velocity_time_mean"].transpose(*cdims, "component").values
    grad = {(a, b): _gradient(u[..., a], b, h[b], periodic[b]) for a in range(2) for b in range(2)}  # d u_a/d x_b
    T = ds["T2"].transpose(*cdims).values
    dt = float((ds["interval_end"] - ds["interval_start"]).mean()) if "interval_end" in ds else 1.0
    jobs = [(name, Pm, off, grad, T, Ac, dt, d, label) for name, (Pm, off) in totals.items()]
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
        out["eta_theory"] = label(1.0 / (2.0 * D) * np.sqrt(m * T / math.pi), "eta_theory")
    else:  # Chapman-Enskog, first order, hard spheres
        out["eta_theory"] = label(5.0 / (16.0 * D * D) * np.sqrt(m * T / math.pi), "eta_theory")
    if "number_time_mean" in ds:  # Enskog at each cell's time-mean packing fraction and T2
        phi = ds["number_time_mean"].transpose(*cdims).values * Vg / Ac
        out["eta_enskog"] = label(transport.enskog_viscosity(phi, T, m, D, d), "eta_enskog")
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


class Derivation:
    """The variables :func:`derived` adds, for one run whose intervals and snapshots arrive in
    order, a block at a time (:func:`derived_blocks`).

    :meth:`intervals` gives a block's per-interval variables and :meth:`snapshots` a block's
    share of the snapshot time means; both only read their block (any thread may call them).
    :meth:`add` takes their sums, in time order, and :meth:`cells` gives the per-cell
    variables at the end: the equation of state, the snapshot time means and the
    viscosities.

    Every sum over intervals or snapshots is added row after row, in time order, as numpy
    sums along a leading axis: the result does not depend on how the run was cut into
    blocks, and is that of the whole run in one block to the bit.

    Parameters
    ----------
    attrs : dict
        The coarse-grained Dataset's attributes (:func:`granpost.coarse.dataset.final_dataset`).
    n_intervals, n_snapshots : int
        The run's intervals and snapshots.
    flow : xarray.DataArray, optional
        The run's ``velocity_time_mean`` (cells, ``component``); without it the kinetic
        pressure is not taken about the flow and the heat flux and the viscosities are not
        derived.
    """

    def __init__(self, attrs: dict, n_intervals: int, n_snapshots: int, flow: xr.DataArray | None = None):
        d = self.d = int(attrs.get("dimension", 2))
        self.h = [float(x) for x in np.atleast_1d(attrs.get("cell_size", [1.0] * d))]
        self.Ac = float(np.prod(self.h))
        self.periodic = [bool(p) for p in np.atleast_1d(attrs.get("periodic", [0] * d))]
        self.m = float(attrs.get("mean_grain_mass", 1.0))
        self.Vg = float(attrs.get("grain_volume", math.pi / 4))
        self.D = float(attrs.get("grain_diameter", 1.0))
        self.viscosity = "viscosity" in str(attrs.get("quantities", "")).split(",")
        self.cdims = [f"cell_{AXES[a]}" for a in range(d)]
        self.n, self.F = int(n_intervals), int(n_snapshots)
        self.flow = flow
        #: its values laid out ``(*cells, component)``, as the per-interval arithmetic reads them
        self._U = None if flow is None else flow.transpose(*self.cdims, "component").values
        #: the snapshots' trapezoid weights of a time mean (normalised)
        self._w = None
        if self.F >= 2:
            w = np.ones(self.F)
            w[0] = w[-1] = 0.5
            self._w = w / w.sum()
        self._sums: dict = {}
        self._coords: dict = {}
        self._off: dict = {}
        self._rows = 0

    def _meta(self, name, **fill):
        return registry.attrs(name, self.d, **fill)

    def _grid_coords(self, blk: xr.Dataset) -> dict:
        """The cell and component coordinates of a block, for the sums' DataArrays."""
        return {k: blk.coords[k].variable for k in (*self.cdims, "component", "component2") if k in blk.coords}

    def intervals(self, blk: xr.Dataset) -> tuple[dict, dict]:
        """The per-interval variables of a block of consecutive intervals (its per-interval
        inputs, :data:`_INTERVAL_INPUTS`, in memory) as ``{name: (dims, values, attrs)}``, and
        its sums for :meth:`add`.

        The arithmetic is numpy's on the variables' values, each in the layout
        ``(interval, *cells, component, component2)``: xarray's overhead per operation cost a
        time chunk of 256 intervals 30 ms, more than the arithmetic."""
        d, meta = self.d, self._meta
        T = ("interval", *self.cdims, "component", "component2")
        V, S = T[:-1], T[:-2]
        names_in = blk.variables

        def val(k, dims):
            return names_in[k].transpose(*dims).values

        U = self._U
        has_kin = "pressure_kinetic_mean" in names_in
        names = [x for x in ("thesis", "ik", "ik_volume") if has_kin and f"pressure_collisional_{x}" in names_in]
        visc = self.viscosity and U is not None
        viscous = [x for x in ("thesis", "ik") if visc and (x in names or f"pressure_total_{x}" in names_in)]
        out, series, off = {}, {}, {}
        if has_kin:
            kin = val("pressure_kinetic_mean", T)
            out["p_kinetic"] = (S, _trace(kin, d) / d)
            # the kinetic stress about the time-mean flow U of each cell, the one a pressure gauge
            # (and the equation of state) sees: <Σ δ (v - U)(v - U) I>/A_c
            if "momentum_flux_kinetic" in names_in and U is not None:
                kin = _stress_about_flow(val("momentum_flux_kinetic", T), U, val("momentum_density_mean", V),
                                         val("mass_density_mean", S))
                out["pressure_kinetic_flow"] = (T, kin)
            for x in names:
                coll = val(f"pressure_collisional_{x}", T)
                tot = kin + coll
                out[f"pressure_total_{x}"] = (T, tot)
                out[f"p_{x}"] = (S, _trace(tot, d) / d)
                # summed in float64 (a file stores the collisional tensors in float32: summed as
                # stored over 10^4 intervals, their mean was off by 3e-6)
                series["collisional", x] = (S[1:], _trace(coll.astype(float, copy=False), d))
        for x in viscous:
            tot = out[f"pressure_total_{x}"][1] if x in names else val(f"pressure_total_{x}", T)
            series["total", x] = (T[1:], tot)
            off[x] = {(a, b): tot[..., a, b] for a, b in _pairs(d)}
        if "energy_flux_kinetic" in names_in and U is not None:
            qk = _heat_about_flow(val("energy_flux_kinetic", V), val("momentum_flux_kinetic", T), U,
                                  val("momentum_density_mean", V), val("kinetic_energy_density_mean", S),
                                  val("mass_density_mean", S))
            out["heat_flux_kinetic_flow"] = (V, qk)
            if "heat_flux_collisional" in names_in:
                out["heat_flux_total"] = (V, qk + val("heat_flux_collisional", V))
        coords = self._grid_coords(blk)
        return ({k: (dims, v, meta(k)) for k, (dims, v) in out.items()},
                {"series": series, "off": off, "intervals": blk.sizes.get("interval", 0), "coords": coords})

    def snapshots(self, blk: xr.Dataset, first: int) -> dict:
        """The sums for :meth:`add` of a block of consecutive snapshots, the run's ``first`` on
        (its lab-frame kinetic flux, momentum and mass, for the kinetic pressure about the flow
        from the snapshots)."""
        names = ("momentum_flux_kinetic_snapshot", "momentum", "mass")
        series = {}
        if self._w is not None and all(k in blk.variables for k in names):
            m = blk.sizes["time"]
            if first < 0 or first + m > self.F:
                raise ValueError(f"snapshots {first}:{first + m} lie outside the run's {self.F}")
            w = self._w[first:first + m]
            for k in names:
                v = blk.variables[k].transpose("time", ...)
                series["snapshot", k] = (v.dims[1:], v.values * w.reshape((m,) + (1,) * (v.ndim - 1)))
        coords = self._grid_coords(blk)
        return {"series": series, "off": {}, "intervals": 0, "coords": coords}

    def add(self, part: dict) -> None:
        """Add the sums of :meth:`intervals` or :meth:`snapshots`, in time order."""
        for k, c in part.get("coords", {}).items():
            self._coords.setdefault(k, c)
        for key, (dims, values) in part["series"].items():
            if not len(values):
                continue
            values = values.astype(float, copy=False)
            if key in self._sums:
                # numpy sums along a leading axis row after row, from the first: continued
                # from the running sum in the same order (in place: joining the running sum
                # and the block first copied every block, 0.3 s of the thesis's long run)
                total = self._sums[key][1]
                flow.add_rows(total.reshape(-1), np.ascontiguousarray(values).reshape(len(values), -1))
            else:
                self._sums[key] = (dims, np.asarray(np.add.reduce(values, axis=0)))  # an array to add to
        m = part["intervals"]
        if self._rows + m > self.n:
            raise ValueError(f"intervals: {self._rows + m} added to a run of {self.n}")
        for x, comps in part["off"].items():
            store = self._off.setdefault(x, {})
            for ab, v in comps.items():
                if ab not in store:
                    store[ab] = np.empty((self.n, *v.shape[1:]))
                store[ab][self._rows : self._rows + m] = v
        self._rows += m

    def _sum(self, key) -> xr.DataArray:
        dims, total = self._sums[key]
        return xr.DataArray(total, dims=dims, coords={k: c for k, c in self._coords.items() if c.dims[0] in dims})

    def cells(self, ds: xr.Dataset, threads: int = 1) -> xr.Dataset:
        """The per-cell variables, after every block was added; ``ds``: the run's Dataset (its
        per-cell time means and interval times are read; it may be a file opened lazily).  An
        empty cell gives NaN without a warning, as xarray's arithmetic did."""
        with np.errstate(all="ignore"):
            return self._cells(ds, threads)

    def _cells(self, ds: xr.Dataset, threads: int) -> xr.Dataset:
        d, Ac, n, meta = self.d, self.Ac, self.n, self._meta
        sums = {k for k in self._sums}
        if any(k[0] in ("collisional", "total") for k in sums) and self._rows != n:
            raise ValueError(f"intervals: {self._rows} of the run's {n} were added")
        U = None
        if "velocity_time_mean" in ds.variables:
            U = ds["velocity_time_mean"].load()
            if self.flow is not None and not np.array_equal(U.values, self.flow.values, equal_nan=True):
                raise ValueError("velocity_time_mean: the run's time-mean flow is not the one its intervals were "
                                 "derived with")
        cd = self.cdims
        grid = {k: ds[k].variable for k in (*cd, "component", "component2") if k in ds.coords}

        def label(values, name, dims=cd, **fill):
            """A variable of values laid out ``dims``, with the grid's coordinates: the arithmetic
            below is numpy's, the same operations in the same order as xarray's on the labelled
            variables (the same bits), without xarray aligning coordinates at each step."""
            return xr.DataArray(values, dims=dims, coords={k: grid[k] for k in dims if k in grid},
                                attrs=meta(name, **fill))

        def values(key, dims):
            return self._sum(key).transpose(*dims).values

        cells = {}
        names = [x for (kind, x) in sums if kind == "collisional"]
        if "number_time_mean" in ds and "pressure_kinetic_mean" in ds:
            nd = ds["number_time_mean"].transpose(*cd).values / Ac
            phi = nd * self.Vg
            ref = transport.henderson(phi) if d == 2 else transport.carnahan_starling(phi)
            cells["eos_reference"] = label(ref, "eos_reference", eos="Henderson H(phi)" if d == 2
                                           else "Carnahan-Starling")
            if "T2" in ds:
                T2 = ds["T2"].transpose(*cd).values
                for x in names:
                    # p/(n T) = 1 + p_col/(n T): the kinetic part of the equation of state is n T2,
                    # the kinetic pressure about the time-mean flow (the thesis's P_kin, 3.16, is
                    # taken about the instantaneous cell mean and is n T1 on average)
                    pc = values(("collisional", x), cd) / n / d
                    cells[f"eos_{x}"] = label(1.0 + pc / (nd * T2), f"eos_{x}")
        snap = [("snapshot", k) for k in ("momentum_flux_kinetic_snapshot", "momentum", "mass")]
        if U is not None and all(k in sums for k in snap):
            # <Σ δ (v - U)(v - U) I>/A_c from the snapshots alone (any trajectory): the trapezoid
            # time means of the lab-frame flux, the mass and the momentum densities, about the
            # cell's time-mean velocity U (the same trapezoid weights make it the interval mean
            # of pressure_kinetic_flow where the event log gives that):
            # ((F_ab - U_a g_b) - g_a U_b) + (ρ U_a) U_b
            tensor = (*cd, "component", "component2")
            flux = values(snap[0], tensor)
            g = values(snap[1], tensor[:-1]) / Ac
            rho = values(snap[2], cd) / Ac
            u = U.transpose(*cd, "component").values
            kin = flux - u[..., :, None] * g[..., None, :] - g[..., :, None] * u[..., None, :] \
                + (rho[..., None] * u)[..., :, None] * u[..., None, :]
            cells["pressure_kinetic_flow_mean"] = label(kin, "pressure_kinetic_flow_mean", tensor)
            cells["p_kinetic_flow_mean"] = label(_trace(kin, d) / d, "p_kinetic_flow_mean")
        viscous = [x for (kind, x) in sums if kind == "total"]
        if self.viscosity and U is not None and viscous:
            inputs = [k for k in ("velocity_time_mean", "T2", "interval_start", "interval_end", "number_time_mean",
                                  "box_stress_integral", "box_collisions") if k in ds.variables]
            v = ds[inputs].load()
            v.attrs = dict(ds.attrs)
            tensor = (*cd, "component", "component2")
            _viscosities(v, d, self.h, self.periodic, Ac, self.Vg, self.m, self.D,
                         {x: (values(("total", x), tensor) / n, self._off[x]) for x in viscous}, cells, label, meta,
                         threads)
        return xr.Dataset(cells)


def derived_blocks(ds: xr.Dataset, threads: int = 1,
                   block_bytes: float | None = None) -> Iterator[tuple[slice | None, xr.Dataset]]:
    """The variables :func:`derived` adds: the per-interval ones a block of intervals at a
    time, then the per-cell ones (the equation of state, the snapshot time means, the
    viscosities), through a :class:`Derivation`.

    Each block's values are those of the whole at once (every per-interval variable is
    computed interval by interval), and so are the per-cell means (every sum is added row
    after row).  ``ds`` is read until the last Dataset is yielded, from the thread that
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
    if block_bytes is None:
        block_bytes = BLOCK_BYTES
    flow = ds["velocity_time_mean"].load() if "velocity_time_mean" in ds.variables else None
    der = Derivation(ds.attrs, ds.sizes.get("interval", 0), ds.sizes.get("time", 0), flow)
    has_kin = "pressure_kinetic_mean" in ds
    any_total = any(f"pressure_total_{x}" in ds for x in ("thesis", "ik"))
    wanted = has_kin or (flow is not None and ("energy_flux_kinetic" in ds or (der.viscosity and any_total)))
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
        for sl in _blocks(ds, "interval", _INTERVAL_INPUTS, block_bytes) if wanted else []:
            blk = ds[inputs].isel(interval=sl).load()
            if pool is None:
                part, sums = der.intervals(blk)
                der.add(sums)
                yield sl, xr.Dataset(part, coords=blk.coords)
                continue
            computing = (sl, blk.coords, pool.submit(der.intervals, blk))  # one worker: the blocks in order
            if pending is not None:
                part, sums = pending[2].result()
                der.add(sums)
                yield pending[0], xr.Dataset(part, coords=pending[1])
            pending = computing
        if pending is not None:
            part, sums = pending[2].result()
            der.add(sums)
            yield pending[0], xr.Dataset(part, coords=pending[1])
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    names = ["momentum_flux_kinetic_snapshot", "momentum", "mass"]
    if flow is not None and all(k in ds for k in names):
        for sl in _blocks(ds, "time", names, block_bytes):
            der.add(der.snapshots(ds[names].isel(time=sl).load(), sl.start))
    yield None, der.cells(ds, threads)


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
