"""Slow, obvious references for the kernels (plain Python / NumPy)."""

from __future__ import annotations

import math

import numpy as np


def min_image(dx, box, periodic):
    dx = np.array(dx, dtype=float)
    for k in range(len(dx)):
        if periodic[k]:
            dx[k] -= box[k] * round(dx[k] / box[k])
    return dx


def collide(vi, vj, ri, rj, mi, mj, alpha):
    """Post-collision velocities of smooth inelastic spheres (PHYSICS.md section 9)."""
    e = (rj - ri) / np.linalg.norm(rj - ri)
    g = np.dot(vj - vi, e)
    mu = mi * mj / (mi + mj)
    J = (1.0 + alpha) * mu * g  # impulse on i along e
    return vi + J / mi * e, vj - J / mj * e


def contact_time(ri, rj, vi, vj, sigma, box, periodic):
    """Earliest s >= 0 with |r_ij + v_ij s| = sigma, by the quadratic formula (or inf)."""
    dr = min_image(rj - ri, box, periodic)
    dv = vj - vi
    a, b, c = dv @ dv, 2 * dr @ dv, dr @ dr - sigma**2
    if b >= 0 or a == 0:
        return math.inf
    disc = b * b - 4 * a * c
    if disc < 0:
        return math.inf
    return max(0.0, (-b - math.sqrt(disc)) / (2 * a))


def wall_time(x, v, lo, hi, g=0.0):
    """Earliest s > 0 at which x + v s - g s^2 / 2 reaches lo (moving down) or hi."""
    roots = []
    for target in (lo, hi):
        if g == 0.0:
            if v != 0.0:
                roots.append((target - x) / v)
        else:
            rr = np.roots([-0.5 * g, v, x - target])
            roots.extend(r.real for r in rr if abs(r.imag) < 1e-12)
    cands = [r for r in roots if r > 1e-12]
    return min(cands) if cands else math.inf


def brute_force_events(pos, vel, box, periodic, sigma, n_events, walls=None):
    """Elastic event-driven dynamics by checking every pair at every step.

    ``walls`` lists the non-periodic axes (hard elastic walls). Returns a list of
    (time, i, j) with j = -(2 axis + side + 1) for walls.
    """
    pos = np.array(pos, float)
    vel = np.array(vel, float)
    n, d = pos.shape
    t = 0.0
    out = []
    R = sigma / 2
    for _ in range(n_events):
        best = (math.inf, -1, -1)
        for i in range(n):
            for j in range(i + 1, n):
                s = contact_time(pos[i], pos[j], vel[i], vel[j], sigma, box, periodic)
                if s < best[0]:
                    best = (s, i, j)
            for k in range(d):
                if periodic[k]:
                    continue
                if vel[i, k] < 0:
                    s = (R - pos[i, k]) / vel[i, k]
                    if s < best[0]:
                        best = (s, i, -(2 * k + 1))
                elif vel[i, k] > 0:
                    s = (box[k] - R - pos[i, k]) / vel[i, k]
                    if s < best[0]:
                        best = (s, i, -(2 * k + 2))
        s, i, j = best
        pos += vel * s
        t += s
        if j >= 0:
            vel[i], vel[j] = collide(vel[i], vel[j], pos[i], pos[i] + min_image(pos[j] - pos[i], box, periodic), 1.0, 1.0, 1.0)
        else:
            k = (-j - 1) // 2
            vel[i, k] = -vel[i, k]
        out.append((t, i, j))
    return out


def henderson(phi):
    """Henderson's hard-disc equation of state p/(nT) (PHYSICS.md section 7)."""
    return (1 + phi**2 / 8) / (1 - phi) ** 2


def carnahan_starling(phi):
    """Carnahan-Starling hard-sphere equation of state p/(nT)."""
    return (1 + phi + phi**2 - phi**3) / (1 - phi) ** 3
