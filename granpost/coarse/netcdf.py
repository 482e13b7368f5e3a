"""Writing coarse-grained Datasets: compressed netCDF4, atomically, in time chunks."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import xarray as xr

from .._files import discard, publish, temporary
from . import registry

__all__ = ["encoding", "to_netcdf", "write_chunks"]


def _single_precision(name: str) -> bool:
    """Whether a variable is stored as float32: a field per snapshot or a stress or heat flux per
    interval (their rounding, 6e-8 relative, is far below their statistical error); balance terms,
    time means, per-cell accumulators and box integrals stay float64, so that the exact balances
    close to round-off from the file too (docs/file-format.md)."""
    try:
        var, _, _ = registry.lookup(name)
    except KeyError:
        return False
    return var.dims in ("time", "interval") and var.quantity != "balance"


def encoding(ds: xr.Dataset) -> dict:
    """netCDF encoding: zlib-compressed data variables (fields and stresses per snapshot or
    interval in float32), coordinates without a fill value."""
    enc = {}
    for name, var in ds.variables.items():
        if name in ds.coords:
            if var.dtype.kind == "f":
                enc[name] = {"_FillValue": None}
        elif var.dtype.kind in "fiu" and var.ndim >= 1:
            enc[name] = {"zlib": True, "complevel": 4, "shuffle": True}
            if var.dtype == "float64" and _single_precision(str(name)):
                enc[name]["dtype"] = "float32"
    return enc


def to_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` compressed (netCDF4, zlib) via a temporary file and rename.

    Parameters
    ----------
    ds : xarray.Dataset
    path : str or pathlib.Path

    Returns
    -------
    pathlib.Path
        ``path``; an interrupted write leaves no partial file under that name.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary(path)
    try:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=encoding(ds))
        publish(tmp, path)
    except BaseException:
        discard(tmp)
        raise
    return path


def _static_coords(ds: xr.Dataset) -> list[str]:
    return [c for c in ds.coords if c in ("time", "interval", "interval_start", "interval_end")
            or c.startswith("cell_") or c.startswith("component")]


def write_chunks(path: str | Path, chunks: Iterable[xr.Dataset], coords: dict, finish) -> Path:
    """Write a Dataset that arrives in time chunks, appending along ``time`` and ``interval``.

    Parameters
    ----------
    path : str or pathlib.Path
        The output; written under a temporary name and renamed when complete.
    chunks : iterable of xarray.Dataset
        Consecutive chunks (``time`` and ``interval`` unlimited).
    coords : dict
        The grid coordinates, written with the first chunk.
    finish : callable
        Called after the last chunk; returns ``(final, derive)``: the Dataset of the time
        means and attributes, and a function from the whole written Dataset to the
        variables derived from it.

    Returns
    -------
    pathlib.Path
    """
    import netCDF4

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary(out)
    try:
        first = True
        for part in chunks:
            if first:
                base = xr.merge([part, xr.Dataset(coords=coords)])
                unlimited = [dim for dim in ("time", "interval") if dim in base.dims]
                base.to_netcdf(tmp, engine="netcdf4", encoding=encoding(base), unlimited_dims=unlimited)
                first = False
                continue
            with netCDF4.Dataset(tmp, "a") as nc:
                for dim in ("time", "interval"):
                    if dim not in part.dims:
                        continue
                    n0 = nc.dimensions[dim].size
                    m = part.sizes[dim]
                    for name, var in part.variables.items():
                        if var.dims and var.dims[0] == dim:
                            nc.variables[name][n0 : n0 + m] = var.values
        final, derive = finish()
        attrs = dict(final.attrs)
        final = final.drop_vars(list(final.coords))
        if final.data_vars:
            final.to_netcdf(tmp, mode="a", engine="netcdf4", encoding=encoding(final))
        with netCDF4.Dataset(tmp, "a") as nc:
            for k, v in attrs.items():
                nc.setncattr(k, v)
        with xr.open_dataset(tmp) as written:
            extra = derive(written.load())
        if extra.data_vars:
            extra = extra.drop_vars(_static_coords(extra), errors="ignore")
            extra.to_netcdf(tmp, mode="a", engine="netcdf4", encoding=encoding(extra))
        publish(tmp, out)
    except BaseException:
        discard(tmp)
        raise
    return out
