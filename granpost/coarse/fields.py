"""Cell fields at one snapshot (docs/fields.md, "Variables"; docs/geometry.md for the cell integrals).

:func:`snapshot_fields` turns the positions and velocities of one snapshot into a
:class:`Frame`: per-cell totals with the volume (Heaviside) kernel, from the exact
cell integrals ``I_c``, ``H_c``, ``K_c`` of :mod:`granpost.geometry`, and with the
point (Dirac) kernel, plus the centre of mass.  What is computed is what the
:class:`~granpost.coarse.plan.Plan` asks for.  The balance, temperature and stress
modules read the :class:`Frame` and its :class:`CellFields`; nothing else does.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .._kernels.scatter import pair_fields, scatter_tensor, scatter_vectors, volume_fields
from .._kernels.snapshots import prepare_block as _prepare_block
from ..geometry import CellOverlaps, Grid, _grid_overlaps
from ..geometry.grid import _max_span
from ._arrays import _floats, _ints, by_column
from .plan import Plan
from .source import Source

__all__ = ["CellFields", "Frame", "snapshot_fields", "snapshot_block", "block_frames", "block_slice", "join_blocks",
           "as_replicas", "cell_sum", "cell_sums", "frame_variables"]


def cell_sum(cell: np.ndarray, weights: np.ndarray, n_cells: int) -> np.ndarray:
    """``Σ_k weights[k]`` over the rows ``k`` of each cell: shape ``(n_cells,)``."""
    return np.bincount(cell, weights=weights, minlength=n_cells)


def cell_sums(cell: np.ndarray, weights: np.ndarray, vectors: np.ndarray, n_cells: int) -> np.ndarray:
    """``Σ_k weights[k] vectors[k, a]`` per cell and component: shape ``(n_cells, d)``."""
    out = np.zeros((n_cells, vectors.shape[1]))
    scatter_vectors(_cells(cell, n_cells), _floats(weights), _floats(vectors), out)
    return out


def cell_tensor(cell: np.ndarray, a: np.ndarray, b: np.ndarray, w: np.ndarray, n_cells: int) -> np.ndarray:
    """``Σ_k w[k] a[k, α] b[k, β]`` per cell: shape ``(n_cells, d, d)``."""
    d = a.shape[1]
    out = np.zeros((n_cells, d, d))
    scatter_tensor(_cells(cell, n_cells), _floats(a), _floats(b), _floats(w), out)
    return out


def _cells(cell, n_cells):
    """Row cells for the scatter kernels, which index without bounds checks: checked here."""
    cell = _ints(cell)
    if cell.size and (cell.min() < 0 or cell.max() >= n_cells):
        raise ValueError(f"cell: indices must lie in 0..{n_cells - 1}")
    return cell


@dataclass
class CellFields:
    """Per-cell totals of one snapshot with one kernel (flat cells, C order).

    Attributes
    ----------
    mass : (nc,)
        ``M_c = Σ δ I_c`` (volume) or ``Σ m`` over the centres in the cell (point).
    momentum : (nc, d)
        ``P_c``.
    ke_components : (nc, d)
        ``Σ δ v_a²/2 I_c`` per component (their sum is ``K_c``).
    number : (nc,)
        ``N_c = Σ I_c / V``.
    number_velocity : (nc, d)
        ``Σ (I_c / V) v`` (``V_c N_c``, 2.35).
    potential_energy : (nc,) or None
        ``U_c = g Σ δ (z I_c + K_{c,z})`` under gravity.
    """

    mass: np.ndarray
    momentum: np.ndarray
    ke_components: np.ndarray
    number: np.ndarray
    number_velocity: np.ndarray
    potential_energy: np.ndarray | None = None

    @cached_property
    def kinetic_energy(self) -> np.ndarray:
        """``K_c``, shape ``(nc,)`` (summed once: the balance, the derived variables and the
        temperatures each ask for it).  The components are added one after the other, as
        ``sum(-1)`` adds them, without its slow reduction over a short last axis."""
        return by_column(self.ke_components, np.add)

    def mean_velocity(self) -> np.ndarray:
        """``V_c`` (2.35), 0 in an empty cell: shape ``(nc, d)`` (``(F, nc, d)`` for a block)."""
        # divided by inf where the cell holds nothing: 0 (its number velocity is 0), in one
        # pass (a masked divide cost 2.6 times as much)
        N = self.number
        return self.number_velocity / np.where(N > 0, N, np.inf)[..., None]


@dataclass
class VolumeFields(CellFields):
    """:class:`CellFields` of the volume kernel, with what the Euler fluxes and the stresses need.

    Attributes
    ----------
    flux_mass, flux_momentum, flux_energy : arrays or None
        Euler integrands ``Σ δ x (v · H_c)`` at this snapshot (mass, momentum, ``v²/2``).
    vz_mass : (nc,) or None
        ``Σ δ v_z I_c`` (the Euler gravity work).
    pressure_kinetic : (nc, d, d) or None
        ``Σ δ C C I_c`` about the instantaneous cell mean (3.16), cell-integrated.
    heat_flux_kinetic : (nc, d) or None
        ``Σ δ (C²/2) C I_c`` (3.15), cell-integrated.
    lab_momentum_flux : (nc, d, d) or None
        ``Σ δ v v I_c`` (lab frame).
    lab_energy_flux : (nc, d) or None
        ``Σ δ (v²/2) v I_c`` (lab frame).
    """

    flux_mass: np.ndarray | None = None
    flux_momentum: np.ndarray | None = None
    flux_energy: np.ndarray | None = None
    vz_mass: np.ndarray | None = None
    pressure_kinetic: np.ndarray | None = None
    heat_flux_kinetic: np.ndarray | None = None
    lab_momentum_flux: np.ndarray | None = None
    lab_energy_flux: np.ndarray | None = None


@dataclass
class Frame:
    """One snapshot: time, wrapped positions, velocities, cell overlaps and fields.

    ``volume`` and ``point`` hold the two kernels' fields (None when the plan does not
    ask for that kernel); ``com`` and ``com_point`` the centre of mass (fields only).
    A *block* (:func:`snapshot_block`) is a Frame of ``F`` snapshots: every array has a
    leading snapshot axis (``t`` too), and its overlaps are stacked: grain ``f n + i``, with
    the cells of the grid.
    """

    t: float
    pos: np.ndarray
    vel: np.ndarray
    overlaps: CellOverlaps | None
    volume: VolumeFields | None
    point: CellFields | None
    com: np.ndarray | None = None
    com_point: np.ndarray | None = None

    def kernel(self, suffix: str) -> CellFields:
        """The fields of the kernel named by a variable suffix (``""`` volume, ``"_point"`` point)."""
        return self.point if suffix == "_point" else self.volume


def _volume_fields(plan: Plan, src: Source, grid: Grid, pos, vel):
    """Volume-kernel fields of ``F`` snapshots at once: ``pos``, ``vel`` of shape ``(F, n, d)``.

    The snapshots are stacked as one system of ``F n`` grains on ``F`` copies of the grid
    (grain ``f n + i``, cell ``f nc + c``): every sum then runs over the same rows in the same
    order as for one snapshot, so the fields are those of the snapshots taken one by one, to
    the bit.  Returns the stacked overlaps and a :class:`VolumeFields` of arrays with a
    leading snapshot axis.
    """
    F, n, d = pos.shape
    nc, g = grid.n_cells, src.gravity
    if not _needs_pairs(plan):
        return None, _fused_volume_fields(src, grid, pos, vel)
    what = ["volume"]
    if plan.euler:
        what.append("normal")
    if plan.potential_energy:
        what.append("moment")
    P = pos.reshape(F * n, d)
    V = _floats(vel.reshape(F * n, d))
    ov = _grid_overlaps(P, np.tile(src.radius, F) if F > 1 else src.radius, grid, what)
    ncs = F * nc

    def shaped(a):
        return a.reshape((F, nc) + a.shape[1:])

    # the fields and the kinetic stresses in one kernel over the pairs (two passes a snapshot);
    # it writes every cell of what it is asked for
    stresses = plan.pressure or plan.heat_flux
    want = (1 if stresses else 0) | (2 if plan.heat_flux else 0)
    out = dict(mass=np.empty(ncs), momentum=np.empty((ncs, d)), ke_components=np.empty((ncs, d)),
               number=np.empty(ncs), number_velocity=np.empty((ncs, d)))
    m1, m2 = (ncs if want & 1 else 0), (ncs if want & 2 else 0)
    Pk, Qk, M, E = np.empty((m1, d, d)), np.empty((m1, d)), np.empty((m1, d, d)), np.empty((m2, d))
    particle = _ints(ov.particle)
    bounds = np.searchsorted(particle, np.arange(F + 1) * n).astype(np.int64)  # the pairs run grain by grain
    pair_fields(bounds, n, _ints(ov.cell), particle, _floats(ov.volume), V, _floats(src.density), _floats(src.volume),
                want, out["mass"], out["momentum"], out["ke_components"], out["number"], out["number_velocity"],
                np.empty((nc, 2 + 5 * d + 2 * d * d)), np.empty((nc, d)), Pk, Qk, M, E)
    f = VolumeFields(**{key: shaped(val) for key, val in out.items()})
    if plan.potential_energy or plan.euler:
        frame = ov.particle // n
        p = ov.particle - frame * n  # the grain
        cell = ov.cell + frame * nc  # the cell of its snapshot's copy of the grid
        delta = src.density[p]
        v = V[ov.particle]
    if plan.potential_energy:
        z = P[ov.particle, d - 1]
        f.potential_energy = shaped(g * cell_sum(cell, delta * (z * ov.volume + ov.moment[:, d - 1]), ncs))
    if plan.euler:
        vh = np.einsum("ka,ka->k", v, ov.normal)
        f.flux_mass = shaped(cell_sum(cell, delta * vh, ncs))
        f.flux_momentum = shaped(np.stack([cell_sum(cell, delta * v[:, a] * vh, ncs) for a in range(d)], -1))
        f.flux_energy = shaped(cell_sum(cell, delta * 0.5 * np.einsum("ka,ka->k", v, v) * vh, ncs))
        if g:
            f.vz_mass = shaped(cell_sum(cell, delta * ov.volume * v[:, d - 1], ncs))
    if stresses:
        f.pressure_kinetic, f.heat_flux_kinetic = shaped(Pk), shaped(Qk)
        f.lab_momentum_flux = shaped(M)
        if plan.heat_flux:
            f.lab_energy_flux = shaped(E)
    return ov, f


def _needs_pairs(plan: Plan) -> bool:
    """Whether anything past the basic fields needs the (grain, cell) pairs of a snapshot: the
    exact balance (the interval's end terms), the Euler fluxes, the potential energy, the stresses."""
    return bool(plan.reads_events or plan.euler or plan.potential_energy or plan.pressure or plan.heat_flux)


def _fused_volume_fields(src: Source, grid: Grid, pos, vel) -> VolumeFields:
    """The basic volume-kernel fields of ``(F, n, d)`` snapshots in one kernel, no pairs stored
    (:func:`granpost._kernels.scatter.volume_fields`; the same sums as the pairs give)."""
    F, n, d = pos.shape
    nc = grid.n_cells
    lo, h, shape, per = grid._arrays()
    max_span = _max_span(float(src.radius.max()), h)
    # every output written by the kernel
    out = dict(mass=np.empty((F, nc)), momentum=np.empty((F, nc, d)), ke_components=np.empty((F, nc, d)),
               number=np.empty((F, nc)), number_velocity=np.empty((F, nc, d)))
    volume_fields(F * n, _floats(pos), _floats(vel), _floats(src.radius), _floats(src.density), _floats(src.volume),
                  lo, h, shape, per, max_span, out["mass"], out["momentum"], out["ke_components"], out["number"],
                  out["number_velocity"])
    return VolumeFields(**out)


def _point_fields(plan: Plan, src: Source, grid: Grid, pos, vel) -> CellFields:
    """Point-kernel fields of ``F`` snapshots at once (stacked as in :func:`_volume_fields`)."""
    F, n, d = pos.shape
    nc = grid.n_cells
    P = pos.reshape(F * n, d)
    V = vel.reshape(F * n, d)
    cell = grid.cell_of(P) + np.repeat(np.arange(F) * nc, n)
    ncs = F * nc
    m = np.tile(src.mass, F) if F > 1 else src.mass
    ones = np.ones(F * n)

    def shaped(a):
        return a.reshape((F, nc) + a.shape[1:])

    f = CellFields(mass=shaped(cell_sum(cell, m, ncs)), momentum=shaped(cell_sums(cell, m, V, ncs)),
                   ke_components=shaped(cell_sums(cell, 0.5 * m, V**2, ncs)), number=shaped(cell_sum(cell, ones, ncs)),
                   number_velocity=shaped(cell_sums(cell, ones, V, ncs)))
    if src.gravity and plan.fields:
        f.potential_energy = shaped(src.gravity * cell_sum(cell, m * P[:, d - 1], ncs))
    return f


@dataclass
class Prepared:
    """One pass over a block of ``F`` snapshots before the cell kernels
    (:func:`prepare_block`).

    Attributes
    ----------
    pos, vel : (F, n, d)
        The positions wrapped into ``[0, L)`` on the periodic axes (``np.mod``), a fresh array,
        and the velocities as C-contiguous float64 (the given array where it is one).
    com, com_point : (F, d)
        The centre of mass with the volume kernel (4.6) and the point kernel (4.5).
    kinetic_energy : (F,)
        ``½ Σ_i m_i v_i²``.
    outside : int
        The first snapshot (its index in the block) with a grain reaching beyond a wall of a
        non-periodic axis by more than ``inside_tol R`` plus the file's rounding, or -1.
    """

    pos: np.ndarray
    vel: np.ndarray
    com: np.ndarray
    com_point: np.ndarray
    kinetic_energy: np.ndarray
    outside: int


def prepare_block(src: Source, pos, vel, inside_tol: float = 0.0) -> Prepared:
    """:class:`Prepared` of ``(F, n, d)`` snapshots in one kernel
    (:func:`granpost._kernels.snapshots.prepare_block`): the wrapped positions and the sums of
    the centre of mass in grain order, the periodic axes' caps (the part of a grain beyond
    ``x = L`` lies near 0, the part below 0 near ``L``), the kinetic energy, the walls' check
    (``max(R - x, x + R - L) > inside_tol R + 2 ε L``, ``ε`` the stored precision)."""
    F, n, d = pos.shape
    box = _floats(src.box)
    vel = np.ascontiguousarray(vel, np.float64)  # a run file's block is already: no copy
    out, lab, caps = np.empty((F, n, d)), np.empty((F, d)), np.empty((F, d))
    ke, beyond = np.empty(F), np.empty(F, np.bool_)
    _prepare_block(np.asarray(pos, np.float64), vel, box, np.asarray(src.periodic, np.bool_), _floats(src.radius),
                   _floats(src.mass), _floats(src.density), float(inside_tol), 2 * src.snapshot_eps * box, out, lab,
                   caps, ke, beyond)
    M = src.mass.sum()
    com = (lab + box * caps) / M
    return Prepared(out, vel, com, lab / M, ke, int(np.argmax(beyond)) if beyond.any() else -1)


def snapshot_block(plan: Plan, src: Source, grid: Grid, times, pos, vel, prepared: Prepared | None = None) -> Frame:
    """The fields of ``F`` snapshots, computed together, as one block :class:`Frame`.

    ``times`` has shape ``(F,)``, ``pos`` and ``vel`` ``(F, n, d)``; positions are wrapped
    into the box first (by :func:`prepare_block`, or given as ``prepared``).  Row ``f`` of each
    array is what :func:`snapshot_fields` gives for snapshot ``f``, to the bit;
    :func:`block_frames` cuts the block into its frames.
    """
    if prepared is None:
        prepared = prepare_block(src, pos, vel)
    pos, vel = prepared.pos, prepared.vel
    ov, vol = _volume_fields(plan, src, grid, pos, vel) if plan.volume_kernel else (None, None)
    point = _point_fields(plan, src, grid, pos, vel) if plan.point_kernel else None
    com = com_point = None
    if plan.fields:
        com, com_point = prepared.com, prepared.com_point
    return Frame(np.asarray(times, dtype=float).reshape(len(pos)), pos, vel, ov, vol, point, com, com_point)


def block_frames(block: Frame) -> list[Frame]:
    """The :class:`Frame` of each snapshot of a block (views of its arrays)."""
    F, n = block.pos.shape[:2]
    ov = block.overlaps
    frames = []
    for f in range(F):
        fr = Frame(float(block.t[f]), block.pos[f], block.vel[f],
                   None if ov is None else (ov if F == 1 else _snapshot_rows(ov, f, f + 1, n)),
                   _fields_at(block.volume, f), _fields_at(block.point, f))
        if block.com is not None:
            fr.com, fr.com_point = block.com[f], block.com_point[f]
        frames.append(fr)
    return frames


def _offset(ov: CellOverlaps, a: int, b: int, df: int, n: int) -> CellOverlaps:
    """Rows ``a:b`` of a block's overlaps, their grains moved ``df`` snapshots on."""
    return CellOverlaps(ov.grid, ov.particle[a:b] + df * n, ov.cell[a:b], ov.volume[a:b], ov.normal[a:b],
                        ov.moment[a:b])


def _snapshot_rows(ov: CellOverlaps, a: int, b: int, n: int) -> CellOverlaps:
    """The rows of snapshots ``a:b`` of a block's overlaps (``n`` grains per snapshot), their
    grains counted from snapshot ``a``."""
    r0, r1 = np.searchsorted(ov.particle, [a * n, b * n])
    return _offset(ov, r0, r1, -a, n)


def _fields_at(fields, index):
    """``fields`` (a leading snapshot axis) at ``index``: one snapshot (an int) or several (a slice)."""
    if fields is None:
        return None
    return type(fields)(**{k: (None if v is None else v[index]) for k, v in vars(fields).items()})


def block_slice(block: Frame, a: int, b: int) -> Frame:
    """Snapshots ``a:b`` of a block as a block (its overlaps' grains counted from snapshot ``a``)."""
    ov = None if block.overlaps is None else _snapshot_rows(block.overlaps, a, b, block.pos.shape[1])
    rows = slice(a, b)
    return Frame(block.t[rows], block.pos[rows], block.vel[rows], ov, _fields_at(block.volume, rows),
                 _fields_at(block.point, rows), None if block.com is None else block.com[a:b],
                 None if block.com_point is None else block.com_point[a:b])


def join_blocks(first: Frame, then: Frame) -> Frame:
    """Two blocks of consecutive snapshots (volume kernel) as one: ``then``'s grains follow
    ``first``'s."""
    F, n = first.pos.shape[:2]
    ov = None
    if first.overlaps is not None:
        o = then.overlaps
        ov = _offset(o, 0, len(o), F, n)
        ov = CellOverlaps(o.grid, *(np.concatenate([getattr(first.overlaps, k), getattr(ov, k)])
                                    for k in ("particle", "cell", "volume", "normal", "moment")))
    vol = None
    if first.volume is not None:
        vol = VolumeFields(**{k: (None if v is None else np.concatenate([v, getattr(then.volume, k)]))
                              for k, v in vars(first.volume).items()})
    return Frame(np.concatenate([first.t, then.t]), np.concatenate([first.pos, then.pos]),
                 np.concatenate([first.vel, then.vel]), ov, vol, None)


def as_replicas(block: Frame, nc: int) -> Frame:
    """A block (volume kernel, ``nc`` cells) as one frame of replicas, the form that
    :mod:`granpost.coarse.stack` reads: a time per replica, grains ``f n + i``, cells ``f nc + c``."""
    F, n, d = block.pos.shape
    ov = block.overlaps
    if ov is not None:
        ov = CellOverlaps(ov.grid, ov.particle, ov.cell + (ov.particle // n) * nc, ov.volume, ov.normal, ov.moment)
    vol = None
    if block.volume is not None:
        vol = VolumeFields(**{k: (None if v is None else v.reshape((-1,) + v.shape[2:]))
                              for k, v in vars(block.volume).items()})
    return Frame(block.t, block.pos.reshape(F * n, d), block.vel.reshape(F * n, d), ov, vol, None)


def snapshot_fields(plan: Plan, src: Source, grid: Grid, t: float, pos, vel) -> Frame:
    """The :class:`Frame` of one snapshot (positions wrapped into the box first)."""
    return block_frames(snapshot_block(plan, src, grid, np.array([t]), pos[None], vel[None]))[0]


def frame_variables(frame: Frame, plan: Plan, cell_volume: float) -> dict[str, np.ndarray]:
    """The per-snapshot variables written for one frame (registry names, flat cells), or for
    each snapshot of a block (:func:`snapshot_block`: a leading snapshot axis).  Every operation
    is elementwise, so a block's rows are its frames' values to the bit."""
    out = {}
    vol = frame.volume
    if vol is not None and vol.pressure_kinetic is not None:
        out["pressure_kinetic"] = vol.pressure_kinetic / cell_volume
        out["heat_flux_kinetic"] = vol.heat_flux_kinetic / cell_volume
        if plan.pressure and vol.lab_momentum_flux is not None:
            out["momentum_flux_kinetic_snapshot"] = vol.lab_momentum_flux / cell_volume
    if not plan.fields:
        return out
    for sfx in plan.suffixes:
        f = frame.kernel(sfx)
        out["mass" + sfx] = f.mass
        out["momentum" + sfx] = f.momentum
        out["kinetic_energy" + sfx] = f.kinetic_energy
        if f.potential_energy is not None:
            out["potential_energy" + sfx] = f.potential_energy
        out["number" + sfx] = f.number
        out["velocity" + sfx] = f.mean_velocity()
    out["center_of_mass"] = frame.com
    out["center_of_mass_point"] = frame.com_point
    return out
