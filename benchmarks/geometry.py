"""Geometry benchmark: exact (particle, cell) integrals against point binning.

10^5 particles placed uniformly in a periodic box (2D discs at phi = 0.5, 3D
spheres at phi = 0.3, diameter 1); grids 19x19 and 200x200 (2D), 19x19x1 and
50x50x50 (3D).  For each case, in the same run: ``granpost.geometry.grid_overlaps``
with the volume only (what the fields need), with volume + normal + moment (what
the Euler flux and the thesis pressure need), and ``numpy.histogramdd`` of the
centres on the same grid (the point kernel every other tool uses).  Each timing
is the median of ``--repeat`` calls after a warm-up call (compilation excluded).
The goal (issue "geometry"): the exact volume kernel costs at most 3x point
binning for cells of one diameter or more.

With ``--spans``, a second table: the same particles grouped by how many cells their span
covers on each axis (``1x2x2``: one cell in x, two in y and z), each group timed alone
(one thread, ``grid_overlaps`` with the volume and with every integral), in ns per particle:
the cell routine takes a path of its own for some spans (docs/geometry.md) and the general
path costs grow with the vertices of the span, so this is where a change to them shows.

    .venv/bin/python benchmarks/geometry.py [--n 100000] [--repeat 7] [--spans] [--out benchmarks/results/geometry.json]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba
import numpy as np

from granpost import geometry as G
from _report import write_json  # noqa: E402  (benchmarks/ is on sys.path)

CASES = [(2, (19, 19)), (2, (200, 200)), (3, (19, 19, 1)), (3, (50, 50, 50))]


def case_particles(d, cells, n, rng):
    """A case's periodic box side, ``n`` particles of diameter 1 placed uniformly (phi = 0.5 in
    2D, 0.3 in 3D) and its grid."""
    phi = 0.5 if d == 2 else 0.3
    L = (n * G.particle_volume(0.5, d) / phi) ** (1 / d)
    return L, rng.uniform(0, L, (n, d)), G.Grid.from_box((L,) * d, cells, (True,) * d)


def median_time(f, repeat):
    f()  # warm-up: compilation and first-touch page faults stay out
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--spans", action="store_true", help="also time the particles by span class, one thread")
    ap.add_argument("--out", default="benchmarks/results/geometry.json")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    for d, cells in CASES:
        L, pos, grid = case_particles(d, cells, args.n, rng)
        pairs = len(G.grid_overlaps(pos, 0.5, grid, what="volume"))
        t_vol = median_time(lambda pos=pos, grid=grid: G.grid_overlaps(pos, 0.5, grid, what="volume"), args.repeat)
        t_all = median_time(lambda pos=pos, grid=grid: G.grid_overlaps(pos, 0.5, grid), args.repeat)
        t_hist = median_time(lambda pos=pos, cells=cells, L=L, d=d: np.histogramdd(pos, bins=cells, range=[(0, L)] * d),
                             args.repeat)
        rows.append(dict(
            dimension=d, cells="x".join(map(str, cells)), cell_over_diameter=float(min(L / np.array(cells))),
            particles=args.n, pairs=pairs, t_volume_s=t_vol, t_all_s=t_all, t_histogramdd_s=t_hist,
            pairs_per_s_volume=pairs / t_vol, pairs_per_s_all=pairs / t_all,
            ratio_volume=t_vol / t_hist, ratio_all=t_all / t_hist,
        ))
    head = f"{'case':>14} {'cell/D':>7} {'pairs':>8} {'volume /s':>10} {'all /s':>10} {'hist ms':>8} {'vol/hist':>8} {'all/hist':>8}"
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['dimension']}D {r['cells']:>11} {r['cell_over_diameter']:7.2f} {r['pairs']:8d} "
              f"{r['pairs_per_s_volume']:10.3g} {r['pairs_per_s_all']:10.3g} {1e3 * r['t_histogramdd_s']:8.2f} "
              f"{r['ratio_volume']:8.2f} {r['ratio_all']:8.2f}")
    print(f"(numba threads: {numba.get_num_threads()}; histogramdd is single-threaded)")
    spans = span_table(args, np.random.default_rng(args.seed)) if args.spans else []
    write_json(args.out, meta=dict(repeat=args.repeat), rows=rows, spans=spans)


def span_classes(pos, R, h):
    """Each particle's cells per axis (``floor((x + R)/h) - floor((x - R)/h) + 1``), as a string."""
    n = np.floor((pos + R) / h).astype(int) - np.floor((pos - R) / h).astype(int) + 1
    return np.array(["x".join(map(str, row)) for row in n])


def span_table(args, rng) -> list[dict]:
    """ns per particle of ``grid_overlaps`` by span class, one thread (groups of fewer than 2 %
    of the particles are left out)."""
    from granpost._numba import threads

    rows = []
    print(f"\n{'case':>14} {'span':>6} {'share':>6} {'volume ns':>10} {'all ns':>8}   (one thread, ns per particle)")
    for d, cells in CASES:
        L, pos, grid = case_particles(d, cells, args.n, rng)
        cls = span_classes(pos, 0.5, L / np.array(cells))
        for c in sorted(set(cls)):
            sel = np.ascontiguousarray(pos[cls == c])
            if len(sel) < 0.02 * len(pos):
                continue
            with threads(1):
                t = {k: median_time(lambda w=w, sel=sel, grid=grid: G.grid_overlaps(sel, 0.5, grid, what=w), args.repeat)
                     for k, w in (("volume", "volume"), ("all", ("volume", "normal", "moment")))}
            rows.append(dict(dimension=d, cells="x".join(map(str, cells)), span=c, share=len(sel) / len(pos),
                             ns_volume=1e9 * t["volume"] / len(sel), ns_all=1e9 * t["all"] / len(sel)))
            r = rows[-1]
            print(f"{d}D {r['cells']:>11} {c:>6} {r['share']:6.2f} {r['ns_volume']:10.0f} {r['ns_all']:8.0f}")
    return rows


if __name__ == "__main__":
    main()
