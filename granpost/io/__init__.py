"""Run files: H5MD snapshots plus the complete event log in one HDF5 file.

Layout (``docs/file-format.md`` has the full description)::

    /h5md                        version [1, 1], author, creator
    /particles/trajectory/
        box/        dimension=3, boundary; edges/{step,time,value}  (2D runs padded, z = 0)
        position/   {step, time, value (T, N, 3)}
        velocity/   {step, time, value (T, N, 3)}
    /observables/kinetic_energy/{step, time, value (T,)}
    /granpost/      attrs: scene (YAML), version, dimension, complete, summary items
        particles/  mass (N,), diameter (N,)
        events/     time (E,), i, j (E,) [j < 0: wall -(face + 1)], position_i/j (E, d),
                    velocity_{i,j}_{before,after} (E, d)   [NaN for the wall's j entries]

Units are the reduced units of docs/physics.md (diameter = mass = k_B T_ref = 1). The
``unit`` attributes say ``Angstrom`` and ``ps`` only so that MDAnalysis, which needs
a unit it knows, reads the numbers unchanged; ``/granpost`` attrs ``units`` says so.

The writer appends in compressed chunks in SWMR mode, so a killed run leaves a
file that reads up to its last flush.
"""

from __future__ import annotations

from .common import _EVENT_CHUNK, EVENT_FIELDS, UNITS_NOTE, RunFileError, atomic_save_npz, h5open  # noqa: F401
from .reader import Run, open_run
from .writer import RunWriter

__all__ = ["RunWriter", "Run", "open_run", "EVENT_FIELDS", "RunFileError"]
