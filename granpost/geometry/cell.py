"""Cell integrals of one particle against one box, and periodic wrapping (docs/geometry.md)."""

from __future__ import annotations

import math

import numpy as np

from .._kernels import geometry as _k

# ----------------------------------------------------------------- validation
def _vector(value, name: str, dim: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a vector of numbers, got {value!r}") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D vector, got shape {arr.shape}")
    if dim is None and arr.shape[0] not in (2, 3):
        raise ValueError(f"{name}: dimension must be 2 or 3, got {arr.shape[0]}")
    if dim is not None and arr.shape[0] != dim:
        raise ValueError(f"{name}: expected {dim} components (the dimension of `center`), got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: coordinates must be finite, got {arr.tolist()}")
    return arr


def _radius(value, name: str = "radius") -> float:
    try:
        r = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(r) or r <= 0.0:
        raise ValueError(f"{name}: must be positive and finite, got {r}")
    return r


def _box(lo, hi, dim: int, names=("lo", "hi")) -> tuple[np.ndarray, np.ndarray]:
    lo = _vector(lo, names[0], dim)
    hi = _vector(hi, names[1], dim)
    bad = np.nonzero(lo >= hi)[0]
    if bad.size:
        ax = int(bad[0])
        raise ValueError(f"{names[0]}/{names[1]}: the box is empty on axis {ax} ({names[0]}={lo[ax]} >= {names[1]}={hi[ax]})")
    return lo, hi


# ------------------------------------------------------------- scalar kernels
def particle_volume(radius: float, dimension: int) -> float:
    """Area (2D) or volume (3D) of a particle of the given radius.

    Parameters
    ----------
    radius : float
        Positive radius.
    dimension : int
        2 or 3.

    Returns
    -------
    float
        ``π R²`` or ``4/3 π R³``.
    """
    r = _radius(radius)
    if dimension == 2:
        return math.pi * r * r
    if dimension == 3:
        return 4.0 / 3.0 * math.pi * r**3
    raise ValueError(f"dimension: must be 2 or 3, got {dimension!r}")


def cell_integrals(center, radius, lo, hi) -> tuple[float, np.ndarray, np.ndarray]:
    """``(I, H, K)`` of one particle against the box ``[lo, hi]`` in one pass (docs/geometry.md).

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    volume : float
        ``I_c``, the part of the particle inside the box (thesis 2.4, 6.6).
    normal : numpy.ndarray, shape (d,)
        ``H_c``, the outward normal over its surface inside the box (2.11, 2.13).
    moment : numpy.ndarray, shape (d,)
        ``K_c``, the first moment of the part inside (3.8, 3.9).
    """
    c = _vector(center, "center")
    r = _radius(radius)
    lo, hi = _box(lo, hi, c.shape[0])
    d = c.shape[0]
    out = np.empty(2 * d + 1)
    _k.box_integrals(c, r, lo, hi, out)
    return float(out[0]), out[1 : 1 + d].copy(), out[1 + d :].copy()


def overlap_volume(center, radius, lo, hi) -> float:
    """Area (2D) or volume (3D) of the disc/sphere inside the box ``[lo, hi]`` (``I_c``, thesis 2.4, 6.6).

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    float
    """
    return cell_integrals(center, radius, lo, hi)[0]


def surface_normal_integral(center, radius, lo, hi) -> np.ndarray:
    """``H_c``: the outward normal integrated over the particle's surface inside the box (2.11).

    ``H_c = ∇_center I_c``, so the overlap changes at the rate ``v · H_c``.

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    numpy.ndarray, shape (d,)
    """
    return cell_integrals(center, radius, lo, hi)[1]


def first_moment(center, radius, lo, hi) -> np.ndarray:
    """``K_c = ∫_box (r - center) Θ(R - |r - center|) dr``, the first moment of the part inside (3.8).

    Parameters
    ----------
    center : array_like, shape (d,)
        Particle centre (d = 2 or 3).
    radius : float
        Particle radius, positive.
    lo, hi : array_like, shape (d,)
        Corners of the box (cell), ``lo < hi`` on every axis.

    Returns
    -------
    numpy.ndarray, shape (d,)
    """
    return cell_integrals(center, radius, lo, hi)[2]


def segment_fraction(a, b, lo, hi) -> float:
    """Fraction of the segment ``a → b`` inside the closed box ``[lo, hi]``.

    A segment of zero length counts as fully inside (1.0) or outside (0.0).

    Parameters
    ----------
    a, b : array_like, shape (d,)
        The segment's ends.
    lo, hi : array_like, shape (d,)
        Corners of the box.

    Returns
    -------
    float
        In ``[0, 1]``.
    """
    a = _vector(a, "a")
    b = _vector(b, "b", a.shape[0])
    lo, hi = _box(lo, hi, a.shape[0])
    r = b - a
    if not np.any(r):
        return float(np.all((a >= lo) & (a <= hi)))
    return float(_k.segment_box_fraction(a, r, lo, hi))


def wrap(positions, box, periodic) -> np.ndarray:
    """Positions wrapped into ``[0, box)`` along the periodic axes (a copy).

    Parameters
    ----------
    positions : numpy.ndarray, shape (n, d)
    box : sequence of float, length d
    periodic : sequence of bool, length d

    Returns
    -------
    numpy.ndarray, shape (n, d)
    """
    out = np.array(positions, dtype=np.float64)
    for ax, per in enumerate(periodic):
        if per:
            out[:, ax] = np.mod(out[:, ax], box[ax])
    return out


def min_image(separations, box, periodic) -> np.ndarray:
    """Minimum-image separations along the periodic axes (a copy).

    Parameters
    ----------
    separations : numpy.ndarray, shape (n, d)
    box : sequence of float, length d
    periodic : sequence of bool, length d

    Returns
    -------
    numpy.ndarray, shape (n, d)
    """
    dx = np.array(separations, dtype=np.float64)
    for ax, per in enumerate(periodic):
        if per:
            dx[:, ax] -= box[ax] * np.round(dx[:, ax] / box[ax])
    return dx
