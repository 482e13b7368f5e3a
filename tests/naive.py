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


def neighbour_pairs(cpos, box, periodic, reach):
    """Every pair (i < j) whose shell centres are closer than ``reach`` (all pairs)."""
    n = len(cpos)
    out = set()
    for i in range(n):
        for j in range(i + 1, n):
            if np.linalg.norm(min_image(cpos[j] - cpos[i], box, periodic)) < reach:
                out.add((i, j))
    return out


def collide(vi, vj, ri, rj, mi, mj, alpha):
    """Post-collision velocities of smooth inelastic spheres (docs/physics.md §9)."""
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


def brute_force_events(pos, vel, box, periodic, sigma, n_events):
    """Elastic event-driven dynamics by checking every pair at every step.

    The non-periodic axes have hard elastic walls at 0 and ``box``. Returns a list of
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
                if periodic[k] or vel[i, k] == 0:
                    continue
                s = wall_time(pos[i, k], vel[i, k], R, box[k] - R)
                if s < best[0]:
                    best = (s, i, -(2 * k + 1) if vel[i, k] < 0 else -(2 * k + 2))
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
    """Henderson's hard-disc equation of state p/(nT) (docs/physics.md §7)."""
    return (1 + phi**2 / 8) / (1 - phi) ** 2


def carnahan_starling(phi):
    """Carnahan-Starling hard-sphere equation of state p/(nT)."""
    return (1 + phi + phi**2 - phi**3) / (1 - phi) ** 3


# --------------------------------------------------------------------------
# Cell geometry (docs/physics.md §2): quadrature of the obvious integrands.
# --------------------------------------------------------------------------
_QUAD = dict(epsabs=1e-14, epsrel=1e-13, limit=500)


def _quad(f, a, b, points=()):
    from scipy import integrate

    pts = sorted(p for p in points if a < p < b)
    return integrate.quad(f, a, b, points=pts or None, **_QUAD)[0]


def _chord(c, half, lo, hi):
    """The part of [c - half, c + half] inside [lo, hi] (may be empty: y1 <= y0)."""
    return max(lo, c - half), min(hi, c + half)


def _kinks(c, R, planes):
    """Offsets along the integration axis where the circle meets a plane of the other axis."""
    out = []
    for p in planes:
        d = p - c
        if abs(d) < R:
            w = math.sqrt(R * R - d * d)
            out += [-w, w]
    return out


def disc_box(center, R, lo, hi):
    """(I, K) of a disc and a rectangle: quadrature over x of the clipped chord."""
    cx, cy = center

    def chord(x):
        s2 = R * R - (x - cx) ** 2
        if s2 <= 0:
            return 0.0, 0.0
        y0, y1 = _chord(cy, math.sqrt(s2), lo[1], hi[1])
        return (y0, y1) if y1 > y0 else (0.0, 0.0)

    x0, x1 = max(lo[0], cx - R), min(hi[0], cx + R)
    if x1 <= x0:
        return 0.0, np.zeros(2)
    pts = [cx + k for k in _kinks(cy, R, (lo[1], hi[1]))]
    I = _quad(lambda x: chord(x)[1] - chord(x)[0], x0, x1, pts)
    kx = _quad(lambda x: (x - cx) * (chord(x)[1] - chord(x)[0]), x0, x1, pts)
    ky = _quad(lambda x: 0.5 * ((chord(x)[1] - cy) ** 2 - (chord(x)[0] - cy) ** 2), x0, x1, pts)
    return I, np.array([kx, ky])


def sphere_box(center, R, lo, hi):
    """(I, K) of a sphere and a box: quadrature over x of the slice's disc_box."""
    cx, cy, cz = center
    x0, x1 = max(lo[0], cx - R), min(hi[0], cx + R)
    if x1 <= x0:
        return 0.0, np.zeros(3)
    pts = []
    for yp in (lo[1], hi[1]):
        for zp in (lo[2], hi[2]):
            r2 = (yp - cy) ** 2 + (zp - cz) ** 2
            if r2 < R * R:
                pts += [cx - math.sqrt(R * R - r2), cx + math.sqrt(R * R - r2)]
    pts += [cx + k for k in _kinks(cy, R, (lo[1], hi[1]))]
    pts += [cx + k for k in _kinks(cz, R, (lo[2], hi[2]))]

    def slab(x):
        s2 = R * R - (x - cx) ** 2
        if s2 <= 0:
            return 0.0, np.zeros(2)
        return disc_box((cy, cz), math.sqrt(s2), lo[1:], hi[1:])

    I = _quad(lambda x: slab(x)[0], x0, x1, pts)
    kx = _quad(lambda x: (x - cx) * slab(x)[0], x0, x1, pts)
    ky = _quad(lambda x: slab(x)[1][0], x0, x1, pts)
    kz = _quad(lambda x: slab(x)[1][1], x0, x1, pts)
    return I, np.array([kx, ky, kz])


def _arcs(cy, cz, s, lo, hi):
    """Sub-arcs (psi0, psi1) of the circle (cy + s cos psi, cz + s sin psi) inside the rectangle."""
    cuts = [0.0, 2 * math.pi]
    for p in (lo[0], hi[0]):
        u = (p - cy) / s
        if abs(u) < 1:
            a = math.acos(u)
            cuts += [a, 2 * math.pi - a]
    for p in (lo[1], hi[1]):
        u = (p - cz) / s
        if abs(u) < 1:
            a = math.asin(u) % (2 * math.pi)
            cuts += [a, (math.pi - math.asin(u)) % (2 * math.pi)]
    cuts = sorted(cuts)
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        m = 0.5 * (a + b)
        y, z = cy + s * math.cos(m), cz + s * math.sin(m)
        if b > a and lo[0] <= y <= hi[0] and lo[1] <= z <= hi[1]:
            out.append((a, b))
    return out


def disc_box_normal(center, R, lo, hi):
    """H of a disc: the arcs inside the rectangle, each integrated exactly (thesis 2.13)."""
    H = np.zeros(2)
    for a, b in _arcs(center[0], center[1], R, lo, hi):
        H += R * np.array([math.sin(b) - math.sin(a), math.cos(a) - math.cos(b)])
    return H


def sphere_box_normal(center, R, lo, hi):
    """H of a sphere: n dS = (x, s cos psi, s sin psi) dx dpsi (Archimedes), arcs in psi, quadrature in x."""
    cx, cy, cz = center

    def ring(x, comp):
        s2 = R * R - x * x
        if s2 <= 0:
            return 0.0
        s = math.sqrt(s2)
        tot = 0.0
        for a, b in _arcs(cy, cz, s, lo[1:], hi[1:]):
            tot += (x * (b - a), s * (math.sin(b) - math.sin(a)), s * (math.cos(a) - math.cos(b)))[comp]
        return tot

    x0, x1 = max(lo[0] - cx, -R), min(hi[0] - cx, R)
    if x1 <= x0:
        return np.zeros(3)
    pts = []
    for yp in (lo[1], hi[1]):
        for zp in (lo[2], hi[2]):
            r2 = (yp - cy) ** 2 + (zp - cz) ** 2
            if r2 < R * R:
                pts += [-math.sqrt(R * R - r2), math.sqrt(R * R - r2)]
    pts += _kinks(cy, R, (lo[1], hi[1])) + _kinks(cz, R, (lo[2], hi[2]))
    return np.array([_quad(lambda x, q=q: ring(x, q), x0, x1, pts) for q in range(3)])


def segment_fraction(a, b, lo, hi, n=1_000_000):
    """Fraction of a -> b inside the box, by testing n midpoints (error <= 2/n)."""
    t = (np.arange(n) + 0.5) / n
    p = np.asarray(a)[None, :] + t[:, None] * (np.asarray(b) - np.asarray(a))[None, :]
    return float(np.mean(np.all((p >= lo) & (p <= hi), axis=1)))


# --------------------------------------------------------------------------
# Pressure and viscosity references (docs/physics.md §5-§6)
# --------------------------------------------------------------------------
def ik_stress_cells(ri, rij, dpi, edges, n=20_000):
    """Cell-integrated line-of-centres stress sum_k dp_i (x) r_ij l_c by sampling each segment.

    ``edges``: per axis the cell edges of a non-periodic grid covering every segment.
    Error: a sampled fraction is off by at most 2/n per cell boundary it crosses.
    """
    d = ri.shape[1]
    shape = tuple(len(e) - 1 for e in edges)
    out = np.zeros(shape + (d, d))
    for k in range(ri.shape[0]):
        a = ri[k] - rij[k]
        for idx in np.ndindex(*shape):
            lo = np.array([edges[ax][idx[ax]] for ax in range(d)])
            hi = np.array([edges[ax][idx[ax] + 1] for ax in range(d)])
            f = segment_fraction(a, ri[k], lo, hi, n=n)
            if f:
                out[idx] += f * np.outer(dpi[k], rij[k])
    return out


def thesis_stress_cells(pos, dv, delta, R, edges):
    """Cell-integrated thesis stress -sum_a (delta/d) dv_a (x) K_c(r_a), K by quadrature (disc_box)."""
    d = pos.shape[1]
    shape = tuple(len(e) - 1 for e in edges)
    out = np.zeros(shape + (d, d))
    for k in range(pos.shape[0]):
        for idx in np.ndindex(*shape):
            lo = [edges[ax][idx[ax]] for ax in range(d)]
            hi = [edges[ax][idx[ax] + 1] for ax in range(d)]
            _, K = disc_box(pos[k], R, lo, hi) if d == 2 else sphere_box(pos[k], R, lo, hi)
            out[idx] += -(delta / d) * np.outer(dv[k], K)
    return out


def autocorrelations(x):
    """The three estimators by direct double loops: thesis 3.27, thesis 3.28, mean-subtracted covariance."""
    n = len(x)
    mean = sum(x) / n
    var = sum((v - mean) ** 2 for v in x) / n
    unb, bia, cov = [], [], []
    for tau in range(n):
        s = sum(x[v] * x[v + tau] for v in range(n - tau))
        c = sum((x[v] - mean) * (x[v + tau] - mean) for v in range(n - tau))
        unb.append(s / (n - tau))
        bia.append(c / n / var)
        cov.append(c / (n - tau))
    return np.array(unb), np.array(bia), np.array(cov)


def helfand_msd(series, max_lag):
    """<[G(t0 + t) - G(t0)]^2> of the running sum G of ``series`` (loops over origins)."""
    G = np.concatenate([[0.0], np.cumsum(series)])
    out = []
    for lag in range(1, max_lag + 1):
        vals = [(G[t0 + lag] - G[t0]) ** 2 for t0 in range(len(G) - lag)]
        out.append(sum(vals) / len(vals))
    return np.array(out)


def transverse_currents(pos, vel, mass, L, n, a, b, periodic=True):
    """j_b(k_n, t) = Σ_i m v_{i,b} φ_n(r_{i,a}) grain by grain, snapshot by snapshot
    (φ_n = exp(-i 2π n r / L) along a periodic axis, cos(π n r / L) across walls)."""
    out = []
    for t in range(pos.shape[0]):
        s = 0j
        for i in range(pos.shape[1]):
            r = pos[t, i, a]
            phase = complex(math.cos(2 * math.pi * n * r / L), -math.sin(2 * math.pi * n * r / L)) if periodic \
                else math.cos(math.pi * n * r / L)
            s += mass * vel[t, i, b] * phase
        out.append(s)
    return np.array(out)


def lagged_correlation_by_origin(j, start, stop, max_lag):
    """Σ_{start <= t < stop, t + τ < N} Re[j(t + τ) conj(j(t))] for τ < max_lag, and the number of
    terms: the correlation sums whose time origin lies in [start, stop), by loops."""
    n = len(j)
    sums, counts = [], []
    for tau in range(max_lag):
        terms = [(j[t + tau] * np.conj(j[t])).real for t in range(start, stop) if t + tau < n]
        sums.append(sum(terms))
        counts.append(len(terms))
    return np.array(sums), np.array(counts)


def enskog_viscosity_3d(phi, T=1.0, m=1.0, sigma=1.0):
    """Enskog shear viscosity of hard spheres (Chapman & Cowling, 3rd ed., section 16.41).

    eta_0 = 1.016 (5/(16 sigma^2)) sqrt(m T/pi) (the 1.016 is the higher Sonine correction);
    eta_E/eta_0 = 1/chi + 0.8 b rho + 0.7614 (b rho)^2 chi with b rho = 4 phi and chi the
    Carnahan-Starling contact value (1 - phi/2)/(1 - phi)^3.
    """
    eta0 = 1.016 * 5.0 / (16.0 * sigma**2) * math.sqrt(m * T / math.pi)
    chi = (1 - phi / 2) / (1 - phi) ** 3
    b = 4 * phi
    return eta0 * (1 / chi + 0.8 * b + 0.7614 * b * b * chi)


# --------------------------------------------------------------------------
# Coarse-grained fields and fluxes (docs/physics.md §2-§3), by brute force
# --------------------------------------------------------------------------
def cell_fields(pos, vel, R, mass, edges):
    """M_c, P_c, K_c, N_c of discs on the grid ``edges`` (one array of edges per axis),
    each cell integral by quadrature (disc_box), every cell against every disc."""
    d = pos.shape[1]
    shape = tuple(len(e) - 1 for e in edges)
    V = math.pi * R * R
    delta = mass / V
    M = np.zeros(shape)
    P = np.zeros(shape + (d,))
    K = np.zeros(shape)
    N = np.zeros(shape)
    for c in np.ndindex(*shape):
        lo = [edges[a][c[a]] for a in range(d)]
        hi = [edges[a][c[a] + 1] for a in range(d)]
        for i in range(pos.shape[0]):
            I = disc_box(pos[i], R, lo, hi)[0]
            M[c] += delta * I
            P[c] += delta * vel[i] * I
            K[c] += delta * 0.5 * float(vel[i] @ vel[i]) * I
            N[c] += I / V
    return M, P, K, N


def flight_momentum_flux(r0, v, t, R, mass, lo, hi, steps=20_000):
    """∫_0^t δ v (v · H_c(r0 + v s)) ds for one disc in free flight, by the midpoint rule,
    with H_c from the closed forms of granpost.geometry (tested against disc_box_normal)."""
    from granpost import geometry

    delta = mass / (math.pi * R * R)
    h = t / steps
    total = np.zeros(len(r0))
    for k in range(steps):
        r = np.asarray(r0) + np.asarray(v) * (k + 0.5) * h
        H = geometry.surface_normal_integral(r, R, lo, hi)
        total += delta * np.asarray(v) * float(np.dot(v, H)) * h
    return total


def plate_gap(s, x, v, t0, r, g, side, z0, amp, omega, phase):
    """Gap between a particle's surface and a vibrating plate ``z0 + amp sin(omega t + phase)``
    at times ``t0 + s`` (array), for a flight ``x + v s - g s^2/2``; positive inside the box."""
    s = np.asarray(s, float)
    z = x + v * s - 0.5 * g * s * s
    zw = z0 + amp * np.sin(omega * (t0 + s) + phase)
    return (z - zw) - r if side == 0 else (zw - z) - r


def plate_contact_time(x, v, t0, r, g, side, z0, amp, omega, phase, horizon, dt=1e-5, s0=0.0):
    """First time step at which the gap of :func:`plate_gap` is <= 0, stepping from ``s0`` by ``dt``
    (a brute-force time-stepped detection, exact to within ``dt``), then bisected to round-off.
    Returns ``(coarse, refined)``, or ``(inf, inf)`` when no step before ``horizon`` touches."""
    chunk = 200_000
    start = s0
    while start < horizon:
        s = start + dt * np.arange(1, chunk + 1)
        h = plate_gap(s, x, v, t0, r, g, side, z0, amp, omega, phase)
        hit = np.nonzero(h <= 0.0)[0]
        if len(hit):
            k = int(hit[0])
            a = s[k - 1] if k > 0 else start
            b = s[k]
            for _ in range(200):
                m = 0.5 * (a + b)
                if m in (a, b):
                    break
                if plate_gap(m, x, v, t0, r, g, side, z0, amp, omega, phase) > 0.0:
                    a = m
                else:
                    b = m
            return float(s[k]), 0.5 * (a + b)
        start = float(s[-1])
    return math.inf, math.inf


def bouncing_ball_map(t, v, amp, omega, g, alpha=1.0, phase=0.0, z0=0.0, dt=1e-5, horizon=100.0):
    """One step of the exact bouncing-ball map of a point ball on a plate ``z0 + amp sin(omega t +
    phase)``: from a bounce at time ``t`` leaving with velocity ``v`` (the ball at the plate), the
    next impact time (brute-force stepping, then bisection) and the velocity after it,
    ``v' = u - alpha (v_in - u)`` with ``u`` the plate's velocity."""
    x = z0 + amp * math.sin(omega * t + phase)
    # start a little after the bounce: the gap is 0 at s = 0 and grows (the ball leaves the plate)
    _, s = plate_contact_time(x, v, t, 0.0, g, 0, z0, amp, omega, phase, horizon, dt=dt, s0=dt * 1e-3)
    if not math.isfinite(s):
        return math.inf, math.nan
    t1 = t + s
    u = amp * omega * math.cos(omega * t1 + phase)
    v_in = v - g * s
    return t1, u - alpha * (v_in - u)


# ------------------------------------------------------------ structure factor (appendix C)
def structure_factor_pairs(pos, k):
    """S^δ(k) of one configuration as the double sum (1/N) Σ_ij cos(k·(r_i - r_j))."""
    n = len(pos)
    s = 0.0
    for i in range(n):
        for j in range(n):
            s += math.cos(float(np.dot(k, pos[i] - pos[j])))
    return s / n


def smeared_amplitude(pos, radius, k, n_r=24, n_a=64):
    """Σ_j (1/V_j) ∫_{grain j} exp(-i k·r) dr by quadrature over each disc or ball: Gauss-Legendre
    in the radius (and in cos θ in 3D), the trapezoid rule in the azimuth (exact for its
    trigonometric integrand once n_a exceeds k R by a margin). Independent of G's closed form."""
    d = pos.shape[1]
    xr_, wr = np.polynomial.legendre.leggauss(n_r)
    phi = 2 * math.pi * np.arange(n_a) / n_a
    total = 0.0 + 0.0j
    for j in range(len(pos)):
        R = float(radius[j])
        r = 0.5 * R * (xr_ + 1)
        w = 0.5 * R * wr
        acc = 0.0 + 0.0j
        if d == 2:
            for rr, ww in zip(r, w):
                pts = pos[j] + rr * np.stack([np.cos(phi), np.sin(phi)], 1)
                acc += ww * rr * (2 * math.pi / n_a) * np.exp(-1j * pts @ k).sum()
            total += acc / (math.pi * R * R)
        else:
            xc, wc = np.polynomial.legendre.leggauss(n_r)
            for rr, ww in zip(r, w):
                for c, wcc in zip(xc, wc):
                    s = math.sqrt(1 - c * c)
                    pts = pos[j] + rr * np.stack([s * np.cos(phi), s * np.sin(phi), np.full(n_a, c)], 1)
                    acc += ww * rr * rr * wcc * (2 * math.pi / n_a) * np.exp(-1j * pts @ k).sum()
            total += acc / (4.0 / 3.0 * math.pi * R ** 3)
    return total


def profile_modes(y, L, modes, periodic):
    """The momentum modes across a profile axis at one position ``y``, one by one:
    cos(π n y / L), n = 1..modes, between walls; cos and sin of 2π n y / L along a periodic axis."""
    out = []
    for n in range(1, modes + 1):
        if periodic:
            out += [math.cos(2 * math.pi * n * y / L), math.sin(2 * math.pi * n * y / L)]
        else:
            out.append(math.cos(math.pi * n * y / L))
    return out


def profile_amplitudes(pos, vel, mass, L, modes, a, comps, periodic):
    """a_f(t) = Σ_i m_i v_{i,b} φ_f(r_{i,a}) grain by grain (time mean removed), and the mass
    matrix <Σ_i m_i φ_f φ_g> - <Σ_i m_i φ_f><Σ_i m_i φ_g> / M, by loops."""
    nt, n = pos.shape[0], pos.shape[1]
    nf = modes * (2 if periodic else 1)
    amp = np.zeros((nt, nf, len(comps)))
    gram, g0 = np.zeros((nf, nf)), np.zeros(nf)
    for t in range(nt):
        for i in range(n):
            phi = profile_modes(pos[t, i, a], L, modes, periodic)
            for f in range(nf):
                for c, b in enumerate(comps):
                    amp[t, f, c] += mass[i] * vel[t, i, b] * phi[f]
                g0[f] += mass[i] * phi[f] / nt
                for g in range(nf):
                    gram[f, g] += mass[i] * phi[f] * phi[g] / nt
    amp -= amp.mean(0)
    return amp, gram - np.outer(g0, g0) / float(np.sum(mass))


def matrix_lagged_sums(a, start, stop, max_lag):
    """Σ_{start <= t < stop, t + τ < N} Σ_c a[t + τ, :, c] a[t, :, c]ᵀ for τ < max_lag, and the
    number of terms, by loops over the origins."""
    n, nf, nc = a.shape
    sums = np.zeros((max_lag, nf, nf))
    counts = np.zeros(max_lag, int)
    for tau in range(max_lag):
        for t in range(start, stop):
            if t + tau < n:
                counts[tau] += 1
                for c in range(nc):
                    sums[tau] += np.outer(a[t + tau, :, c], a[t, :, c])
    return sums, counts


def chain_rows(p, t, pos, vb, va, a_t, a_pos, a_vel, g, box, periodic, vel_tol, pos_tol):
    """Reference for ``_kernels.flights.chain_rows``: row by row, each grain's incoming flight
    (from the snapshot for its first row, else from its previous row), the first rows off in
    velocity and in position (scale ``1 + max|va|``), and each grain's last row.

    Returns ``prev_t, prev_r, prev_v, last`` (dict grain -> row) and ``bad`` ([k_vel, k_pos], -1: none).
    """
    m, d = pos.shape
    prev_t, prev_r, prev_v = np.empty(m), np.empty((m, d)), np.empty((m, d))
    bad, last = [-1, -1], {}
    for k in range(m):
        q = int(p[k])
        if k > 0 and p[k - 1] == q:
            prev_t[k], prev_r[k], prev_v[k] = t[k - 1], pos[k - 1], va[k - 1]
        else:
            prev_t[k], prev_r[k], prev_v[k] = a_t[q], a_pos[q], a_vel[q]
        s = t[k] - prev_t[k]
        r_end = prev_r[k] + prev_v[k] * s
        v_end = prev_v[k].copy()
        if g:
            v_end[-1] -= g * s
            r_end[-1] -= 0.5 * g * s * s
        dx = pos[k] - r_end
        for ax in range(d):
            if periodic[ax]:
                dx[ax] -= box[ax] * round(dx[ax] / box[ax])
        scale = 1.0 + np.max(np.abs(va[k]))
        if bad[0] < 0 and not np.max(np.abs(vb[k] - v_end)) <= vel_tol * scale:
            bad[0] = k
        if bad[1] < 0 and not np.max(np.abs(dx)) <= pos_tol * scale:
            bad[1] = k
        last[q] = k
    return prev_t, prev_r, prev_v, last, bad


def line_of_centres_volume(rj, rij, dpi, R, nodes, weights, edges, box, periodic):
    """Reference for ``_kernels.scatter.line_of_centres_tensors``: per cell,
    ``Σ_c Σ_q w_q I_cell(r_j + s_q r_ij)/V Δp ⊗ r_ij``, each ``I`` by :func:`disc_box`
    quadrature against the cell and its periodic images; ``edges``: the grid lines per axis."""
    ex, ey = edges
    V = math.pi * R * R
    P = np.zeros((len(ex) - 1, len(ey) - 1, 2, 2))
    shifts = [(sx, sy) for sx in ((-1, 0, 1) if periodic[0] else (0,)) for sy in ((-1, 0, 1) if periodic[1] else (0,))]
    for c in range(rj.shape[0]):
        for s, w in zip(nodes, weights):
            x = rj[c] + s * rij[c]
            for a in range(2):
                if periodic[a]:
                    x[a] %= box[a]
            for i in range(len(ex) - 1):
                for j in range(len(ey) - 1):
                    I = sum(disc_box(x + np.array([sx * box[0], sy * box[1]]), R, (ex[i], ey[j]),
                                     (ex[i + 1], ey[j + 1]))[0] for sx, sy in shifts)
                    P[i, j] += w * I / V * np.outer(dpi[c], rij[c])
    return P


def stress_about_flow(F, U, g, M):
    """Reference for ``_kernels.flow.stress_about_flow``: ``F - U g - g U + M U U`` entry by
    entry, for ``F`` (intervals, cells, d, d), ``U`` (cells, d), ``g`` (intervals, cells, d),
    ``M`` (intervals, cells), in double precision."""
    F, U, g, M = (np.asarray(x, dtype=float) for x in (F, U, g, M))
    n, c, d, _ = F.shape
    out = np.zeros((n, c, d, d))
    for i in range(n):
        for k in range(c):
            for a in range(d):
                for b in range(d):
                    out[i, k, a, b] = (F[i, k, a, b] - U[k, a] * g[i, k, b] - g[i, k, a] * U[k, b]
                                       + M[i, k] * U[k, a] * U[k, b])
    return out


def add_rows(acc, rows):
    """Reference for ``_kernels.flow.add_rows``: ``acc`` plus each row of ``rows`` in turn, one
    entry at a time, in double precision (a new array)."""
    out = np.array(acc, dtype=float)
    for row in np.asarray(rows, dtype=float):
        for j in range(out.shape[0]):
            out[j] = out[j] + row[j]
    return out


def heat_about_flow(E, S, U, P, K, M):
    """Reference for ``_kernels.flow.heat_about_flow``: the kinetic heat flux about ``U``,
    ``E - K U - S·U + (U·P) U + (U²/2) P - (U²/2) M U``, entry by entry, in double precision."""
    E, S, U, P, K, M = (np.asarray(x, dtype=float) for x in (E, S, U, P, K, M))
    n, c, d = E.shape
    out = np.zeros((n, c, d))
    for i in range(n):
        for k in range(c):
            u = U[k]
            uu = float(u @ u)
            up = float(u @ P[i, k])
            for a in range(d):
                out[i, k, a] = (E[i, k, a] - K[i, k] * u[a] - float(S[i, k, a] @ u) + up * u[a]
                                + 0.5 * uu * P[i, k, a] - 0.5 * uu * M[i, k] * u[a])
    return out


def pair_fields(cell, row, grain, vol, vel, density, volume, nc):
    """Reference for ``_kernels.scatter.pair_fields``: per cell, the sums over its stored
    (grain, cell) pairs of ``w = δ I``, ``n = I/V`` times the grain's velocity moments, and the
    kinetic stresses about the cell's number-weighted mean velocity, entry by entry."""
    d = vel.shape[1]
    out = dict(mass=np.zeros(nc), momentum=np.zeros((nc, d)), ke_components=np.zeros((nc, d)),
               number=np.zeros(nc), number_velocity=np.zeros((nc, d)), lab_momentum_flux=np.zeros((nc, d, d)),
               lab_energy_flux=np.zeros((nc, d)), pressure_kinetic=np.zeros((nc, d, d)),
               heat_flux_kinetic=np.zeros((nc, d)))
    for k in range(len(cell)):
        c, g, v = cell[k], grain[k], vel[row[k]]
        w, n = density[g] * vol[k], vol[k] / volume[g]
        out["mass"][c] += w
        out["number"][c] += n
        out["momentum"][c] += w * v
        out["ke_components"][c] += w * v * v / 2
        out["number_velocity"][c] += n * v
        out["lab_momentum_flux"][c] += w * np.outer(v, v)
        out["lab_energy_flux"][c] += w * np.dot(v, v) / 2 * v
    for k in range(len(cell)):
        c, g = cell[k], grain[k]
        N = out["number"][c]
        U = out["number_velocity"][c] / N if N > 0 else np.zeros(d)
        C = vel[row[k]] - U
        w = density[g] * vol[k]
        out["pressure_kinetic"][c] += w * np.outer(C, C)
        out["heat_flux_kinetic"][c] += w * np.dot(C, C) / 2 * C
    return out


def participants(ev, d, dpi_el=None, mass=None):
    """Reference for ``coarse.eventlog.participants`` (``_kernels.flights.event_rows``): the rows
    of every event's grains (``i``; and ``j`` for a pair), concatenated and sorted with
    ``np.lexsort`` by grain, time and event; ``dv_el`` from the pairs' ``dpi_el`` (in event order)
    and the masses, zero for walls or without ``dpi_el``."""
    t, i, j = ev["time"], ev["i"].astype(np.int64), ev["j"].astype(np.int64)
    pair = j >= 0
    dvi_el = np.zeros((t.size, d))
    dvj_el = np.zeros((int(pair.sum()), d))
    if dpi_el is not None and np.any(pair):
        dvi_el[pair] = dpi_el / mass[i[pair]][:, None]
        dvj_el = -dpi_el / mass[j[pair]][:, None]
    seq = np.concatenate([np.arange(t.size), np.nonzero(pair)[0]])
    rows = dict(time=np.concatenate([t, t[pair]]), particle=np.concatenate([i, j[pair]]),
                position=np.concatenate([ev["position_i"], ev["position_j"][pair]]).reshape(-1, d),
                vb=np.concatenate([ev["velocity_i_before"], ev["velocity_j_before"][pair]]).reshape(-1, d),
                va=np.concatenate([ev["velocity_i_after"], ev["velocity_j_after"][pair]]).reshape(-1, d),
                wall=np.concatenate([np.where(pair, 0, -j), np.zeros(int(pair.sum()), np.int64)]),
                dv_el=np.concatenate([dvi_el, dvj_el]).reshape(-1, d))
    order = np.lexsort((seq, rows["time"], rows["particle"]))
    return {k: v[order] for k, v in rows.items()}


def end_sums(cell, particle, vol, density, vel, nc):
    """Reference for ``_kernels.scatter.end_sums``: per cell, ``Σ δ I``, ``Σ δ I v`` and
    ``Σ δ I |v|²/2`` over the stored pairs, pair by pair."""
    d = vel.shape[1]
    M, P, K = np.zeros(nc), np.zeros((nc, d)), np.zeros(nc)
    for k in range(len(cell)):
        c, v = cell[k], vel[particle[k]]
        w = density[particle[k]] * vol[k]
        M[c] += w
        P[c] += w * v
        K[c] += w * np.dot(v, v) / 2
    return M, P, K


def pair_collisions(ev, d, box, periodic, mass):
    """Reference for ``coarse.eventlog.pair_collisions`` (``_kernels.flights.pair_columns``):
    event by event, the pair collisions' grains, contact positions and velocities, the
    minimum-image ``r_ij = r_i - r_j``, ``Δp_i = m_i (v_i' - v_i)`` and the elastic
    ``Δp_el = 2 μ ((v_j - v_i)·e) e``, ``e = -r_ij/|r_ij|`` (B.5, B.12)."""
    out = {k: [] for k in ("i", "j", "ri", "rj", "rij", "dpi", "dpi_el", "vib", "via", "vjb", "vja")}
    for e in range(len(ev["i"])):
        i, j = int(ev["i"][e]), int(ev["j"][e])
        if j < 0:
            continue
        ri, rj = np.asarray(ev["position_i"][e], float), np.asarray(ev["position_j"][e], float)
        vib, via = np.asarray(ev["velocity_i_before"][e], float), np.asarray(ev["velocity_i_after"][e], float)
        vjb, vja = np.asarray(ev["velocity_j_before"][e], float), np.asarray(ev["velocity_j_after"][e], float)
        rij = min_image(ri - rj, box, periodic)
        unit = -rij / math.sqrt(float(np.sum(rij * rij)))
        mu = mass[i] * mass[j] / (mass[i] + mass[j])
        for k, v in (("i", i), ("j", j), ("ri", ri), ("rj", rj), ("rij", rij), ("dpi", mass[i] * (via - vib)),
                     ("dpi_el", 2.0 * mu * float(np.dot(vjb - vib, unit)) * unit), ("vib", vib), ("via", via),
                     ("vjb", vjb), ("vja", vja)):
            out[k].append(v)
    return {k: np.array(v, dtype=np.int64 if k in ("i", "j") else float).reshape((-1,) if k in ("i", "j") else (-1, d))
            for k, v in out.items()}


def prepared_block(pos, vel, box, periodic, R, mass, density, inside_tol, slack):
    """``coarse.fields.prepare_block``, grain by grain: the positions wrapped with Python's
    float ``%``; the volume-kernel centre of mass (4.6) as ``Σ_i m_i x_i`` plus, on a periodic
    axis, ``L δ_i`` times the part of grain ``i`` below 0 (it lies near ``L``) less the part
    beyond ``L`` (it lies near 0), those parts by quadrature (:func:`disc_box`,
    :func:`sphere_box`), for the grains that reach across ``0`` or ``L`` (of the others no part
    does); ``½ Σ m v²``; the first snapshot with a grain reaching beyond a wall of a
    non-periodic axis by more than ``inside_tol R + slack``."""
    F, n, d = pos.shape
    part = disc_box if d == 2 else sphere_box
    out = np.array(pos, dtype=float)
    com, com_point, ke = np.zeros((F, d)), np.zeros((F, d)), np.zeros(F)
    outside = -1
    M = float(np.sum(mass))
    for f in range(F):
        for i in range(n):
            x = out[f, i]
            for a in range(d):
                if periodic[a]:
                    x[a] = float(x[a]) % box[a]
                elif max(R[i] - x[a], x[a] + R[i] - box[a]) > inside_tol * R[i] + slack[a] and outside < 0:
                    outside = f
            com_point[f] += mass[i] * x
            com[f] += mass[i] * x
            for a in range(d):
                if periodic[a] and R[i] > min(x[a], box[a] - x[a]):  # else no part lies across
                    lo, hi = x - R[i] - 1.0, x + R[i] + 1.0  # a box around the grain
                    on = np.arange(d) == a
                    below = part(x, R[i], lo, np.where(on, 0.0, hi))
                    beyond = part(x, R[i], np.where(on, box[a], lo), np.where(on, max(hi[a], box[a] + 1.0), hi))
                    com[f, a] += box[a] * density[i] * (below[0] - beyond[0])
            ke[f] += 0.5 * mass[i] * float(np.dot(vel[f, i], vel[f, i]))
    return out, com / M, com_point / M, ke, outside


def temperature_sums(N, mass, mom, ke, nv, start, samples, number, t1, ke2, vel):
    """``TemperatureSums.add`` snapshot by snapshot, in numpy per snapshot (as it was written
    before its kernel): each snapshot's terms ``ok``, ``N``, ``c2``, ``2K/N``, ``V`` (0 where the
    cell is empty) added to the sums, in place."""
    for f in range(start, N.shape[0]):
        n = N[f]
        ok = n > 0
        Nk = np.where(ok, n, 1.0)[:, None]
        K2 = 2.0 * ke[f]
        V = nv[f] / Nk
        c2 = (K2 - 2 * V * mom[f] + V * V * mass[f][:, None]) / Nk
        okv = ok[:, None]
        samples += ok
        number += n
        t1 += np.where(okv, c2, 0.0)
        ke2 += np.where(okv, K2 / Nk, 0.0)
        vel += np.where(okv, V, 0.0)


def contact_velocity(i, j, rj, rij, rad, grid, grains, N, nv):
    """The mean velocity ``nv / N`` (``nv`` in an empty cell) of the cell holding each contact
    point ``r_j + R_j/(R_i + R_j) r_ij``, found by ``Grid.cell_of`` and moved to the grid copy
    of ``j``'s replica."""
    out = np.empty(rj.shape)
    for k in range(len(i)):
        c = rj[k] + rad[j[k]] / (rad[i[k]] + rad[j[k]]) * rij[k]
        cell = int(grid.cell_of(c[None])[0]) + (j[k] // grains) * grid.n_cells
        out[k] = nv[cell] / (N[cell] if N[cell] > 0 else 1.0)
    return out
