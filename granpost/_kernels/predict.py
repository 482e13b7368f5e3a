"""Event prediction: delayed states, pair contact times, wall and shell crossing times."""

from __future__ import annotations

import math


from .._numba import jit_inline, jit_kernel
from .codes import (EV_NONE, EV_PAIR, EV_SHELL, EV_WALL, INF, PC_COUNT, PC_FACE, PC_HI, PC_HORIZON, PC_LO, PC_TIME,
                    WALL_PERIODIC, WALL_VIBRATING)
from .memory import prefetch

#: steps of the plate-contact search per prediction; past them the particle is predicted
#: again from where the search stopped (a check event), so a search never loops forever
PLATE_MAXIT = 48

# --------------------------------------------------------------------------
@jit_inline
def _min_image(dx, length, periodic):
    # positions stay within a shell of the box, so |dx| < 1.5 L and one shift suffices
    if periodic:
        if dx > 0.5 * length:
            dx -= length
        elif dx < -0.5 * length:
            dx += length
    return dx


@jit_inline
def _advance(pos, vel, tp, i, t, g, d):
    """Move particle ``i`` to time ``t`` (parabola along the last axis)."""
    dt = t - tp[i]
    if dt != 0.0:
        for k in range(d):
            pos[i, k] += vel[i, k] * dt
        if g != 0.0:
            pos[i, d - 1] -= 0.5 * g * dt * dt
            vel[i, d - 1] -= g * dt
        tp[i] = t


@jit_inline
def _cell_index(cpos, i, box, ncell, clen):
    d = len(box)
    idx = 0
    stride = 1
    for k in range(d):
        c = int(math.floor(cpos[i, k] / clen[k]))
        if c < 0:
            c = 0
        elif c >= ncell[k]:
            c = ncell[k] - 1
        idx += c * stride
        stride *= ncell[k]
    return idx


@jit_inline
def _nbr_remove(nbr, nnbr, j, i):
    """Remove ``i`` from the list of ``j`` (order does not matter)."""
    n = nnbr[j]
    for k in range(n):
        if nbr[j, k] == i:
            nbr[j, k] = nbr[j, n - 1]
            nnbr[j] = n - 1
            return


@jit_inline
def _prefetch_state(j, pos, vel, tp, rad, counter):
    """Ask for the lines a pair prediction with particle ``j`` reads (memory.py)."""
    prefetch(pos, j)
    prefetch(vel, j)
    prefetch(tp, j)
    prefetch(rad, j)
    prefetch(counter, j)


# --------------------------------------------------------------------------
# event prediction
# --------------------------------------------------------------------------
@jit_inline
def _state_at(pos, vel, tp, i, t, g, d):
    """Position and velocity of particle i at time t, as 3-tuples (zero beyond d)."""
    dt = t - tp[i]
    x0 = pos[i, 0] + vel[i, 0] * dt
    x1 = pos[i, 1] + vel[i, 1] * dt
    v0 = vel[i, 0]
    v1 = vel[i, 1]
    x2 = 0.0
    v2 = 0.0
    if d == 3:
        x2 = pos[i, 2] + vel[i, 2] * dt
        v2 = vel[i, 2]
    if g != 0.0:
        if d == 3:
            x2 -= 0.5 * g * dt * dt
            v2 -= g * dt
        else:
            x1 -= 0.5 * g * dt * dt
            v1 -= g * dt
    return (x0, x1, x2), (v0, v1, v2)


@jit_inline
def _pair_time(xi, vi, ri, pos, vel, tp, rad, box, periodic, j, t, g, horizon):
    """Absolute time of the next contact of a particle at ``xi``, ``vi`` (its state
    at t, radius ``ri``) with particle j, or inf; also inf when the contact cannot
    come before ``horizon``.

    Under gravity both states are taken at t, so the relative motion is a straight
    line (gravity acts on both alike).
    """
    d = len(box)
    xj, vj = _state_at(pos, vel, tp, j, t, g, d)
    b = 0.0
    dr2 = 0.0
    for k in range(d):
        dx = _min_image(xj[k] - xi[k], box[k], periodic[k])
        b += dx * (vj[k] - vi[k])
        dr2 += dx * dx
    sig = ri + rad[j]
    c = dr2 - sig * sig
    if c <= 0.0:
        # in contact (or overlapping by round-off): collide now if approaching
        return t if b < 0.0 else INF
    # the contact time c / (-b + sqrt(b^2 - dv2 c)) is at least c / (-2b) when b < 0.
    # One test drops receding pairs (b >= 0: the right side is <= 0 < c) and those
    # whose contact cannot come before the horizon, without a square root or
    # division, and with one branch instead of two (receding is a coin toss, and
    # mispredicted). The margin 1e-10 covers the rounding of both sides, so no
    # event changes; b = 0 with an infinite horizon gives nan (false) and falls
    # through to disc < 0.
    if c > -2.0 * b * (horizon - t) * (1.0 + 1e-10):
        return INF
    dv2 = 0.0  # only for the few pairs left
    for k in range(d):
        dv2 += (vj[k] - vi[k]) * (vj[k] - vi[k])
    disc = b * b - dv2 * c
    if disc <= 0.0:
        return INF
    return t + c / (-b + math.sqrt(disc))


@jit_inline
def _entry_time(c, b, a2):
    """Earliest ``s >= 0`` with ``c + b s + a2 s^2 <= 0``, given ``c >= 0`` (inf if never)."""
    if a2 == 0.0:
        if b < 0.0:
            return c / -b
        return INF
    disc = b * b - 4.0 * a2 * c
    if a2 < 0.0:
        # concave: the positive root always exists (disc >= b^2)
        sq = math.sqrt(disc)
        if b <= 0.0:
            return 2.0 * c / (sq - b)
        return (b + sq) / (-2.0 * a2)
    # convex: reaches zero only when approaching, and only if the minimum is low enough
    if b >= 0.0 or disc < 0.0:
        return INF
    return 2.0 * c / (-b + math.sqrt(disc))


@jit_kernel  # not inlined: the event loop inlines predict() at six sites, and this search is long
def _plate_time(x, v, t0, r, gk, side, z0, amp, om, ph, tol, smax):
    """Earliest contact of a particle with a plane face (docs/generator.md, "Vibrating plates").

    The particle is at ``x`` (its coordinate along the face's axis) with velocity ``v`` at time
    ``t0`` and acceleration ``-gk``; the face sits at ``z0 + amp sin(om t + ph)`` (``amp = 0``: a
    fixed wall at ``z0``) on the low (``side`` 0) or high (1) end of the axis.

    Returns ``(s, contact)``: the contact comes at ``t0 + s``; or, when ``contact`` is False, no
    contact can come before ``t0 + s`` and the particle must be predicted again from there;
    ``(inf, True)`` when no contact comes before ``t0 + smax`` (another event comes first).

    The gap ``h(s)`` (particle surface to plate, positive inside the box) has ``h'' >= -M``,
    ``M = max(+-gk + amp om^2, 0)`` (``+`` on the low face, ``-`` on the high one), so
    ``h(s + u) >= h + h' u - M u^2 / 2``: the search steps to the first root of that bound, which
    can never pass a root of ``h`` (no contact is skipped, grazing or not), and converges
    quadratically on a simple root. Outside the band ``|z - z0| <= amp`` the plate
    cannot be reached, and the band's entry time is exact (the flight is a parabola).
    """
    sgn = 1.0 if side == 0 else -1.0
    y0 = sgn * (x - z0) - r  # distance to the plate's mean position
    y1 = sgn * v
    a2 = -0.5 * sgn * gk  # y(s) = y0 + y1 s + a2 s^2
    if amp == 0.0:
        if y0 <= 0.0 and y1 < 0.0:
            return 0.0, True
        return _entry_time(max(y0, 0.0), y1, a2), True
    s = 0.0
    if y0 > amp:
        s = _entry_time(y0 - amp, y1, a2)
        if s > smax:  # (inf included) the band comes too late, or never
            return INF, True
    # h'' = -sgn gk + sgn amp om^2 sin(th) >= -(sgn gk + amp om^2): a ceiling under gravity has
    # the smaller bound (zero on the thesis's plates, where amp om^2 = g: h is convex there)
    M = max(sgn * gk + amp * om * om, 0.0)
    th0 = om * t0 + ph
    th0 -= 2.0 * math.pi * math.floor(th0 / (2.0 * math.pi))  # reduced once: the steps take sin of small angles
    aw = amp * om
    J = aw * om * om
    Mabs = abs(gk) + amp * om * om  # bounds |h''|
    smin = 1e-15 * (1.0 + abs(t0))  # a few ulps of t0: a vanishing flight cannot stall the clock
    for _ in range(PLATE_MAXIT):
        if s > smax or s == INF:
            return INF, True
        ys = y0 + s * (y1 + a2 * s)
        dys = y1 + 2.0 * a2 * s
        if ys > amp + tol:
            # above the band again (a rising flight): no contact before it comes back
            s += _entry_time(ys - amp, dys, a2)
            continue
        th = th0 + om * s
        sn = math.sin(th)
        h = ys - sgn * amp * sn
        h1 = dys - sgn * aw * math.cos(th)
        if h <= tol:
            if h1 < 0.0:
                return s, True
            h = max(h, 0.0)  # touching and separating (just bounced, or grazing)
        disc = math.sqrt(h1 * h1 + 2.0 * M * h)
        if h1 < 0.0:
            u = 2.0 * h / (disc - h1)  # the root of the global bound: safe
            # over the next U, h'' >= h''(s) - J U (J = amp om^3 bounds the third derivative):
            # a bound valid up to U and tighter near the root; its root, if below U, is safe
            # too, and so is U itself (the bound is positive up to U)
            U = 2.0 * u
            m_loc = min(M, max(J * U - (2.0 * a2 + sgn * amp * om * om * sn), 0.0))
            u = 2.0 * h / (math.sqrt(h1 * h1 + 2.0 * m_loc * h) - h1)
            if u >= U:
                s += U
                continue
            s += u
            # at the bound's root h + h1 u = m_loc u^2 / 2, so h(s + u) <= (m_loc + Mabs) u^2 / 2:
            # within the tolerance, and still approaching, it is the contact (one evaluation less)
            if Mabs * u * u <= tol and h1 + Mabs * u < 0.0:
                return s, True
        elif M == 0.0:
            return INF, True  # convex and not approaching: it never comes back
        else:
            s += max((h1 + disc) / M, smin)  # separating or grazing: a step that moves the clock
    return s, False


@jit_inline
def _plate_motion(wvib, face, t):
    """Position and velocity of a vibrating plate at time t."""
    th = wvib[face, 2] * t + wvib[face, 3]
    return (wvib[face, 0] + wvib[face, 1] * math.sin(th),
            wvib[face, 1] * wvib[face, 2] * math.cos(th))


@jit_inline
def _wall_time(pos, vel, tp, rad, box, wkind, i, g):
    """Earliest contact of particle i with a fixed wall: (absolute time, face). Vibrating plates
    are left to :func:`_plate_bounds` and :func:`_plate_search`."""
    d = len(box)
    best = INF
    face = -1
    for k in range(d):
        if wkind[2 * k] == WALL_PERIODIC:
            continue
        if wkind[2 * k] == WALL_VIBRATING or wkind[2 * k + 1] == WALL_VIBRATING:
            gk = g if k == d - 1 else 0.0
            tol = 1e-12 * (1.0 + box[k])
            for side in range(2):
                f = 2 * k + side
                if wkind[f] != WALL_VIBRATING:  # a fixed face facing a plate: exact
                    s, _ = _plate_time(pos[i, k], vel[i, k], tp[i], rad[i], gk, side,
                                       0.0 if side == 0 else box[k], 0.0, 0.0, 0.0, tol, INF)
                    if s < best:
                        best = s
                        face = f
            continue
        x = pos[i, k]
        v = vel[i, k]
        lo = rad[i]
        hi = box[k] - rad[i]
        if k == d - 1 and g != 0.0:
            # floor: x + v s - g s^2/2 = lo, the later (positive) root
            c = x - lo
            if c < 0.0:
                c = 0.0
            sq = math.sqrt(v * v + 2.0 * g * c)
            if v >= 0.0:
                s = (v + sq) / g
            else:
                s = 2.0 * c / (sq - v)
            if s < best:
                best = s
                face = 2 * k
            # ceiling: reached only if the apex is above it
            if v > 0.0:
                c2 = hi - x
                if c2 <= 0.0:
                    s2 = 0.0
                    if s2 < best:
                        best = s2
                        face = 2 * k + 1
                else:
                    disc = v * v - 2.0 * g * c2
                    if disc >= 0.0:
                        s2 = 2.0 * c2 / (v + math.sqrt(disc))
                        if s2 < best:
                            best = s2
                            face = 2 * k + 1
        else:
            if v < 0.0:
                s = (lo - x) / v
                if s < 0.0:
                    s = 0.0
                if s < best:
                    best = s
                    face = 2 * k
            elif v > 0.0:
                s = (hi - x) / v
                if s < 0.0:
                    s = 0.0
                if s < best:
                    best = s
                    face = 2 * k + 1
    return tp[i] + best, face


@jit_inline
def _leave_time(y0, y1, a2, amp, aw):
    """Earliest contact time possible for a particle inside a plate's band (``y0 <= amp``, the
    flight ``y0 + y1 s + a2 s^2`` measured from the plate's mean position): 0 unless it leaves
    the band faster than the plate can follow (``aw = amp omega``, the plate's top speed), as it
    does after most bounces. Then the gap only grows until the flight passes the band's top
    (``y' > aw`` all along), and no contact comes before the flight re-enters the band: the
    later root of ``y = amp``, or never (no force back, ``a2 >= 0``)."""
    if y1 <= aw:
        return 0.0
    if a2 >= 0.0:
        return INF
    disc = y1 * y1 - 4.0 * a2 * (y0 - amp)  # y'^2 where the flight passes the band's top
    if disc <= aw * aw * (1.0 + 1e-6):  # (the margin: round-off never turns this test)
        return 0.0
    return (y1 + math.sqrt(disc)) / (-2.0 * a2)


@jit_inline
def _plate_bounds(pos, vel, tp, rad, box, wkind, wvib, i, g):
    """Bounds on particle i's next plate contact, ``(lo, hi)`` absolute times (inf, inf without
    plates, ``wvib`` then empty): no contact before it enters a plate's band (``lo``; a particle
    that leaves the band, :func:`_leave_time`, before it comes back), and one by the time it would
    pass the band's far side (``hi``). Both exact, from the parabolic flight."""
    d = len(box)
    lo = INF
    hi = INF
    if wvib.shape[0] == 0:  # no plates (the engine passes an empty table): one branch, no loop
        return lo, hi
    for f in range(2 * d):
        if wkind[f] != WALL_VIBRATING:
            continue
        k = f // 2
        sgn = 1.0 if f % 2 == 0 else -1.0
        y0 = sgn * (pos[i, k] - wvib[f, 0]) - rad[i]
        y1 = sgn * vel[i, k]
        a2 = -0.5 * sgn * (g if k == d - 1 else 0.0)
        amp = wvib[f, 1]
        if y0 > amp:
            s_in = _entry_time(y0 - amp, y1, a2)
        else:
            s_in = _leave_time(y0, y1, a2, amp, amp * wvib[f, 2])
        if s_in == INF:
            continue  # never enters the band (a ceiling above the flight's apex): nor passes it
        # (a particle at the band's far side, y0 <= -amp by round-off, is touching the plate at
        # its lowest: it passes the far side again on the way back, never before s_in)
        s_out = max(_entry_time(max(y0 + amp, 0.0), y1, a2), s_in)
        lo = min(lo, tp[i] + s_in)
        hi = min(hi, tp[i] + s_out)
    return lo, hi


@jit_inline
def _plate_search(pos, vel, tp, rad, box, wkind, wvib, i, g, horizon):
    """Particle i's earliest plate contact before ``horizon``: (absolute time, face), a face
    ``f + 2 d`` being a check event of face ``f`` (no contact before that time: the search
    stopped; predict again then); (inf, -1) if none comes before ``horizon``."""
    d = len(box)
    best = INF
    face = -1
    for f in range(2 * d):
        if wkind[f] != WALL_VIBRATING:
            continue
        k = f // 2
        s, contact = _plate_time(pos[i, k], vel[i, k], tp[i], rad[i], g if k == d - 1 else 0.0, f % 2,
                                 wvib[f, 0], wvib[f, 1], wvib[f, 2], wvib[f, 3], 1e-12 * (1.0 + box[k]),
                                 min(horizon, best) - tp[i])
        if tp[i] + s < best:
            best = tp[i] + s
            face = f if contact else f + 2 * d
    return best, face


@jit_inline
def _shell_time(pos, vel, tp, cpos, i, shell, g, d):
    """Time by which particle i may leave its shell (exact without gravity)."""
    b = 0.0
    v2 = 0.0
    c = 0.0
    for k in range(d):
        dx = pos[i, k] - cpos[i, k]
        b += dx * vel[i, k]
        v2 += vel[i, k] * vel[i, k]
        c += dx * dx
    if g == 0.0:
        if v2 == 0.0:
            return INF
        c -= shell * shell
        if c >= 0.0:
            return tp[i]
        disc = b * b - v2 * c
        if b <= 0.0:
            s = (-b + math.sqrt(disc)) / v2
        else:
            s = -c / (b + math.sqrt(disc))
        return tp[i] + s
    # |dx + v s - g s^2/2 e| <= |dx| + |v| s + g s^2/2: conservative bound
    room = shell - math.sqrt(c)
    if room <= 0.0:
        return tp[i]
    vn = math.sqrt(v2)
    return tp[i] + 2.0 * room / (vn + math.sqrt(v2 + 2.0 * g * room))


@jit_inline
def predict(i, t, pos, vel, tp, rad, cpos, counter, nbr, nnbr, box, periodic, wkind, wvib, pcache,
            ev_time, ev_type, ev_partner, ev_pcount, shell, g):
    """Schedule particle i's earliest event (prediction made at time t).

    A vibrating plate's contact needs a search (:func:`_plate_time`); it runs last, and only when
    the plate can come before every other event: the pairs are pruned by the bound ``hi`` by
    which the plate is certainly reached, and the search is skipped when another event comes
    before the particle even enters a plate's band (``lo``).

    Both depend on the particle's flight alone, which a stale event (a partner that collided
    elsewhere) or a shell crossing leaves as it was: ``pcache[i]`` (the ``PC_*`` columns of
    codes.py) keeps the last bounds and search while ``counter[i]`` is unchanged; the
    search's answer ``(time, face)`` holds for any new horizon up to the one it searched to.
    The event loop invalidates it (``counter`` -1) at the particle's plate events, and
    ``rebuild_all`` for everyone. Without plates ``pcache`` is empty, like ``wvib``.
    """
    # every neighbour's lines at once, before the branches that depend on them (memory.py)
    for k in range(nnbr[i]):
        _prefetch_state(nbr[i, k], pos, vel, tp, rad, counter)
    best, face = _wall_time(pos, vel, tp, rad, box, wkind, i, g)
    typ = EV_WALL if face >= 0 else EV_NONE
    partner = face
    pcount = 0
    cached = False
    if wvib.shape[0] == 0:
        lo = INF
        hi = INF
    elif pcache[i, PC_COUNT] == counter[i]:
        cached = True  # its flight is unchanged since the last prediction
        lo = pcache[i, PC_LO]
        hi = pcache[i, PC_HI]
    else:
        lo, hi = _plate_bounds(pos, vel, tp, rad, box, wkind, wvib, i, g)
        pcache[i, PC_LO] = lo
        pcache[i, PC_HI] = hi
        pcache[i, PC_HORIZON] = -INF  # no search yet
        pcache[i, PC_COUNT] = counter[i]
    horizon = min(best, hi)
    ts = _shell_time(pos, vel, tp, cpos, i, shell, g, len(box))
    if ts < best:
        best = ts
        typ = EV_SHELL
        partner = -1
        horizon = min(horizon, ts)
    xi, vi = _state_at(pos, vel, tp, i, t, g, len(box))
    ri = rad[i]
    for k in range(nnbr[i]):
        j = nbr[i, k]
        tc = _pair_time(xi, vi, ri, pos, vel, tp, rad, box, periodic, j, t, g, horizon)
        if tc < best:
            best = tc
            typ = EV_PAIR
            partner = j
            pcount = counter[j]
            horizon = min(horizon, tc)
    if lo < best:
        if cached and best <= pcache[i, PC_HORIZON]:
            tw = pcache[i, PC_TIME]
            f = int(pcache[i, PC_FACE])
        else:
            tw, f = _plate_search(pos, vel, tp, rad, box, wkind, wvib, i, g, best)
            pcache[i, PC_TIME] = tw
            pcache[i, PC_HORIZON] = best
            pcache[i, PC_FACE] = f
        if tw < best:
            best = tw
            typ = EV_WALL
            partner = f
            pcount = 0
    if best < t:
        best = t
    ev_time[i] = best
    ev_type[i] = typ
    ev_partner[i] = partner
    ev_pcount[i] = pcount
