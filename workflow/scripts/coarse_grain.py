"""Thin wrapper: coarse-grain one run (a time chunk, a grid, or every k-th snapshot)."""

import contextlib

from granpost import coarse_grain_to_netcdf, open_run

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, contextlib.redirect_stderr(log):
    run = open_run(sm.input[0])
    n = run.n_snapshots
    if "chunks" in sm.params.keys():
        # chunk k of K: snapshots [a, b], consecutive chunks share their boundary snapshot
        K, k = int(sm.params.chunks), int(sm.wildcards.k)
        a, b = (k * (n - 1)) // K, ((k + 1) * (n - 1)) // K
        snapshots = slice(a, b + 1)
    elif "step" in sm.params.keys():
        snapshots = slice(0, None, int(sm.params.step))
    else:
        snapshots = None
    coarse_grain_to_netcdf(run, sm.output[0], sm.params.cells, sm.params.quantities, estimator="both",
                           kernel="both", snapshots=snapshots, progress=True,
                           threads=sm.threads)
    print(f"wrote {sm.output[0]}", file=log)
