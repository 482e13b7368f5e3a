"""Compile granpost's kernels into the on-disk cache before the test suite, half of them in each
of two processes side by side (``.ci/run``): a clean machine otherwise compiles them one after
the other inside pytest, most of the suite's time on two cores.  The tests then load them.

    .venv/bin/python .ci/warm.py 2d & .venv/bin/python .ci/warm.py 3d & wait

Each half runs a small scene through the generator and every quantity of the coarse-graining
(both estimators and kernels, in memory and to netCDF, one and two threads); what it does not
reach compiles in the tests as before, so this only moves work, never skips it.
"""

from __future__ import annotations

import sys
import tempfile
import time
import warnings
from pathlib import Path

import granpost

ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"


def main(which: str) -> None:
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="granpost-warm-") as tmp:
        run = Path(tmp) / "run.h5md"
        if which == "2d":
            granpost.simulate("thermal-walls-300", run, progress=False,
                              updates={"time.equilibrate": 1.0, "time.end": 3.0, "particles.count": 100})
            cells = (5, 5)
        else:
            granpost.simulate("periodic-elastic-3d", run, progress=False,
                              updates={"time.equilibrate": 0.0, "time.end": 1.0})
            cells = (3, 3, 3)
        for kw in ({}, {"estimator": "both", "kernel": "both"}):
            granpost.coarse_grain(run, cells, ALL, **kw)
        granpost.coarse_grain(run, cells, ALL, threads=2)
        granpost.coarse_grain_to_netcdf(run, Path(tmp) / "out.nc", cells, ALL, threads=1, chunk=8)
    print(f"warm {which}: {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "2d")
