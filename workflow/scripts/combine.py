"""Thin wrapper: join the time chunks of one run (granpost.combine) and write it atomically."""

import contextlib

import xarray as xr

from granpost import combine
from granpost.coarse import to_netcdf

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, contextlib.redirect_stderr(log):
    parts = [xr.open_dataset(p).load() for p in sm.input]
    ds = parts[0] if len(parts) == 1 else combine(parts)
    to_netcdf(ds, sm.output[0])
    print(f"joined {len(parts)} chunk(s) into {sm.output[0]}", file=log)
