"""Writing coarse-grained Datasets: netCDF4 (compressed where it pays), atomically, in time chunks."""

from __future__ import annotations

import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import xarray as xr

from .._files import discard, publish, temporary
from . import registry

__all__ = ["encoding", "join_chunks", "to_netcdf", "write_chunks"]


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


#: a variable is stored zlib-compressed when a sample of it shrinks at least this much: most
#: fields and stresses shrink by 1.1-1.6x only (their low bits are noise), at ten times the
#: cost of writing them raw; residuals and wall terms, mostly zeros, shrink by 8-230x
#: (docs/file-format.md)
COMPRESS_MIN_RATIO = 2.0
_SAMPLE_BYTES = 1 << 16
#: bytes of a stored chunk of a per-snapshot or per-interval variable
CHUNK_BYTES = 1 << 20
#: the chunk cache of each variable while chunks are appended: the partly filled chunk an append
#: ends in stays cached until the next append fills it (written once, not read back), and no
#: more.  One open file for all appends with netCDF's default cache (64 MB per variable) held
#: the whole output in memory until it was closed (1.5 GB for the thesis's long run); a file
#: opened and closed for each append wrote every partly filled chunk and read it back.  39
#: appends of 256 snapshots of every quantity (thermal-walls-300): 3.5 s reopened per append,
#: 2.2 s with this cache and 2 MB more memory, 2.6 s with none (docs/fields.md, "Stop 31")
APPEND_CACHE_BYTES = 2 * CHUNK_BYTES


def _compresses(values: np.ndarray, dtype) -> bool:
    """Whether zlib (level 1, bytes shuffled as HDF5's filter does) shrinks the first
    :data:`_SAMPLE_BYTES` of ``values``, stored as ``dtype``, by :data:`COMPRESS_MIN_RATIO`."""
    item = np.dtype(dtype).itemsize
    per_row = item * max(1, int(np.prod(values.shape[1:])))
    sample = np.ascontiguousarray(values[: max(1, _SAMPLE_BYTES // per_row)], dtype=dtype).reshape(-1)
    raw = sample.view(np.uint8).reshape(-1, item).T.tobytes()
    return len(raw) >= COMPRESS_MIN_RATIO * len(zlib.compress(raw, 1))


def _record_chunks(stored: np.dtype, shape: tuple, length: int) -> tuple:
    """Chunks of about :data:`CHUNK_BYTES` of a per-snapshot or per-interval variable of
    ``shape`` stored as ``stored``, its record dimension ``length`` long."""
    rec = max(1, stored.itemsize * int(np.prod(shape[1:])))
    return (min(length, max(1, CHUNK_BYTES // rec)), *shape[1:])


def encoding(ds: xr.Dataset) -> dict:
    """netCDF encoding: fields and stresses per snapshot or interval in float32, and zlib
    compression (level 1, shuffled) for the data variables that it shrinks by at least
    :data:`COMPRESS_MIN_RATIO`; coordinates without a fill value."""
    enc = {}
    for name, var in ds.variables.items():
        if name in ds.coords:
            if var.dtype.kind == "f":
                enc[name] = {"_FillValue": None}
        elif var.dtype.kind in "fiu" and var.ndim >= 1:
            enc[name] = {}
            stored = var.dtype
            if var.dtype == "float64" and _single_precision(str(name)):
                enc[name]["dtype"] = "float32"
                stored = np.dtype("float32")
            if var.size and _compresses(var.values, stored):
                enc[name].update(zlib=True, complevel=1, shuffle=True)
            if var.dims[0] in ("time", "interval") and var.shape[0] > 0:
                # chunks of many snapshots (about 1 MB): netCDF's default for a record
                # dimension is one snapshot per chunk, thousands of 1-6 kB chunks that made
                # writing and reading a long run slow
                enc[name]["chunksizes"] = _record_chunks(stored, var.shape, var.shape[0])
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


def _write_rows(nc, part: xr.Dataset, rows: slice, dim: str = "interval") -> None:
    """Write the ``rows`` of ``dim`` of ``part``'s variables, new to the open file ``nc``: each is
    created on its first block with :func:`encoding`'s storage (as if written whole: its chunks
    of about :data:`CHUNK_BYTES` along the file's length of ``dim``) and attributes."""
    enc = None
    n = nc.dimensions[dim].size
    for name, var in part.data_vars.items():
        if dim not in var.dims:
            raise ValueError(f"{name}: a block of {dim}s holds a variable without {dim!r} ({var.dims})")
        if name not in nc.variables:
            if enc is None:
                enc = encoding(part.drop_vars(_static_coords(part), errors="ignore"))
            e = enc.get(name, {})
            stored = np.dtype(e.get("dtype", var.dtype))
            chunks = _record_chunks(stored, var.shape, n) if var.dims[0] == dim else None
            fill = np.array(np.nan, stored) if stored.kind == "f" else None
            v = nc.createVariable(name, stored, var.dims, zlib=bool(e.get("zlib", False)), complevel=e.get("complevel", 1),
                                  shuffle=bool(e.get("shuffle", False)), chunksizes=chunks, fill_value=fill)
            v.setncatts({k: x for k, x in var.attrs.items() if x is not None})
            v.set_var_chunk_cache(size=APPEND_CACHE_BYTES)  # written a block at a time, as the chunks
        at = tuple(rows if x == dim else slice(None) for x in var.dims)
        nc.variables[name][at] = var.values


def _appending(path):
    """``path`` opened for appending, each variable's chunk cache :data:`APPEND_CACHE_BYTES`."""
    import netCDF4

    nc = netCDF4.Dataset(path, "a")
    try:
        for v in nc.variables.values():
            v.set_var_chunk_cache(size=APPEND_CACHE_BYTES)
    except BaseException:
        nc.close()
        raise
    return nc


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
        means and attributes, and a function from the whole written Dataset (opened
        lazily) to the variables derived from it (or None): ``(rows, Dataset)`` pairs, a
        block of the per-interval variables (new to the file) for the intervals ``rows``, or
        ``(None, Dataset)`` of variables to append whole
        (:func:`granpost.coarse.derived.derived_blocks`).

    Returns
    -------
    pathlib.Path
    """
    import netCDF4

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary(out)
    try:
        nc = None
        try:
            for part in chunks:
                if nc is None:
                    base = xr.merge([part, xr.Dataset(coords=coords)])
                    unlimited = [dim for dim in ("time", "interval") if dim in base.dims]
                    base.to_netcdf(tmp, engine="netcdf4", encoding=encoding(base), unlimited_dims=unlimited)
                    nc = _appending(tmp)
                    del base
                else:
                    for dim in ("time", "interval"):
                        if dim not in part.dims:
                            continue
                        n0 = nc.dimensions[dim].size
                        m = part.sizes[dim]
                        for name, var in part.variables.items():
                            if var.dims and var.dims[0] == dim:
                                nc.variables[name][n0 : n0 + m] = var.values
                # written: its memory serves the next chunk, which the loop computes (or waits
                # for) only now
                del part
        finally:
            if nc is not None:
                nc.close()
        final, derive = finish()
        attrs = dict(final.attrs)
        final = final.drop_vars(list(final.coords))
        if final.data_vars:
            final.to_netcdf(tmp, mode="a", engine="netcdf4", encoding=encoding(final))
        with netCDF4.Dataset(tmp, "a") as nc:
            for k, v in attrs.items():
                nc.setncattr(k, v)
        if derive is not None:
            # read lazily through the handle the per-interval variables are written by, a
            # block of intervals at a time (derived_blocks): each input is read once, in blocks,
            # and no variable is held whole.  The variables read bypass HDF5's chunk cache
            # (each chunk is read once): through the cache every 1 MB chunk took fresh memory,
            # a page fault per 4 kB, and the derived step took 3.2 s instead of 2.3 s.  They are
            # read undecoded: the only fill value this writer stores is a float's NaN, so masking
            # changes no value, and it cost a pass over every block read (0.25 s of the thesis's
            # long run, one thread)
            per_cell = []
            with netCDF4.Dataset(tmp, "a") as nc:
                for v in nc.variables.values():
                    v.set_var_chunk_cache(size=0)
                written = xr.open_dataset(xr.backends.NetCDF4DataStore(nc), mask_and_scale=False)
                for rows, part in derive(written):
                    if rows is None:
                        per_cell.append(part.load())
                    elif part.data_vars:
                        _write_rows(nc, part, rows)
            for extra in per_cell:
                if extra.data_vars:
                    extra = extra.drop_vars(_static_coords(extra), errors="ignore")
                    extra.to_netcdf(tmp, mode="a", engine="netcdf4", encoding=encoding(extra))
        publish(tmp, out)
    except BaseException:
        discard(tmp)
        raise
    return out


def join_chunks(out: str | Path, parts: Iterable[xr.Dataset], coords: dict, snapshots: str,
                threads: int = 1) -> Path:
    """Write consecutive time chunks of one run, arriving as Datasets, into ``out`` as one file.

    Each of ``parts`` is the Dataset of a chunk (without derived variables), and each after
    the first starts with the snapshot that ends the one before it.  Per-snapshot and
    per-interval variables are appended as they arrive (the shared snapshots once, the
    intervals renumbered), the time means recomputed at the end from the chunks' accumulators
    (:func:`granpost.coarse.dataset.join_summaries`, as :func:`granpost.combine` does), and
    the derived variables from the joined file, as :func:`write_chunks` does for one chunked
    pass: the file is the one a single pass writes.

    Parameters
    ----------
    out : str or pathlib.Path
    parts : iterable of xarray.Dataset
        The chunks, in time order.
    coords : dict
        The grid coordinates.
    snapshots : str
        The whole selection (the ``snapshots`` attribute).
    threads : int
        Threads for the derived variables (:func:`granpost.coarse.derived.derived_blocks`).

    Returns
    -------
    pathlib.Path
    """
    from .dataset import _aggregation, join_attrs, join_summaries
    from .derived import derived_blocks

    summaries = []

    def chunks():
        n_interval = 0
        for i, p in enumerate(parts):
            kind = {v: _aggregation(str(v)) for v in p.data_vars}
            summaries.append(p[[v for v, k in kind.items() if k in ("recompute", "weighted_mean")]])
            stream = p[[v for v, k in kind.items() if k in ("time", "interval")]]
            if i and "time" in stream.dims:
                stream = stream.isel(time=slice(1, None))  # the snapshot shared with the previous chunk
            if "interval" in stream.dims:
                stream = stream.assign_coords(interval=stream.interval.values + n_interval)
                n_interval += stream.sizes["interval"]
            yield stream

    def finish():
        final = xr.Dataset(join_summaries(summaries))
        final.attrs = dict(summaries[0].attrs)
        final.attrs.update(join_attrs(summaries), snapshots=snapshots)
        return final, lambda ds: derived_blocks(ds, threads=threads)

    return write_chunks(out, chunks(), coords, finish)
