"""Generator benchmark: collisions per second, event log off and on.

Fully periodic elastic systems, N = 4000: 2D at phi = 0.3, 0.5, 0.6 and 3D at
phi = 0.3, 0.5, each an equilibrated fluid: a disordered start (initial.kind: disordered;
a lattice at 3D phi = 0.5 stays crystalline) run 4 time units, and its collisions per particle
checked against Enskog's with the Carnahan-Starling/Henderson contact value (the "state"
column). Compile time and equilibration are kept out of the timing.

Three rates per case, measured in the same run, each the best of --repeat runs
(the machines are shared and noise only ever slows a run down):
* "engine": the event loop alone (no snapshots, no log), the number to compare
  with the C reference;
* "sim, no log" and "sim, log": granpost.simulate writing the H5MD file (10
  snapshots, checkpoints) without and with the event log; "log cost" is
  1 - log/no log, the cost of the log itself.

    .venv/bin/python benchmarks/generator.py [--collisions 3e6] [--repeat 3] [--out benchmarks/results/generator.json]
    .venv/bin/python benchmarks/generator.py --scaling 4000,32000,256000   # engine rate against N

A row measures the log's cost with every core busy (one spinning process per core; 3D
phi = 0.5, N = --n): simulate with and without the log in six or more rounds, the order reversed
every round, and the median of the rounds' paired costs with its quartiles.

A row times the vibrating plates: the thesis's vibrated box (elastic grains) with its plates
vibrating against the same box with fixed hard plates, collisions (pair and wall) per second.

Reference (PERFORMANCE.md, fastest C code on these machines, one core):
2D 0.97 / 1.52 / 1.75 x 10^6, 3D 0.70 / 1.33 x 10^6 collisions per second.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from granpost import Scene, load_scene, simulate
from granpost.engine import Engine
from granpost.initial import initial_state
from _report import write_json  # noqa: E402  (benchmarks/ is on sys.path)

REFERENCE = {(2, 0.3): 0.97e6, (2, 0.5): 1.52e6, (2, 0.6): 1.75e6, (3, 0.3): 0.70e6,
             (3, 0.5): 1.33e6}


def scene(d, n, phi, end, log):
    v = math.pi / 4 if d == 2 else math.pi / 6
    L = (n * v / phi) ** (1 / d)
    return Scene.from_dict(dict(
        name=f"bench-{d}d-{phi}", dimension=d, box=[L] * d, periodic=[True] * d,
        particles=dict(count=n, diameter=1.0), restitution=1.0,
        initial=dict(kind="disordered", temperature=1.0, seed=1),
        time=dict(equilibrate=0.0, end=end, snapshot_every=end / 10), log_events=log))


def enskog_frequency(d, phi, T=1.0):
    """Collisions per particle and unit time of an equilibrium hard-sphere/disc fluid (diameter 1,
    mass 1): Enskog's frequency with the Carnahan–Starling (3D) or Henderson (2D) contact value."""
    if d == 3:
        n, g = 6 * phi / math.pi, (1 - phi / 2) / (1 - phi) ** 3
        return 4 * n * g * math.sqrt(math.pi * T)
    n, g = 4 * phi / math.pi, (1 - 7 * phi / 16) / (1 - phi) ** 2
    return 2 * n * g * math.sqrt(math.pi * T)


def _phase(ratio):
    """A state by its collision frequency: an equilibrium fluid makes Enskog's (CS/Henderson
    contact values, a few per cent at these densities); a crystal far fewer (3D phi = 0.5 FCC: 0.68)."""
    return f"fluid ({ratio:.2f})" if abs(ratio - 1) < 0.1 else f"NOT a fluid ({ratio:.2f})"


def collision_rate(d, n, phi):
    """Collisions per unit time (from a short run after equilibrating the disordered start), to
    size the timed runs, and the state's collisions per particle against Enskog's (a fluid: 1)."""
    sc = scene(d, n, phi, 1.0, False)
    p, v = initial_state(sc)
    e = Engine(sc, p, v)
    e.run_until(4.0, log_on=False)
    c0, t0 = e.n_collisions, e.time
    e.run_until(t0 + 2.0, log_on=False)
    rate = (e.n_collisions - c0) / 2.0
    return rate, e, 2 * rate / n / enskog_frequency(d, phi)


def simulate_rate(d, n, phi, span, log):
    """Collisions per second of granpost.simulate over the recorded window."""
    with tempfile.TemporaryDirectory() as tmp:
        sc = scene(d, n, phi, span, log)
        s = simulate(sc, Path(tmp) / "b.h5md", progress=False,
                     updates={"time.equilibrate": 4.0, "time.end": 4.0 + span,
                              "time.snapshot_every": span / 10})
    return s.collisions_per_second


#: embedded scenes timed through simulate (snapshots every 0.1, log on): what a
#: user of the thesis's systems sees, writer included
SCENES = {"thermal-walls-300": 510.0, "thermal-walls-4800": 110.0, "periodic-elastic-3d": 210.0}


def scene_rates():
    rows = []
    for name, end in SCENES.items():
        with tempfile.TemporaryDirectory() as tmp:
            s = simulate(name, Path(tmp) / "s.h5md", progress=False,
                         updates={"time.equilibrate": 10.0, "time.end": end})
        engine_share = s.engine_time / s.wall_time if s.wall_time > 0 else math.nan
        rows.append(dict(scene=name, particles=load_scene(name).count, collisions=s.n_collisions,
                         snapshots=s.n_snapshots, collisions_per_second=s.collisions_per_second,
                         engine_share=engine_share))
        print(f"{name}: {s.collisions_per_second:.3e}/s", flush=True)
    return rows


def scaling(sizes, collisions, repeat):
    """Engine rate against N at phi = 0.5 (cache locality).  Each timed span starts with a
    rebuild, as a run does at every time.checkpoint_every: from ``granpost.engine.RENUMBER_MIN``
    particles on it renumbers them along a Morton curve (the ``renumbered`` column)."""
    from granpost.engine import RENUMBER_MIN

    rows = []
    for d in (2, 3):
        for n in sizes:
            rate, eng, enskog = collision_rate(d, n, 0.5)
            span = collisions / rate
            best = 0.0
            for _ in range(repeat):
                eng.rebuild()
                t0, c0, w0 = eng.time, eng.n_collisions, time.perf_counter()
                eng.run_until(t0 + span, log_on=False)
                best = max(best, (eng.n_collisions - c0) / (time.perf_counter() - w0))
            rows.append(dict(dimension=d, phi=0.5, n=n, engine=best, over_enskog=enskog, phase=_phase(enskog),
                             renumbered=n >= RENUMBER_MIN))
            print(f"{d}D phi=0.5 N={n}: engine {best:.3e}/s ({_phase(enskog)}"
                  f"{', renumbered' if n >= RENUMBER_MIN else ''})", flush=True)
    return rows


def _quartiles(xs) -> list[float]:
    """The 25th, 50th and 75th percentiles of ``xs``."""
    return [float(x) for x in np.percentile(xs, [25, 50, 75])]


def loaded_log_cost(n, collisions, repeat, rounds=6):
    """The event log's cost when other jobs hold every core: simulate with and without the log,
    while one spinning process per core loads the machine (the writer thread then competes for
    a core instead of taking the idle one).  ``max(rounds, repeat)`` rounds, each running both
    one after the other (the order reversed every round): on a loaded machine the best of a
    few runs each moved between 0 % and 14 % (2026-12-24), so the cost reported is the median
    of the rounds' paired costs, with their quartiles (``log_cost``), beside the cost of the
    best rates (``log_cost_of_best``).

    The rates of a loaded machine move by 20-40 % from run to run (twelve rounds at stop 36:
    paired costs from -15 % to +30 %), more than the cost itself, so the rounds also give the
    log's cost in CPU time (``log_cpu_cost``: the median of the rounds' paired
    ``cpu_on / cpu_off - 1``, the process's CPU time for the same events, writer thread
    included), what a machine whose every core is busy pays for the log.  It is noisy too
    (a loaded machine's CPU time per event moved by 35 % between rounds: eight rounds at
    stop 36 gave quartiles 3-21 %)."""
    import os

    from _report import spinning

    rate, _eng, _ = collision_rate(3, n, 0.5)
    span = collisions / rate
    rates = {False: [], True: []}
    cpu = {False: [], True: []}
    with spinning(os.cpu_count() or 1) as loaders:
        for k in range(max(rounds, repeat)):
            for log in ((False, True) if k % 2 == 0 else (True, False)):
                c0 = time.process_time()
                rates[log].append(simulate_rate(3, n, 0.5, span, log))
                cpu[log].append(time.process_time() - c0)
    paired = [1 - on / off for off, on in zip(rates[False], rates[True])]
    q = _quartiles(paired)
    cq = _quartiles([on / off - 1 for off, on in zip(cpu[False], cpu[True])])
    off, on = max(rates[False]), max(rates[True])
    return dict(dimension=3, phi=0.5, n=n, loaders=len(loaders), rounds=len(paired), simulate_log_off=off,
                simulate_log_on=on, log_cost_of_best=1 - on / off, log_cost=q[1], log_cost_quartiles=q,
                rates_log_off=rates[False], rates_log_on=rates[True], log_cpu_cost=cq[1],
                log_cpu_cost_quartiles=cq, cpu_log_off=cpu[False], cpu_log_on=cpu[True])


def _plate_scenes():
    """The thesis's vibrated box with elastic grains, the same box with fixed hard plates at the
    plates' mean positions (box[2] less 2 A), and the vibrating one with its plates slowed to
    omega = 1e-3 (A omega^2 ~ 1e-8: the fixed box's dynamics through the plates' code): the
    plate's cost with the same dynamics otherwise."""
    vib = load_scene("vibrated-box-400").to_dict()
    vib.update(restitution=1.0, initial=dict(kind="disordered", temperature=0.15, seed=1))
    vib.pop("inelasticity", None)
    fixed = dict(vib, name="fixed-plates-400", box=[20.0, 20.0, 1.85],
                 walls=dict(z_low=dict(kind="hard", restitution=1.0), z_high=dict(kind="hard", restitution=1.0)))
    slow = dict(vib, name="slow-plates-400", walls={k: dict(w, omega=1e-3) for k, w in vib["walls"].items()})
    return Scene.from_dict(vib), Scene.from_dict(fixed), Scene.from_dict(slow)


def plate_cost(contacts, rounds):
    """Pair and wall collisions per CPU second of the engine in the vibrated box, its plates
    vibrating, fixed or slowed, in ``rounds`` interleaved rounds of ``contacts`` collisions each:
    the median of the rounds' ratios (each round's engines run back to back, so a busy spell of
    the shared machine slows both) and the best rates."""
    engines = {}
    for sc in _plate_scenes():
        p, v = initial_state(sc)
        e = Engine(sc, p, v)
        e.run_until(5.0, log_on=False)
        engines[sc.name] = e
    best, ratios = {}, {"vibrating": [], "slowed": []}
    for _ in range(rounds):
        r = {}
        for name, e in engines.items():
            c0 = e.n_collisions + e.n_wall_events
            rate0 = (c0 + 1) / max(e.time, 1e-9)
            w0 = time.process_time()
            e.run_until(e.time + contacts / rate0, log_on=False)
            r[name] = (e.n_collisions + e.n_wall_events - c0) / (time.process_time() - w0)
            best[name] = max(best.get(name, 0.0), r[name])
        ratios["vibrating"].append(r["vibrated-box-400"] / r["fixed-plates-400"])
        ratios["slowed"].append(r["slow-plates-400"] / r["fixed-plates-400"])
    walls = {name: e.n_wall_events / max(e.n_collisions + e.n_wall_events, 1) for name, e in engines.items()}
    q = {k: _quartiles(v) for k, v in ratios.items()}
    return dict(n=400, rounds=rounds, contacts_per_round=contacts, vibrating=best["vibrated-box-400"],
                fixed=best["fixed-plates-400"], slowed=best["slow-plates-400"],
                ratio=q["vibrating"][1], ratio_quartiles=q["vibrating"], slowed_ratio=q["slowed"][1],
                slowed_quartiles=q["slowed"], wall_share_vibrating=walls["vibrated-box-400"],
                wall_share_fixed=walls["fixed-plates-400"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--collisions", type=float, default=3e6)
    ap.add_argument("--repeat", type=int, default=3,
                    help="best of this many runs per rate (the machines are shared: noise "
                         "only slows a run down)")
    ap.add_argument("--out", default="benchmarks/results/generator.json")
    ap.add_argument("--scaling", default="",
                    help="comma-separated N (e.g. 4000,32000,256000): only the engine rate "
                         "against N at phi = 0.5, to generator-scaling.json")
    args = ap.parse_args()
    if args.scaling:
        sizes = [int(x) for x in args.scaling.split(",")]
        res = scaling(sizes, args.collisions / 2, args.repeat)
        print(f"\n{'case':<10}{'N':>9}{'engine /s':>12}  state (collisions / Enskog's)")
        for r in res:
            print(f"{r['dimension']}D 0.5{r['n']:>11}{r['engine']:>12.3e}  {r['phase']}")
        write_json(Path(args.out).with_name("generator-scaling.json"), rows=res)
        return
    rows = []
    for (d, phi), ref in REFERENCE.items():
        rate, eng, enskog = collision_rate(d, args.n, phi)
        span = args.collisions / rate
        # the engine alone, from the equilibrated state: no snapshots, no log
        engine = 0.0
        for _ in range(args.repeat):
            t0 = eng.time
            c0 = eng.n_collisions
            w0 = time.perf_counter()
            eng.run_until(t0 + span, log_on=False)
            engine = max(engine, (eng.n_collisions - c0) / (time.perf_counter() - w0))
        # the full simulate() path (snapshots, checkpoints, H5MD file) without and with
        # the event log, alternated: their ratio is the cost of the log itself
        off = on = 0.0
        for _ in range(args.repeat):
            off = max(off, simulate_rate(d, args.n, phi, span, False))
            on = max(on, simulate_rate(d, args.n, phi, span, True))
        rows.append(dict(dimension=d, phi=phi, n=args.n, collisions=int(eng.n_collisions - c0),
                         repeats=args.repeat,
                         engine=engine, simulate_log_off=off, simulate_log_on=on,
                         log_cost=1 - on / off, reference=ref,
                         engine_over_reference=engine / ref, over_enskog=enskog, phase=_phase(enskog)))
        print(f"{d}D phi={phi}: engine {engine:.3e}/s  simulate {off:.3e}/s, with log "
              f"{on:.3e}/s", flush=True)
    print()
    print(f"{'case':<12}{'engine /s':>11}{'C ref /s':>11}{'eng/ref':>9}{'sim, no log':>13}"
          f"{'sim, log':>11}{'log cost':>10}  state")
    for r in rows:
        print(f"{r['dimension']}D phi={r['phi']:<5}{r['engine']:>11.3e}{r['reference']:>11.2e}"
              f"{r['engine_over_reference']:>9.2f}{r['simulate_log_off']:>13.3e}"
              f"{r['simulate_log_on']:>11.3e}{100 * r['log_cost']:>9.1f}%  {r['phase']}")
    plates = plate_cost(1e5, 10 * args.repeat)
    print(f"\nvibrated box (400 elastic spheres, 20 x 20 x 1.85; {plates['rounds']} interleaved rounds): best "
          f"{plates['vibrating']:.3e} collisions/s with the plates vibrating "
          f"({100 * plates['wall_share_vibrating']:.0f} % at a plate), {plates['fixed']:.3e}/s with them fixed "
          f"({100 * plates['wall_share_fixed']:.0f} %), {plates['slowed']:.3e}/s slowed to omega = 1e-3; median "
          f"ratio to fixed {plates['ratio']:.3f} (quartiles {plates['ratio_quartiles'][0]:.3f}-"
          f"{plates['ratio_quartiles'][2]:.3f}), slowed {plates['slowed_ratio']:.3f}", flush=True)
    loaded = loaded_log_cost(args.n, args.collisions, args.repeat)
    print(f"\nlog cost with every core busy (3D phi = 0.5, {loaded['loaders']} spinning processes): "
          f"{loaded['simulate_log_off']:.3e}/s without the log, {loaded['simulate_log_on']:.3e}/s with it: "
          f"{100 * loaded['log_cost_of_best']:.1f} % between the best rates; the median of {loaded['rounds']} "
          f"rounds' paired costs {100 * loaded['log_cost']:.1f} % (quartiles "
          f"{100 * loaded['log_cost_quartiles'][0]:.1f}-{100 * loaded['log_cost_quartiles'][2]:.1f} %); in CPU time "
          f"{100 * loaded['log_cpu_cost']:.1f} % (quartiles {100 * loaded['log_cpu_cost_quartiles'][0]:.1f}-"
          f"{100 * loaded['log_cpu_cost_quartiles'][2]:.1f} %)", flush=True)
    scenes = scene_rates()
    print()
    print(f"{'embedded scene':<22}{'N':>6}{'snapshots':>11}{'collisions /s':>15}{'engine share':>14}")
    for r in scenes:
        print(f"{r['scene']:<22}{r['particles']:>6}{r['snapshots']:>11}"
              f"{r['collisions_per_second']:>15.3e}{100 * r['engine_share']:>13.0f}%")
    write_json(args.out, rows=rows, plate_cost=plates, loaded_log_cost=loaded, scenes=scenes)


if __name__ == "__main__":
    main()
