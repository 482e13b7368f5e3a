"""Thin wrapper: run one configured run with granpost.simulate (no physics here)."""

import contextlib

from granpost import simulate

with open(snakemake.log[0], "w") as log, contextlib.redirect_stderr(log):  # noqa: F821
    summary = simulate(snakemake.params.scene, snakemake.output[0],  # noqa: F821
                       updates=dict(snakemake.params.updates), progress=True)  # noqa: F821
    print(summary, file=log)
