"""Pipeline benchmark: the cost of the analysis against the cost of the simulation it analyses.

For each system, simulate it (``granpost.simulate``: snapshots and event log written) and
coarse-grain the run with each quantity group alone and with all of them (exact estimator,
volume kernel, one thread), and print the ratio analysis / simulation.  Goals (issue
"performance"): all quantities <= 1.0, fields alone <= 0.2.

Systems:

* ``tw300``: thermal-walls-300 (the thesis's system, 300 discs, phi = 0.59, walls at T = 1
  and 5), ``--time`` time units with snapshots every 0.1, on the thesis's 19 x 19 cells;
* ``tw4800``: thermal-walls-4800 (4 800 discs in 80 x 80), ``--time / 5`` time units, on
  76 x 76 cells (the same cell size);
* ``p3d``: 32 000 elastic spheres, fully periodic, phi = 0.3, ``--time / 50`` time units with
  snapshots every 0.1, on 16^3 cells;

then the threads rows: first what the machine's cores give its own compute (``threads``
copies of a pure-Python loop side by side against one alone: on a virtual machine whose cores
are hyperthreads of one physical core, or shared, no program reaches ``threads`` times its
one-core speed), then the full set on the thesis system's long run (``--threads-time`` time
units, 1000 as the thesis's runs), written to netCDF as the workflow and the CLI do, with 1
and with ``--threads`` threads (the run cut into time chunks coarse-grained side by side), on
an idle machine and with a second process spinning on one core ("loaded"); each timing in a
fresh process, as a workflow job runs it (best of ``--repeat``, the thread counts alternated).

The "fresh" columns time the fields and the full set once more in fresh processes (best of
``--repeat``), as a workflow job or a CLI call runs them: the kernels loaded from the cache by a
call on the run's first few snapshots, then the whole run timed (:data:`_FRESH`).  In this
process a call finds the memory earlier calls freed; a fresh one takes every page of its result
from the kernel, about 1 ms per megabyte on our virtual machines.

The "in kernels" column is the time spent inside the compiled kernels (``granpost/_kernels``)
during one more call of each quantity group, from ``cProfile``'s own time of each kernel call
(the compiled code runs inside that one call, so the profiler's cost per Python call does not
enter it), and its ratio to the simulation: the floor of the analysis as the kernels are
written today, with no Python, numpy or file reading at all.

Every other timing is the best of ``--repeat`` runs in this process (the first also compiles or
loads the cached kernels, and noise only ever slows a run down); compare ratios, not times:
the machines are shared.

    .venv/bin/python benchmarks/pipeline.py [--time 100] [--repeat 2] [--systems tw300,tw4800,p3d]
                                            [--threads 2] [--threads-time 1000]
                                            [--out benchmarks/results/pipeline.json]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import os
import pstats
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import granpost
from granpost import Scene, coarse_grain, load_scene, simulate
from granpost.limits import snapshot_bytes
from _report import machine_speedup, spinning, write_json  # noqa: E402  (benchmarks/ is on sys.path)
from ab import _LONG, ROOT, _time  # noqa: E402

GROUPS = ["fields", "balance", "temperature", "pressure", "heat_flux", "viscosity"]
ALL = ",".join(GROUPS)


def systems(T: float) -> dict:
    tw300 = load_scene("thermal-walls-300")
    tw4800 = load_scene("thermal-walls-4800")
    p3 = load_scene("periodic-elastic-3d").to_dict()
    L = (32000 * math.pi / 6 / 0.3) ** (1 / 3)
    p3.update(name="periodic-3d-32000", box=[L, L, L], particles=dict(p3["particles"], count=32000))
    return {
        "tw300": (tw300, {"time.equilibrate": 0.0, "time.end": T, "time.snapshot_every": 0.1}, (19, 19)),
        "tw4800": (tw4800, {"time.equilibrate": 0.0, "time.end": T / 5, "time.snapshot_every": 0.1}, (76, 76)),
        "p3d": (Scene.from_dict(p3), {"time.equilibrate": 0.0, "time.end": T / 50, "time.snapshot_every": 0.1},
                (16, 16, 16)),
    }


def best(f, repeat, before=None):
    """The least time of ``repeat`` calls of ``f``, each after an untimed call of ``before``."""
    t = math.inf
    for _ in range(repeat):
        if before is not None:
            before()
        t0 = time.perf_counter()
        f()
        t = min(t, time.perf_counter() - t0)
    return t


def kernel_seconds(f) -> float:
    """Seconds inside the compiled kernels of ``granpost/_kernels`` during one call of ``f``."""
    pr = cProfile.Profile()
    pr.enable()
    try:
        f()
    finally:
        pr.disable()
    kernels = os.sep + os.path.join("granpost", "_kernels") + os.sep
    return sum(v[2] for k, v in pstats.Stats(pr, stream=io.StringIO()).stats.items() if kernels in k[0])


#: one quantity set in a fresh process, as a workflow job or a CLI call runs it: the kernels are
#: loaded (from the cache) by a call on the run's first snapshots (enough grains for the
#: parallel builds), then one call on the whole run is timed, with its page faults
_FRESH = r"""
import json, math, resource, sys, time
from granpost import coarse_grain, open_run
run, quantities = open_run(sys.argv[1]), sys.argv[3]
cells = tuple(int(c) for c in sys.argv[2].split(","))
k = max(3, math.ceil(2000 / run.scene.count) + 1)
coarse_grain(run, cells, quantities, snapshots=slice(0, k), threads=1)
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
t0 = time.perf_counter()
coarse_grain(run, cells, quantities, threads=1)
t = time.perf_counter() - t0
import granpost
print(json.dumps({"imported": granpost.__file__, "seconds": t,
                  "page faults": resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0}))
"""


def fresh_call(run_path: Path, cells, quantities: str) -> tuple[float, int]:
    """Seconds and page faults of one coarse-graining in a fresh process (:data:`_FRESH`).

    In this process every call after the first finds memory the calls before it freed and kept
    (granpost/_allocator.py); a fresh process takes every page of its result from the kernel,
    and on our virtual machines that costs about 1 ms per megabyte (docs/fields.md, "Stop 41")."""
    got = _time(ROOT, run_path, _FRESH, ",".join(str(c) for c in cells), quantities)
    return got["seconds"], int(got["page faults"])


def fresh_long_run(run_path: Path, out: Path, threads: int) -> tuple[float, float]:
    """Seconds and peak memory (MB) of the long run to netCDF in a fresh process (warmed on 200
    snapshots first; ``out`` deleted before, untimed: replacing a 1.8 GB file costs about 1 s),
    as a workflow job or a CLI call runs it: ``benchmarks/ab.py``'s ``--long`` child on this
    tree.  In one process a run after others reuses their grown heap, and the two-thread run
    gained most (7.15 s against 8.3 s fresh, stop 32: the page faults of its workers' fresh memory)."""
    got = _time(ROOT, run_path, _LONG, str(out), str(threads))
    return got[f"long run, {threads} thread(s) (s)"], got[f"long run, {threads} thread(s), peak memory (MB)"]


def threads_table(tmp: Path, args) -> list[dict]:
    """The full set on the thesis system's long run, to netCDF, 1 against ``args.threads``
    threads, idle and with one spinning process."""
    sc, upd, cells = systems(args.threads_time)["tw300"]
    run_path, out = tmp / "long.h5md", tmp / "long.nc"
    t_sim = best(lambda: simulate(sc, run_path, updates=upd, progress=False, overwrite=True), 1)
    n_snap = granpost.open_run(run_path).n_snapshots
    print(f"\nthreads: thermal-walls-300, {args.threads_time:g} time units ({n_snap} snapshots, simulated in "
          f"{t_sim:.2f} s), every quantity to netCDF")
    rows = []
    ceiling = machine_speedup(args.threads)
    print(f"the machine: {args.threads} copies of a pure-Python loop side by side run {ceiling['speedup']:.2f} times "
          f"as fast as one ({ceiling['per_core']:.2f} per core): a ceiling for the speed-up per core below")
    for load in ("idle", "loaded"):
        with spinning(1 if load == "loaded" else 0):
            t = {th: math.inf for th in (1, args.threads)}
            peak = dict.fromkeys(t, 0.0)
            for _ in range(args.repeat):
                for th in t:
                    seconds, mb = fresh_long_run(run_path, out, th)
                    t[th], peak[th] = min(t[th], seconds), max(peak[th], mb)
        tn = t[args.threads]
        rows.append(dict(system="tw300", time=args.threads_time, snapshots=n_snap, load=load,
                         threads=args.threads, one_thread=t[1], seconds=tn, speedup=t[1] / tn,
                         per_core=t[1] / tn / args.threads, simulate_seconds=t_sim, machine=ceiling,
                         peak_memory_mb={str(th): mb for th, mb in peak.items()}))
        print(f"{load}: 1 thread {t[1]:.2f} s, {args.threads} threads {tn:.2f} s: speed-up {t[1] / tn:.2f} "
              f"({t[1] / tn / args.threads:.2f} per core); analysis / simulation {tn / t_sim:.1f}", flush=True)
    out.unlink(missing_ok=True)
    run_path.unlink(missing_ok=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--time", type=float, default=100.0, help="time units of the thesis system")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--systems", default="tw300,tw4800,p3d")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="threads of the threads rows")
    ap.add_argument("--threads-time", type=float, default=1000.0,
                    help="time units of the threads rows' run (0: no threads rows)")
    ap.add_argument("--out", default="benchmarks/results/pipeline.json")
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # empty cells give NaN temperatures by design
    tmp = Path(tempfile.mkdtemp(prefix="granpost-pipeline-"))
    rows, threads_rows = [], []
    try:
        for key in [k for k in args.systems.split(",") if k]:
            sc, upd, cells = systems(args.time)[key]
            run_path = tmp / f"{key}.h5md"

            t_sim = best(lambda sc=sc, out=run_path, upd=upd: simulate(sc, out, updates=upd, progress=False,
                                                                       overwrite=True), args.repeat)
            run = granpost.open_run(run_path)
            n_ev, n_snap = run.n_events, run.n_snapshots
            size = run_path.stat().st_size
            ran = sc.with_updates(upd)  # the scene as run (its snapshot count)
            snap_bytes = snapshot_bytes(ran) / ran.n_snapshots  # per snapshot, as stored
            per_mevent = (size - snapshot_bytes(ran)) / max(n_ev, 1) * 1e6
            print(f"\n{key}: {sc.count} grains, {n_snap} snapshots, {n_ev} events, "
                  f"simulated in {t_sim:.3f} s, run file {size / 1e6:.1f} MB "
                  f"({snap_bytes / 1e3:.1f} kB per snapshot, {per_mevent / 1e6:.0f} MB per million events); "
                  f"cells {cells}")
            print(f"{'quantities':<58} {'time (s)':>9} {'/ sim':>7} {'us/event':>9} {'in kernels':>11} {'/ sim':>7}"
                  f" {'fresh (s)':>10} {'/ sim':>7}")
            for q in GROUPS + [ALL]:
                call = (lambda run=run, cells=cells, q=q: coarse_grain(run, cells, q, threads=1))
                t = best(call, args.repeat)
                tk = min(kernel_seconds(call) for _ in range(args.repeat))
                r = dict(system=key, n=sc.count, snapshots=n_snap, events=n_ev, cells=list(cells),
                         quantities=q, seconds=t, simulate_seconds=t_sim, ratio=t / t_sim,
                         us_per_event=1e6 * t / max(n_ev, 1), kernel_seconds=tk, kernel_ratio=tk / t_sim,
                         run_file_bytes=size, bytes_per_snapshot=snap_bytes, bytes_per_million_events=per_mevent)
                fresh = ""
                if q in (GROUPS[0], ALL):  # the fields and the full set, each in fresh processes too
                    tf, faults = min(fresh_call(run_path, cells, q) for _ in range(args.repeat))
                    r.update(fresh_seconds=tf, fresh_ratio=tf / t_sim, fresh_page_faults=faults)
                    fresh = f" {tf:10.3f} {tf / t_sim:7.2f}"
                rows.append(r)
                print(f"{q:<58} {t:9.3f} {r['ratio']:7.2f} {r['us_per_event']:9.2f} {tk:11.3f} {r['kernel_ratio']:7.2f}"
                      + fresh, flush=True)
            run_path.unlink()
        if args.threads > 1 and args.threads_time > 0:
            threads_rows = threads_table(tmp, args)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load = os.getloadavg()
    write_json(args.out, meta=dict(load=load, time=args.time, repeat=args.repeat, date=time.strftime("%Y-%m-%d")),
               rows=rows, threads=threads_rows)


if __name__ == "__main__":
    main()
