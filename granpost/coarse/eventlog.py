"""The event log as the coarse-graining reads it: intervals of events, their participants,
and the checks that the log chains with the snapshots (docs/fields.md, "Estimators").

* :class:`EventReader` reads the events between two snapshots in buffered chunks and
  checks their order and particle indices;
* :func:`pair_collisions` gives the pair collisions of an interval (:class:`Collisions`);
* :func:`participants` gives one row per particle taking part in an event
  (:class:`EventRows`), sorted by particle and time;
* :func:`chain` gives each row's incoming flight and each particle's last flight
  (:class:`Flights`), and checks that the log and the snapshots agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._kernels.flights import chain_rows, event_rows, pair_columns
from ..geometry import min_image
from ..io import EVENT_FIELDS, Run, h5open
from ._arrays import _floats, _ints, by_column
from .errors import EventLogError
from .stack import particle_times

if TYPE_CHECKING:
    from .fields import Frame
    from .source import Source

__all__ = ["EventReader", "Collisions", "EventRows", "Flights", "pair_collisions", "participants", "chain",
           "check_event_count"]

# Tolerances of the event-log consistency checks: the log and the snapshots come
# from the same double-precision flights, so they agree to round-off (1e-12 or so
# after a long flight); a genuinely inconsistent log is off by O(1).
_VEL_TOL = 1e-7
_POS_TOL = 1e-6


def check_event_count(run: Run) -> None:
    """Refuse a complete run whose file holds fewer or more events than it reports."""
    if run.complete and "n_collisions" in run.attrs:
        expected = int(run.attrs["n_collisions"]) + int(run.attrs.get("n_wall_events", 0))
        if expected != run.n_events:
            raise EventLogError(f"event log: the run reports {expected} events but the file holds "
                                f"{run.n_events} (truncated log)")


class EventReader:
    """The events between two snapshots, read from the log in buffered chunks.

    The run file records, for every snapshot, how many events were logged before
    it (``/granpost/snapshot_events``), so the events of an interval are an exact
    index range even when an event falls at exactly a snapshot time.

    Parameters
    ----------
    run : granpost.io.Run
        The run file.
    n : int
        Number of particles (to check the indices).
    d : int
        Dimension (to check the wall numbers).
    chunk : int
        Events read at a time.
    """

    def __init__(self, run: Run, n: int, d: int, chunk: int = 1 << 18):
        self.path, self.total, self.n, self.d, self.chunk = run.path, run.n_events, n, d, chunk
        with h5open(run.path) as f:
            if "granpost/snapshot_events" not in f:
                raise EventLogError(f"event log: {run.path} has no /granpost/snapshot_events (written by an "
                                    "older granpost); simulate it again to coarse-grain its balance terms")
            self.counts = f["granpost/snapshot_events"][: run.n_snapshots].astype(np.int64)
        if np.any(np.diff(self.counts) < 0):
            raise EventLogError("event log: the per-snapshot event counts decrease (corrupt file)")
        self.buf: dict[str, np.ndarray] | None = None
        self.b0 = self.b1 = 0
        #: the events a read ahead may reach (:meth:`read_until`)
        self.last = self.total

    def read_until(self, k: int) -> None:
        """Read ahead no further than snapshot ``k``, the last one a caller will ask for.

        A read of the events from snapshot ``k0`` on takes ``chunk`` events (2^18) at once.  Of
        a run split in time, each piece needs about 47 000 of them (the thesis's long run in
        40 pieces): without this limit, the pieces read and decompressed 5.5 times the log
        between them."""
        self.last = min(self.total, int(self.counts[k]))

    def _load(self, e0: int, e1: int) -> None:
        lo = max(e0 - 1, 0)  # one event before, to check the order across reads
        stop = min(self.total, max(e1, min(e0 + self.chunk, self.last)))
        try:
            with h5open(self.path) as f:
                ev = f["granpost/events"]
                b = {k: ev[k][lo:stop] for k in EVENT_FIELDS}
        except (OSError, KeyError) as exc:
            raise EventLogError(f"event log: events {lo}..{stop - 1} of {self.path} cannot be read ({exc}); the file "
                                "is damaged") from None
        t = b["time"]
        if not np.all(np.isfinite(t)):
            k = int(np.argmin(np.isfinite(t)))
            raise EventLogError(f"event log: event {lo + k} has time {t[k]} (the file is damaged)")
        back = np.diff(t) < 0
        if np.any(back):
            raise EventLogError(f"event log: events are out of time order at event {lo + int(np.argmax(back)) + 1}")
        bad = (b["i"] < 0) | (b["i"] >= self.n) | (b["j"] >= self.n) | (b["j"] < -2 * self.d)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise EventLogError(f"event log: event {lo + k} names particle(s) i={b['i'][k]}, j={b['j'][k]} "
                                f"outside 0..{self.n - 1} (or a wall the box does not have)")
        self.buf = {k: v[e0 - lo:] for k, v in b.items()}
        self.b0, self.b1 = e0, stop

    def interval(self, k0: int, k1: int) -> dict[str, np.ndarray]:
        """Events between snapshots ``k0`` and ``k1``: the log's columns (``granpost.io.EVENT_FIELDS``)."""
        e0, e1 = int(self.counts[k0]), int(self.counts[k1])
        if e1 > self.total:
            raise EventLogError(f"event log: snapshot {k1} follows {e1} events but the log holds {self.total} "
                                "(truncated log)")
        if self.buf is None or e0 < self.b0 or e1 > self.b1:
            self._load(e0, e1)
        return {k: v[e0 - self.b0 : e1 - self.b0] for k, v in self.buf.items()}


@dataclass
class Collisions:
    """The pair collisions of an interval, in log order (``n`` collisions, ``(n, d)`` vectors).

    ``i``, ``j``: particles; ``ri``, ``rj``: positions at contact; ``rij``: minimum-image
    ``r_i - r_j``; ``dpi``: momentum change of ``i``; ``dpi_el``: what an elastic collision
    would have given (B.5, B.12); ``vib``, ``via``, ``vjb``, ``vja``: velocities before/after.
    """

    i: np.ndarray
    j: np.ndarray
    ri: np.ndarray
    rj: np.ndarray
    rij: np.ndarray
    dpi: np.ndarray
    dpi_el: np.ndarray
    vib: np.ndarray | None = None
    via: np.ndarray | None = None
    vjb: np.ndarray | None = None
    vja: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of collisions."""
        return int(self.i.shape[0])


def pair_collisions(ev: dict, d: int, box, periodic, mass) -> Collisions:
    """The pair collisions of an interval's events (``ev`` from :meth:`EventReader.interval`),
    in one pass (:func:`granpost._kernels.flights.pair_columns`): ``r_ij`` the minimum image,
    ``Δp_i = m_i (v_i' - v_i)`` and the elastic part of the same collision (B.5, B.12),
    ``Δv_i = ((v_j - v_i)·e) e`` with ``e = r_ji/|r_ij|`` from i to j (equal masses; for
    unequal masses the reduced mass)."""
    i, j = _ints(ev["i"]), _ints(ev["j"])
    n = int(np.count_nonzero(j >= 0))
    out = [np.empty(n, np.int64), np.empty(n, np.int64)] + [np.empty((n, d)) for _ in range(9)]
    vec = [_floats(ev[k]).reshape(-1, d) for k in ("position_i", "position_j", "velocity_i_before",
                                                   "velocity_i_after", "velocity_j_before", "velocity_j_after")]
    pair_columns(i, j, *vec, _floats(mass), _floats(box), np.asarray(periodic, np.bool_), *out)
    oi, oj, ri, rj, rij, dpi, dpi_el, vib, via, vjb, vja = out
    return Collisions(i=oi, j=oj, ri=ri, rj=rj, rij=rij, dpi=dpi, dpi_el=dpi_el, vib=vib, via=via, vjb=vjb, vja=vja)


@dataclass
class EventRows:
    """One row per particle taking part in an event, sorted by (particle, time).

    ``time``; ``particle``; ``position`` at contact ``(m, d)``; velocities ``vb`` before and
    ``va`` after; ``wall``: 0 for a pair collision, else the wall's face number + 1;
    ``dv_el``: the velocity change an elastic collision would have given (0 for walls).
    """

    time: np.ndarray
    particle: np.ndarray
    position: np.ndarray
    vb: np.ndarray
    va: np.ndarray
    wall: np.ndarray
    dv_el: np.ndarray

    @property
    def size(self) -> int:
        """Number of rows."""
        return int(self.particle.size)


def participants(ev: dict, d: int, coll: Collisions | None = None, mass=None) -> EventRows:
    """The :class:`EventRows` of an interval's events.

    With the pair collisions ``coll``, also ``dv_el``: the velocity change an elastic
    collision would have given the grain (``2μ ((v_j - v_i)·e) e / m``; zero for wall events).
    """
    t = _floats(ev["time"])
    i = _ints(ev["i"])
    j = _ints(ev["j"])
    E = t.size
    n_pairs = int(np.count_nonzero(j >= 0))
    m = E + n_pairs
    grains = int(max(i.max(initial=-1), j.max(initial=-1))) + 1
    with_el = coll is not None and n_pairs > 0
    dpi_el = _floats(coll.dpi_el).reshape(-1, d) if with_el else np.zeros((0, d))
    out = EventRows(time=np.empty(m), particle=np.empty(m, np.int64), position=np.empty((m, d)), vb=np.empty((m, d)),
                    va=np.empty((m, d)), wall=np.empty(m, np.int64), dv_el=np.empty((m, d)))
    # ties in time (a grain in two collisions at one instant) keep the log's order
    event_rows(t, i, j, *(_floats(ev[k]).reshape(-1, d) for k in _ROW_FIELDS), dpi_el,
               _floats(mass) if with_el else np.ones(1), with_el, np.empty(grains + 1, np.int64), out.time, out.particle,
               out.position, out.vb, out.va, out.wall, out.dv_el)
    return out


#: the log's columns that :func:`participants` turns into rows
_ROW_FIELDS = ("position_i", "position_j", "velocity_i_before", "velocity_i_after", "velocity_j_before",
               "velocity_j_after")


@dataclass
class Flights:
    """The free flights of an interval.

    ``prev_t``, ``prev_r``, ``prev_v`` (per event row): the start of the flight that
    ends at the row's event (the previous event of that particle, or the snapshot);
    ``last_t``, ``last_r``, ``last_v`` (per particle): the start of its last flight,
    which ends at the next snapshot.
    """

    prev_t: np.ndarray
    prev_r: np.ndarray
    prev_v: np.ndarray
    last_t: np.ndarray
    last_r: np.ndarray
    last_v: np.ndarray


def _carry(r, v, s, g, d):
    """Position and velocity after flights of durations ``s`` from ``(r, v)`` (parabolas under gravity)."""
    r_end = r + v * s[:, None]
    v_end = v.copy()
    if g:
        v_end[:, d - 1] -= g * s
        r_end[:, d - 1] -= 0.5 * g * s * s
    return r_end, v_end


def chain(A: Frame, B: Frame, rows: EventRows, src: Source) -> Flights:
    """The :class:`Flights` of the interval from ``A`` to ``B``.

    Checks that the log chains with the snapshots: each event's velocity before
    equals the flight it ends, each position at contact lies on that flight, and
    the flights end at the next snapshot.

    Raises
    ------
    EventLogError
        Naming the first particle and time where the log and the snapshots disagree.
    """
    d, g = src.dimension, src.gravity
    # single-precision snapshots: the flights start from rounded states
    eps = getattr(src, "snapshot_eps", 0.0)
    vel_tol = _VEL_TOL + 8 * eps
    pos_tol = _POS_TOL + 16 * eps * float(np.max(src.box))
    p = rows.particle
    m = p.size
    prev_t, prev_r, prev_v = np.empty(m), np.empty((m, d)), np.empty((m, d))
    lt = particle_times(src, A.t)
    lr = A.pos.copy()  # the snapshot's precision, as the last flights' starts
    lv = A.vel.copy()
    bad, off = np.empty(2, np.int64), np.empty(2)
    chain_rows(p, _floats(rows.time), _floats(rows.position), _floats(rows.vb), _floats(rows.va), lt.copy(), A.pos, A.vel,
               float(g), np.asarray(src.box, np.float64), np.asarray(src.periodic, np.bool_),
               float(vel_tol), float(pos_tol), prev_t, prev_r, prev_v, lt, lr, lv, bad, off)
    for which, what in ((0, "velocity before the event differs from the flight that ends there"),
                        (1, "position at contact is not on the particle's flight")):
        k = int(bad[which])
        if k >= 0:
            raise EventLogError(f"event log does not match the snapshots: particle {rows.particle[k] % src.grains} at "
                                f"t={rows.time[k]:.12g}: {what} (off by {off[which]:.3g})")
    tb = particle_times(src, B.t)
    expect, v_end = _carry(lr, lv, tb - lt, g, d)
    dv = by_column(np.abs(B.vel - v_end), np.maximum)
    dr = by_column(np.abs(min_image(B.pos - expect, src.box, src.periodic)), np.maximum)
    if np.any(dv > vel_tol * (1 + np.abs(B.vel).max())) or np.any(dr > pos_tol):
        bad = int(np.argmax(np.maximum(dv, dr)))
        raise EventLogError(
            f"event log does not match the snapshots: particle {bad % src.grains} reaches t={tb[bad]:g} with velocity "
            f"{v_end[bad].tolist()} at {expect[bad].tolist()}, but the snapshot has {B.vel[bad].tolist()} at "
            f"{B.pos[bad].tolist()} (events missing or truncated?)")
    return Flights(prev_t=prev_t, prev_r=prev_r, prev_v=prev_v, last_t=lt, last_r=lr, last_v=lv)
