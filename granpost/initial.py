"""Initial configurations: centred/face-centred lattices, random insertion, explicit."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from .scene import AXES, MAX_PACKING, Scene, SceneError

__all__ = ["initial_state", "lattice_positions", "random_positions", "thermal_velocities"]

_BASIS = {
    2: np.array([[0.0, 0.0], [0.5, 0.5]]),  # centred rectangular (hexagonal when a_y = sqrt(3) a_x)
    3: np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]]),  # fcc
}


def _spacings(box, periodic, radius, cells, margin=0.0):
    """Lattice constants per axis for ``cells`` unit cells (walls keep centres off by R + margin)."""
    a = []
    for L, per, c in zip(box, periodic, cells):
        if per:
            a.append(L / c)
        else:
            a.append((L - 2.0 * (radius + margin)) / (c - 0.5))
    return np.array(a)


def _min_distance(a, periodic, cells):
    d = len(a)
    cands = []
    for k in range(d):
        if periodic[k] or cells[k] >= 2:
            cands.append(a[k])
    for k, l in itertools.combinations(range(d), 2):
        cands.append(math.hypot(a[k] / 2.0, a[l] / 2.0))
    return min(cands)


def lattice_positions(scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Place the ``scene``'s ``count`` particles on the roomiest centred (2D) / fcc (3D) lattice (``rng`` shuffles it).

    Unit-cell counts per axis are searched for the largest nearest-neighbour
    distance; surplus sites are left empty at random. Raises :class:`SceneError`
    when no lattice keeps the particles apart.
    """
    d, n, box, per = scene.dimension, scene.count, scene.box, scene.periodic
    R, sigma = scene.radius, scene.diameter
    nb = len(_BASIS[d])
    limits = [int(L / sigma) + 2 for L in box]
    best = (-1.0, None)
    if d == 2:
        for c0 in range(1, limits[0] + 1):
            c1 = max(1, math.ceil(n / (nb * c0)))
            cells = (c0, c1)
            dist = _min_distance(_spacings(box, per, R, cells), per, cells)
            if dist > best[0]:
                best = (dist, cells)
    else:
        for c0 in range(1, limits[0] + 1):
            for c1 in range(1, limits[1] + 1):
                c2 = max(1, math.ceil(n / (nb * c0 * c1)))
                cells = (c0, c1, c2)
                dist = _min_distance(_spacings(box, per, R, cells), per, cells)
                if dist > best[0]:
                    best = (dist, cells)
    dist, cells = best
    # the margin keeps round-off from creating an overlap at t = 0
    if cells is None or dist < sigma * (1.0 + 1e-9):
        raise SceneError(
            f"particles.count: cannot place {n} particles of diameter {sigma} on a lattice "
            f"in box {list(box)} (phi = {scene.packing_fraction:.4f}; the best lattice has "
            f"nearest-neighbour distance {dist:.4f} < {sigma}); the generator reaches "
            f"about phi = {0.8 if d == 2 else 0.68} (densest packing "
            f"{MAX_PACKING[d]:.4f}): use fewer particles or a larger box")
    # leave a gap at the walls (a quarter of the free space between neighbours), so that
    # no particle starts in contact with a wall
    margin = 0.25 * (dist - sigma)
    a = _spacings(box, per, R, cells, margin)
    if _min_distance(a, per, cells) < sigma * (1.0 + 1e-9):
        margin = 0.0
        a = _spacings(box, per, R, cells)
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in cells], indexing="ij"), -1).reshape(-1, d)
    sites = (grid[:, None, :] + _BASIS[d][None, :, :]).reshape(-1, d) * a
    for k in range(d):
        if not per[k]:
            sites[:, k] += R + margin
        else:
            sites[:, k] += 0.25 * a[k]  # keep sites off the periodic boundary
            sites[:, k] %= box[k]
    keep = np.sort(rng.choice(len(sites), size=n, replace=False))
    return np.ascontiguousarray(sites[keep])


def random_positions(scene: Scene, rng: np.random.Generator, max_tries: int = 2000) -> np.ndarray:
    """Random sequential insertion from ``rng`` (dilute ``scene``), at most ``max_tries`` per particle."""
    d, n, box, per = scene.dimension, scene.count, np.array(scene.box), scene.periodic
    R, sigma = scene.radius, scene.diameter
    lo = np.array([0.0 if p else R for p in per])
    hi = np.array([L if p else L - R for L, p in zip(box, per)])
    ncell = np.maximum(1, (box / sigma).astype(int))
    clen = box / ncell
    cells: dict[tuple, list[int]] = {}
    pos = np.empty((n, d))
    for i in range(n):
        for _ in range(max_tries):
            x = lo + rng.random(d) * (hi - lo)
            c = tuple(np.minimum((x / clen).astype(int), ncell - 1))
            ok = True
            for off in itertools.product((-1, 0, 1), repeat=d):
                cc = []
                for k in range(d):
                    v = c[k] + off[k]
                    if per[k]:
                        v %= ncell[k]
                    elif v < 0 or v >= ncell[k]:
                        break
                    cc.append(v)
                else:
                    for j in cells.get(tuple(cc), ()):
                        dx = pos[j] - x
                        for k in range(d):
                            if per[k]:
                                dx[k] -= box[k] * round(dx[k] / box[k])
                        if dx @ dx < sigma * sigma * (1.0 + 1e-9) ** 2:
                            ok = False
                            break
                if not ok:
                    break
            if ok:
                pos[i] = x
                cells.setdefault(c, []).append(i)
                break
        else:
            raise SceneError(f"initial.kind: random insertion placed only {i} of {n} "
                             f"particles (phi = {scene.packing_fraction:.3f}); use kind: lattice")
    return pos


def disordered_positions(scene: Scene, rng: np.random.Generator, max_sweeps: int = 5000) -> np.ndarray:
    """Uniform random positions from ``rng`` with their overlaps pushed apart
    (:func:`granpost._kernels.relax.push_apart`): a disordered state at any packing fraction
    below random close packing, to be equilibrated into a fluid (no lattice to melt)."""
    from ._kernels.relax import push_apart

    d, n, box, per = scene.dimension, scene.count, np.array(scene.box, float), scene.periodic
    R, sigma = scene.radius, scene.diameter
    lo = np.array([0.0 if p else R for p in per])
    hi = np.array([L if p else L - R for L, p in zip(box, per)])
    pos = lo + rng.random((n, d)) * (hi - lo)
    if n < 2:
        return pos
    sweeps = push_apart(pos, box, np.array(per, dtype=np.bool_), lo, hi, sigma, 0.02, max_sweeps)
    if sweeps < 0:
        raise SceneError(f"initial.kind: disordered: the overlaps were not all pushed apart in {max_sweeps} sweeps "
                         f"(phi = {scene.packing_fraction:.3f}, near random close packing); use kind: lattice")
    # numbered in spatial order (row-major over cells of a diameter), as a lattice is: neighbours
    # then lie near in memory (random numbering cost the engine 8 % at N = 4000, 2D phi = 0.5)
    ncell = np.maximum(1, (box / sigma).astype(np.int64))
    cell = np.minimum((pos / (box / ncell)).astype(np.int64), ncell - 1)
    order = np.lexsort(tuple(cell[:, k] for k in reversed(range(d))))
    return pos[order]


def thermal_velocities(scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Maxwellian velocities from ``rng`` at the ``scene``'s ``initial.temperature``, zero total momentum.

    Rescaled so that sum m v^2 / (d N) equals the temperature exactly.
    """
    d, n, m = scene.dimension, scene.count, scene.mass
    T = scene.initial["temperature"]
    v = rng.normal(0.0, math.sqrt(T / m) if T > 0 else 0.0, size=(n, d))
    if n > 1:
        v -= v.mean(axis=0)
    ke = m * float((v * v).sum())
    if ke > 0.0:
        v *= math.sqrt(T * d * n / ke)
    return v


def check_explicit(scene: Scene, pos: np.ndarray) -> None:
    """Raise :class:`SceneError` naming the first particle outside the box or overlapping."""
    d, box, per, R = scene.dimension, np.array(scene.box), scene.periodic, scene.radius
    # the faces at t = 0 (a vibrating plate sits inside its face)
    lo = [scene.wall_position(f"{AXES[k]}_low", 0.0) for k in range(d)]
    hi = [scene.wall_position(f"{AXES[k]}_high", 0.0) for k in range(d)]
    for i, x in enumerate(pos):
        for k in range(d):
            if not per[k] and not (lo[k] + R <= x[k] <= hi[k] - R):
                what = "the box" if not scene.plate_inset(k) else "the box between its plates at t = 0"
                raise SceneError(f"initial.positions[{i}]: particle reaches outside {what} "
                                 f"along axis {k} (coordinate {x[k]}, allowed [{lo[k] + R}, {hi[k] - R}])")
            if per[k] and not (0.0 <= x[k] < box[k]):
                raise SceneError(f"initial.positions[{i}]: coordinate {x[k]} along periodic "
                                 f"axis {k} must lie in [0, {box[k]})")
    dx = pos[:, None, :] - pos[None, :, :]
    for k in range(d):
        if per[k]:
            dx[..., k] -= box[k] * np.round(dx[..., k] / box[k])
    r2 = (dx * dx).sum(-1)
    np.fill_diagonal(r2, np.inf)
    i, j = np.unravel_index(np.argmin(r2), r2.shape)
    if r2[i, j] < scene.diameter**2 * (1.0 - 1e-12):
        raise SceneError(f"initial.positions: particles {min(i, j)} and {max(i, j)} overlap "
                         f"(centre distance {math.sqrt(r2[i, j]):.6g} < diameter {scene.diameter})")


def initial_state(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities at t = 0 for the ``scene``'s ``initial`` block."""
    rng = np.random.default_rng(scene.initial["seed"])
    kind = scene.initial["kind"]
    if kind == "explicit":
        pos = np.array(scene.initial["positions"], dtype=float).reshape(scene.count, scene.dimension)
        vel = np.array(scene.initial["velocities"], dtype=float).reshape(scene.count, scene.dimension)
        check_explicit(scene, pos)
        return pos, vel
    # vibrating plates: place the grains where no plate ever reaches (each sweeps [0, 2A] of its face)
    inset = np.zeros(scene.dimension)
    inner = scene
    if scene.plates:
        box = list(scene.box)
        for face, w in scene.plates.items():
            k = AXES.index(face[0])
            box[k] -= 2.0 * w.amplitude
            if face.endswith("low"):
                inset[k] = 2.0 * w.amplitude
        inner = dataclasses.replace(scene, box=tuple(box))
    if kind == "lattice":
        pos = lattice_positions(inner, rng)
    elif kind == "disordered":
        pos = disordered_positions(inner, rng)
    else:
        pos = random_positions(inner, rng)
    return pos + inset, thermal_velocities(scene, rng)
