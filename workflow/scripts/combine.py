"""Thin wrapper: join the time chunks of one run (granpost.combine) and write it atomically."""

import contextlib
import shutil

import xarray as xr

from granpost import combine
from granpost._files import publish, temporary
from granpost.coarse import to_netcdf

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, contextlib.redirect_stderr(log):
    if len(sm.input) == 1:  # one chunk: the file itself, copied (atomically), not decoded and written again
        tmp = temporary(sm.output[0])
        shutil.copyfile(sm.input[0], tmp)
        publish(tmp, sm.output[0])
    else:
        to_netcdf(combine([xr.open_dataset(p).load() for p in sm.input]), sm.output[0])
    print(f"joined {len(sm.input)} chunk(s) into {sm.output[0]}", file=log)
