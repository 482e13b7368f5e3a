"""Event-driven dynamics of smooth inelastic hard discs/spheres (numba kernels): the collision
rules, the event log and the event loop; the calendar, prediction, neighbour lists and random
numbers live in :mod:`.calendar`, :mod:`.predict`, :mod:`.neighbours` and :mod:`.rng`.

Private module: plain arrays in, plain arrays out; :mod:`granpost.engine`
checks inputs, owns the arrays and calls these functions.

Design (see ``docs/generator.md``):

* delayed states: particle ``i`` stores ``pos[i]``, ``vel[i]`` valid at its own
  time ``tp[i]``; it is advanced only when an event touches it;
* neighbour lists with a shell: ``i`` and ``j`` are neighbours when their shell
  centres ``cpos`` are closer than ``sigma_ij + 2 shell``; a particle that may
  leave the sphere of radius ``shell`` about its centre schedules a *shell*
  event that rebuilds its list from a cell grid of the shell centres;
* one scheduled event per particle (its earliest) in an event calendar;
  an event with a partner stores the partner's collision counter, so events
  made stale by a later collision of the partner are dropped lazily;
* walls: per face ``f = 2 axis + side`` (side 0 low, 1 high) a kind
  (0 periodic, 1 hard, 2 thermal); gravity ``-g`` along the last axis makes
  wall flights parabolic and the shell test conservative (pair motion stays
  straight).

``box`` and ``periodic`` are tuples (not arrays): the dimension ``d = len(box)``
is then a compile-time constant, so every loop over axes unrolls and numba
compiles one specialised kernel per dimension.

Every float operation that decides an event's time is plain IEEE arithmetic
(no fastmath), so a run is bit-for-bit reproducible.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit_inline, jit_kernel
# the parts of the engine, re-exported: granpost.engine and the tests use them as ed.<name>
from .calendar import (  # noqa: F401
    Q_CUR, Q_LISTED, Q_SCAN, Q_SIZE, Q_TREE, QUEUE_PER_BUCKET, _list_push, _list_remove, queue_arrays, queue_build,
    queue_top, queue_update)
from .codes import (  # noqa: F401
    EV_NONE, EV_PAIR, EV_SHELL, EV_WALL, INF, N_STATS, PC_COUNT, PC_WIDTH, S_ERRPART, S_EVENTS, S_PAIR, S_SHELL,
    S_SLOW, S_STALE, S_TC, S_WALL, ST_LOG_FULL, ST_MAX_EVENTS, ST_NBR_OVERFLOW, ST_REACHED, WALL_HARD, WALL_PERIODIC,
    WALL_THERMAL, WALL_VIBRATING)
from .memory import prefetch
from .neighbours import _largest, _rebuild_one, rebuild_all  # noqa: F401
from .predict import (  # noqa: F401
    _advance, _min_image, _pair_time, _plate_motion, _prefetch_state, _state_at, _wall_time, predict)
from .rng import rng_next, rng_normal, rng_uniform  # noqa: F401
# --------------------------------------------------------------------------
# collision rules
# --------------------------------------------------------------------------
@jit_inline
def _collide_pair(i, j, pos, vel, mass, box, periodic, alpha, virial, dx, slow2):
    """Smooth inelastic collision (docs/physics.md §9). Returns 0 if receding, 1 after a
    collision, 2 after one made elastic because its normal speed is below ``sqrt(slow2)``
    (``collapse.elastic_below``; docs/generator.md).

    ``dx`` is scratch space of length 3.
    """
    d = len(box)
    r2 = 0.0
    b = 0.0
    for k in range(d):
        dx[k] = _min_image(pos[j, k] - pos[i, k], box[k], periodic[k])
        r2 += dx[k] * dx[k]
    for k in range(d):
        b += (vel[j, k] - vel[i, k]) * dx[k]
    if b >= 0.0:
        return 0
    done = 1
    if b * b < slow2 * r2 and alpha != 1.0:  # normal speed |b|/|r| below the threshold
        alpha = 1.0
        done = 2
    # Delta v_i = (1 + alpha) m_j/(m_i + m_j) ((v_j - v_i).e) e, e = (r_j - r_i)/|r_j - r_i|
    f = (1.0 + alpha) * b / r2 / (mass[i] + mass[j])
    for k in range(d):
        dvi = f * mass[j] * dx[k]
        vel[i, k] += dvi
        vel[j, k] -= f * mass[i] * dx[k]
        # collisional virial: m_i Delta v_i (x) r_ij, r_ij = r_i - r_j = -dx
        for l in range(d):
            virial[k, l] -= mass[i] * dvi * dx[l]
    return done


@jit_inline
def _collide_wall(i, face, vel, mass, wkind, wtemp, walpha, wdiffuse, rng, elastic, wall_impulse, u, wmin):
    """Wall collision of particle i on ``face``; ``u`` is the face's velocity (a vibrating plate),
    ``wmin`` the least speed away from a plate a bounce leaves (the TC model's, or 0)."""
    d = vel.shape[1]
    k = face // 2
    inward = 1.0 if face % 2 == 0 else -1.0
    v_before = vel[i, k]
    kind = wkind[face]
    if kind == WALL_THERMAL:
        # outgoing normal speed from the flux Maxwellian (m/T) v exp(-m v^2 / 2T)
        vel[i, k] = inward * math.sqrt(-2.0 * wtemp[face] / mass[i] * math.log(rng_uniform(rng)))
        if wdiffuse[face]:
            s = math.sqrt(wtemp[face] / mass[i])
            for l in range(d):
                if l != k:
                    vel[i, l] = s * rng_normal(rng)
    elif kind == WALL_VIBRATING:
        # the velocity relative to the plate is reflected: v' - u = -alpha_p (v - u)
        a = 1.0 if elastic else walpha[face]
        vel[i, k] = u - a * (v_before - u)
        # the TC model on a plate: no flight shorter than about t_c (docs/generator.md)
        if inward * (vel[i, k] - u) < wmin:
            vel[i, k] = u + inward * wmin
    else:
        a = 1.0 if elastic else walpha[face]
        vel[i, k] = -a * v_before
    # momentum delivered to the wall (outward normal component is positive)
    wall_impulse[face] += -inward * mass[i] * (vel[i, k] - v_before)


@jit_inline
def _log(lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja, t, i, j, pos, vel, vib, vjb,
         box, periodic):
    n = lc[0]
    d = len(box)
    ltime[n] = t
    li[n] = i
    lj[n] = j
    for k in range(d):
        x = pos[i, k]
        if periodic[k]:
            x -= box[k] * math.floor(x / box[k])
        lri[n, k] = x
        lvib[n, k] = vib[k]
        lvia[n, k] = vel[i, k]
        if j >= 0:
            y = pos[j, k]
            if periodic[k]:
                y -= box[k] * math.floor(y / box[k])
            lrj[n, k] = y
            lvjb[n, k] = vjb[k]
            lvja[n, k] = vel[j, k]
        else:
            lrj[n, k] = np.nan
            lvjb[n, k] = np.nan
            lvja[n, k] = np.nan
    lc[0] = n + 1


# --------------------------------------------------------------------------
# the event loop
# --------------------------------------------------------------------------
@jit_inline
def _prefetch_particle(i, pos, vel, tp, rad, mass, last, counter, nbr, nnbr, queue):
    """Ask for the lines an event of particle ``i`` reads and writes (memory.py): its state (those
    of a pair prediction, and more), its neighbour list and its calendar entry."""
    _prefetch_state(i, pos, vel, tp, rad, counter)
    prefetch(mass, i)
    prefetch(last, i)
    prefetch(nnbr, i)
    prefetch(nbr, i)
    prefetch(queue[1], i)  # hpos, qbin, qnext, qprev
    prefetch(queue[2], i)
    prefetch(queue[3], i)
    prefetch(queue[4], i)


@jit_inline
def _prefetch_next(queue, pos, vel, tp, rad, mass, last, counter, nbr, nnbr, ev_type, ev_partner, ev_pcount):
    """Ask for the lines of the events next in the calendar's tree (its root's children), which
    the following iterations most likely process."""
    heap = queue[0]
    for h in range(1, min(queue[6][Q_SIZE], 3)):
        k = heap[h]
        prefetch(ev_type, k)
        prefetch(ev_partner, k)
        prefetch(ev_pcount, k)
        _prefetch_particle(k, pos, vel, tp, rad, mass, last, counter, nbr, nnbr, queue)


@jit_kernel
def run_events(t_stop, max_events, log_on, box, periodic, state, cells, events, walls, run, log):
    """Process events in time order up to ``t_stop`` (exclusive of later events).

    The arrays come in tuples (built by :class:`granpost.engine.Engine`):

    * ``state = (tnow, pos, vel, tp, rad, mass, last, counter)``: ``tnow`` is a length-1
      array holding the time of the last processed event;
    * ``cells = (cpos, nbr, nnbr, ncell, clen, cfirst, cnext, cprev, cof)``: neighbour lists
      and the cell grid of the shell centres;
    * ``events = (ev_time, ev_type, ev_partner, ev_pcount, queue, pcache)``: each particle's
      next event, the calendar, and each particle's last plate prediction (``PC_*`` columns;
      :func:`~granpost._kernels.predict.predict`), empty ``(0, PC_WIDTH)`` without plates;
    * ``walls = (wkind, wtemp, walpha, wdiffuse, wvib)``: per face; ``wvib[f] = (z0, A, omega,
      phase)`` of a vibrating plate at ``z0 + A sin(omega t + phase)``;
    * ``run = (rng, fpar, stats, virial, wall_impulse, work)``: ``fpar = [alpha, tc, g, shell,
      elastic_below]``,
      ``work`` (3, 3) scratch space (the loop allocates nothing: it is compiled without
      numba's reference counting);
    * ``log = (lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja)``: the event-log buffer.

    Returns a status code ``ST_*``.
    """
    tnow, pos, vel, tp, rad, mass, last, counter = state
    cpos, nbr, nnbr, ncell, clen, cfirst, cnext, cprev, cof = cells
    ev_time, ev_type, ev_partner, ev_pcount, queue, pcache = events
    wkind, wtemp, walpha, wdiffuse, wvib = walls
    rng, fpar, stats, virial, wall_impulse, work = run
    lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja = log
    alpha = fpar[0]
    tc = fpar[1]
    g = fpar[2]
    shell = fpar[3]
    slow = fpar[4]  # collapse.elastic_below: slower contacts are elastic
    slow2 = slow * slow
    rmax = _largest(rad)
    d = len(box)
    cap_log = ltime.shape[0]
    vib = work[0]  # velocities before the event, for the log
    vjb = work[1]
    scratch = work[2]
    done = 0
    while True:
        if done >= max_events:
            return ST_MAX_EVENTS
        if log_on and lc[0] >= cap_log:
            return ST_LOG_FULL
        i = queue_top(queue, ev_time)
        if i < 0:  # no particle has an event (all at rest, nothing in reach)
            tnow[0] = t_stop
            return ST_REACHED
        t = ev_time[i]
        if t > t_stop:
            return ST_REACHED
        typ = ev_type[i]
        tnow[0] = t
        done += 1
        stats[S_EVENTS] += 1
        # what this event and the next ones will read, asked for at once (memory.py)
        _prefetch_next(queue, pos, vel, tp, rad, mass, last, counter, nbr, nnbr, ev_type, ev_partner, ev_pcount)
        if typ == EV_PAIR:
            _prefetch_particle(ev_partner[i], pos, vel, tp, rad, mass, last, counter, nbr, nnbr, queue)
        _prefetch_particle(i, pos, vel, tp, rad, mass, last, counter, nbr, nnbr, queue)
        if typ == EV_PAIR:
            j = ev_partner[i]
            if ev_pcount[i] != counter[j]:
                stats[S_STALE] += 1
                predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                        wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
                queue_update(queue, ev_time, i)
                continue
            _advance(pos, vel, tp, i, t, g, d)
            _advance(pos, vel, tp, j, t, g, d)
            for k in range(d):
                vib[k] = vel[i, k]
                vjb[k] = vel[j, k]
            a = alpha
            if tc > 0.0 and (t - last[i] < tc or t - last[j] < tc):
                a = 1.0
                stats[S_TC] += 1
            hit = _collide_pair(i, j, pos, vel, mass, box, periodic, a, virial, scratch, slow2)
            if hit:
                stats[S_PAIR] += 1
                if hit == 2:
                    stats[S_SLOW] += 1
                counter[i] += 1
                counter[j] += 1
                last[i] = t
                last[j] = t
                if log_on:
                    _log(lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja, t, i, j,
                         pos, vel, vib, vjb, box, periodic)
            else:
                stats[S_STALE] += 1
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, i)
            predict(j, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, j)
        elif typ == EV_WALL:
            face = ev_partner[i]
            _advance(pos, vel, tp, i, t, g, d)
            if pcache.shape[0] > 0:
                pcache[i, PC_COUNT] = -1.0  # a plate's contact or check event: search again
            if face >= 2 * d:
                # a plate's check event: no contact came before it; predict again from here
                stats[S_STALE] += 1
                predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                        wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
                queue_update(queue, ev_time, i)
                continue
            for k in range(d):
                vib[k] = vel[i, k]
            k = face // 2
            zw = 0.0
            u = 0.0
            if wkind[face] == WALL_VIBRATING:
                zw, u = _plate_motion(wvib, face, t)
            outward = vel[i, k] < u if face % 2 == 0 else vel[i, k] > u
            if outward:
                elastic = tc > 0.0 and t - last[i] < tc
                if elastic:
                    stats[S_TC] += 1
                elif slow > 0.0 and wkind[face] != WALL_THERMAL and abs(vel[i, k] - u) < slow:
                    elastic = True
                    stats[S_SLOW] += 1
                wmin = 0.0
                if tc > 0.0 and wkind[face] == WALL_VIBRATING:
                    # the relative speed whose flight lasts t_c: |h''| <= g + A omega^2
                    wmin = 0.5 * tc * ((g if k == d - 1 else 0.0) + wvib[face, 1] * wvib[face, 2] * wvib[face, 2])
                _collide_wall(i, face, vel, mass, wkind, wtemp, walpha, wdiffuse, rng,
                              elastic, wall_impulse, u, wmin)
                stats[S_WALL] += 1
                counter[i] += 1
                last[i] = t
                if log_on:
                    _log(lc, ltime, li, lj, lri, lrj, lvib, lvia, lvjb, lvja, t, i,
                         -(face + 1), pos, vel, vib, vjb, box, periodic)
                    if wkind[face] == WALL_VIBRATING:
                        # the plate's position and velocity at contact, in the partner's columns
                        lrj[lc[0] - 1, k] = zw
                        lvjb[lc[0] - 1, k] = u
                        lvja[lc[0] - 1, k] = u
            else:
                stats[S_STALE] += 1
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, i)
        else:
            # EV_SHELL (EV_NONE, no event at all, lies at infinity: queue_top never
            # returns it, and t > t_stop above)
            _advance(pos, vel, tp, i, t, g, d)
            stats[S_SHELL] += 1
            if not _rebuild_one(i, pos, rad, cpos, box, periodic, ncell, clen, cfirst,
                                cnext, cprev, cof, nbr, nnbr, shell, rmax):
                stats[S_ERRPART] = i
                return ST_NBR_OVERFLOW
            predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic,
                    wkind, wvib, pcache, ev_time, ev_type, ev_partner, ev_pcount, shell, g)
            queue_update(queue, ev_time, i)


@jit_kernel
def positions_at(t, pos, vel, tp, box, periodic, g, out_pos, out_vel):
    """Positions (wrapped into the box) and velocities of all particles at time t."""
    n = pos.shape[0]
    d = len(box)
    for i in range(n):
        dt = t - tp[i]
        for k in range(d):
            x = pos[i, k] + vel[i, k] * dt
            v = vel[i, k]
            if g != 0.0 and k == d - 1:
                x -= 0.5 * g * dt * dt
                v -= g * dt
            if periodic[k]:
                x -= box[k] * math.floor(x / box[k])
                if x >= box[k]:
                    x = 0.0
            out_pos[i, k] = x
            out_vel[i, k] = v
