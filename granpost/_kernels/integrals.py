"""Exact integrals of a disc or sphere against axis-aligned boxes (docs/geometry.md).

Everything rests on *corner functions*: the integral of a quantity over the part of
the particle (centred at the origin, radius ``R``) that lies in the orthant
``{x < a, y < b [, z < c]}``.  A box integral is the inclusion–exclusion of its
``2**d`` vertices, and on a grid every vertex is shared by the cells around it, so
the sums over cells telescope: ``Σ_c I_c = V``, ``Σ_c H_c = 0`` and ``Σ_c K_c = 0``
hold to round-off by construction.

The three integrals and their corner functions (``s(a) = sqrt(R² - a²)``):

* volume ``I``: area/volume of the orthant piece (closed forms below);
* normal integral ``H = ∇_centre I``: ``∂_a`` of the corner volume is the measure
  of the slice ``x = a`` of the piece, so ``H_x`` at a vertex is minus that slice
  (a chord length in 2D, a disc-in-quadrant area in 3D);
* first moment ``K = ∫ (r - r_i) Θ``: with ``φ = (R² - |r|²)/2``, ``∇φ = -r`` and
  ``φ = 0`` on the particle's surface, so ``K = -∮ φ n`` over the cut faces only:
  ``K_x`` at a vertex is minus the integral of ``(s(a)² - ρ²)/2`` over the slice.

Orthant pieces with negative offsets are reduced to non-negative ones by
reflection (``{x > a} = all - mirror{x > -a}``), so the closed forms below are only
ever evaluated for offsets in ``[0, R)``:

* 2D, disc of radius ``s``: cap ``{y > b}``: ``s² acos(b/s) - b sqrt(s² - b²)``;
  corner ``{y > b, z > c}`` (thesis I_4c):
  ``s²/2 (acos(c/s) - asin(b/s)) - (b sqrt(s² - b²) + c sqrt(s² - c²))/2 + bc``.
* 3D, sphere: cap ``π (R - a)² (2R + a)/3``; the octant corner
  ``W(a, b, c) = ∫_a^{x_m} corner_2D(b, c; s(x)) dx`` integrated in closed form
  (``_corner3``); the edge ``{y > b, z > c}`` is ``2 W(0, b, c)``.
"""

from __future__ import annotations

import math

import numpy as np

from .._numba import jit, jit_inline, jit_kernel

PI = math.pi
AREA = 0  # kind of a 2D slice integral: ∫ 1
PARABOLOID = 1  # ∫ (s² - ρ²)/2


# --------------------------------------------------------------------------- 1D
@jit_inline
def _chord_below(b, s):
    """Length of the chord ``[-s, s]`` below ``b`` (0 for ``s ≤ 0``; a select, not a branch:
    inlined into vector loops)."""
    u = min(max(b, -s), s)
    return 0.0 if s <= 0.0 else u + s


@jit_inline
def _parabola_below(b, s):
    """``∫_{-s}^{min(b, s)} (s² - y²)/2 dy`` (0 for ``s ≤ 0``, as :func:`_chord_below`)."""
    u = min(max(b, -s), s)
    return 0.0 if s <= 0.0 else 0.5 * s * s * u - u * u * u / 6.0 + s * s * s / 3.0


# --------------------------------------------------------------------------- 2D
@jit
def _cube_primitive(y, s):
    """A primitive of ``(s² - y²)^{3/2}`` on ``[-s, s]``."""
    t = math.sqrt(max((s - y) * (s + y), 0.0))
    return y * (5.0 * s * s - 2.0 * y * y) * t / 8.0 + 0.375 * s**4 * math.atan2(y, t)


@jit
def _base2(kind, n, b, c, s):
    """Integral over the part of the disc of radius ``s`` with ``y > b, z > c``.

    ``n`` constraints are active (0, 1 or 2); active offsets are in ``[0, s)``.
    """
    if n == 0:
        if kind == AREA:
            return PI * s * s
        return 0.25 * PI * s**4
    # Near tangency the half-chords are square roots of tiny differences: they are
    # computed as (s - b)(s + b), and the angles from them (atan2), so that all
    # terms describe one and the same (slightly perturbed) geometry and cancel.
    if n == 1:
        if kind == AREA:
            w = math.sqrt((s - b) * (s + b))
            return s * s * math.atan2(w, b) - b * w
        return (2.0 / 3.0) * (0.1875 * PI * s**4 - _cube_primitive(b, s))
    if b * b + c * c >= s * s:
        return 0.0
    yc = math.sqrt((s - c) * (s + c))
    if kind == AREA:
        yb = math.sqrt((s - b) * (s + b))
        return 0.5 * s * s * (math.atan2(yc, c) - math.atan2(b, yb)) - 0.5 * (c * yc + b * yb) + b * c
    # ∫_b^{yc} [t³/3 - c t²/2 + c³/6] dy with t² = s² - y²
    return (
        (_cube_primitive(yc, s) - _cube_primitive(b, s)) / 3.0
        - 0.5 * c * (s * s * (yc - b) - (yc**3 - b**3) / 3.0)
        + c**3 / 6.0 * (yc - b)
    )


@jit
def _above2(kind, b, c, s):
    """Integral over the part of the disc of radius ``s`` with ``y > b, z > c``.

    Any offsets (±inf included): negative ones are reflected (``{y > b} = all -
    mirror{y > -b}``), so the closed forms only see offsets in ``[0, s)``.
    """
    if s <= 0.0 or b >= s or c >= s:
        return 0.0
    total = 0.0
    for ib in range(2):
        if ib == 0:
            if b >= 0.0:
                continue
            sb, ub, nb = 1.0, 0.0, 0  # constraint dropped
        else:
            if b <= -s:
                continue
            if b >= 0.0:
                sb, ub, nb = 1.0, b, 1
            else:
                sb, ub, nb = -1.0, -b, 1
        for ic in range(2):
            if ic == 0:
                if c >= 0.0:
                    continue
                sc, uc, nc = 1.0, 0.0, 0
            else:
                if c <= -s:
                    continue
                if c >= 0.0:
                    sc, uc, nc = 1.0, c, 1
                else:
                    sc, uc, nc = -1.0, -c, 1
            n = nb + nc
            if n == 1:
                u1 = ub if nb == 1 else uc
                total += sb * sc * _base2(kind, 1, u1, 0.0, s)
            else:
                total += sb * sc * _base2(kind, n, ub, uc, s)
    return total


#: fdlibm's arc tangent (``s_atan.c``): the breakpoints of its argument reduction, ``atan``
#: of the reduction points (high and low parts) and the odd polynomial on ``[0, 7/16]``
_ATAN_HI = (4.63647609000806093515e-01, 7.85398163397448278999e-01, 9.82793723247329054082e-01,
            1.57079632679489655800e+00)
_ATAN_LO = (2.26987774529616870924e-17, 3.06161699786838301793e-17, 1.39033110312309984516e-17,
            6.12323399573676603587e-17)
_AT = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
       -3.65315727442169155270e-02, 1.62858201153657823623e-02)
_PI_LO = 1.2246467991473531772e-16  # π - fl(π)


@jit_inline
def _angle(w, u):
    """``atan2(w, u)`` for ``w ≥ 0`` (in ``[0, π]``), within an ulp of it, written without
    branches or calls so that a loop over many lines compiles to vector code.

    fdlibm's arc tangent of ``t = w / |u|`` (its argument reduction to ``|x| < 7/16`` by one of
    four points, chosen by selects, in one division; the odd polynomial of degree 23), then
    ``π - atan(t)`` for ``u < 0`` with ``π`` in two parts, as fdlibm's ``atan2`` forms it.
    ``u = ±0`` gives ``t = ∞`` and ``π/2``; ``w = 0`` gives 0 or ``π``."""
    t = w / abs(u) if u != 0.0 else math.inf  # a select, not a branch (and no ZeroDivisionError without numba)
    c1 = t < 0.4375
    c2 = t < 0.6875
    c3 = t < 1.1875
    c4 = t < 2.4375
    num = t if c1 else (2.0 * t - 1.0 if c2 else (t - 1.0 if c3 else (t - 1.5 if c4 else -1.0)))
    den = 1.0 if c1 else (2.0 + t if c2 else (t + 1.0 if c3 else (1.0 + 1.5 * t if c4 else t)))
    hi = 0.0 if c1 else (_ATAN_HI[0] if c2 else (_ATAN_HI[1] if c3 else (_ATAN_HI[2] if c4 else _ATAN_HI[3])))
    lo = 0.0 if c1 else (_ATAN_LO[0] if c2 else (_ATAN_LO[1] if c3 else (_ATAN_LO[2] if c4 else _ATAN_LO[3])))
    x = num / den
    z = x * x
    q = z * z
    s1 = z * (_AT[0] + q * (_AT[2] + q * (_AT[4] + q * (_AT[6] + q * (_AT[8] + q * _AT[10])))))
    s2 = q * (_AT[1] + q * (_AT[3] + q * (_AT[5] + q * (_AT[7] + q * _AT[9]))))
    r = hi - ((x * (s1 + s2) - lo) - x)
    return PI - (r - _PI_LO) if u < 0.0 else r


@jit_inline
def _disc_line(e, s):
    """A grid line at offset ``e`` (clipped to ``[-s, s]``) of the disc of radius ``s``, seen
    from the reflected side ``u = -e``: the half-chord ``w = sqrt((s - |e|)(s + |e|))``, the angle
    ``θ = atan2(w, u)`` in ``[0, π]`` and the area ``A = s² θ - u w`` of the disc's part with
    ``x > u`` (``{x < e}`` reflected).  See :func:`_disc_vertex`.

    ``θ`` is :func:`_angle`'s (within an ulp of ``atan2``, ``tests/test_geometry.py``); with
    no branch, a loop over many discs' lines compiles to vector code (docs/geometry.md)."""
    u = -e
    a = abs(e)
    w = math.sqrt((s - a) * (s + a))  # 0 for a line clipped to the edge (|e| = s)
    t = _angle(w, u)
    return w, t, s * s * t - u * w


@jit_inline
def _disc_vertex(ea, eb, s, wa, ta, Aa, wb, tb, Ab):
    """Area of the disc of radius ``s`` (centred at the origin) with ``x < ea, y < eb``, from
    its two lines' :func:`_disc_line` values: reflected through the centre, the part with
    ``x > u, y > v`` (``u = -ea``, ``v = -eb``).  With the corner inside the disc
    (``u² + v² < s²``), Green's theorem on its boundary (the two cut segments and the arc from
    angle ``π/2 - θ_v`` to ``θ_u``) gives ``s²/2 (θ_u + θ_v - π/2) - (u w_u + v w_v)/2 + u v``;
    outside, the part is empty, one cap or the disc less two disjoint caps."""
    u = -ea
    v = -eb
    # each case's value, chosen by selects (no branch: the caller's loop stays vector code)
    inner = 0.5 * s * s * (ta + tb - 0.5 * PI) - 0.5 * (u * wa + v * wb) + u * v
    right = 0.0 if v >= 0.0 else Aa
    left = Ab if v >= 0.0 else Aa + Ab - PI * s * s
    outer = right if u >= 0.0 else left
    return inner if u * u + v * v < s * s else outer


# --------------------------------------------------------------------------- 3D
@jit
def _corner3(a, b, c, R):
    """Volume of the sphere with ``x > a, y > b, z > c``, all offsets ``≥ 0``.

    ``W = ∫_a^{x_m} corner_2D(b, c; sqrt(R² - x²)) dx`` with
    ``x_m = sqrt(R² - b² - c²)``.  Term by term, with ``k_c² = R² - c²`` and
    ``w_c(x) = sqrt(k_c² - x²)`` (likewise for ``b``), a primitive of
    ``(R² - x²) acos(c / sqrt(R² - x²))`` is (integration by parts)

        (R²x - x³/3) acos(c/sqrt(R² - x²))
        + c [ (k_c²/2 · asin(x/k_c) - x w_c/2)/3 - (2R²/3) asin(x/k_c) ]
        + (2R³/3) atan(c x / (R w_c)),

    and one of ``sqrt(k² - x²)`` is ``(x sqrt(k² - x²) + k² asin(x/k))/2``.  At
    the upper limit ``w_c = b`` and ``w_b = c``, the two ``acos`` add up to π/2 and
    the two ``atan`` to ``atan2(x_m R, b c)``; at the lower limit the pairs are
    merged with ``atan2(y1, x1) + atan2(y2, x2) = atan2(y1 x2 + x1 y2, x1 x2 - y1 y2)``
    (all angles lie in ``[0, π/2]``).  ``W`` then costs at most seven ``atan2``.
    """
    # offsets are >= 0; abs() turns a -0.0 into +0.0, which atan2 needs below
    a = abs(a)
    b = abs(b)
    c = abs(c)
    if a * a + b * b + c * c >= R * R:
        return 0.0
    # x_m² = R² - b² - c², factored where it cancels; the formula below assumes
    # R² = x_m² + b² + c² exactly, so R is replaced by the radius consistent with
    # the rounded x_m (it differs from R by an ulp): every term then describes the
    # same sphere and the pieces near tangency cancel to round-off.
    big = max(b, c)
    small = min(b, c)
    xm = math.sqrt(max((R - big) * (R + big) - small * small, 0.0))
    if xm <= a:
        return 0.0
    R2 = xm * xm + b * b + c * c
    R = math.sqrt(R2)
    kc2 = xm * xm + b * b
    kb2 = xm * xm + c * c
    Ac = math.atan2(xm, b)  # asin(xm / k_c)
    Ab = math.atan2(xm, c)  # asin(xm / k_b)
    poly = R2 * xm - xm**3 / 3.0
    j = (
        poly * (0.5 * PI)
        + c * ((0.5 * kc2 * Ac - 0.5 * xm * b) / 3.0 - (2.0 / 3.0) * R2 * Ac)
        + b * ((0.5 * kb2 * Ab - 0.5 * xm * c) / 3.0 - (2.0 / 3.0) * R2 * Ab)
        + (2.0 / 3.0) * R2 * R * math.atan2(xm * R, b * c)
    )
    dc = 0.5 * (xm * b + kc2 * Ac)
    db = 0.5 * (xm * c + kb2 * Ab)
    if a != 0.0:  # every primitive vanishes at 0 (the edge pieces call with a = 0)
        wc = math.sqrt((xm - a) * (xm + a) + b * b)
        wb = math.sqrt((xm - a) * (xm + a) + c * c)
        ac = math.atan2(a, wc)
        ab = math.atan2(a, wb)
        acos_sum = math.atan2(wc * b + c * wb, c * b - wc * wb)
        atan_sum = math.atan2(c * a * R * wb + R * wc * b * a, R * R * wc * wb - c * b * a * a)
        j -= (
            (R2 * a - a**3 / 3.0) * acos_sum
            + c * ((0.5 * kc2 * ac - 0.5 * a * wc) / 3.0 - (2.0 / 3.0) * R2 * ac)
            + b * ((0.5 * kb2 * ab - 0.5 * a * wb) / 3.0 - (2.0 / 3.0) * R2 * ab)
            + (2.0 / 3.0) * R2 * R * atan_sum
        )
        dc -= 0.5 * (a * wc + kc2 * ac)
        db -= 0.5 * (a * wb + kb2 * ab)
    quad = R2 * (xm - a) - (xm**3 - a**3) / 3.0
    return 0.5 * j - 0.25 * PI * quad - 0.5 * c * dc - 0.5 * b * db + b * c * (xm - a)


@jit
def _base3(n, u1, u2, u3, R):
    if n == 0:
        return 4.0 / 3.0 * PI * R**3
    if n == 1:
        return PI * (R - u1) ** 2 * (2.0 * R + u1) / 3.0
    if n == 2:
        return 2.0 * _corner3(0.0, u1, u2, R)
    return _corner3(u1, u2, u3, R)


@jit
def _option(v, opt, R):
    """One side of the reflection ``{x > v} = all - mirror{x > -v}``.

    Returns ``(valid, sign, active, offset)`` for option 0 (constraint dropped,
    valid for ``v < 0``) or 1 (constraint kept at ``|v|``, valid for ``v > -R``).
    """
    if opt == 0:
        if v >= 0.0:
            return False, 1.0, 0, 0.0
        return True, 1.0, 0, 0.0
    if v <= -R:
        return False, 1.0, 1, 0.0
    if v >= 0.0:
        return True, 1.0, 1, v
    return True, -1.0, 1, -v


@jit
def _above3(a, b, c, R):
    """Volume of the sphere with ``x > a, y > b, z > c``, any offsets."""
    if a >= R or b >= R or c >= R:
        return 0.0
    total = 0.0
    for ia in range(2):
        va, sa, na, ua = _option(a, ia, R)
        if not va:
            continue
        for ib in range(2):
            vb, sb, nb, ub = _option(b, ib, R)
            if not vb:
                continue
            for ic in range(2):
                vc, sc, nc, uc = _option(c, ic, R)
                if not vc:
                    continue
                # pack the active offsets first
                u1 = ua if na else (ub if nb else uc)
                if na:
                    u2 = ub if nb else uc
                else:
                    u2 = uc
                total += sa * sb * sc * _base3(na + nb + nc, u1, u2, uc, R)
    return total


# ------------------------------------------------------------- vertex values
@jit
def _slice_radius(a, R):
    return math.sqrt(max((R - a) * (R + a), 0.0))


@jit
def _vertex2(a, b, R, nq, out):
    """Corner values at a vertex at offset ``(a, b)``: ``out = [I, Hx, Hy, Kx, Ky][:nq]``
    (one box's vertices, :func:`box_integrals`; a grid's are :func:`~.geometry._disc_cells`'s)."""
    if a <= -R or b <= -R:  # the orthant misses the disc
        for q in range(nq):
            out[q] = 0.0
        return
    out[0] = _above2(AREA, -a, -b, R)
    if nq == 1:
        return
    sa = _slice_radius(a, R)
    sb = _slice_radius(b, R)
    out[1] = -_chord_below(b, sa)
    out[2] = -_chord_below(a, sb)
    if nq == 3:
        return
    out[3] = -_parabola_below(b, sa)
    out[4] = -_parabola_below(a, sb)


@jit_kernel
def _vertex3(a, b, c, R, nq, out, volume=True):
    """Corner values at offset ``(a, b, c)``: ``out = [I, Hx, Hy, Hz, Kx, Ky, Kz][:nq]``.
    Compiled without reference counting, as :func:`_vertex_volumes3` (called per sphere and
    vertex, they allocate nothing)."""
    if a <= -R or b <= -R or c <= -R:
        for q in range(nq):
            out[q] = 0.0
        return
    out[0] = _above3(-a, -b, -c, R) if volume else 0.0
    if nq == 1:
        return
    sa = _slice_radius(a, R)
    sb = _slice_radius(b, R)
    sc = _slice_radius(c, R)
    out[1] = -_above2(AREA, -b, -c, sa)
    out[2] = -_above2(AREA, -a, -c, sb)
    out[3] = -_above2(AREA, -a, -b, sc)
    if nq == 4:
        return
    out[4] = -_above2(PARABOLOID, -b, -c, sa)
    out[5] = -_above2(PARABOLOID, -a, -c, sb)
    out[6] = -_above2(PARABOLOID, -a, -b, sc)


@jit_inline
def _vertex_sum(a, b, c, R, full, capx, capy, capz, qxy, qxz, qyz, w):
    """The volume of the orthant ``{x < a, y < b, z < c}`` (offsets ``> −R``) from its pieces:
    each axis expanded by reflection (``a <= 0``: the mirror ``{x > |a|}``; ``a > 0``: all minus
    ``{x > a}``; ``a >= R``: the constraint dropped), the terms added in one fixed order.  The
    pieces are the whole sphere, the caps at ``|a|``, ``|b|``, ``|c|``, the edges at their pairs
    and the corner ``W``; a piece is only read where its axes keep their constraint.  Shared by
    :func:`_vertex_volumes3` and :func:`~.geometry._sphere_in_two` (the same bits)."""
    total = 0.0
    for ia in range(2):  # 0: constraint dropped, 1: kept at |a|
        if ia == 0 and a <= 0.0:
            continue
        if ia == 1 and a >= R:
            continue
        sa = -1.0 if (ia == 1 and a > 0.0) else 1.0
        for ib in range(2):
            if ib == 0 and b <= 0.0:
                continue
            if ib == 1 and b >= R:
                continue
            sb = -1.0 if (ib == 1 and b > 0.0) else 1.0
            for ic in range(2):
                if ic == 0 and c <= 0.0:
                    continue
                if ic == 1 and c >= R:
                    continue
                sc = -1.0 if (ic == 1 and c > 0.0) else 1.0
                m = ia + ib + ic
                if m == 0:
                    piece = full
                elif m == 3:
                    piece = w
                elif m == 1:
                    piece = capx if ia else (capy if ib else capz)
                else:
                    piece = qxy if ic == 0 else (qxz if ib == 0 else qyz)
                total += sa * sb * sc * piece
    return total


@jit_kernel
def _vertex_volumes3(ex, nvx, nvy, nvz, R, cap, edge, wc, vol):
    """Corner volumes ``vol[vx, vy, vz]`` on a local vertex grid, sharing pieces.

    ``below(a, b, c)`` is expanded per axis (``a <= 0``: the mirror ``{x > |a|}``;
    ``a > 0``: all minus ``{x > a}``) into orthant pieces with non-negative
    offsets: the cap of one axis, the edge of two, the corner ``W`` of three.
    Each piece depends on one, two or three of the vertex coordinates, so it is
    computed once per coordinate (pair, triple) rather than once per vertex.
    """
    n = (nvx, nvy, nvz)
    for ax in range(3):
        for v in range(n[ax]):
            u = abs(ex[ax, v])
            cap[ax, v] = PI * (R - u) ** 2 * (2.0 * R + u) / 3.0 if u < R else 0.0
    for p in range(3):
        a1 = 0 if p < 2 else 1
        a2 = 1 if p == 0 else 2
        for v1 in range(n[a1]):
            u1 = abs(ex[a1, v1])
            for v2 in range(n[a2]):
                u2 = abs(ex[a2, v2])
                edge[p, v1, v2] = 2.0 * _corner3(0.0, u1, u2, R) if u1 * u1 + u2 * u2 < R * R else 0.0
    full = 4.0 / 3.0 * PI * R**3
    for vx in range(nvx):
        a = ex[0, vx]
        for vy in range(nvy):
            b = ex[1, vy]
            for vz in range(nvz):
                c = ex[2, vz]
                if a <= -R or b <= -R or c <= -R:
                    vol[vx, vy, vz] = 0.0
                    continue
                ua, ub, uc = abs(a), abs(b), abs(c)
                if ua * ua + ub * ub + uc * uc < R * R:
                    wc[vx, vy, vz] = _corner3(ua, ub, uc, R)
                else:
                    wc[vx, vy, vz] = 0.0
                vol[vx, vy, vz] = _vertex_sum(a, b, c, R, full, cap[0, vx], cap[1, vy], cap[2, vz], edge[0, vx, vy],
                                              edge[1, vx, vz], edge[2, vy, vz], wc[vx, vy, vz])


@jit
def _clip(v, R):
    return min(max(v, -R), R)


@jit
def box_integrals(center, R, lo, hi, out):
    """``out = [I, H..., K...]`` of one particle against the box ``[lo, hi]``."""
    d = center.shape[0]
    tmp = np.empty(2 * d + 1)
    out[:] = 0.0
    for mask in range(1 << d):
        sign = 1.0
        off = np.empty(d)
        for ax in range(d):
            if (mask >> ax) & 1:
                off[ax] = _clip(hi[ax] - center[ax], R)
            else:
                off[ax] = _clip(lo[ax] - center[ax], R)
                sign = -sign
        if d == 2:
            _vertex2(off[0], off[1], R, 2 * d + 1, tmp)
        else:
            _vertex3(off[0], off[1], off[2], R, 2 * d + 1, tmp)
        for q in range(2 * d + 1):
            out[q] += sign * tmp[q]
