"""Pressure benchmark: cost per event and per snapshot, FFT vs direct autocorrelation, EOS table.

1. thermal-walls-300 on 19x19 cells (``--time`` time units): run time of the pressure and
   heat-flux pass (``quantities="pressure,heat_flux"``) per event and per snapshot, next to the
   fields pass in the same run.
2. Green-Kubo autocorrelation of 361 cell series: FFT against the direct O(N^2) sum, for
   series of 1000 to 16000 intervals.
3. Equation of state p/(nT) = 1 + p_col/(nT) with the thesis's collisional pressure and the
   line-of-centres one, against Henderson (2D) and Carnahan-Starling (3D), on 10^3 grains,
   periodic, elastic, 30 time units, 5^d cells.

    .venv/bin/python benchmarks/pressure.py [--time 50] [--out benchmarks/results/pressure.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import granpost
from granpost import coarse_grain
from granpost import transport as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import periodic_scene  # noqa: E402
from _report import write_json  # noqa: E402  (benchmarks/ is on sys.path)


def timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def direct_autocov(x, m):
    n = x.shape[0]
    y = x - x.mean(0)
    return np.stack([(y[: n - k] * y[k:]).sum(0) / (n - k) for k in range(m)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--time", type=float, default=50.0)
    ap.add_argument("--out", default="benchmarks/results/pressure.json")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="granpost-bench-"))
    path = tmp / "tw.h5md"
    granpost.simulate("thermal-walls-300", path, progress=False,
                      updates={"time.equilibrate": 20.0, "time.end": 20.0 + args.time})
    run = granpost.open_run(path)
    coarse_grain(run, (19, 19), "pressure,heat_flux", snapshots=slice(0, 3))  # compile
    t_f, _ = timed(lambda: coarse_grain(run, (19, 19), "fields"))
    t_p, ds = timed(lambda: coarse_grain(run, (19, 19), "pressure,heat_flux"))
    cost = dict(snapshots=run.n_snapshots, events=run.n_events, t_fields_s=t_f, t_pressure_s=t_p,
                pressure_us_per_event=1e6 * t_p / run.n_events, pressure_ms_per_snapshot=1e3 * t_p / run.n_snapshots)
    print(f"thermal-walls-300, 19x19, {run.n_snapshots} snapshots, {run.n_events} events: pressure+heat flux "
          f"{t_p:.2f} s = {cost['pressure_us_per_event']:.1f} us/event = {cost['pressure_ms_per_snapshot']:.2f} ms/snapshot "
          f"(fields alone {t_f:.2f} s)")
    bulk = dict(cell_y=slice(3, 16))
    cost["eos_phi_0589"] = {k: float(ds[v].isel(**bulk).mean()) for k, v in
                            (("thesis", "eos_thesis"), ("ik", "eos_ik"), ("ik_volume", "eos_ik_volume"),
                             ("henderson", "eos_reference"))}

    rng = np.random.default_rng(1)
    ac = []
    print(f"\n{'intervals':>9} {'FFT ms':>8} {'direct ms':>10} {'ratio':>7}")
    for n in (1000, 4000, 16000):
        x = rng.normal(size=(n, 361))
        m = n // 2 + 1
        tf, cf = timed(lambda x=x, m=m: st.autocov_fft(x)[:m])
        td, cd = timed(lambda x=x, m=m: direct_autocov(x, m))
        assert np.allclose(cf, cd, atol=1e-10)
        ac.append(dict(intervals=n, fft_ms=1e3 * tf, direct_ms=1e3 * td, ratio=td / tf))
        print(f"{n:9d} {1e3 * tf:8.1f} {1e3 * td:10.1f} {td / tf:7.1f}")

    eos = []
    print(f"\n{'case':>8} {'Henderson/CS':>12} {'thesis':>8} {'IK':>8} {'IK vol':>8}")
    for d, phi in ((2, 0.3), (2, 0.5), (2, 0.6), (3, 0.3), (3, 0.45)):
        sc = periodic_scene(d, 1000, phi, end=30.0, dt=1.0, time=dict(equilibrate=10.0, end=40.0, snapshot_every=1.0))
        p = tmp / f"p{d}{phi}.h5md"
        granpost.simulate(sc, p, progress=False)
        e = coarse_grain(p, (5,) * d, "pressure")
        ref = st.henderson(phi) if d == 2 else st.carnahan_starling(phi)
        row = dict(dimension=d, phi=phi, reference=ref, **{k: float(e[f"eos_{k}"].mean()) for k in ("thesis", "ik", "ik_volume")})
        eos.append(row)
        print(f"{d}D {phi:4.2f} {ref:12.3f} {row['thesis']:8.3f} {row['ik']:8.3f} {row['ik_volume']:8.3f}")
    write_json(args.out, cost=cost, autocorrelation=ac, eos=eos)


if __name__ == "__main__":
    main()
