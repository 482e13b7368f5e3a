"""Write the regression cases of tests/test_regression.py: two small fixed runs and the datasets
that granpost d5d6084 (before the batched coarse-graining) made of them.

    .venv/bin/python tests/data/regression/make.py            # the runs, with this tree
    PYTHONPATH=<worktree of d5d6084> .venv/bin/python tests/data/regression/make.py --datasets

The runs are inputs (kept, so that a change of the generator does not touch this test); the
datasets are the reference: the speed work must reproduce them to round-off.
"""

import sys
import warnings
from pathlib import Path

import granpost

HERE = Path(__file__).resolve().parent
ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"
CASES = {
    "walls2d": dict(name="walls2d", dimension=2, box=[8.0, 8.0], periodic=[True, False], restitution=0.95,
                    particles=dict(count=30, diameter=1.0),
                    walls=dict(y_low=dict(kind="thermal", temperature=1.0), y_high=dict(kind="thermal", temperature=3.0)),
                    initial=dict(kind="lattice", temperature=1.0, seed=2),
                    time=dict(equilibrate=2.0, end=3.0, snapshot_every=0.1)),
    "gravity3d": dict(name="gravity3d", dimension=3, box=[4.0, 4.0, 6.0], periodic=[True, False, False],
                      gravity=0.5, restitution=0.9, particles=dict(count=20, diameter=1.0),
                      walls=dict(y_low=dict(kind="hard", restitution=0.8), y_high=dict(kind="hard"),
                                 z_low=dict(kind="thermal", temperature=2.0), z_high=dict(kind="hard")),
                      initial=dict(kind="lattice", temperature=1.0, seed=3),
                      time=dict(equilibrate=0.5, end=1.0, snapshot_every=0.05)),
}
CELLS = {"walls2d": (5, 4), "gravity3d": (2, 2, 3)}

def compact(src, dst):
    """A copy of a run file with every dataset contiguous and exactly its size (a run file
    preallocates its chunks: 2 MB for a few thousand events)."""
    import h5py

    with h5py.File(src, "r") as a, h5py.File(dst, "w") as b:
        for k, v in a.attrs.items():
            b.attrs[k] = v

        def visit(name, obj):
            if isinstance(obj, h5py.Group):
                g = b.require_group(name)
            else:
                g = b.create_dataset(name, data=obj[()])
            for k, v in obj.attrs.items():
                g.attrs[k] = v

        a.visititems(visit)


if __name__ == "__main__":
    for name, doc in CASES.items():
        run = HERE / f"{name}.h5md"
        if "--datasets" in sys.argv:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ds = granpost.coarse_grain(run, CELLS[name], ALL, estimator="both", kernel="both")
            # the values only (a netCDF of 150 small variables is mostly HDF5 overhead)
            import numpy as np

            np.savez_compressed(HERE / f"{name}.npz", **{v: ds[v].values for v in ds.data_vars})
        else:
            full = HERE / f"{name}.full.h5md"
            granpost.simulate(granpost.Scene.from_dict(doc), full, progress=False, overwrite=True)
            compact(full, run)
            full.unlink()

