"""Coarse-graining benchmark: time per snapshot and per event, exact vs Euler, cost vs error, memory.

1. thermal-walls-300 (300 discs between thermal walls, the thesis's system) on 19x19 cells,
   ``--time`` time units after a short equilibration, snapshots every 0.1: time per snapshot
   for the fields (volume kernel) and time per interval / per event for the balance terms
   with the exact and the Euler estimator (goal: exact <= 2x Euler).
2. Cost versus error over the snapshot interval dt (every k-th snapshot): run time and the
   mean absolute momentum-balance residual (thesis 4.7, Er) of each estimator.
3. Threads on a shared machine: the fields and exact balance of the same run in a fresh
   process, with the machine idle and with a second process spinning on one core: every
   kernel parallel with OpenMP's spinning wait (``OMP_WAIT_POLICY=ACTIVE``) and with
   sleeping workers (``PASSIVE``), granpost's default (sleeping workers, and the serial
   build below ``PARALLEL_MIN_ITEMS`` items, granpost/_numba.py) and one thread.
4. Peak memory of ``coarse_grain_to_netcdf`` for 10^5 discs (phi = 0.3, periodic) with 11 and
   21 snapshots: bounded by the chunk, independent of the run's length (tracemalloc peak of
   the numpy/Python allocations).

    .venv/bin/python benchmarks/coarse_grain.py [--time 100] [--out benchmarks/results/coarse_grain.json]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

import granpost
from granpost import Scene, coarse_grain, coarse_grain_to_netcdf
from _report import spinning, write_json  # noqa: E402  (benchmarks/ is on sys.path)


def timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


_TIMED = """
import sys, time
import granpost
run = granpost.open_run(sys.argv[1])
granpost.coarse_grain(run, (19, 19), "fields,balance", snapshots=slice(0, 3))  # compile / load the cache
best = 1e300
for _ in range(3):
    t0 = time.perf_counter()
    granpost.coarse_grain(run, (19, 19), "fields,balance")
    best = min(best, time.perf_counter() - t0)
print(best)
"""


def thread_rows(run_path):
    """Fields + exact balance in a fresh process per setting, idle and with one core loaded."""
    settings = [("spinning workers, all parallel", {"OMP_WAIT_POLICY": "ACTIVE", "GRANPOST_PARALLEL_MIN_ITEMS": "1"}),
                ("sleeping workers, all parallel", {"GRANPOST_PARALLEL_MIN_ITEMS": "1"}),
                ("granpost default", {}),
                ("one thread", {"NUMBA_NUM_THREADS": "1"})]
    rows = []
    for load in (False, True):
        with spinning(1 if load else 0):
            for name, env in settings:
                e = {k: v for k, v in os.environ.items()
                     if k not in ("OMP_WAIT_POLICY", "NUMBA_NUM_THREADS", "GRANPOST_PARALLEL_MIN_ITEMS")}
                e.update(env)
                out = subprocess.run([sys.executable, "-c", _TIMED, str(run_path)], env=e, check=True,
                                     capture_output=True, text=True)
                rows.append(dict(setting=name, loaded=load, t_s=float(out.stdout.split()[-1])))
    print("\nthreads: fields + exact balance, best of 3, a fresh process per row; 'loaded': a second "
          "process spins on one core")
    head = f"{'setting':<32} {'idle s':>8} {'loaded s':>9} {'loaded/idle':>12}"
    print(head)
    print("-" * len(head))
    for name, _ in settings:
        t_idle = next(r["t_s"] for r in rows if r["setting"] == name and not r["loaded"])
        t_load = next(r["t_s"] for r in rows if r["setting"] == name and r["loaded"])
        print(f"{name:<32} {t_idle:8.2f} {t_load:9.2f} {t_load / t_idle:12.2f}")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--time", type=float, default=100.0, help="recorded time units of thermal-walls-300")
    ap.add_argument("--big", type=int, default=100_000, help="particles of the memory case")
    ap.add_argument("--out", default="benchmarks/results/coarse_grain.json")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="granpost-bench-"))
    try:
        run_benchmarks(args, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run_benchmarks(args, tmp):
    run_path = tmp / "walls.h5md"
    granpost.simulate("thermal-walls-300", run_path, progress=False,
                      updates={"time.equilibrate": 20.0, "time.end": 20.0 + args.time})
    run = granpost.open_run(run_path)
    n_snap, n_ev = run.n_snapshots, run.n_events
    coarse_grain(run, (19, 19), "fields,balance", estimator="both", snapshots=slice(0, 3))  # compile
    t_fields, _ = timed(lambda: coarse_grain(run, (19, 19), "fields"))
    t_exact, ds_x = timed(lambda: coarse_grain(run, (19, 19), "balance", estimator="exact"))
    t_euler, ds_e = timed(lambda: coarse_grain(run, (19, 19), "balance", estimator="euler"))
    res = dict(snapshots=n_snap, events=n_ev, t_fields_s=t_fields, t_exact_s=t_exact, t_euler_s=t_euler,
               fields_ms_per_snapshot=1e3 * t_fields / n_snap,
               exact_us_per_event=1e6 * t_exact / n_ev, euler_us_per_event=1e6 * t_euler / n_ev,
               exact_over_euler=t_exact / t_euler)
    print(f"thermal-walls-300, 19x19 cells, {n_snap} snapshots, {n_ev} events")
    print(f"  fields (volume kernel): {res['fields_ms_per_snapshot']:.2f} ms per snapshot")
    print(f"  balance exact: {t_exact:.2f} s ({res['exact_us_per_event']:.2f} us/event), "
          f"Euler: {t_euler:.2f} s ({res['euler_us_per_event']:.2f} us/event), exact/Euler = {res['exact_over_euler']:.2f}")

    rows = []
    for k in (1, 2, 4, 8, 16):
        te, de = timed(lambda k=k: coarse_grain(run, (19, 19), "balance", estimator="euler", snapshots=slice(0, None, k)))
        tx, dx = timed(lambda k=k: coarse_grain(run, (19, 19), "balance", estimator="exact", snapshots=slice(0, None, k)))
        rows.append(dict(dt=0.1 * k, intervals=int(de.sizes["interval"]), t_euler_s=te, t_exact_s=tx,
                         Er_euler=float(np.abs(de.momentum_residual).mean()),
                         Er_exact=float(np.abs(dx.momentum_residual).mean()),
                         Er_euler_energy=float(np.abs(de.energy_residual).mean()),
                         Er_exact_energy=float(np.abs(dx.energy_residual).mean())))
    print("\ncost versus error (momentum balance, mean |change - sum of terms| per cell and interval)")
    head = f"{'dt':>5} {'intervals':>9} {'Euler s':>8} {'exact s':>8} {'Er Euler':>10} {'Er exact':>10}"
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['dt']:5.1f} {r['intervals']:9d} {r['t_euler_s']:8.2f} {r['t_exact_s']:8.2f} "
              f"{r['Er_euler']:10.3g} {r['Er_exact']:10.3g}")

    threads = thread_rows(run_path)

    mem = []
    L = math.sqrt(args.big * math.pi / 4 / 0.3)
    for end in (0.5, 1.0):
        doc = dict(name="big-2d", dimension=2, box=[L, L], periodic=[True, True],
                   particles=dict(count=args.big, diameter=1.0), restitution=1.0,
                   initial=dict(kind="random", temperature=1.0, seed=1),
                   time=dict(equilibrate=0.0, end=end, snapshot_every=0.05))
        big = tmp / f"big{end}.h5md"
        granpost.simulate(Scene.from_dict(doc), big, progress=False)
        tracemalloc.start()
        t_big, _ = timed(lambda big=big: coarse_grain_to_netcdf(big, tmp / "big.nc", (200, 200), "fields,balance,temperature",
                                                        chunk=4, overwrite=True))
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        r = granpost.open_run(big)
        mem.append(dict(particles=args.big, snapshots=r.n_snapshots, events=r.n_events, cells="200x200",
                        chunk=4, peak_mib=peak / 2**20, t_s=t_big))
        print(f"\n{args.big} discs, {r.n_snapshots} snapshots, {r.n_events} events, 200x200 cells, chunk 4: "
              f"peak {peak / 2**20:.0f} MiB, {t_big:.1f} s")
    write_json(args.out, thermal_walls=res, cost_vs_error=rows, threads=threads, memory=mem)


if __name__ == "__main__":
    main()
