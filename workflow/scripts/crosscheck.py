"""Thin wrapper: the cross-check's dataset and table, or its figure (granpost.crosscheck)."""

import contextlib

import xarray as xr

from granpost._files import publish, temporary
from granpost.crosscheck import crosscheck, draw_crosscheck, table

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, contextlib.redirect_stderr(log):
    if sm.rule == "fig_crosscheck":
        with xr.open_dataset(sm.input[0]) as ds:
            draw_crosscheck(ds.load(), sm.output[0])
    else:
        ds = crosscheck(sm.input.generator, list(sm.input.lammps), rows=sm.params.rows, blocks=sm.params.blocks)
        tmp = temporary(sm.output.data, suffix=".nc")
        ds.to_netcdf(tmp)
        publish(tmp, sm.output.data)
        tab = table(ds)
        tmp = temporary(sm.output.table, suffix=".csv")
        tab.to_csv(tmp, index=False, float_format="%.6g")
        publish(tmp, sm.output.table)
        print(tab.T.to_string(), file=log)
