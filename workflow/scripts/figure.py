"""Thin wrapper: draw one thesis figure with granpost.figures.draw."""

import contextlib

from granpost.figures import draw

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, contextlib.redirect_stderr(log):
    inputs = {k: (list(v) if not isinstance(v, str) else v) for k, v in sm.input.items()}
    draw(sm.params.name, inputs, sm.output.png, **dict(sm.params.overrides))
    print(f"drew {sm.output.png}", file=log)
