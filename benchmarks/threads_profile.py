"""Where a coarse-graining split in time chunks loses its cores: CPU time per thread, sampled.

The thesis's long run (thermal-walls-300, ``--time`` time units from ``equilibrate: 0``,
snapshots every 0.1) is coarse-grained to netCDF with every quantity, as the workflow and the
CLI do, with ``--threads`` threads, in this process (warmed on 200 snapshots first).  Every
0.1 s the CPU time of each of the process's threads is read from ``/proc`` (Linux), and the
run is cut at the moment the last worker thread stops computing: before it, the time chunks
(the workers, and the main thread appending each chunk to the file); after it, the last
chunk's append and the derived variables read back from the file.  The table gives each
phase's length and how many cores it kept busy on average, and the CPU time of every thread;
the per-core speed-up (issue "performance": at least 0.8) is what the one-thread run of
``benchmarks/ab.py --long`` or ``benchmarks/pipeline.py`` compares this with.

    .venv/bin/python benchmarks/threads_profile.py [--time 1000] [--threads 2]
                                                   [--out benchmarks/results/threads-profile.json]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import threading
import time
import warnings
from pathlib import Path

from _report import write_json  # noqa: E402  (benchmarks/ is on sys.path)

ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"
TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def thread_cpu() -> dict[int, float]:
    """CPU seconds (user + system) of each thread of this process, by native thread id."""
    out = {}
    for name in os.listdir(f"/proc/{os.getpid()}/task"):
        try:
            with open(f"/proc/{os.getpid()}/task/{name}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended between the listing and the read
            continue
        out[int(name)] = (int(fields[11]) + int(fields[12])) / TICK
    return out


def sampled(fn, period: float = 0.1):
    """Run ``fn()`` while a thread samples :func:`thread_cpu` every ``period`` seconds; returns
    the wall time, the samples ``[(seconds since the start, {thread: CPU seconds})]`` and the
    sampling thread's id."""
    samples, stop = [], threading.Event()
    t0 = time.perf_counter()

    def watch():
        while not stop.is_set():
            samples.append((time.perf_counter() - t0, thread_cpu()))
            time.sleep(period)

    w = threading.Thread(target=watch, daemon=True)
    w.start()
    try:
        fn()
    finally:
        wall = time.perf_counter() - t0
        stop.set()
        w.join()
    samples.append((wall, thread_cpu()))
    return wall, samples, w.native_id


def phases(samples, main: int, watcher: int, wall: float, workers: int) -> dict:
    """Per-thread CPU, and the chunk phase (until the last of the ``workers`` busiest threads
    other than the main one, the chunk workers, stops gaining CPU time) against the rest, with
    the cores each kept busy."""
    start = samples[0][1]
    last = {}
    for _, cpu in samples:
        last.update(cpu)  # a thread that ended keeps its last reading
    used = {k: v - start.get(k, 0.0) for k, v in last.items() if k != watcher}
    pool = sorted((k for k in used if k != main), key=lambda k: -used[k])[:workers]
    end_chunks = 0.0
    for (_, a), (tb, b) in zip(samples, samples[1:]):
        if any(b.get(k, a.get(k, 0.0)) > a.get(k, 0.0) for k in pool):
            end_chunks = tb

    def busy(lo, hi):
        tot = 0.0
        for (ta, a), (tb, b) in zip(samples, samples[1:]):
            if ta >= lo and tb <= hi + 1e-9:
                tot += sum(max(0.0, b.get(k, a.get(k, 0.0)) - a.get(k, 0.0)) for k in b if k != watcher)
        return tot / max(hi - lo, 1e-9)

    return dict(wall=wall, chunk_phase=end_chunks, chunk_phase_cores=busy(0.0, end_chunks),
                tail=wall - end_chunks, tail_cores=busy(end_chunks, wall), main_cpu=used.get(main, 0.0),
                other_cpu=sorted((v for k, v in used.items() if k != main and v > 0.05), reverse=True),
                total_cpu=sum(used.values()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--time", type=float, default=1000.0, help="time units of the long run")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/threads-profile.json")
    args = ap.parse_args()
    if not os.path.isdir(f"/proc/{os.getpid()}/task"):
        raise SystemExit("threads_profile.py reads the threads' CPU time from /proc (Linux only)")
    warnings.simplefilter("ignore")  # empty cells give NaN temperatures by design
    from granpost import coarse_grain, coarse_grain_to_netcdf, simulate

    tmp = Path(tempfile.mkdtemp(prefix="granpost-threads-"))
    try:
        run, out = tmp / "long.h5md", tmp / "long.nc"
        simulate("thermal-walls-300", run, progress=False,
                 updates={"time.equilibrate": 0.0, "time.end": args.time, "time.snapshot_every": 0.1})
        coarse_grain(run, (19, 19), ALL, snapshots=slice(0, 200), threads=args.threads)  # compile / load

        def job():
            coarse_grain_to_netcdf(run, out, (19, 19), ALL, threads=args.threads, progress=False)

        wall, samples, watcher = sampled(job)
        res = phases(samples, threading.get_native_id(), watcher, wall, args.threads)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"thermal-walls-300, {args.time:g} time units, every quantity to netCDF, {args.threads} threads: "
          f"{res['wall']:.2f} s, {res['total_cpu']:.2f} s of CPU")
    print(f"{'phase':<44} {'s':>7} {'cores busy':>11}")
    print(f"{'time chunks (until the last worker stops)':<44} {res['chunk_phase']:7.2f} {res['chunk_phase_cores']:11.2f}")
    print(f"{'last append, derived variables':<44} {res['tail']:7.2f} {res['tail_cores']:11.2f}")
    print(f"CPU per thread: main {res['main_cpu']:.2f} s, others " + ", ".join(f"{v:.2f}" for v in res["other_cpu"]))
    write_json(args.out, meta=dict(time=args.time, threads=args.threads, load=os.getloadavg(),
                                   date=time.strftime("%Y-%m-%d")), result=res)


if __name__ == "__main__":
    main()
