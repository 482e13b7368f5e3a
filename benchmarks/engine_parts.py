"""Where the event loop's time goes, by parts: processor cycles per event in each part.

Our machines give no hardware counters (``perf stat``: ``cycles <not supported>``), so this
times the parts with the processor's time-stamp counter (``llvm.readcyclecounter``) in a copy
of the pair and shell branches of ``granpost._kernels.ed.run_events`` (the only events of a
periodic elastic fluid), built from the same helpers, prefetches included.  The timers cost a
few per cent; compare parts and sizes, not the rate with ``benchmarks/generator.py``'s.

    .venv/bin/python benchmarks/engine_parts.py [--sizes 4000,256000] [--dims 2,3] [--collisions 1e6]

Each size: an equilibrated fluid at phi = 0.5 (benchmarks/generator.py's), saved as a
checkpoint; four engines resumed from it run side by side, with and without the prefetches
(granpost/_kernels/memory.py) and with the per-particle arrays in one block (as the engine
lays them out) or each in an allocation of its own (as before).  Each timed span starts with a
rebuild (renumbered along the Morton curve from ``RENUMBER_MIN`` particles on); the order of the
variants is reversed every round, and each variant's span with the fewest cycles is printed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from granpost._kernels.ed import (EV_PAIR, S_EVENTS, S_PAIR, S_SHELL, S_STALE, ST_MAX_EVENTS, ST_REACHED,
                                  _advance, _collide_pair, _largest, _prefetch_next, _prefetch_particle,
                                  _rebuild_one, predict, queue_top, queue_update)
from granpost._numba import jit_kernel
from granpost.engine import Engine
from _report import write_json  # noqa: E402  (benchmarks/ is on sys.path)
from generator import collision_rate, scene  # noqa: E402

PARTS = ("calendar, pref.", "stale check", "adv.+collide", "predict", "calendar upd.", "list rebuild")


@intrinsic
def _cycles(_typingctx):
    def codegen(_context, builder, _sig, _args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen


@jit_kernel
def _run_parts(t_stop, max_events, box, periodic, state, cells, events, walls, run, acc, pf):
    tnow, pos, vel, tp, rad, mass, last, counter = state
    cpos, nbr, nnbr, ncell, clen, cfirst, cnext, cprev, cof = cells
    ev_time, ev_type, ev_partner, ev_pcount, queue, pcache = events
    wkind, wtemp, walpha, wdiffuse, wvib = walls
    rng, fpar, stats, virial, wall_impulse, work = run
    alpha = fpar[0]
    g = fpar[2]
    shell = fpar[3]
    rmax = _largest(rad)
    d = len(box)
    scratch = work[2]
    done = 0
    while True:
        if done >= max_events:
            return ST_MAX_EVENTS
        c0 = _cycles()
        i = queue_top(queue, ev_time)
        if i < 0:
            return ST_REACHED
        t = ev_time[i]
        if t > t_stop:
            return ST_REACHED
        typ = ev_type[i]
        tnow[0] = t
        done += 1
        stats[S_EVENTS] += 1
        if pf:
            _prefetch_next(queue, pos, vel, tp, rad, mass, last, counter, nbr, nnbr, ev_type, ev_partner,
                           ev_pcount)
            if typ == EV_PAIR:
                _prefetch_particle(ev_partner[i], pos, vel, tp, rad, mass, last, counter, nbr, nnbr, queue)
            _prefetch_particle(i, pos, vel, tp, rad, mass, last, counter, nbr, nnbr, queue)
        c1 = _cycles()
        acc[0] += c1 - c0
        if typ == EV_PAIR:
            j = ev_partner[i]
            if ev_pcount[i] != counter[j]:
                c2 = _cycles()
                acc[1] += c2 - c1
                stats[S_STALE] += 1
                predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                        wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
                c3 = _cycles()
                acc[3] += c3 - c2
                queue_update(queue, ev_time, i)
                acc[4] += _cycles() - c3
                continue
            c2 = _cycles()
            acc[1] += c2 - c1
            _advance(pos, vel, tp, i, t, g, d)
            _advance(pos, vel, tp, j, t, g, d)
            if _collide_pair(i, j, pos, vel, mass, box, periodic, alpha, virial, scratch, 0.0):
                stats[S_PAIR] += 1
                counter[i] += 1
                counter[j] += 1
                last[i] = t
                last[j] = t
            else:
                stats[S_STALE] += 1
            c3 = _cycles()
            acc[2] += c3 - c2
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            c4 = _cycles()
            acc[3] += c4 - c3
            queue_update(queue, ev_time, i)
            c5 = _cycles()
            acc[4] += c5 - c4
            predict(j, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            c6 = _cycles()
            acc[3] += c6 - c5
            queue_update(queue, ev_time, j)
            acc[4] += _cycles() - c6
        else:  # a shell crossing (a periodic elastic fluid has no walls)
            c2 = _cycles()
            acc[1] += c2 - c1
            _advance(pos, vel, tp, i, t, g, d)
            stats[S_SHELL] += 1
            if not _rebuild_one(i, pos, rad, cpos, box, periodic, ncell, clen, cfirst,
                                cnext, cprev, cof, nbr, nnbr, shell, rmax):
                return -1
            c3 = _cycles()
            acc[5] += c3 - c2
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            c4 = _cycles()
            acc[3] += c4 - c3
            queue_update(queue, ev_time, i)
            acc[4] += _cycles() - c4


def _separate(e: Engine) -> None:
    """Give each per-particle array an allocation of its own again (as before ``_one_block``)."""
    for k in e._packed_names():
        setattr(e, k, getattr(e, k).copy())
    e._carve_record()  # 3D: the views of the record's copy
    e.queue = (*(a.copy() for a in e.queue[:6]), *e.queue[6:])


#: the variants timed side by side: (prefetches, one block)
VARIANTS = {"neither": (False, False), "prefetches": (True, False), "one block": (False, True), "both": (True, True)}


def parts(d: int, n: int, collisions: float, rounds: int) -> list[dict]:
    """Each variant's best span (fewest cycles) over ``rounds`` rounds, the order reversed every round."""
    rate, e0, enskog = collision_rate(d, n, 0.5)
    e0.rebuild(renumber=False)
    ck = e0.checkpoint()
    del e0
    engines = {}
    for name, (pf, block) in VARIANTS.items():
        e = Engine.from_checkpoint(scene(d, n, 0.5, 1.0, False), ck)
        if not block:
            _separate(e)
        args = (e._box, e._periodic, e._state(), e._cells(), e._events(),
                (e.wkind, e.wtemp, e.walpha, e.wdiffuse, e.wvib),
                (e.rng, e.fpar, e.stats, e.virial, e.wall_impulse, e.work))
        _run_parts(e.time + 1e4 / rate, 10**12, *args, np.zeros(len(PARTS), np.int64), pf)  # compile, warm
        engines[name] = (e, args, pf)
    best = {}
    for r in range(rounds):
        for name in (list(VARIANTS) if r % 2 == 0 else list(VARIANTS)[::-1]):
            e, args, pf = engines[name]
            e.rebuild()
            e.reset_counters()
            acc = np.zeros(len(PARTS), np.int64)
            w = time.perf_counter()
            st = _run_parts(e.time + collisions / rate, 10**12, *args, acc, pf)
            w = time.perf_counter() - w
            if st < 0:
                raise RuntimeError("a neighbour list overflowed")
            events = int(e.stats[S_EVENTS])
            row = dict(variant=name, dimension=d, n=n, collisions_per_second=int(e.stats[S_PAIR]) / w,
                       events_per_collision=events / int(e.stats[S_PAIR]), enskog=enskog,
                       **{p: float(acc[k]) / events for k, p in enumerate(PARTS)})
            row["total"] = sum(row[p] for p in PARTS)
            if name not in best or row["total"] < best[name]["total"]:
                best[name] = row
    return list(best.values())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="4000,256000")
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--collisions", type=float, default=1e6)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/engine_parts.json")
    args = ap.parse_args()
    rows = []
    head = f"{'case':<28}" + "".join(f"{p:>14}" for p in PARTS) + f"{'total':>8}{'coll./s':>10}"
    print("processor cycles per event by part: prefetches and one block of arrays on and off, side by side;\n"
          "each variant's best span (fewest cycles)")
    print(head)
    for d in map(int, args.dims.split(",")):
        for n in map(int, args.sizes.split(",")):
            for r in parts(d, n, args.collisions, args.rounds):
                rows.append(r)
                print(f"{f'{d}D N = {n}, ' + r['variant']:<28}" + "".join(f"{r[p]:14.0f}" for p in PARTS)
                      + f"{r['total']:8.0f}{r['collisions_per_second']:10.3g}", flush=True)
    write_json(args.out, rows=rows)


if __name__ == "__main__":
    main()
