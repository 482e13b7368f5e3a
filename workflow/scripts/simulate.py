"""Thin wrapper: run one scene with granpost.simulate (no physics here)."""

import sys

from granpost import simulate

with open(snakemake.log[0], "w") as log:  # noqa: F821
    sys.stderr = log
    summary = simulate(snakemake.wildcards.scene, snakemake.output[0],  # noqa: F821
                       updates=dict(snakemake.params.updates), progress=True)  # noqa: F821
    print(summary, file=log)
