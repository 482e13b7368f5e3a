"""Cell fields at one snapshot (docs/fields.md, "Variables"; docs/geometry.md for the cell integrals).

:func:`snapshot_fields` turns the positions and velocities of one snapshot into a
:class:`Frame`: per-cell totals with the volume (Heaviside) kernel, from the exact
cell integrals ``I_c``, ``H_c``, ``K_c`` of :mod:`granpost.geometry`, and with the
point (Dirac) kernel, plus the centre of mass.  What is computed is what the
:class:`~granpost.coarse.plan.Plan` asks for.  The balance, temperature and stress
modules read the :class:`Frame` and its :class:`CellFields`; nothing else does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import CellOverlaps, Grid, _grid_overlaps, wrap
from .plan import Plan
from .source import Source

__all__ = ["CellFields", "Frame", "snapshot_fields", "cell_sum", "cell_sums", "frame_variables"]


def cell_sum(cell: np.ndarray, weights: np.ndarray, n_cells: int) -> np.ndarray:
    """``Σ_k weights[k]`` over the rows ``k`` of each cell: shape ``(n_cells,)``."""
    return np.bincount(cell, weights=weights, minlength=n_cells)


def cell_sums(cell: np.ndarray, weights: np.ndarray, vectors: np.ndarray, n_cells: int) -> np.ndarray:
    """``Σ_k weights[k] vectors[k, a]`` per cell and component: shape ``(n_cells, d)``."""
    return np.stack([np.bincount(cell, weights=weights * vectors[:, a], minlength=n_cells)
                     for a in range(vectors.shape[1])], -1)


def cell_tensor(cell: np.ndarray, a: np.ndarray, b: np.ndarray, w: np.ndarray, n_cells: int) -> np.ndarray:
    """``Σ_k w[k] a[k, α] b[k, β]`` per cell: shape ``(n_cells, d, d)``."""
    d = a.shape[1]
    out = np.empty((n_cells, d, d))
    for al in range(d):
        for be in range(d):
            out[:, al, be] = np.bincount(cell, weights=w * a[:, al] * b[:, be], minlength=n_cells)
    return out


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

    @property
    def kinetic_energy(self) -> np.ndarray:
        """``K_c``, shape ``(nc,)``."""
        return self.ke_components.sum(-1)

    def mean_velocity(self) -> np.ndarray:
        """``V_c`` (2.35), 0 in an empty cell: shape ``(nc, d)``."""
        N = self.number
        Nk = np.where(N > 0, N, 1.0)
        return np.where((N > 0)[:, None], self.number_velocity / Nk[:, None], 0.0)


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


def _cap(dist, R, d):
    """Part of a particle beyond a plane at signed distance ``dist`` (≥ R: nothing)."""
    u = np.clip(dist / R, -1.0, 1.0)
    if d == 2:
        return R * R * (np.arccos(u) - u * np.sqrt(1 - u * u))
    return math.pi * R**3 * (1 - u) ** 2 * (2 + u) / 3.0


def kinetic_stress(ov: CellOverlaps, vel, delta, volume, nc):
    """Cell-integrated kinetic stress ``Σ δ C_α C_β I`` and heat flux ``Σ δ (C²/2) C I`` (3.15, 3.16).

    ``C_i = v_i - V_c`` with ``V_c`` the number-weighted cell mean (2.35) at this instant.
    """
    p = ov.particle
    nw = ov.volume / volume[p]
    N = cell_sum(ov.cell, nw, nc)
    V = cell_sums(ov.cell, nw, vel[p], nc)
    V = np.where((N > 0)[:, None], V / np.where(N > 0, N, 1.0)[:, None], 0.0)
    C = vel[p] - V[ov.cell]
    w = delta[p] * ov.volume
    P = cell_tensor(ov.cell, C, C, w, nc)
    c2 = 0.5 * np.einsum("ka,ka->k", C, C)
    Q = cell_sums(ov.cell, w * c2, C, nc)
    return P, Q


def _volume_fields(plan: Plan, src: Source, grid: Grid, pos, vel):
    d, nc, g = src.dimension, grid.n_cells, src.gravity
    what = ["volume"]
    if plan.euler:
        what.append("normal")
    if plan.potential_energy:
        what.append("moment")
    ov = _grid_overlaps(pos, src.radius, grid, what)
    delta = src.density
    p = ov.particle
    w = delta[p] * ov.volume
    v = vel[p]
    nw = ov.volume / src.volume[p]
    f = VolumeFields(mass=cell_sum(ov.cell, w, nc), momentum=cell_sums(ov.cell, w, v, nc),
                     ke_components=cell_sums(ov.cell, 0.5 * w, v**2, nc), number=cell_sum(ov.cell, nw, nc),
                     number_velocity=cell_sums(ov.cell, nw, v, nc))
    if plan.potential_energy:
        z = pos[p, d - 1]
        f.potential_energy = g * cell_sum(ov.cell, delta[p] * (z * ov.volume + ov.moment[:, d - 1]), nc)
    if plan.euler:
        vh = np.einsum("ka,ka->k", v, ov.normal)
        f.flux_mass = cell_sum(ov.cell, delta[p] * vh, nc)
        f.flux_momentum = np.stack([cell_sum(ov.cell, delta[p] * v[:, a] * vh, nc) for a in range(d)], -1)
        f.flux_energy = cell_sum(ov.cell, delta[p] * 0.5 * np.einsum("ka,ka->k", v, v) * vh, nc)
        if g:
            f.vz_mass = cell_sum(ov.cell, w * v[:, d - 1], nc)
    if plan.pressure or plan.heat_flux:
        f.pressure_kinetic, f.heat_flux_kinetic = kinetic_stress(ov, vel, delta, src.volume, nc)
        f.lab_momentum_flux = cell_tensor(ov.cell, v, v, w, nc)
        if plan.heat_flux:
            e = 0.5 * np.einsum("ka,ka->k", v, v)
            f.lab_energy_flux = cell_sums(ov.cell, w * e, v, nc)
    return ov, f


def _point_fields(plan: Plan, src: Source, grid: Grid, pos, vel) -> CellFields:
    d, nc, m = src.dimension, grid.n_cells, src.mass
    cell = grid.cell_of(pos)
    ones = np.ones(src.n)
    f = CellFields(mass=cell_sum(cell, m, nc), momentum=cell_sums(cell, m, vel, nc),
                   ke_components=cell_sums(cell, 0.5 * m, vel**2, nc), number=cell_sum(cell, ones, nc),
                   number_velocity=cell_sums(cell, ones, vel, nc))
    if src.gravity and plan.fields:
        f.potential_energy = src.gravity * cell_sum(cell, m * pos[:, d - 1], nc)
    return f


def _centre_of_mass(src: Source, pos):
    """Centre of mass with the point kernel (4.5) and the volume kernel (4.6)."""
    M = src.mass.sum()
    com_point = (src.mass[:, None] * pos).sum(0) / M
    com = (src.mass[:, None] * pos).sum(0)
    delta = src.density
    for ax in range(src.dimension):
        if src.periodic[ax]:
            L = src.box[ax]
            R = src.radius
            hi = _cap(L - pos[:, ax], R, src.dimension)  # the part beyond x = L lies near 0
            lo = _cap(pos[:, ax], R, src.dimension)  # the part below 0 lies near L
            com[ax] += L * (np.sum(delta * lo) - np.sum(delta * hi))
    return com / M, com_point


def snapshot_fields(plan: Plan, src: Source, grid: Grid, t: float, pos, vel) -> Frame:
    """The :class:`Frame` of one snapshot (positions wrapped into the box first)."""
    pos = wrap(pos, src.box, src.periodic)
    ov, vol = _volume_fields(plan, src, grid, pos, vel) if plan.volume_kernel else (None, None)
    point = _point_fields(plan, src, grid, pos, vel) if plan.point_kernel else None
    fr = Frame(t, pos, vel, ov, vol, point)
    if plan.fields:
        fr.com, fr.com_point = _centre_of_mass(src, pos)
    return fr


def frame_variables(frame: Frame, plan: Plan, cell_volume: float) -> dict[str, np.ndarray]:
    """The per-snapshot variables written for one frame (registry names, flat cells)."""
    out = {}
    vol = frame.volume
    if vol is not None and vol.pressure_kinetic is not None:
        out["pressure_kinetic"] = vol.pressure_kinetic / cell_volume
        out["heat_flux_kinetic"] = vol.heat_flux_kinetic / cell_volume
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
