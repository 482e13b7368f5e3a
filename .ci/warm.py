"""Compile granpost's kernels into the on-disk cache before the test suite, half of them in each
of two processes side by side (``make test`` on a machine whose cache is empty): otherwise the
tests compile them one after the other, most of the suite's time on a clean machine.  The tests
then load them.

    .venv/bin/python .ci/warm.py            # both halves side by side, once per kernel version
    .venv/bin/python .ci/warm.py 2d|3d      # one half, whatever the cache holds

Each half runs a small scene through the generator and every quantity of the coarse-graining
(both estimators and kernels, in memory and to netCDF, one and two threads); what it does not
reach compiles in the tests as before, so this only moves work, never skips it.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"


def half(which: str) -> None:
    """Run the 2D or the 3D half."""
    import granpost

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
        # the fields alone take a kernel of their own (no grain-cell pairs stored): 30 s of
        # the suite's time on a clean machine before it ran here
        granpost.coarse_grain(run, cells, "fields,temperature")
        granpost.coarse_grain(run, cells, ALL, threads=2)
        granpost.coarse_grain_to_netcdf(run, Path(tmp) / "out.nc", cells, ALL, threads=1, chunk=8)
    print(f"compiled the {which} kernels in {time.perf_counter() - t0:.0f} s", flush=True)


def _stamp() -> Path:
    """The file that says both halves ran into the cache of this version of the kernels."""
    import os

    import granpost._numba  # noqa: F401  (sets NUMBA_CACHE_DIR to the folder of this kernel version)

    return Path(os.environ["NUMBA_CACHE_DIR"]) / "warmed"


def cold() -> bool:
    """Whether the warm-up has not yet run for this version of the kernels (never, with
    ``NUMBA_DISABLE_JIT`` set: nothing is compiled then).  A cache that holds some kernels only
    (a benchmark that compiled the generator's) is still cold: the rest would compile in the
    tests one after the other."""
    import os

    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return False
    return not _stamp().exists()


def main(argv: list[str]) -> int:
    if argv:
        half(argv[0])
        return 0
    if not cold():
        return 0
    print("compiling the kernels into the cache (two processes, a few minutes, once)", flush=True)
    jobs = [subprocess.Popen([sys.executable, __file__, which]) for which in ("2d", "3d")]
    rc = max(job.wait() for job in jobs)
    if rc == 0:
        _stamp().write_text("both halves of .ci/warm.py ran into this cache\n")
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
