"""What every benchmark writes next to its printed table: a JSON file with the machine."""

from __future__ import annotations

import contextlib
import json
import platform
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np


def write_json(path: str | Path, **sections) -> Path:
    """Write ``sections`` and the machine's description (``meta``) to ``path``."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(machine=platform.node(), processor=platform.processor() or platform.machine(),
                python=platform.python_version(), numba=numba.__version__,
                numpy=np.__version__, threads=numba.get_num_threads())
    out.write_text(json.dumps(dict(meta={**meta, **sections.pop("meta", {})}, **sections),
                              indent=1))
    print(f"\nwrote {out}")
    return out


@contextlib.contextmanager
def spinning(count: int = 1):
    """Load the machine with ``count`` processes that spin on a core each (0: none), for the
    "loaded" rows; they are killed on exit."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()


#: a pure-Python loop that prints, every ``dt`` seconds, its iterations in that window: integer
#: work in registers and the first cache level, so copies side by side contend only for the cores
_LOOP = """
import sys, time
dt, end = float(sys.argv[1]), time.perf_counter() + float(sys.argv[2])
while True:
    t0 = time.perf_counter(); k = 0; s = 0
    while time.perf_counter() - t0 < dt:
        for i in range(2000):
            s += i * i
        k += 1
    print(t0, k, flush=True)
    if t0 > end:
        break
"""


def machine_speedup(count: int, seconds: float = 20.0, window: float = 0.25) -> dict:
    """What ``count`` cores give this machine's own compute: a pure-Python loop's rate while
    ``count - 1`` copies of a spinning loop run beside it, over its rate while they are stopped
    (``SIGSTOP``), the two states alternated every two windows of ``window`` seconds for
    ``seconds``: ``count`` times that ratio is the speed-up ``count`` copies of the loop side by
    side get over one (alternating within a second cancels the host's slower drifts, which moved
    a loop's rate by up to 1.7x over minutes on the 2-core machines).

    A virtual machine's cores may be hyperthreads of one physical core, or shared with other
    machines' jobs: then no program reaches ``count`` times its one-core speed, and a speed-up
    per core is best judged against this one, measured in the same session."""
    import signal
    import statistics
    import time

    probe = subprocess.Popen([sys.executable, "-c", _LOOP, str(window), str(seconds)], stdout=subprocess.PIPE,
                             text=True)
    others = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count - 1)]
    switches = []  # (time, running) of the others
    try:
        running = True
        end = time.perf_counter() + seconds
        while time.perf_counter() < end and probe.poll() is None:
            for p in others:
                p.send_signal(signal.SIGCONT if running else signal.SIGSTOP)
            switches.append((time.perf_counter(), running))
            time.sleep(2 * window)
            running = not running
        out = probe.communicate()[0]
    finally:
        for p in others:
            p.send_signal(signal.SIGCONT)
            p.kill()
            p.wait()
    rates = {True: [], False: []}
    rows = [tuple(map(float, line.split())) for line in out.strip().splitlines()]
    for t0, k in rows:
        # the state the others were in over this whole window (windows across a switch dropped)
        state = [r for ts, r in switches if ts <= t0]
        later = [ts for ts, _ in switches if ts > t0]
        if state and (not later or later[0] >= t0 + window):
            rates[state[-1]].append(k)
    together, alone = statistics.median(rates[True]), statistics.median(rates[False])
    ratio = together / alone
    return dict(processes=count, speedup=count * ratio, per_core=ratio, windows=[len(rates[True]), len(rates[False])])
