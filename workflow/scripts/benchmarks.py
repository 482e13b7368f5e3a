"""Thin wrapper: run the four benchmarks and draw run time against error (coarse-graining)."""

import json
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log:
    for name in ("generator", "geometry", "coarse_grain", "pressure"):
        subprocess.run([sys.executable, f"benchmarks/{name}.py", "--out", sm.output[name]], check=True,
                       stdout=log, stderr=subprocess.STDOUT)
    rows = json.loads(Path(sm.output.coarse_grain).read_text())["cost_vs_error"]
    fig, ax = plt.subplots(figsize=(5, 4))
    for est, mark in (("euler", "o-"), ("exact", "s-")):
        ax.loglog([r[f"t_{est}_s"] for r in rows], [max(r[f"Er_{est}"], 1e-300) for r in rows], mark, label=est)
    ax.set_xlabel("run time (s)")
    ax.set_ylabel("Er of the momentum balance")
    ax.legend()
    fig.savefig(sm.output.figure, dpi=110)
