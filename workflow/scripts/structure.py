"""Thin wrapper: a run's structure factor, or the figure of several (granpost.structure)."""

import contextlib

import xarray as xr

from granpost._files import publish, temporary
from granpost.structure import draw_structure, structure_factor

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, contextlib.redirect_stderr(log):
    if sm.rule == "fig_structure":
        sets = {}
        for title, path in zip(sm.params.titles, sm.input):
            with xr.open_dataset(path) as ds:
                sets[title] = ds.load()
        draw_structure(sets, sm.output[0])
    else:
        ds = structure_factor(sm.input[0], kmax=sm.params.kmax, progress=True)
        tmp = temporary(sm.output[0], suffix=".nc")
        ds.to_netcdf(tmp)
        publish(tmp, sm.output[0])
        print(f"wrote {sm.output[0]}: {ds.attrs['snapshots']} snapshots", file=log)
