"""Reader benchmark: milliseconds per frame, from a granpost run file, from a LAMMPS text dump
(granpost's own reader) and from the run file through MDAnalysis's H5MD reader.

The thesis's system (thermal-walls-300, 300 discs) is simulated for --frames snapshots and
written out as a LAMMPS `dump custom` (id type x y z vx vy vz radius mass, 17 significant
digits). Each source is then read frame by frame, all frames, best of --repeat; the first pass
over each file is not timed (the page cache is warm for all three). Also timed: a selection of
a tenth of the frames from the dump, which costs what those frames cost (the dump is indexed
once).

    .venv/bin/python benchmarks/readers.py [--frames 1001] [--repeat 3] [--out benchmarks/results/readers.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import granpost
from granpost.coarse.source import open_source
from _report import write_json  # noqa: E402  (benchmarks/ is on sys.path)

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.test_lammps_dump import DT, write_dump  # noqa: E402  (the dump writer the tests use)


def _per_frame(read, ks, repeat):
    read(ks[0])
    best = np.inf
    for _ in range(repeat):
        w = time.perf_counter()
        for k in ks:
            read(int(k))
        best = min(best, (time.perf_counter() - w) / len(ks))
    return 1e3 * best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=1001)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/results/readers.json")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run_path = tmp / "run.h5md"
        end = 10.0 + 0.1 * (args.frames - 1)
        granpost.simulate("thermal-walls-300", run_path, progress=False,
                          updates={"time.equilibrate": 10.0, "time.end": end})
        run = granpost.open_run(run_path)
        dump = tmp / "run.lammpstrj"
        write_dump(dump, run, shuffle=False)
        ks = np.arange(run.n_snapshots)
        rows = {}
        src = open_source(run)
        rows["granpost run file (h5py)"] = _per_frame(src.frame, ks, args.repeat)
        w = time.perf_counter()
        dsrc = open_source(dump, dt=DT)
        index_s = time.perf_counter() - w
        rows["LAMMPS text dump (granpost)"] = _per_frame(dsrc.frame, ks, args.repeat)
        rows["LAMMPS dump, every 10th frame"] = _per_frame(dsrc.frame, ks[::10], args.repeat)
        u = run.to_universe()
        rows["run file through MDAnalysis (H5MD)"] = _per_frame(lambda k: u.trajectory[k].positions, ks,
                                                                 args.repeat)
        size = dict(run=run_path.stat().st_size, dump=dump.stat().st_size)
    print(f"\n{'source':<38}{'ms / frame':>12}")
    for name, ms in rows.items():
        print(f"{name:<38}{ms:>12.3f}")
    print(f"\nindexing the dump ({args.frames} frames, {size['dump'] / 1e6:.1f} MB): {index_s:.2f} s")
    write_json(args.out, rows=rows, index_seconds=index_s, frames=args.frames, bytes=size)


if __name__ == "__main__":
    main()
