"""The event-driven engine: owns the state arrays and drives the numba kernels."""

from __future__ import annotations

import math
import os

import numpy as np

from ._kernels import ed
from .io import _EVENT_CHUNK as EVENT_CHUNK  # a log buffer is one chunk of the run file
from .scene import FACES, Scene

__all__ = ["Engine", "CollapseError", "EngineError", "WALL_ID"]

#: wall ids in the event log: j = -(face + 1), face = 2 * axis + side
WALL_ID = {face: -(n + 1) for n, face in enumerate(FACES)}


def auto_shell(scene: Scene) -> float:
    """Neighbour-list shell ``a`` (lists reach (1 + a) sigma) tuned on these machines.

    Dilute systems move far between collisions, so rebuilds dominate and a wide
    shell pays; dense ones pay for long lists. Measured optimum (benchmarks/generator.py):
    2D a ~ 1.2 at phi = 0.3, 0.6-0.8 at 0.6; 3D a ~ 0.8 at 0.3, 0.5 at 0.5.

    A 2D system of :data:`RENUMBER_MIN` particles or more (too large for the processor's
    caches) takes twice that shell, within the same bounds: a list rebuild there costs memory
    round trips (the cell lists, every old neighbour's list), while a longer list's neighbours lie
    near in memory (the Morton order).  2D, N = 256 000, the two shells side by side from one
    equilibrated state (median of 4-6 spans each, 2026-12-22): phi = 0.3, a = 1.5 against 1.2,
    +11 %; phi = 0.5, 1.44 against 0.72, +17 %; phi = 0.7, 1.03 against 0.51, +9 %.  In 3D
    (phi = 0.5, N = 256 000) 0.5 stays the best: 0.75 cost 11 %, 1.0 24 % (docs/generator.md).
    """
    phi = max(scene.packing_fraction, 1e-6)
    if scene.dimension == 2:
        wide = 2.0 if scene.count >= RENUMBER_MIN else 1.0
        return min(1.5, max(0.5, wide * 0.36 / phi))
    return min(1.0, max(0.45, 0.25 / phi))


class EngineError(RuntimeError):
    """The engine cannot continue (the message says why and what to change)."""


class CollapseError(EngineError):
    """The event rate ran away (inelastic collapse)."""


_STATE_ARRAYS = ("pos", "vel", "tp", "last", "counter", "rng", "stats", "virial",
                 "wall_impulse", "tnow", "ident")

#: from this many particles on, every rebuild (the start, and each time.checkpoint_every)
#: renumbers the particles along a Morton curve of diameter-sized cells, so that neighbours
#: lie near each other in memory.  A system this large no longer fits in the processor's
#: caches and the grains diffuse out of any order they start in; 2D phi = 0.5, N = 256 000,
#: equilibrated fluid: 2.10e5 collisions/s as numbered, 2.14e5 in random order, 2.86e5 in
#: row-major cell order, 3.29e5 along the Morton curve (docs/generator.md).  At 32 000 the
#: gain is within the noise (+5 % in benchmarks/generator.py) and a 2-unit run of 32 000
#: spheres straight from its start (numbered by cell) ran 15 % slower renumbered.  Below it the
#: numbering (and so every event, bit for bit) is the one the particles start with.
#: ``GRANPOST_RENUMBER_MIN`` sets it (a huge value never renumbers).
RENUMBER_MIN = int(os.environ.get("GRANPOST_RENUMBER_MIN", "100000"))


def morton_order(pos: np.ndarray, box, cell: float) -> np.ndarray:
    """The permutation that sorts points ``pos`` ``(n, d)`` in ``box`` along a Morton (Z-order)
    curve of cells of side ``cell`` (stable: points of one cell keep their order)."""
    n, d = pos.shape
    key = np.zeros(n, np.uint64)
    bits = 63 // d
    for k in range(d):
        m = max(1, int(math.ceil(float(box[k]) / cell)))
        c = np.clip(np.floor(pos[:, k] / cell), 0, m - 1).astype(np.uint64)
        for b in range(min(bits, max(1, m.bit_length()))):
            key |= ((c >> np.uint64(b)) & np.uint64(1)) << np.uint64(d * b + k)
    return np.argsort(key, kind="stable")


#: the per-particle arrays of the kernels, carved out of one allocation (:func:`_one_block`);
#: in 3D ``pos``, ``vel``, ``tp`` and ``rad`` are views of one record per particle, ``rec``
#: (:meth:`Engine._carve_record`; empty in 2D)
_PARTICLE_ARRAYS = ("pos", "vel", "tp", "rad", "rec", "mass", "last", "counter", "ident", "cpos", "nbr", "nnbr",
                    "cnext", "cprev", "cof", "ev_time", "ev_type", "ev_partner", "ev_pcount", "pcache")
_RECORD = ("pos", "vel", "tp", "rad")


def _record_columns(d: int) -> dict:
    """Where each of :data:`_RECORD` lies in a 3D record (``rec[:, cols]``): position,
    velocity, time, radius, eight float64."""
    return dict(zip(_RECORD, (np.s_[:, :d], np.s_[:, d:2 * d], np.s_[:, 2 * d], np.s_[:, 2 * d + 1])))


def _one_block(arrays: list[np.ndarray]) -> list[np.ndarray]:
    """Copies of ``arrays`` laid out in one allocation, each on a cache-line boundary.

    numpy asks the operating system for huge (2 MiB) pages for an allocation of 4 MiB and
    more (``madvise``), and a system of 256 000 particles has some twenty arrays of 2 MiB each
    (one value per particle) on 4 KiB pages otherwise: a random particle's event then misses
    the address-translation cache on nearly every array it reads.  In one block they share
    huge pages (2D phi = 0.5, N = 256 000: docs/generator.md).  The copies are plain C-ordered
    arrays; in 3D the kernels' ``pos``, ``vel``, ``tp`` and ``rad`` are then strided views of the
    record's copy (:meth:`Engine._carve_record`).
    """
    line = 64
    offsets, total = [], 0
    for a in arrays:
        offsets.append(total)
        total += -(-a.nbytes // line) * line
    block = np.empty(total + line, np.uint8)
    start = -block.ctypes.data % line
    out = []
    for a, off in zip(arrays, offsets):
        b = np.ndarray(a.shape, a.dtype, buffer=block, offset=start + off)
        b[...] = a
        out.append(b)
    return out


def _seed_rng(seed: int) -> np.ndarray:
    """xoshiro256** state from a seed via splitmix64."""
    s = np.empty(4, np.uint64)
    x = (int(seed) * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019) & 0xFFFFFFFFFFFFFFFF
    for k in range(4):
        x = (x + 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF
        z = x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
        s[k] = z ^ (z >> 31)
    return s


class Engine:
    """State of an event-driven run of one scene.

    Parameters
    ----------
    scene : Scene
    pos, vel : (N, d) float arrays
        Positions and velocities at time ``t``.
    t : float
        Time of the state.
    log_capacity : int
        Events buffered before the kernel returns to flush them.
    """

    def __init__(self, scene: Scene, pos: np.ndarray, vel: np.ndarray, t: float = 0.0,
                 log_capacity: int = EVENT_CHUNK, state: dict | None = None):
        self.scene = scene
        n, d = scene.count, scene.dimension
        self.n, self.d = n, d
        self.pos = np.ascontiguousarray(pos, dtype=np.float64).copy()
        self.vel = np.ascontiguousarray(vel, dtype=np.float64).copy()
        if self.pos.shape != (n, d) or self.vel.shape != (n, d):
            raise ValueError(f"pos and vel must have shape ({n}, {d}), got "
                             f"{self.pos.shape} and {self.vel.shape}")
        self.tp = np.full(n, float(t))
        self.rad = np.full(n, scene.radius)
        self.mass = np.full(n, scene.mass)
        self.last = np.full(n, -np.inf)
        self.counter = np.zeros(n, np.int64)
        #: the particle held in each slot of the state arrays (the numbering of the log and
        #: snapshots); the identity unless the engine renumbers (RENUMBER_MIN)
        self.ident = np.arange(n, dtype=np.int64)
        self._permuted = False  # whether ident is not the identity (the log and snapshots are mapped)
        self.box = np.array(scene.box, dtype=np.float64)
        self.periodic = np.array(scene.periodic, dtype=np.bool_)
        # the kernels take box and periodic flags as tuples: their length (the
        # dimension) is then a compile-time constant and the loops over axes unroll
        self._box = tuple(float(x) for x in self.box)
        self._periodic = tuple(bool(x) for x in self.periodic)
        nf = 2 * d
        self.wkind = np.zeros(nf, np.int64)
        self.wtemp = np.zeros(nf)
        self.walpha = np.ones(nf)
        self.wdiffuse = np.zeros(nf, np.bool_)
        # a plate's (z0, A, omega, phase) per face; an empty table when the box has no plate, so
        # that the predictions skip the plates with one test
        self.wvib = np.zeros((nf if scene.plates else 0, 4))
        # each particle's last plate prediction, reused while its flight is unchanged (predict)
        self.pcache = np.full((n if scene.plates else 0, ed.PC_WIDTH), -1.0)
        kinds = {"hard": ed.WALL_HARD, "thermal": ed.WALL_THERMAL, "vibrating": ed.WALL_VIBRATING}
        for f, face in enumerate(FACES[:nf]):
            w = scene.walls.get(face)
            if w is None:
                continue
            self.wkind[f] = kinds[w.kind]
            if w.kind == "vibrating":
                self.wvib[f] = (scene.plate_centre(face), w.amplitude, w.omega, w.phase)
            self.wtemp[f] = w.temperature
            self.walpha[f] = w.restitution
            self.wdiffuse[f] = w.tangential == "diffusive"
        sigma = 2.0 * float(self.rad.max())
        shell = (auto_shell(scene) if scene.shell is None else scene.shell) * sigma / 2.0
        # periodic minimum image must stay valid for any pair within prediction reach
        for k in range(d):
            if scene.periodic[k]:
                shell = min(shell, 0.9 * (self.box[k] / 2.0 - sigma) / 4.0)
        if shell <= 0.0:
            raise EngineError("the periodic box is too small for the neighbour-list shell")
        if state is not None and "shell" in state:
            # a checkpoint continues with its own run's shell, whatever auto_shell says now
            # (RENUMBER_MIN may differ): the resumed events are then those of the run
            shell = float(np.asarray(state["shell"])[0])
        self.shell = shell
        reach = sigma + 2.0 * shell
        self.ncell = np.ones(3, np.int64)
        self.clen = np.ones(3)
        for k in range(d):
            self.ncell[k] = max(1, int(self.box[k] // reach))
            self.clen[k] = self.box[k] / self.ncell[k]
        self.cfirst = np.full(int(np.prod(self.ncell)), -1, np.int64)
        self.cnext = np.full(n, -1, np.int64)
        self.cprev = np.full(n, -1, np.int64)
        self.cof = np.full(n, -1, np.int64)
        # capacity from the densest packing of shell centres within reach
        cap = 32 if d == 2 else 80
        self.nbr = np.zeros((n, min(cap, max(n - 1, 1))), np.int32)
        self.nnbr = np.zeros(n, np.int64)
        self.cpos = self.pos.copy()
        self.ev_time = np.full(n, np.inf)
        self.ev_type = np.zeros(n, np.int64)
        self.ev_partner = np.zeros(n, np.int64)
        self.ev_pcount = np.zeros(n, np.int64)
        self.queue = ed.queue_arrays(n)
        # in 3D what a pair prediction reads of a neighbour, in one record per particle (_carve_record)
        self.rec = np.zeros((n, 2 * d + 2) if d == 3 else (0, 0))
        if d == 3:
            for k, cols in _record_columns(d).items():
                self.rec[cols] = getattr(self, k)
        # one allocation for every per-particle array and the calendar's (huge pages for a large system)
        arrays = {k: getattr(self, k) for k in self._packed_names()}
        packed = _one_block([*arrays.values(), *self.queue[:6]])
        for k, a in zip(arrays, packed):
            setattr(self, k, a)
        self.queue = (*packed[len(arrays):], *self.queue[6:])
        self._carve_record()
        self.rng = _seed_rng(scene.initial["seed"])
        self.fpar = np.array([scene.restitution, scene.tc, scene.gravity, shell, scene.elastic_below])
        self.stats = np.zeros(ed.N_STATS, np.int64)
        self.virial = np.zeros((d, d))
        self.wall_impulse = np.zeros(nf)
        self.work = np.zeros((3, 3))
        self.tnow = np.array([float(t)])
        self.log_capacity = int(log_capacity)
        self._log_pool: list[dict[str, np.ndarray]] = []
        self._new_log_buffers()
        if state is not None:  # a checkpoint: restore counters, RNG, statistics
            for k in _STATE_ARRAYS:
                if k == "ident" and k not in state:  # a checkpoint from before renumbering
                    continue
                a = np.asarray(state[k])
                if k == "stats":  # a checkpoint from before a slot was added: the new ones start at 0
                    self.stats[:a.shape[0]] = a
                else:
                    getattr(self, k)[...] = a
            # renumbered or not by its own run, whatever RENUMBER_MIN says now
            self._permuted = bool(np.any(self.ident != np.arange(n)))
        # a checkpoint holds a state renumbered at its own rebuild: continue with that numbering
        self.rebuild(renumber=state is None)

    def _carve_record(self) -> None:
        """``pos``, ``vel``, ``tp`` and ``rad`` as views of ``rec``.

        In 3D a particle's position, velocity, time and radius are the eight float64 of one
        64-byte record on a cache-line boundary (:func:`_one_block`), so a pair prediction
        reads one line of each neighbour instead of four, one from each array: at N = 256 000
        (phi = 0.5, memory-bound) the engine ran 1.16x faster (median of ten alternated
        rounds), and at 4 000 and 32 000 1.01x (docs/generator.md).  In 2D the arrays stay
        separate (``rec`` is empty): there a line of positions holds four discs, which the
        Morton numbering makes neighbours, and a record per disc measured 0.94-0.99x.  The views
        change no value, so no event changes."""
        if self.d == 3:
            for k, cols in _record_columns(self.d).items():
                setattr(self, k, self.rec[cols])

    def _packed_names(self) -> list[str]:
        """The per-particle arrays that own their memory in the engine's block (the others
        are views of ``rec``)."""
        return [k for k in _PARTICLE_ARRAYS if getattr(self, k).size and not (self.d == 3 and k in _RECORD)]

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        return float(self.tnow[0])

    @property
    def n_collisions(self) -> int:
        return int(self.stats[ed.S_PAIR])

    @property
    def n_wall_events(self) -> int:
        return int(self.stats[ed.S_WALL])

    def _new_log_buffers(self):
        """Start an empty log buffer, reusing one given back by :meth:`recycle_log`."""
        self.log_count = np.zeros(1, np.int64)
        self._log_mapped = 0  # the first entries already in particle numbers (:meth:`_map_log`)
        if self._log_pool:
            self.log = self._log_pool.pop()
            return
        c, d = self.log_capacity, self.d
        self.log = {
            "time": np.zeros(c), "i": np.zeros(c, np.int64), "j": np.zeros(c, np.int64),
            "position_i": np.zeros((c, d)), "position_j": np.zeros((c, d)),
            "velocity_i_before": np.zeros((c, d)), "velocity_i_after": np.zeros((c, d)),
            "velocity_j_before": np.zeros((c, d)), "velocity_j_after": np.zeros((c, d)),
        }

    def _map_log(self) -> None:
        """Turn the slots of the logged events not yet mapped into particle numbers."""
        n = int(self.log_count[0])
        if n > self._log_mapped and self._permuted:
            a = self._log_mapped
            i, j = self.log["i"][a:n], self.log["j"][a:n]
            i[:] = self.ident[i]
            pair = j >= 0  # a wall event's j is the wall's id
            j[pair] = self.ident[j[pair]]
        self._log_mapped = n

    def log_view(self) -> dict[str, np.ndarray]:
        """The filled part of the log buffer (views; the engine goes on appending)."""
        self._map_log()
        n = int(self.log_count[0])
        return {k: v[:n] for k, v in self.log.items()}

    def take_log(self) -> dict[str, np.ndarray]:
        """Hand over the filled part of the log buffer and start a new buffer."""
        out = self.log_view()
        self._new_log_buffers()
        return out

    def recycle_log(self, buf: dict[str, np.ndarray]) -> None:
        """Give back a buffer ``buf`` from :meth:`take_log` once it is written (any thread).

        Reusing buffers spares a fresh allocation, and its page faults, per buffer.
        """
        full = {k: v if v.base is None else v.base for k, v in buf.items()}
        if all(v.shape[0] == self.log_capacity for v in full.values()):
            self._log_pool.append(full)

    def preload_log(self, buf: dict[str, np.ndarray]) -> None:
        """Put already logged events ``buf`` (a resumed run's partial chunk) in the buffer."""
        n = len(buf["time"])
        for k, v in self.log.items():
            v[:n] = buf[k]
        self.log_count[0] = n
        self._log_mapped = n  # in particle numbers already

    def rebuild(self, renumber: bool = True) -> None:
        """Synchronise all particles to the current time, rebuild lists, predict all.

        With ``renumber`` (and at least :data:`RENUMBER_MIN` particles) the particles are first
        renumbered along a Morton curve of their positions now; the log and the snapshots keep
        the particles' own numbers (:attr:`ident`).
        """
        t = self.time
        if renumber and self.n >= RENUMBER_MIN:
            self._map_log()
            p, _ = self._slots_at(t)
            order = morton_order(p, self.box, 2.0 * float(self.rad.max()))
            # in place: the arrays stay in their block (_one_block)
            for name in ("pos", "vel", "tp", "rad", "mass", "last", "counter", "ident"):
                a = getattr(self, name)
                a[...] = a[order]
            if self.pcache.shape[0]:
                self.pcache[...] = self.pcache[order]
            self._permuted = True
        ok = ed.rebuild_all(t, self._box, self._periodic, self._state(), self._cells(), self._events(),
                            self.wkind, self.wvib, self.shell, self.scene.gravity)
        if not ok:
            self._overflow()

    # the kernels' argument tuples (granpost._kernels.ed.run_events)
    def _state(self):
        return (self.tnow, self.pos, self.vel, self.tp, self.rad, self.mass, self.last, self.counter)

    def _cells(self):
        return (self.cpos, self.nbr, self.nnbr, self.ncell, self.clen, self.cfirst, self.cnext, self.cprev,
                self.cof)

    def _events(self):
        return (self.ev_time, self.ev_type, self.ev_partner, self.ev_pcount, self.queue, self.pcache)

    # what the run driver (granpost.generate) sets and reads
    def set_time(self, t: float) -> None:
        """Set the engine's clock (the time of the last event) to ``t`` (no event may lie before it)."""
        self.tnow[0] = float(t)

    def reset_counters(self) -> None:
        """Zero the event counters, the collisional virial and the wall impulses (after equilibration)."""
        self.stats[:] = 0
        self.virial[:] = 0.0
        self.wall_impulse[:] = 0.0

    @property
    def n_events(self) -> int:
        """Events processed since the counters were last reset."""
        return int(self.stats[ed.S_EVENTS])

    @property
    def n_rebuilds(self) -> int:
        """Neighbour-list rebuilds since the counters were last reset."""
        return int(self.stats[ed.S_SHELL])

    @property
    def n_tc_elastic(self) -> int:
        """Collisions made elastic by the TC model since the counters were last reset."""
        return int(self.stats[ed.S_TC])

    @property
    def n_slow_elastic(self) -> int:
        """Collisions made elastic by ``collapse.elastic_below`` since the counters were last reset."""
        return int(self.stats[ed.S_SLOW])

    @property
    def n_logged(self) -> int:
        """Events waiting in the log buffer."""
        return int(self.log_count[0])

    def _overflow(self):
        raise EngineError(
            f"a neighbour list exceeded its capacity ({self.nbr.shape[1]}); particles "
            "overlap or are packed beyond the supported density — check the scene "
            "(lower particles.count) or reduce engine.shell")

    def advance(self, t_stop: float, max_events: int, log_on: bool) -> int:
        """Process events up to ``t_stop``, at most ``max_events``, logging them if ``log_on``.

        Returns the kernel status (``ed.ST_*``).
        """
        L = self.log
        log = (self.log_count, L["time"], L["i"], L["j"], L["position_i"], L["position_j"],
               L["velocity_i_before"], L["velocity_i_after"], L["velocity_j_before"], L["velocity_j_after"])
        st = ed.run_events(float(t_stop), int(max_events), bool(log_on), self._box, self._periodic, self._state(),
                           self._cells(), self._events(), (self.wkind, self.wtemp, self.walpha, self.wdiffuse, self.wvib),
                           (self.rng, self.fpar, self.stats, self.virial, self.wall_impulse, self.work), log)
        if st == ed.ST_NBR_OVERFLOW:
            self._overflow()
        if st == ed.ST_REACHED:
            self.tnow[0] = max(self.time, t_stop)
        return st

    def run_until(self, t_stop: float, *, log_on: bool, on_log=None, progress=None,
                  batch: int | None = None) -> None:
        """Advance to ``t_stop`` with the runaway guard.

        Parameters
        ----------
        t_stop : float
            Time to reach.
        log_on : bool
            Whether events are logged.
        on_log : callable, optional
            ``on_log(dict)`` receives each full log buffer.
        progress : callable, optional
            ``progress(engine)`` after each batch.
        batch : int, optional
            Events per kernel call (default ``max(10^5, 200 N)``).

        Raises
        ------
        CollapseError
            When more than ``collapse.max_events_per_particle_per_time`` events per
            particle and unit time are processed.
        """
        max_rate = self.scene.event_rate_limit
        if batch is None:
            batch = max(100_000, 200 * self.n)
        t_w, e_w = self.time, int(self.stats[ed.S_EVENTS])
        while True:
            st = self.advance(t_stop, batch, log_on)
            if st == ed.ST_LOG_FULL:
                buf = self.take_log()
                if on_log is not None:
                    on_log(buf)
            if progress is not None:
                progress(self)
            if st == ed.ST_REACHED:
                return
            done = int(self.stats[ed.S_EVENTS]) - e_w
            if done >= batch:
                dt = self.time - t_w
                if done > max_rate * self.n * dt:
                    rate = math.inf if dt <= 0 else done / (self.n * dt)
                    raise CollapseError(
                        f"inelastic collapse at t = {self.time:.6g}: {done} events in a "
                        f"simulated time of {dt:.3g} ({rate:.3g} per particle per unit time, "
                        f"above the guard's {max_rate:.3g}{self._guard_origin()}); " + self._collapse_advice())
                t_w, e_w = self.time, int(self.stats[ed.S_EVENTS])

    def _guard_origin(self) -> str:
        sc = self.scene
        if sc.max_event_rate is not None:
            return " = collapse.max_events_per_particle_per_time"
        return (f", {sc.GUARD_FACTOR:g} x the {sc.predicted_event_rate:.3g} the scene predicts; "
                "collapse.max_events_per_particle_per_time sets it")

    def _collapse_advice(self) -> str:
        """What helps, by regime: a bed settled on an inelastic floor, or a collapsing gas."""
        sc = self.scene
        floor_face = ("y_low", "z_low")[sc.dimension - 2]
        floor = sc.walls.get(floor_face)
        if sc.gravity and floor is not None and floor.kind == "hard" and floor.restitution < 1.0:
            v = 0.1 * math.sqrt(sc.gravity * sc.diameter)
            if sc.elastic_below > 0:
                return (f"the grains have settled onto the floor and collapse.elastic_below = {sc.elastic_below:g} "
                        f"still lets them bounce this fast: raise it (e.g. to {2 * sc.elastic_below:g}): a settled "
                        "bed's rate falls as it grows (docs/generator.md)")
            return (f"the grains have settled onto the floor: a grain at rest on an inelastic floor "
                    f"(walls.{floor_face}.restitution = {floor.restitution:g}) and on its neighbours bounces ever "
                    f"faster, and collapse.tc only bounds that at one bounce every t_c; set "
                    f"collapse.elastic_below: {v:.3g} (0.1 sqrt(g d): a contact slower than it is elastic, and the "
                    f"settled bed rattles at a bounded rate), or drive the bed with a thermal floor "
                    f"(walls.{floor_face}.kind: thermal, and a temperature) and collapse.tc > 0 (e.g. 1e-4)")
        if sc.tc > 0 or sc.elastic_below > 0:
            return (f"collapse.tc = {sc.tc:g} and collapse.elastic_below = {sc.elastic_below:g} are in force and "
                    "the rate is still this high: raise one of them (a collision within t_c of a grain's previous "
                    "one, or one slower than elastic_below, is elastic) or the restitution")
        return ("set collapse.tc > 0 (the TC model, e.g. 1e-5 to 1e-3 of the mean free time) or "
                "collapse.elastic_below > 0 (contacts slower than it are elastic), or raise the restitution")

    def _slots_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions (wrapped) and velocities at time ``t``, in slot order."""
        p = np.empty_like(self.pos)
        v = np.empty_like(self.vel)
        ed.positions_at(float(t), self.pos, self.vel, self.tp, self._box, self._periodic,
                        self.scene.gravity, p, v)
        return p, v

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions (wrapped) and velocities at time ``t`` (no event may lie before t), by
        particle number."""
        p, v = self._slots_at(t)
        if not self._permuted:
            return p, v
        P, V = np.empty_like(p), np.empty_like(v)
        P[self.ident] = p
        V[self.ident] = v
        return P, V

    # ------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict[str, np.ndarray]:
        """The state needed to continue exactly (call right after :meth:`rebuild`)."""
        return {**{k: getattr(self, k).copy() for k in _STATE_ARRAYS}, "shell": np.array([self.shell])}

    @classmethod
    def from_checkpoint(cls, scene: Scene, ck: dict, log_capacity: int = EVENT_CHUNK) -> Engine:
        t = float(np.asarray(ck["tnow"])[0])
        return cls(scene, ck["pos"], ck["vel"], t=t, log_capacity=log_capacity, state=ck)

    def kinetic_energy(self) -> float:
        """The total kinetic energy now."""
        _, v = self.state_at(self.time)
        return 0.5 * float((self.mass[:, None] * v * v).sum())
