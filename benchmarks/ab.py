"""Same-run comparison of this working tree with another commit: engine rate and coarse-graining time.

A git worktree of REV is made in a scratch folder and imported through PYTHONPATH, so both
versions run with this tree's .venv; the two are timed alternately (--rounds times) on one
fixed run file (written once, by this tree), best of 3 inside each process, the order of the
two swapped from round to round, and the ratio after/before is printed per case. The worktree and the run file are removed afterwards.

    .venv/bin/python benchmarks/ab.py b89065d [--rounds 2] [--long T] [--tree DIR] [--out benchmarks/results/ab.json]

Cases: the event loop alone for 4000 elastic discs/spheres at phi = 0.5 (periodic), and
coarse-graining thermal-walls-300 (50 time units, 501 snapshots) on 19 x 19 cells with
fields, the exact balance and every quantity.  With ``--long T`` instead: the thesis's long
run (thermal-walls-300, ``T`` time units from ``equilibrate: 0``, snapshots every 0.1, as
``benchmarks/pipeline.py``'s threads rows) written to netCDF with every quantity, with 1 and
with 2 threads, one fresh process per timing (warmed on 200 snapshots first), with its peak
memory; the previous output is deleted untimed.  With ``--large N`` instead: the event loop alone for N
discs and N spheres at phi = 0.5 (periodic, elastic), each from one equilibrated fluid state
(a disordered start run 4 time units, saved once by this tree), timed over ``--collisions``
collisions after a rebuild as a run makes at every checkpoint (from ``RENUMBER_MIN``
particles on it renumbers them along the Morton curve), best of 2 per process.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _report import write_json  # noqa: E402  (benchmarks/ is on sys.path)

ROOT = Path(__file__).resolve().parents[1]
#: the environment as the user gave it: importing granpost here sets OMP_WAIT_POLICY, which the
#: children must not inherit (each version runs with its own defaults)
_USER_ENV = dict(os.environ)

#: the children's periodic elastic scene of n grains at packing fraction phi
_SCENE = r"""
import math
from granpost import Scene

def scene(d, n, phi, kind="lattice"):
    L = (n * (math.pi / 4 if d == 2 else math.pi / 6) / phi) ** (1 / d)
    return Scene.from_dict(dict(name="b", dimension=d, box=[L] * d, periodic=[True] * d,
        particles=dict(count=n, diameter=1.0), restitution=1.0,
        initial=dict(kind=kind, temperature=1.0, seed=1),
        time=dict(equilibrate=0.0, end=1.0, snapshot_every=0.1), log_events=False))
"""

_TIMED = _SCENE + r"""
import json, math, sys, time
from granpost import coarse_grain, open_run
from granpost.engine import Engine
from granpost.initial import initial_state

out = {}
for d in (2, 3):
    sc = scene(d, 4000, 0.5)
    p, v = initial_state(sc)
    e = Engine(sc, p, v)
    e.run_until(5.0, log_on=False)
    best = 0.0
    for _ in range(3):
        c0, t0 = e.n_collisions, time.perf_counter()
        e.run_until(e.time + (8.0 if d == 2 else 6.0), log_on=False)
        best = max(best, (e.n_collisions - c0) / (time.perf_counter() - t0))
    out[f"engine {d}D (collisions/s)"] = best
run = open_run(sys.argv[1])
ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"
coarse_grain(run, (19, 19), ALL, snapshots=slice(0, 3))  # compile / load the cache
for name, q in (("fields", "fields"), ("exact balance", "balance"), ("every quantity", ALL)):
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        coarse_grain(run, (19, 19), q)
        best = min(best, time.perf_counter() - t0)
    out[f"coarse-grain {name} (s)"] = best
import granpost
print(json.dumps({"imported": granpost.__file__, **out}))
"""


_LONG = r"""
import json, os, resource, sys, time
from granpost import coarse_grain, coarse_grain_to_netcdf
run, out, threads = sys.argv[1], sys.argv[2], int(sys.argv[3])
ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"
coarse_grain(run, (19, 19), ALL, snapshots=slice(0, 200), threads=threads)  # compile / load, warm
if os.path.exists(out):
    os.unlink(out)
t0 = time.perf_counter()
coarse_grain_to_netcdf(run, out, (19, 19), ALL, threads=threads)
t = time.perf_counter() - t0
os.unlink(out)
import granpost
print(json.dumps({"imported": granpost.__file__, f"long run, {threads} thread(s) (s)": t,
                  f"long run, {threads} thread(s), peak memory (MB)": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3}))
"""


_LARGE = _SCENE + r"""
import json, sys, time
import numpy as np
from granpost.engine import Engine
path, d, n, collisions = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
sc = scene(d, n, 0.5, "disordered")
ck = dict(np.load(path))
rate = float(ck.pop("rate")[0])
e = Engine.from_checkpoint(sc, ck)
e.run_until(e.time + 1e4 / rate, log_on=False)  # compile / load the cache
best = 0.0
for _ in range(2):
    e.rebuild()
    t0, c0, w0 = e.time, e.n_collisions, time.perf_counter()
    e.run_until(t0 + collisions / rate, log_on=False)
    best = max(best, (e.n_collisions - c0) / (time.perf_counter() - w0))
import granpost
print(json.dumps({"imported": granpost.__file__, f"engine {d}D N = {n} (collisions/s)": best}))
"""


def _large_states(tmp: Path, n: int) -> list[tuple[int, Path]]:
    """Equilibrated fluids of n discs and n spheres at phi = 0.5, saved as checkpoints (with the
    collision rate, to size the timed spans)."""
    from generator import collision_rate  # benchmarks/generator.py

    out = []
    for d in (2, 3):
        rate, eng, ratio = collision_rate(d, n, 0.5)
        eng.rebuild(renumber=False)
        path = tmp / f"fluid-{d}d-{n}.npz"
        np.savez(path, rate=np.array([rate]), **eng.checkpoint())
        print(f"{d}D N = {n}: equilibrated, {ratio:.2f} of Enskog's collision rate", flush=True)
        out.append((d, path))
    return out


def _time(tree: Path, run: Path, code: str = _TIMED, *args: str) -> dict:
    """The timings of the granpost in ``tree``, in a fresh process.

    The child runs in ``tree`` with ``tree`` first on PYTHONPATH: a ``python -c`` puts its
    working directory first on ``sys.path``, so a child started in this tree would import this
    tree's granpost whatever PYTHONPATH says (this script measured this tree twice until it
    checked); the child reports the granpost it imported and that is checked.
    """
    env = {k: v for k, v in _USER_ENV.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(tree)
    res = subprocess.run([sys.executable, "-W", "ignore", "-c", code, str(run), *args], env=env, cwd=tree,
                         capture_output=True, text=True, check=True)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    imported = Path(out.pop("imported")).resolve()
    if not imported.is_relative_to(tree.resolve()):
        raise RuntimeError(f"the child imported {imported}, not the granpost of {tree}")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rev", help="the commit to compare with (before)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--long", type=float, default=0.0, metavar="T",
                    help="instead: the long run of T time units to netCDF, 1 and 2 threads")
    ap.add_argument("--large", type=int, default=0, metavar="N",
                    help="instead: the event loop alone for N discs and N spheres at phi = 0.5")
    ap.add_argument("--collisions", type=float, default=2e6, help="collisions per timed span of --large")
    ap.add_argument("--tree", default="", metavar="DIR",
                    help="an existing checkout of REV to use (kept): its compiled kernels are reused, where a "
                         "fresh worktree compiles them again (about 5 minutes)")
    ap.add_argument("--out", default="benchmarks/results/ab.json")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="granpost-ab-"))
    tree = Path(args.tree) if args.tree else tmp / "before"
    try:
        if args.tree:
            head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tree, capture_output=True, text=True, check=True)
            want = subprocess.run(["git", "rev-parse", args.rev], cwd=ROOT, capture_output=True, text=True, check=True)
            if head.stdout.strip() != want.stdout.strip():
                raise SystemExit(f"--tree {tree} is at {head.stdout.strip()[:10]}, not at {args.rev}")
        else:
            subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tree), args.rev], cwd=ROOT, check=True)
        import granpost

        run = tmp / "tw.h5md"
        if args.large:
            states = _large_states(tmp, args.large)
        else:
            upd = ({"time.equilibrate": 0.0, "time.end": args.long, "time.snapshot_every": 0.1} if args.long
                   else {"time.equilibrate": 20.0, "time.end": 70.0})
            granpost.simulate("thermal-walls-300", run, progress=False, updates=upd)
        rows = {"before": [], "after": []}
        for k in range(args.rounds):
            # the order alternates from round to round: whichever side runs second in a round
            # may find the machine in another state (the same engine measured 0.88x second)
            sides = (("before", tree), ("after", ROOT))
            for side, where in (sides if k % 2 == 0 else sides[::-1]):
                if args.large:
                    row = {}
                    for d, path in states:
                        row.update(_time(where, path, _LARGE, str(d), str(args.large), str(args.collisions)))
                    rows[side].append(row)
                    continue
                if not args.long:
                    rows[side].append(_time(where, run))
                    continue
                row = {}
                for th in (1, 2):
                    row.update(_time(where, run, _LONG, str(tmp / "long.nc"), str(th)))
                rows[side].append(row)
    finally:
        if not args.tree:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    keys = list(rows["after"][0])
    best = {side: {k: (max if "collisions" in k else min)(r[k] for r in rows[side]) for k in keys} for side in rows}
    if args.long:
        for side in best:
            best[side]["long run, speed-up per core"] = (best[side]["long run, 1 thread(s) (s)"]
                                                         / best[side]["long run, 2 thread(s) (s)"] / 2)
        keys.append("long run, speed-up per core")
    # the median of the rounds' ratios, each round's two sides run one after the other: on a
    # noisy machine a best-of can come from one lucky run (a two-thread long run moved from
    # 15 to 20 s between rounds of the same tree)
    paired = {k: float(np.median([a[k] / b[k] for a, b in zip(rows["after"], rows["before"])]))
              for k in keys if k in rows["after"][0]}
    head = f"{'case':<48} {args.rev[:10]:>12} {'this tree':>12} {'after/before':>13} {'median pair':>12}"
    print(head)
    print("-" * len(head))
    for k in keys:
        b, a = best["before"][k], best["after"][k]
        med = f"{paired[k]:12.3f}" if k in paired else f"{'':>12}"
        print(f"{k:<48} {b:12.4g} {a:12.4g} {a / b:13.3f} {med}")
    print("(rates and speed-ups: higher is better; times and memory: lower is better; best of the rounds,\n"
          " and the median over the rounds of each round's after/before)")
    write_json(args.out, rev=args.rev, rounds=rows, best=best, median_pair_ratio=paired)


if __name__ == "__main__":
    main()
