"""Coarse-grained fields, exact balance terms and temperatures (PHYSICS.md §1–§4).

:func:`coarse_grain` turns a run (snapshots + event log) into per-cell fields on a
regular grid, with each grain's mass, momentum and energy spread over its own
area/volume (the *volume* kernel, exact cell integrals from
:mod:`granpost.geometry`) or lumped at its centre (the *point* kernel).

Balance terms, on every interval ``[t_n, t_{n+1}]`` between snapshots and per cell:

* ``*_change``: the change of the cell total (``ΔM``, ``ΔP``, ``ΔK``);
* ``*_collision`` and ``*_wall``: every pair collision / wall event of the interval,
  ``Σ_k Σ_a δ_a Δx_a I_c(r_a(t_k))``;
* ``*_flux``: the advection through the cell walls, ``∫ Σ δ_i x_i (v_i · H_c) dt``;
* ``*_gravity``: the work/impulse of gravity on the cell's content.

Two estimators of the time integrals: ``euler`` (the thesis's: ``Δt`` times the
integrand at ``t_n``) and ``exact``: between events every grain flies freely and
``v · H_c = dI_c/dt``, so each flux is a sum over free-flight segments of exact
differences of ``I_c`` (the segment ends are the snapshot times and every event of
the grain, from the event log) and ``change − Σ terms`` is round-off.  Under
gravity the flights are parabolas; integrating by parts, ``∫ v dI = [v I] + g ẑ ∫ I dt``,
and ``∫ I dt`` (which the gravity term also needs) is a 3-point Gauss–Legendre sum on
each segment — it appears with opposite signs in the flux and gravity terms, so the
residual stays round-off while their split carries the quadrature error.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from . import __version__
from . import stress as _st
from .geometry import Grid, grid_overlaps
from .io import Run, h5open, open_run

QUANTITIES = ("fields", "balance", "temperature", "pressure", "heat_flux", "viscosity")
ESTIMATORS = ("exact", "euler", "both")
KERNELS = ("volume", "point", "both")
AXES = "xyz"

# reduced units: D = m = k_B T_ref = 1 (see docs/fields.md)
U_MASS = "grain_mass"
U_LEN = "diameter"
U_MOM = "grain_mass diameter time-1"
U_EN = "grain_mass diameter2 time-2"
U_VEL = "diameter time-1"
U_T = "grain_mass diameter2 time-2"  # k_B T

# Tolerances of the event-log consistency checks: the log and the snapshots come
# from the same double-precision flights, so they agree to round-off (1e-12 or so
# after a long flight); a genuinely inconsistent log is off by O(1).
_VEL_TOL = 1e-7
_POS_TOL = 1e-6


class CoarseGrainError(ValueError):
    """Bad input to :func:`coarse_grain` (the message names what is wrong)."""


class EventLogError(CoarseGrainError):
    """The event log does not match the snapshots."""


# ------------------------------------------------------------------- source
@dataclass
class _Source:
    """What coarse-graining needs from a trajectory, whatever its origin."""

    name: str
    dimension: int
    box: np.ndarray
    periodic: tuple[bool, ...]
    radius: np.ndarray
    mass: np.ndarray
    gravity: float
    walls: bool
    times: np.ndarray
    frame: object  # callable k -> (pos, vel)
    run: Run | None
    scene_yaml: str = ""

    @property
    def n(self) -> int:
        return int(self.radius.shape[0])

    @property
    def volume(self) -> np.ndarray:
        d = self.dimension
        return (math.pi * self.radius**2) if d == 2 else (4.0 / 3.0 * math.pi * self.radius**3)

    @property
    def density(self) -> np.ndarray:
        return self.mass / self.volume


def _from_run(run: Run) -> _Source:
    sc = run.scene
    d = sc.dimension
    with h5open(run.path) as f:
        times = f["particles/trajectory/position/time"][: run.n_snapshots]
        mass = f["granpost/particles/mass"][...]
        diameter = f["granpost/particles/diameter"][...]
    path = run.path

    def frame(k):
        with h5open(path) as f:
            pos = f["particles/trajectory/position/value"][k, :, :d]
            vel = f["particles/trajectory/velocity/value"][k, :, :d]
        return pos.astype(np.float64), vel.astype(np.float64)

    return _Source(
        name=sc.name, dimension=d, box=np.asarray(sc.box, float), periodic=tuple(sc.periodic),
        radius=0.5 * diameter, mass=mass, gravity=float(sc.gravity), walls=bool(sc.walls),
        times=np.asarray(times, float), frame=frame, run=run, scene_yaml=sc.to_yaml(),
    )


def _from_universe(u, dimension, box, periodic, diameter, mass, gravity) -> _Source:
    n = u.atoms.n_atoms
    traj = u.trajectory
    if not getattr(traj.ts, "has_velocities", False):
        raise CoarseGrainError("run: the trajectory has no velocities (fields need them); "
                               "write velocities to the dump (vx vy vz)")
    d = int(dimension) if dimension is not None else 3
    if d not in (2, 3):
        raise CoarseGrainError(f"dimension: must be 2 or 3, got {dimension!r}")
    if box is None:
        dims = traj.ts.dimensions
        if dims is None:
            raise CoarseGrainError("box: the trajectory has no box; pass box=(Lx, Ly[, Lz])")
        box = dims[:d]
    box = np.asarray(box, float)
    if box.shape != (d,) or not np.all(box > 0):
        raise CoarseGrainError(f"box: expected {d} positive lengths, got {box.tolist()}")
    periodic = tuple(periodic) if periodic is not None else (True,) * d
    if diameter is None:
        radii = getattr(u.atoms, "radii", None)
        if radii is None:
            raise CoarseGrainError("diameter: the trajectory carries no radii; pass diameter=")
        radius = np.asarray(radii, float)
    else:
        radius = np.full(n, 0.5 * float(diameter)) if np.ndim(diameter) == 0 else 0.5 * np.asarray(diameter, float)
    if mass is None:
        m = getattr(u.atoms, "masses", None)
        mass = np.asarray(m, float) if m is not None and np.all(np.asarray(m) > 0) else np.ones(n)
    else:
        mass = np.full(n, float(mass)) if np.ndim(mass) == 0 else np.asarray(mass, float)
    times = np.array([ts.time for ts in traj], float)

    def frame(k):
        ts = traj[k]
        return ts.positions[:, :d].astype(np.float64), ts.velocities[:, :d].astype(np.float64)

    return _Source(name=str(getattr(u, "filename", "universe")), dimension=d, box=box, periodic=periodic,
                   radius=radius, mass=mass, gravity=float(gravity), walls=not all(periodic),
                   times=times, frame=frame, run=None)


def _source(run, **kw) -> _Source:
    if isinstance(run, Run):
        return _from_run(run)
    if isinstance(run, (str, os.PathLike)):
        return _from_run(open_run(run))
    if hasattr(run, "trajectory") and hasattr(run, "atoms"):
        return _from_universe(run, **kw)
    raise CoarseGrainError(f"run: expected a run file path, granpost.open_run(...) or an MDAnalysis "
                           f"Universe, got {type(run).__name__}")


# ------------------------------------------------------------------- events
_EVENT_NAMES = ("time", "i", "j", "position_i", "position_j", "velocity_i_before", "velocity_i_after",
                "velocity_j_before", "velocity_j_after")


class _EventReader:
    """The events between two snapshots, read from the log in buffered chunks.

    The run file records, for every snapshot, how many events were logged before
    it (``/granpost/snapshot_events``), so the events of an interval are an exact
    index range even when an event falls at exactly a snapshot time.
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

    def _load(self, e0: int, e1: int) -> None:
        lo = max(e0 - 1, 0)  # one event before, to check the order across reads
        stop = min(self.total, max(e1, e0 + self.chunk))
        with h5open(self.path) as f:
            ev = f["granpost/events"]
            b = {k: ev[k][lo:stop] for k in _EVENT_NAMES}
        t = b["time"]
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
        """Events between snapshots ``k0`` and ``k1``."""
        e0, e1 = int(self.counts[k0]), int(self.counts[k1])
        if e1 > self.total:
            raise EventLogError(f"event log: snapshot {k1} follows {e1} events but the log holds {self.total} "
                                "(truncated log)")
        if self.buf is None or e0 < self.b0 or e1 > self.b1:
            self._load(e0, e1)
        return {k: v[e0 - self.b0 : e1 - self.b0] for k, v in self.buf.items()}


# ------------------------------------------------------------ per snapshot
def _cap(dist, R, d):
    """Part of a particle beyond a plane at signed distance ``dist`` (≥ R: nothing)."""
    u = np.clip(dist / R, -1.0, 1.0)
    if d == 2:
        return R * R * (np.arccos(u) - u * np.sqrt(1 - u * u))
    return math.pi * R**3 * (1 - u) ** 2 * (2 + u) / 3.0


@dataclass
class _Frame:
    t: float
    pos: np.ndarray
    vel: np.ndarray
    ov: object  # CellOverlaps or None
    f: dict  # cell fields (flat cells)


class _Engine:
    def __init__(self, src: _Source, grid: Grid, quantities, estimator, kernel):
        self.src, self.grid = src, grid
        self.d = src.dimension
        self.q = set(quantities)
        self.estimator, self.kernel = estimator, kernel
        self.volume_kernel = kernel in ("volume", "both") or "balance" in self.q
        self.point_kernel = kernel in ("point", "both")
        self.euler = "balance" in self.q and estimator in ("euler", "both")
        self.exact = "balance" in self.q and estimator in ("exact", "both")
        self.pressure = "pressure" in self.q
        self.heat = "heat_flux" in self.q
        self.collisional = (self.pressure or self.heat) and src.run is not None and src.run.scene.log_events
        self.eta_box = "viscosity" in self.q and all(src.periodic) and self.collisional
        self.volume_kernel = self.volume_kernel or self.pressure or self.heat
        self.gravity = src.gravity
        self.nc = grid.n_cells
        self.delta = src.density

    # fields at one snapshot -------------------------------------------------
    def frame(self, t, pos, vel) -> _Frame:
        src, d, nc = self.src, self.d, self.nc
        pos = _st.wrap(pos, src.box, src.periodic)
        f: dict[str, np.ndarray] = {}
        ov = None
        if self.volume_kernel:
            what = ["volume"]
            if self.euler:
                what.append("normal")
            if self.gravity and ("fields" in self.q or self.exact):
                what.append("moment")
            ov = grid_overlaps(pos, src.radius, self.grid, what=what)
            p = ov.particle
            w = self.delta[p] * ov.volume
            v = vel[p]
            bc = lambda x: np.bincount(ov.cell, weights=x, minlength=nc)  # noqa: E731
            f["mass"] = bc(w)
            f["momentum"] = np.stack([bc(w * v[:, a]) for a in range(d)], -1)
            f["ke_comp"] = np.stack([bc(0.5 * w * v[:, a] ** 2) for a in range(d)], -1)
            nw = ov.volume / src.volume[p]
            f["number"] = bc(nw)
            f["nv"] = np.stack([bc(nw * v[:, a]) for a in range(d)], -1)
            if self.gravity and ("fields" in self.q or self.exact):
                z = pos[p, d - 1]
                f["potential_energy"] = self.gravity * bc(self.delta[p] * (z * ov.volume + ov.moment[:, d - 1]))
            if self.euler:
                vh = np.einsum("ka,ka->k", v, ov.normal)
                f["flux_mass"] = bc(self.delta[p] * vh)
                f["flux_momentum"] = np.stack([bc(self.delta[p] * v[:, a] * vh) for a in range(d)], -1)
                f["flux_energy"] = bc(self.delta[p] * 0.5 * np.einsum("ka,ka->k", v, v) * vh)
                if self.gravity:
                    f["vz_mass"] = bc(w * v[:, d - 1])
        if (self.pressure or self.heat) and ov is not None:
            Pk, Qk, _ = _st.kinetic(ov, vel, self.delta, src.volume, nc, d)
            f["pressure_kinetic"] = Pk
            f["heat_flux_kinetic"] = Qk
            vv = vel[ov.particle]
            ww = self.delta[ov.particle] * ov.volume
            f["_lab_flux"] = _st._bincount_tensor(ov.cell, vv, vv, ww, nc)
            if self.heat:
                e = 0.5 * np.einsum("ka,ka->k", vv, vv)
                f["_lab_energy_flux"] = np.stack([np.bincount(ov.cell, weights=ww * e * vv[:, a], minlength=nc)
                                                  for a in range(d)], -1)
        if self.point_kernel:
            idx = np.floor((pos - np.asarray(self.grid.lo)) / self.grid.spacing).astype(np.int64)
            for ax in range(d):
                idx[:, ax] = np.clip(idx[:, ax], 0, self.grid.shape[ax] - 1)
            cell = np.ravel_multi_index(tuple(idx.T), self.grid.shape)
            m = src.mass
            bc = lambda x: np.bincount(cell, weights=x, minlength=nc)  # noqa: E731
            f["mass_point"] = bc(m)
            f["momentum_point"] = np.stack([bc(m * vel[:, a]) for a in range(d)], -1)
            f["ke_comp_point"] = np.stack([bc(0.5 * m * vel[:, a] ** 2) for a in range(d)], -1)
            f["number_point"] = bc(np.ones(src.n))
            f["nv_point"] = np.stack([bc(vel[:, a]) for a in range(d)], -1)
            if self.gravity and "fields" in self.q:
                f["potential_energy_point"] = self.gravity * bc(m * pos[:, d - 1])
        if "fields" in self.q:
            M = src.mass.sum()
            f["com_point"] = (src.mass[:, None] * pos).sum(0) / M
            com = (src.mass[:, None] * pos).sum(0)
            for ax in range(d):
                if src.periodic[ax]:
                    L = src.box[ax]
                    R = src.radius
                    hi = _cap(L - pos[:, ax], R, d)  # the part beyond x = L lies near 0
                    lo = _cap(pos[:, ax], R, d)  # the part below 0 lies near L
                    com[ax] += L * (np.sum(self.delta * lo) - np.sum(self.delta * hi))
            f["com"] = com / M
        return _Frame(t, pos, vel, ov, f)

    # balance over one interval ----------------------------------------------
    def interval(self, A: _Frame, B: _Frame, ev: dict) -> dict:
        src = self.src
        coll = _st.pair_collisions(ev, self.d, src.box, src.periodic, src.mass) if self.collisional else None
        rows = _participants(ev, self.d, coll, src.mass)
        out = self._balance(A, B, rows) if "balance" in self.q else {}
        if self.pressure or self.heat:
            out.update(self._stress(A, B, coll, rows))
        return out

    def _stress(self, A, B, coll, rows) -> dict:
        src, d, nc, grid = self.src, self.d, self.nc, self.grid
        dt = B.t - A.t
        Ac = grid.cell_volume
        out = {}
        if self.collisional:
            want = set()
            ov = None
            if self.pressure:
                want |= {"thesis", "ik", "ik_volume"}
                if rows["particle"].size:
                    ov = grid_overlaps(rows["position"], src.radius[rows["particle"]], grid, what="moment")
            if self.heat:
                want.add("heat")
            col = _st.collisional(coll, rows, ov, src, grid, A.f, want)
            if self.pressure:
                for name in ("thesis", "ik", "ik_volume"):
                    out[f"pressure_collisional_{name}"] = col[name] / (Ac * dt)
                    out[f"pressure_collisional_{name}_elastic"] = col[name + "_elastic"] / (Ac * dt)
                    out[f"pressure_collisional_{name}_inelastic"] = (col[name] - col[name + "_elastic"]) / (Ac * dt)
                # the elastic/inelastic split of the collision terms of the balances
                # (B.9/B.10, B.14/B.15): what an elastic collision would have given each grain
                mP = np.zeros((nc, d))
                mK = np.zeros(nc)
                if ov is not None and len(ov):
                    k = ov.particle
                    pair = rows["wall"][k] == 0
                    a = rows["particle"][k][pair]
                    w = self.delta[a] * ov.volume[pair]
                    dv_el = rows["dv_el"][k][pair]
                    vb = rows["vb"][k][pair]
                    ke_el = 0.5 * (np.einsum("ka,ka->k", vb + dv_el, vb + dv_el) - np.einsum("ka,ka->k", vb, vb))
                    for ax in range(d):
                        mP[:, ax] = np.bincount(ov.cell[pair], weights=w * dv_el[:, ax], minlength=nc)
                    mK = np.bincount(ov.cell[pair], weights=w * ke_el, minlength=nc)
                    dv = (rows["va"] - rows["vb"])[k][pair]
                    dk = 0.5 * (np.einsum("ka,ka->k", rows["va"][k][pair], rows["va"][k][pair])
                                - np.einsum("ka,ka->k", vb, vb))
                    mP_all = np.stack([np.bincount(ov.cell[pair], weights=w * dv[:, ax], minlength=nc)
                                       for ax in range(d)], -1)
                    mK_all = np.bincount(ov.cell[pair], weights=w * dk, minlength=nc)
                else:
                    mP_all, mK_all = mP.copy(), mK.copy()
                out["momentum_collision_elastic"] = mP
                out["momentum_collision_inelastic"] = mP_all - mP
                out["energy_collision_elastic"] = mK
                out["energy_collision_inelastic"] = mK_all - mK
                if src.walls:
                    for face, arr in _st.wall_pressure(rows, src, grid, src.mass, dt).items():
                        out[f"pressure_wall_{face}"] = arr
            if self.heat:
                out["heat_flux_collisional"] = col["heat_ik"] / (Ac * dt)
            if self.eta_box:
                prev_v, prev_t, prev_r, lv, lt, lr = _chain(A, B, rows, src, self.gravity)
                S = _st.flight_stress(A, B, rows, lt, lv, prev_t, prev_v, src.mass, self.gravity, d)
                S += np.einsum("ka,kb->ab", coll["dpi"], coll["rij"])
                out["box_stress_integral"] = S
                out["box_collisions"] = np.array(float(coll["i"].shape[0]))
        if self.pressure:
            out["pressure_kinetic_mean"] = 0.5 * (A.f["pressure_kinetic"] + B.f["pressure_kinetic"]) / Ac
        if self.pressure or self.heat:
            out["momentum_flux_kinetic"] = 0.5 * (A.f["_lab_flux"] + B.f["_lab_flux"]) / Ac
            out["mass_density_mean"] = 0.5 * (A.f["mass"] + B.f["mass"]) / Ac
            out["momentum_density_mean"] = 0.5 * (A.f["momentum"] + B.f["momentum"]) / Ac
        if self.heat:
            out["heat_flux_kinetic_mean"] = 0.5 * (A.f["heat_flux_kinetic"] + B.f["heat_flux_kinetic"]) / Ac
            out["energy_flux_kinetic"] = 0.5 * (A.f["_lab_energy_flux"] + B.f["_lab_energy_flux"]) / Ac
            out["kinetic_energy_density_mean"] = 0.5 * (A.f["ke_comp"].sum(-1) + B.f["ke_comp"].sum(-1)) / Ac
        return out

    def _balance(self, A: _Frame, B: _Frame, rows) -> dict:
        src, d, nc, g = self.src, self.d, self.nc, self.gravity
        dt = B.t - A.t
        out: dict[str, np.ndarray] = {}
        fa, fb = A.f, B.f
        KA = fa["ke_comp"].sum(-1)
        KB = fb["ke_comp"].sum(-1)
        out["mass_change"] = fb["mass"] - fa["mass"]
        out["momentum_change"] = fb["momentum"] - fa["momentum"]
        out["energy_change"] = KB - KA

        zero_v = np.zeros((nc, d))
        C_P, C_K, F_P, F_K = zero_v.copy(), np.zeros(nc), zero_v.copy(), np.zeros(nc)
        if rows["particle"].size:
            ov = grid_overlaps(rows["position"], src.radius[rows["particle"]], self.grid, what="volume")
            k = ov.particle
            a = rows["particle"][k]
            w = self.delta[a] * ov.volume
            dv = rows["va"][k] - rows["vb"][k]
            dk = 0.5 * (np.einsum("ka,ka->k", rows["va"][k], rows["va"][k]) - np.einsum("ka,ka->k", rows["vb"][k], rows["vb"][k]))
            pair = rows["wall"][k] == 0
            for mask, P_, K_ in ((pair, C_P, C_K), (~pair, F_P, F_K)):
                if np.any(mask):
                    for ax in range(d):
                        P_[:, ax] += np.bincount(ov.cell[mask], weights=(w * dv[:, ax])[mask], minlength=nc)
                    K_ += np.bincount(ov.cell[mask], weights=(w * dk)[mask], minlength=nc)
        else:
            ov = None
        out["momentum_collision"], out["energy_collision"] = C_P, C_K
        if src.walls:
            out["momentum_wall"], out["energy_wall"] = F_P, F_K

        if self.exact:
            self._exact(A, B, rows, ov, dt, out)
        if self.euler:
            suffix = "_euler" if self.estimator == "both" else ""
            out["mass_flux" + suffix] = dt * fa["flux_mass"]
            out["momentum_flux" + suffix] = dt * fa["flux_momentum"]
            out["energy_flux" + suffix] = dt * fa["flux_energy"]
            if g:
                gp = zero_v.copy()
                gp[:, d - 1] = -g * dt * fa["mass"]
                out["momentum_gravity" + suffix] = gp
                out["energy_gravity" + suffix] = -g * dt * fa["vz_mass"]
            self._residuals(out, suffix)
        if self.exact:
            self._residuals(out, "")
        return out

    def _residuals(self, out, suffix):
        names = ("mass", "momentum", "energy") + (("potential_energy",) if "potential_energy_change" in out and not suffix else ())
        for name in names:
            r = out[f"{name}_change"] - out[f"{name}_flux{suffix}"]
            if name == "potential_energy":
                r = r - out["potential_energy_gravity"]
            elif name != "mass":
                r = r - out[f"{name}_collision"]
                if f"{name}_wall" in out:
                    r = r - out[f"{name}_wall"]
                if f"{name}_gravity{suffix}" in out:
                    r = r - out[f"{name}_gravity{suffix}"]
            out[f"{name}_residual{suffix}"] = r

    def _exact(self, A: _Frame, B: _Frame, rows, ov, dt, out):
        """Flux terms as sums over free-flight segments of exact differences of I."""
        src, d, nc, g = self.src, self.d, self.nc, self.gravity
        n = src.n
        # the segment velocity entering each event row (the previous event's "after",
        # or the snapshot's), and the last one of each particle (for the end of the
        # interval); the log must chain: checked here
        prev_v, prev_t, prev_r, last_v, last_t, last_r = _chain(A, B, rows, src, g)
        delta = self.delta
        flux_P = np.zeros((nc, d))
        flux_K = np.zeros(nc)
        flux_M = np.zeros(nc)
        if ov is not None:
            k = ov.particle
            a = rows["particle"][k]
            w = delta[a] * ov.volume
            # a segment's ΔI contributes v_seg (I_end − I_start): at an event row the
            # segment ending there brings +v_in I, the one starting there −v_out I
            v_in = prev_v[k] - (g * (rows["time"][k] - prev_t[k]))[:, None] * _ez(d) if g else prev_v[k]
            v_out = rows["va"][k]
            ke_in = 0.5 * np.einsum("ka,ka->k", v_in, v_in)
            ke_out = 0.5 * np.einsum("ka,ka->k", v_out, v_out)
            for ax in range(d):
                flux_P[:, ax] += np.bincount(ov.cell, weights=w * (v_in[:, ax] - v_out[:, ax]), minlength=nc)
            flux_K += np.bincount(ov.cell, weights=w * (ke_in - ke_out), minlength=nc)
        # the ends of the interval: −v(t_n) I(t_n) for the first segment, +v_end I(t_{n+1})
        # for the last (v_end from the log's last velocity, carried to t_{n+1})
        oa, ob = A.ov, B.ov
        wa = delta[oa.particle] * oa.volume
        wb = delta[ob.particle] * ob.volume
        v_end = last_v - (g * (B.t - last_t))[:, None] * _ez(d) if g else last_v
        va_, vb_ = A.vel[oa.particle], v_end[ob.particle]
        flux_M += np.bincount(ob.cell, weights=wb, minlength=nc) - np.bincount(oa.cell, weights=wa, minlength=nc)
        for ax in range(d):
            flux_P[:, ax] += np.bincount(ob.cell, weights=wb * vb_[:, ax], minlength=nc) - np.bincount(
                oa.cell, weights=wa * va_[:, ax], minlength=nc)
        flux_K += np.bincount(ob.cell, weights=wb * 0.5 * np.einsum("ka,ka->k", vb_, vb_), minlength=nc) - np.bincount(
            oa.cell, weights=wa * 0.5 * np.einsum("ka,ka->k", va_, va_), minlength=nc)
        if g:
            # ∫ v dI = [v I] + g ẑ ∫ I dt and ∫ (v²/2) dI = [(v²/2) I] + g ∫ v_z I dt
            Q, Qz = self._gravity_quadrature(A, B, rows, prev_t, prev_r, prev_v)
            flux_P[:, d - 1] += g * Q
            flux_K += g * Qz
            gp = np.zeros((nc, d))
            gp[:, d - 1] = -g * Q
            out["momentum_gravity"] = gp
            out["energy_gravity"] = -g * Qz
            # potential energy U_c = g Σ δ (z I + K_z) depends on positions only, which are
            # continuous: the segment sum of [U] telescopes to ΔU, and the exchange with
            # the kinetic energy is +g ∫ Σ δ v_z I dt
            dU = B.f["potential_energy"] - A.f["potential_energy"]
            out["potential_energy_change"] = dU
            out["potential_energy_gravity"] = g * Qz
            out["potential_energy_flux"] = dU - g * Qz
        out["mass_flux"], out["momentum_flux"], out["energy_flux"] = flux_M, flux_P, flux_K

    def _gravity_quadrature(self, A, B, rows, prev_t, prev_r, prev_v):
        """``Σ_i δ_i ∫ I_c dt`` and ``Σ_i δ_i ∫ v_z I_c dt`` over every parabolic segment."""
        src, d, nc, g = self.src, self.d, self.nc, self.gravity
        # segments: (start time, start position, start velocity, end time, particle)
        seg_t0, seg_r0, seg_v0, seg_t1, seg_p = [], [], [], [], []
        if rows["particle"].size:
            seg_t0.append(prev_t)
            seg_r0.append(prev_r)
            seg_v0.append(prev_v)
            seg_t1.append(rows["time"])
            seg_p.append(rows["particle"])
        # the last segment of each particle, to t_{n+1}
        lt, lr, lv = _last(A, rows, src.n)
        seg_t0.append(lt)
        seg_r0.append(lr)
        seg_v0.append(lv)
        seg_t1.append(np.full(src.n, B.t))
        seg_p.append(np.arange(src.n))
        t0, r0, v0, t1, p = (np.concatenate(x) for x in (seg_t0, seg_r0, seg_v0, seg_t1, seg_p))
        nodes, weights = np.polynomial.legendre.leggauss(3)
        Q = np.zeros(nc)
        Qz = np.zeros(nc)
        h = t1 - t0
        for x, wq in zip(nodes, weights):
            s = 0.5 * (x + 1.0) * h
            r = r0 + v0 * s[:, None]
            r[:, d - 1] -= 0.5 * g * s * s
            vz = v0[:, d - 1] - g * s
            ov = grid_overlaps(_st.wrap(r, src.box, src.periodic), src.radius[p], self.grid, what="volume")
            k = ov.particle
            ww = 0.5 * wq * h[k] * self.delta[p[k]] * ov.volume
            Q += np.bincount(ov.cell, weights=ww, minlength=nc)
            Qz += np.bincount(ov.cell, weights=ww * vz[k], minlength=nc)
        return Q, Qz


def _ez(d):
    e = np.zeros(d)
    e[-1] = 1.0
    return e


def _participants(ev: dict, d: int, coll=None, mass=None) -> dict:
    """One row per particle taking part in an event, sorted by (particle, time).

    With the pair collisions ``coll`` (:func:`granpost.stress.pair_collisions`), also
    ``dv_el``: the velocity change an elastic collision would have given the grain
    (``2μ ((v_j - v_i)·e) e / m``; zero for wall events).
    """
    t, i, j = ev["time"], ev["i"].astype(np.int64), ev["j"].astype(np.int64)
    pair = j >= 0
    dvi_el = np.zeros((t.size, d))
    dvj_el = np.zeros((int(pair.sum()), d))
    if coll is not None and np.any(pair):
        dvi_el[pair] = coll["dpi_el"] / mass[coll["i"]][:, None]
        dvj_el = -coll["dpi_el"] / mass[coll["j"]][:, None]
    time = np.concatenate([t, t[pair]])
    particle = np.concatenate([i, j[pair]])
    position = np.concatenate([ev["position_i"], ev["position_j"][pair]]).reshape(-1, d)
    vb = np.concatenate([ev["velocity_i_before"], ev["velocity_j_before"][pair]]).reshape(-1, d)
    va = np.concatenate([ev["velocity_i_after"], ev["velocity_j_after"][pair]]).reshape(-1, d)
    wall = np.concatenate([np.where(pair, 0, -j), np.zeros(int(pair.sum()), np.int64)])
    dv_el = np.concatenate([dvi_el, dvj_el]).reshape(-1, d)
    # ties in time (a grain in two collisions at one instant) keep the log's order
    seq = np.concatenate([np.arange(t.size), np.nonzero(pair)[0]])
    order = np.lexsort((seq, time, particle))
    return dict(time=time[order], particle=particle[order], position=position[order],
                vb=vb[order], va=va[order], wall=wall[order], dv_el=dv_el[order])


def _chain(A, B, rows, src, g):
    """Previous segment of each event row and the last segment of each particle.

    Checks that the log chains with the snapshots: each event's velocity before
    equals the flight it ends, each position at contact lies on that flight, and
    the flights end at the next snapshot.
    """
    d = src.dimension
    n = src.n
    p = rows["particle"]
    first = np.ones(p.size, bool)
    first[1:] = p[1:] != p[:-1]
    prev_v = np.empty_like(rows["va"])
    prev_t = np.empty(p.size)
    prev_r = np.empty_like(rows["position"])
    prev_v[first] = A.vel[p[first]]
    prev_t[first] = A.t
    prev_r[first] = A.pos[p[first]]
    nf = ~first
    prev_v[nf] = rows["va"][np.nonzero(nf)[0] - 1]
    prev_t[nf] = rows["time"][np.nonzero(nf)[0] - 1]
    prev_r[nf] = rows["position"][np.nonzero(nf)[0] - 1]
    if p.size:
        s = rows["time"] - prev_t
        v_in = prev_v.copy()
        expect = prev_r + prev_v * s[:, None]
        if g:
            v_in[:, d - 1] -= g * s
            expect[:, d - 1] -= 0.5 * g * s * s
        _check(rows["vb"] - v_in, _VEL_TOL, rows, "velocity before the event differs from the flight that "
               "ends there", p)
        _check(_st.min_image(rows["position"] - expect, src.box, src.periodic), _POS_TOL, rows,
               "position at contact is not on the particle's flight", p)
    lt, lr, lv = _last(A, rows, n)
    s = B.t - lt
    v_end = lv.copy()
    expect = lr + lv * s[:, None]
    if g:
        v_end[:, d - 1] -= g * s
        expect[:, d - 1] -= 0.5 * g * s * s
    dv = np.abs(B.vel - v_end).max(axis=1)
    dr = np.abs(_st.min_image(B.pos - expect, src.box, src.periodic)).max(axis=1)
    if np.any(dv > _VEL_TOL * (1 + np.abs(B.vel).max())) or np.any(dr > _POS_TOL):
        bad = int(np.argmax(np.maximum(dv, dr)))
        raise EventLogError(
            f"event log does not match the snapshots: particle {bad} reaches t={B.t:g} with velocity "
            f"{v_end[bad].tolist()} at {expect[bad].tolist()}, but the snapshot has {B.vel[bad].tolist()} at "
            f"{B.pos[bad].tolist()} (events missing or truncated?)")
    return prev_v, prev_t, prev_r, lv, lt, lr


def _last(A, rows, n):
    """Start of each particle's last flight in the interval: (time, position, velocity)."""
    p = rows["particle"]
    lt = np.full(n, A.t)
    lr = A.pos.copy()
    lv = A.vel.copy()
    if p.size:
        last = np.ones(p.size, bool)
        last[:-1] = p[:-1] != p[1:]
        q = p[last]
        lt[q] = rows["time"][last]
        lr[q] = rows["position"][last]
        lv[q] = rows["va"][last]
    return lt, lr, lv


def _check(diff, tol, rows, what, p):
    err = np.abs(diff).max(axis=1)
    scale = 1.0 + np.abs(rows["va"]).max(axis=1)
    bad = err > tol * scale
    if np.any(bad):
        k = int(np.argmax(bad))
        raise EventLogError(f"event log does not match the snapshots: particle {p[k]} at t={rows['time'][k]:.12g}: "
                            f"{what} (off by {err[k]:.3g})")


# --------------------------------------------------------------- assembly
def _grid(src: _Source, cells) -> Grid:
    try:
        cells = tuple(int(c) for c in cells)
    except (TypeError, ValueError):
        raise CoarseGrainError(f"cells: expected {src.dimension} whole numbers, got {cells!r}") from None
    if len(cells) != src.dimension:
        raise CoarseGrainError(f"cells: the run is {src.dimension}-D, so give {src.dimension} counts "
                               f"(cell_{', cell_'.join(AXES[: src.dimension])}), got {len(cells)}: {cells}")
    for ax, c in enumerate(cells):
        if c < 1:
            raise CoarseGrainError(f"cells: axis {AXES[ax]} needs at least one cell, got {c}")
    return Grid.from_box(tuple(src.box), cells, src.periodic)


def _coords(grid: Grid, d: int) -> dict:
    coords = {}
    for ax in range(d):
        name = f"cell_{AXES[ax]}"
        e = grid.edges(ax)
        coords[name] = (name, 0.5 * (e[1:] + e[:-1]),
                        {"units": U_LEN, "long_name": f"cell centre, {AXES[ax]}", "axis": AXES[ax].upper(),
                         "bounds": f"{name}_bounds"})
        coords[f"{name}_bounds"] = ((name, "bound"), np.stack([e[:-1], e[1:]], -1),
                                    {"units": U_LEN, "long_name": f"cell bounds, {AXES[ax]}"})
    coords["component"] = ("component", list(AXES[:d]), {"long_name": "vector component"})
    coords["component2"] = ("component2", list(AXES[:d]), {"long_name": "second tensor index"})
    return coords


_COMP_DIMS = {0: (), 1: ("component",), 2: ("component", "component2")}
U_P = "P"  # pressure: force per length (2D) / area (3D), resolved by _units
U_Q = "grain_mass time-3"  # heat flux density in 2D: energy per time per length

_STRESS_META = {
    "pressure_collisional_thesis": ("collisional pressure tensor, thesis definition (3.10/6.39, first moment K)", "P"),
    "pressure_collisional_ik": ("collisional pressure tensor, line-of-centres (Irving-Kirkwood) segments", "P"),
    "pressure_collisional_ik_volume": ("collisional pressure tensor, line-of-centres with the Heaviside kernel", "P"),
    "pressure_kinetic_mean": ("kinetic pressure tensor (3.16, about the instantaneous cell mean), mean of the "
                              "interval's two snapshots", "P"),
    "momentum_flux_kinetic": ("kinetic momentum flux density Σ δ v v I / A_c (lab frame), mean of the interval's "
                              "two snapshots", "P"),
    "energy_flux_kinetic": ("kinetic energy flux density Σ δ (v²/2) v I / A_c (lab frame), mean of the "
                            "interval's two snapshots", "Q"),
    "kinetic_energy_density_mean": ("kinetic energy density of the cell, mean of the interval's two snapshots",
                                    "grain_mass diameter-d (d the dimension) diameter2 time-2"),
    "mass_density_mean": ("mass density of the cell, mean of the interval's two snapshots", "grain_mass diameter-d (d the dimension)"),
    "momentum_density_mean": ("momentum density of the cell, mean of the interval's two snapshots",
                              "grain_mass diameter-d diameter time-1"),
    "heat_flux_collisional": ("collisional heat flux density, line-of-centres segments", "Q"),
    "heat_flux_kinetic_mean": ("kinetic heat flux density, mean of the interval's two snapshots", "Q"),
    "momentum_collision_elastic": ("momentum given by pair collisions had they been elastic (B.5, B.12)", U_MOM),
    "momentum_collision_inelastic": ("inelastic part of the collision momentum (B.6, B.13)", U_MOM),
    "energy_collision_elastic": ("kinetic energy exchanged by pair collisions had they been elastic (B.9, B.14)", U_EN),
    "energy_collision_inelastic": ("local energy sink: inelastic part of the collision energy (B.10, B.15)", U_EN),
}
for _name in ("thesis", "ik", "ik_volume"):
    for _part, _what in (("elastic", "elastic part (B.5, B.16)"), ("inelastic", "inelastic part (B.6, B.17)")):
        _STRESS_META[f"pressure_collisional_{_name}_{_part}"] = (
            _STRESS_META[f"pressure_collisional_{_name}"][0] + ", " + _what, "P")

_FIELD_META = {
    "mass": ("mass in the cell", U_MASS),
    "momentum": ("momentum in the cell", U_MOM),
    "kinetic_energy": ("kinetic energy in the cell", U_EN),
    "potential_energy": ("gravitational potential energy in the cell", U_EN),
    "number": ("number of grains in the cell (sum of I/V)", "1"),
    "velocity": ("cell mean velocity (number weighted, eq. 2.35; 0 in an empty cell)", U_VEL),
    "pressure_kinetic": ("kinetic pressure tensor (3.16/6.40): Σ δ C C I / A_c", "P"),
    "heat_flux_kinetic": ("kinetic heat flux density (3.15): Σ δ (C²/2) C I / A_c", "Q"),
}
_BAL_META = {
    "mass_change": ("change of the cell mass over the interval", U_MASS),
    "mass_flux": ("mass advected into the cell over the interval", U_MASS),
    "mass_residual": ("mass change minus the sum of the terms", U_MASS),
    "momentum_change": ("change of the cell momentum over the interval", U_MOM),
    "momentum_collision": ("momentum given by pair collisions in the cell", U_MOM),
    "momentum_flux": ("momentum advected into the cell", U_MOM),
    "momentum_wall": ("momentum given by wall events in the cell", U_MOM),
    "momentum_gravity": ("impulse of gravity on the cell's content", U_MOM),
    "momentum_residual": ("momentum change minus the sum of the terms", U_MOM),
    "energy_change": ("change of the cell kinetic energy over the interval", U_EN),
    "energy_collision": ("kinetic energy change by pair collisions in the cell", U_EN),
    "energy_flux": ("kinetic energy advected into the cell", U_EN),
    "energy_wall": ("kinetic energy given by wall events in the cell", U_EN),
    "energy_gravity": ("work of gravity on the cell's content", U_EN),
    "energy_residual": ("kinetic energy change minus the sum of the terms", U_EN),
    "potential_energy_change": ("change of the cell potential energy over the interval", U_EN),
    "potential_energy_flux": ("potential energy advected into the cell", U_EN),
    "potential_energy_gravity": ("kinetic energy turned into potential energy in the cell", U_EN),
    "potential_energy_residual": ("potential energy change minus the sum of the terms", U_EN),
}


class _Accumulator:
    """Time averages for the temperatures (PHYSICS.md §4), mergeable across chunks."""

    def __init__(self, nc, d, suffixes):
        self.d = d
        self.s = {}
        for sfx in suffixes:
            self.s[sfx] = dict(n=np.zeros(nc), t1=np.zeros((nc, d)), ke=np.zeros((nc, d)), v=np.zeros((nc, d)),
                               nsum=np.zeros(nc), count=0)

    def add(self, f, sfx):
        N = f["number" + sfx]
        ok = N > 0
        Nk = np.where(ok, N, 1.0)
        M = f["mass" + sfx]
        P = f["momentum" + sfx]
        K2 = 2.0 * f["ke_comp" + sfx]  # Σ δ v_a² I per component
        V = f["nv" + sfx] / Nk[:, None]
        # Σ δ (v_a - V_a)² I = 2K_a - 2 V_a P_a + V_a² M, per grain
        c2 = (K2 - 2 * V * P + V * V * M[:, None]) / Nk[:, None]
        acc = self.s[sfx]
        acc["n"] += ok
        acc["nsum"] += N
        acc["count"] += 1
        acc["t1"] += np.where(ok[:, None], c2, 0.0)
        acc["ke"] += np.where(ok[:, None], K2 / Nk[:, None], 0.0)
        acc["v"] += np.where(ok[:, None], V, 0.0)


def _temperature_vars(acc: _Accumulator, shape, dims, d, mean_mass, sfx):
    a = acc.s[sfx]
    n = np.where(a["n"] > 0, a["n"], 1.0)
    t1 = a["t1"] / n[:, None]
    ke = a["ke"] / n[:, None]
    v = a["v"] / n[:, None]
    t2c = ke - mean_mass * v * v
    empty = a["n"] == 0
    out = {}
    tag = " (point kernel)" if sfx else ""

    def put(name, val, long):
        val = np.where(empty, np.nan, val)
        out[name + sfx] = (dims, val.reshape(shape), {"units": U_T, "long_name": long + tag})

    put("T1", t1.sum(-1) / d, "granular temperature T1: fluctuations about the instantaneous cell mean")
    put("T2", t2c.sum(-1) / d, "granular temperature T2: <v²> minus the squared time-mean velocity")
    if d == 3:
        put("T1_xy", t1[:, :2].sum(-1) / 2, "in-plane T1")
        put("T1_z", t1[:, 2], "vertical T1")
        put("T2_xy", t2c[:, :2].sum(-1) / 2, "in-plane T2")
        put("T2_z", t2c[:, 2], "vertical T2")
    out["number_time_mean" + sfx] = (dims, (a["nsum"] / max(a["count"], 1)).reshape(shape), {
        "units": "1", "long_name": "time mean of the number of grains in the cell" + tag,
        "snapshots": int(a["count"])})
    out["temperature_samples" + sfx] = (dims, a["n"].reshape(shape).astype(np.int64),
                                        {"units": "1", "long_name": "snapshots with the cell non-empty" + tag})
    out["velocity_time_mean" + sfx] = (dims + ("component",), v.reshape(shape + (d,)),
                                       {"units": U_VEL, "long_name": "time mean of the cell velocity" + tag})
    out["kinetic_temperature_sum" + sfx] = (dims + ("component",), a["ke"].reshape(shape + (d,)),
                                            {"units": U_T, "long_name": "sum over snapshots of 2K_a/N (merging)" + tag})
    out["t1_sum" + sfx] = (dims + ("component",), a["t1"].reshape(shape + (d,)),
                           {"units": U_T, "long_name": "sum over snapshots of the T1 numerator (merging)" + tag})
    return out


def _validate(quantities, estimator, kernel):
    if isinstance(quantities, str):
        quantities = [q.strip() for q in quantities.split(",") if q.strip()]
    quantities = list(quantities)
    for q in quantities:
        if q not in QUANTITIES:
            import difflib

            hint = difflib.get_close_matches(q, QUANTITIES, 1)
            raise CoarseGrainError(f"quantities: unknown quantity {q!r}"
                                   + (f" (did you mean {hint[0]!r}?)" if hint else "")
                                   + f"; choose from {', '.join(QUANTITIES)}")
    if not quantities:
        raise CoarseGrainError("quantities: ask for at least one of " + ", ".join(QUANTITIES))
    if estimator not in ESTIMATORS:
        raise CoarseGrainError(f"estimator: must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    if kernel not in KERNELS:
        raise CoarseGrainError(f"kernel: must be one of {', '.join(KERNELS)}, got {kernel!r}")
    return quantities


def _prepare(
    run,
    cells: Sequence[int],
    quantities: Iterable[str] | str = ("fields",),
    estimator: str = "exact",
    kernel: str = "volume",
    *,
    snapshots: slice | None = None,
    progress: bool = False,
    dimension: int | None = None,
    box: Sequence[float] | None = None,
    periodic: Sequence[bool] | None = None,
    diameter=None,
    mass=None,
    gravity: float = 0.0,
) -> _Context:
    """Validate the arguments and open the trajectory (see :func:`coarse_grain`)."""
    quantities = _validate(quantities, estimator, kernel)
    # what the derived quantities need: viscosity the stresses and temperatures, the
    # equation-of-state comparison of the pressure the temperatures and densities
    if "viscosity" in quantities and "pressure" not in quantities:
        quantities.append("pressure")
    if ("pressure" in quantities or "heat_flux" in quantities) and "temperature" not in quantities:
        quantities.append("temperature")
    src = _source(run, dimension=dimension, box=box, periodic=periodic, diameter=diameter, mass=mass,
                  gravity=gravity)
    grid = _grid(src, cells)
    d = src.dimension
    skipped = []
    if "balance" in quantities and src.run is None:
        raise CoarseGrainError("quantities: 'balance' needs the event log of a granpost run; this trajectory "
                               "has none (fields and temperature work without it)")
    if "balance" in quantities and not src.run.scene.log_events:
        raise CoarseGrainError("quantities: 'balance' needs the event log, but this run was made with "
                               "log_events: false")
    sel = snapshots if snapshots is not None else slice(None)
    if sel.step is not None and sel.step < 1:
        raise CoarseGrainError(f"snapshots: the step must be a positive whole number, got {sel.step}")
    frames = range(len(src.times))[sel]
    if len(frames) == 0:
        raise CoarseGrainError(f"snapshots: selects no snapshot of the {len(src.times)} in the run")
    for q in ("balance", "pressure", "heat_flux", "viscosity"):
        if q in quantities and len(frames) < 2:
            raise CoarseGrainError(f"snapshots: {q!r} needs at least two snapshots (one interval)")

    eng = _Engine(src, grid, quantities, estimator, kernel)
    sfx_list = ([""] if kernel in ("volume", "both") else []) + (["_point"] if kernel in ("point", "both") else [])
    shape = grid.shape
    cdims = tuple(f"cell_{AXES[a]}" for a in range(d))
    nc = grid.n_cells
    acc = _Accumulator(nc, d, sfx_list) if "temperature" in quantities else None
    mean_mass = float(src.mass.mean())

    reader = None
    has_log = src.run is not None and src.run.scene.log_events
    if ("pressure" in quantities or "heat_flux" in quantities) and not has_log:
        skipped.append("collisional pressure and heat flux, wall pressure, eta_box: the trajectory has no "
                       "event log (kinetic parts only)")
    if "balance" in quantities or (has_log and ("pressure" in quantities or "heat_flux" in quantities)):
        run_obj = src.run
        expected = None
        if run_obj.complete and "n_collisions" in run_obj.attrs:
            expected = int(run_obj.attrs["n_collisions"]) + int(run_obj.attrs.get("n_wall_events", 0))
        if expected is not None and expected != run_obj.n_events:
            raise EventLogError(f"event log: the run reports {expected} events but the file holds "
                                f"{run_obj.n_events} (truncated log)")
        reader = _EventReader(run_obj, src.n, d)

    ctx = _Context(src=src, grid=grid, eng=eng, quantities=quantities, sfx_list=sfx_list, acc=acc,
                   reader=reader, frames=frames, mean_mass=mean_mass, skipped=skipped,
                   estimator=estimator, kernel=kernel, progress=progress)
    return ctx


@dataclass
class _Context:
    src: _Source
    grid: Grid
    eng: _Engine
    quantities: list
    sfx_list: list
    acc: object
    reader: object
    frames: range
    mean_mass: float
    skipped: list
    estimator: str
    kernel: str
    progress: bool
    ke_sum: float = 0.0
    ke_count: int = 0

    @property
    def cdims(self):
        return tuple(f"cell_{AXES[a]}" for a in range(self.src.dimension))


def _chunks(ctx: _Context, chunk: int):
    """Yield Datasets of consecutive snapshots (fields) and the intervals they close (balance)."""
    src, eng, d = ctx.src, ctx.eng, ctx.src.dimension
    bar = None
    if ctx.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(ctx.frames), desc=f"coarse-grain {src.name}", unit="snapshot")
    field_series: dict[str, list] = {}
    bal_series: dict[str, list] = {}
    times, ivals = [], []
    n_interval = 0
    prev = None
    try:
        for k in ctx.frames:
            t = float(src.times[k])
            pos, vel = src.frame(k)
            if pos.shape != (src.n, d) or vel.shape != (src.n, d):
                raise CoarseGrainError(f"run: snapshot {k} has positions {pos.shape} / velocities {vel.shape}, "
                                       f"expected ({src.n}, {d})")
            if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
                raise CoarseGrainError(f"run: snapshot {k} (t={t:g}) has non-finite positions or velocities")
            fr = eng.frame(t, pos, vel)
            times.append(t)
            ctx.ke_sum += 0.5 * float(np.sum(src.mass[:, None] * vel * vel))
            ctx.ke_count += 1
            fr.f["_cell_volume"] = ctx.grid.cell_volume
            _collect_fields(field_series, fr.f, ctx.sfx_list if "fields" in ctx.quantities else [])
            # a chunk that starts after snapshot 0 shares its first snapshot with the
            # previous chunk, which already counted it in the time averages
            if ctx.acc is not None and not (k == ctx.frames[0] and k > 0):
                for sfx in ctx.sfx_list:
                    ctx.acc.add(fr.f, sfx)
            if ctx.reader is not None and prev is not None:
                ev = ctx.reader.interval(prev_k, k)
                b = eng.interval(prev, fr, ev)
                for key, val in b.items():
                    bal_series.setdefault(key, []).append(val)
                ivals.append((prev.t, t))
            prev = fr if ctx.reader is not None else None
            prev_k = k
            if bar is not None:
                bar.update(1)
            if len(times) >= chunk:
                yield _chunk_dataset(ctx, field_series, bal_series, times, ivals, n_interval)
                n_interval += len(ivals)
                field_series, bal_series, times, ivals = {}, {}, [], []
        if times or ivals:
            yield _chunk_dataset(ctx, field_series, bal_series, times, ivals, n_interval)
    finally:
        if bar is not None:
            bar.close()


def _units(u, d):
    if u == "P":  # force per unit length (2D) or area (3D)
        return "grain_mass time-2" if d == 2 else "grain_mass diameter-1 time-2"
    if u == "Q":  # energy per unit time and length (2D) or area (3D)
        return "grain_mass diameter time-3" if d == 2 else "grain_mass time-3"
    return u


def _chunk_dataset(ctx, field_series, bal_series, times, ivals, n0) -> xr.Dataset:
    shape, cdims = ctx.grid.shape, ctx.cdims
    times = np.asarray(times)
    coords = {"time": ("time", times, {"units": "time", "long_name": "snapshot time", "axis": "T"})}
    data = {}
    for key, seq in field_series.items():
        arr = np.stack(seq)
        if key.startswith("center_of_mass"):
            data[key] = (("time", "component"), arr, {
                "units": U_LEN, "long_name": "centre of mass of the system"
                + (" (point kernel, eq. 4.5)" if key.endswith("_point") else " (volume kernel, eq. 4.6)")})
            continue
        long, units = _FIELD_META[key.replace("_point", "")]
        tail = arr.shape[2:]
        data[key] = (("time",) + cdims + _COMP_DIMS[len(tail)], arr.reshape((len(times),) + shape + tail),
                     {"units": units, "long_name": long + (" (point kernel)" if key.endswith("_point") else "")})
    if ctx.reader is not None:
        iv = np.asarray(ivals, float).reshape(-1, 2)
        coords["interval"] = ("interval", np.arange(n0, n0 + len(iv)), {"long_name": "interval between snapshots"})
        coords["interval_start"] = ("interval", iv[:, 0], {"units": "time", "long_name": "interval start"})
        coords["interval_end"] = ("interval", iv[:, 1], {"units": "time", "long_name": "interval end"})
        for key, seq in bal_series.items():
            arr = np.stack(seq)
            if key.startswith("pressure_wall_"):
                face = key[len("pressure_wall_"):]
                ax = "xyz".index(face[0])
                tdims = tuple(c for a, c in enumerate(cdims) if a != ax)
                data[key] = (("interval",) + tdims, arr, {
                    "units": U_P, "long_name": f"pressure on the {face} wall: normal momentum delivered per unit "
                    "time and length/area, over each cell along the wall (8.9)"})
                continue
            if key == "box_collisions":
                data[key] = (("interval",), arr, {"units": "1", "long_name": "pair collisions in the interval"})
                continue
            if key == "box_stress_integral":
                data[key] = (("interval", "component", "component2"), arr, {
                    "units": U_MOM + " " + U_LEN, "long_name": "time integral over the interval of the box's total "
                    "stress times its volume (flights exact, collisions Δp_i r_ij)"})
                continue
            meta = _BAL_META.get(key.replace("_euler", "")) or _STRESS_META[key]
            long, units = meta
            if key.endswith("_euler"):
                long += " (Euler estimator)"
            tail = arr.shape[2:]
            data[key] = (("interval",) + cdims + _COMP_DIMS[len(tail)],
                         arr.reshape((len(iv),) + shape + tail), {"units": units, "long_name": long})
    d = ctx.src.dimension
    for key, (dims, arr, attrs) in data.items():
        attrs["units"] = _units(attrs["units"], d)
    return xr.Dataset(data, coords=coords)


def _final(ctx: _Context) -> xr.Dataset:
    """Temperatures (time averages), grid coordinates and provenance."""
    src, grid, d = ctx.src, ctx.grid, ctx.src.dimension
    data = {}
    if ctx.acc is not None:
        for sfx in ctx.sfx_list:
            data.update(_temperature_vars(ctx.acc, grid.shape, ctx.cdims, d, ctx.mean_mass, sfx))
    ds = xr.Dataset(data, coords=_coords(grid, d))
    skipped = list(ctx.skipped)
    if "balance" in ctx.quantities:
        if not src.walls:
            skipped.append("momentum_wall, energy_wall: the box has no walls")
        if not src.gravity:
            skipped.append("momentum_gravity, energy_gravity: the scene has no gravity")
        if src.gravity and ctx.estimator == "euler":
            skipped.append("potential_energy_*: the potential-energy balance needs the exact estimator")
    if "fields" in ctx.quantities and not src.gravity:
        skipped.append("potential_energy: the scene has no gravity")
    frames = ctx.frames
    ds.attrs.update({
        "Conventions": "CF-1.10",
        "title": f"granpost coarse-grained fields of {src.name}",
        "source": f"granpost {__version__}",
        "history": f"granpost {__version__} coarse_grain(cells={list(grid.shape)}, "
                   f"quantities={ctx.quantities}, estimator={ctx.estimator!r}, kernel={ctx.kernel!r})",
        "granpost_version": __version__,
        "scene": src.scene_yaml or src.name,
        "scene_name": src.name,
        "quantities": ",".join(ctx.quantities),
        "estimator": ctx.estimator if "balance" in ctx.quantities else "none",
        "kernel": ctx.kernel,
        "balance_kernel": "volume",
        "cells": list(grid.shape),
        "cell_size": grid.spacing.tolist(),
        "box": src.box.tolist(),
        "periodic": [int(p) for p in src.periodic],
        "dimension": d,
        "snapshots": f"{frames[0]}:{frames[-1] + 1}",
        "mean_grain_mass": ctx.mean_mass,
        "grain_volume": float(src.volume.mean()),
        "grain_diameter": float(2 * src.radius.mean()),
        "box_volume": float(np.prod(src.box)),
        "particles": src.n,
        "kinetic_temperature": 2.0 * ctx.ke_sum / max(ctx.ke_count, 1) / (d * src.n),
        "skipped": "; ".join(skipped) if skipped else "nothing",
        "units": "reduced: diameter D = 1, grain mass m = 1, k_B T_ref = 1",
    })
    return ds


def coarse_grain(run, cells, quantities=("fields",), estimator="exact", kernel="volume", **options) -> xr.Dataset:
    """Coarse-grain a run on a regular grid of ``cells`` (the whole result in memory).

    Parameters
    ----------
    run : path, :class:`granpost.io.Run` or MDAnalysis Universe
        A granpost run (snapshots and event log), or any trajectory with
        positions and velocities (``fields`` and ``temperature`` only; pass
        ``dimension``, ``diameter`` and, where the trajectory lacks them, ``box``,
        ``periodic``, ``mass``, ``gravity``).
    cells : (nx, ny[, nz])
        Cells per axis, covering the box.
    quantities : "fields", "balance", "temperature" (a list or a comma-separated string)
    estimator : "exact" (free-flight integration along the event log), "euler"
        (the thesis's) or "both" (the Euler flux and gravity terms then end in ``_euler``).
    kernel : "volume" (Heaviside, the thesis's), "point" (Dirac) or "both"
        (point twins suffixed ``_point``).  Balance terms use the volume kernel.
    snapshots : slice, optional
        Snapshot indices to coarse-grain: a time chunk of a long run, or with a
        step, every k-th snapshot (intervals then join the chosen snapshots and
        collect every event between them: the error-versus-Δt series).
        Let chunks overlap by one snapshot (``slice(0, 101)``, ``slice(100, 201)``)
        and join them with :func:`combine`; a chunk starting after snapshot 0
        leaves its first snapshot out of the temperatures' time averages (the
        previous chunk has it).
    progress : bool
        Show a progress bar.

    Returns
    -------
    xarray.Dataset
        Dims ``time``, ``interval`` (with ``interval_start``/``interval_end``),
        ``cell_x``, ``cell_y`` [, ``cell_z``], ``component``; see docs/fields.md.
        For runs too long for memory use :func:`coarse_grain_to_netcdf`.
    """
    ctx = _prepare(run, cells, quantities, estimator, kernel, **options)
    parts = list(_chunks(ctx, chunk=1 << 62))
    final = _final(ctx)
    ds = xr.merge(parts + [final], combine_attrs="override") if parts else final
    ds.attrs = dict(final.attrs)
    return derived(ds)


def coarse_grain_to_netcdf(run, out, cells, quantities=("fields",), estimator="exact", kernel="volume",
                           *, chunk: int = 256, **options) -> Path:
    """Coarse-grain and write ``out`` (netCDF4, compressed) in time chunks: bounded memory.

    The file is written under a temporary name and renamed when complete, so an
    interrupted call leaves no partial netCDF behind.  Arguments as
    :func:`coarse_grain`; ``chunk`` snapshots are held in memory at a time.
    """
    import netCDF4

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ctx = _prepare(run, cells, quantities, estimator, kernel, **options)
    fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".tmp", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        first = True
        for part in _chunks(ctx, chunk=max(int(chunk), 2)):
            if first:
                base = xr.merge([part, xr.Dataset(coords=_coords(ctx.grid, ctx.src.dimension))])
                unlimited = [dim for dim in ("time", "interval") if dim in base.dims]
                base.to_netcdf(tmp, engine="netcdf4", encoding=_encoding(base), unlimited_dims=unlimited)
                first = False
                continue
            with netCDF4.Dataset(tmp, "a") as nc:
                for dim in ("time", "interval"):
                    if dim not in part.dims:
                        continue
                    n0 = nc.dimensions[dim].size
                    m = part.sizes[dim]
                    for name, var in part.variables.items():
                        if var.dims and var.dims[0] == dim:
                            nc.variables[name][n0 : n0 + m] = var.values
        final = _final(ctx)
        attrs = dict(final.attrs)
        final = final.drop_vars([c for c in final.coords])
        if final.data_vars:
            final.to_netcdf(tmp, mode="a", engine="netcdf4", encoding=_encoding(final))
        with netCDF4.Dataset(tmp, "a") as nc:
            for k, v in attrs.items():
                nc.setncattr(k, v)
        with xr.open_dataset(tmp) as written:
            extra = derived(written.load(), only_new=True)
        if extra.data_vars:
            extra = extra.drop_vars([c for c in extra.coords if c in ("time", "interval", "interval_start",
                                                                       "interval_end") or c.startswith("cell_")
                                     or c.startswith("component")], errors="ignore")
            extra.to_netcdf(tmp, mode="a", engine="netcdf4", encoding=_encoding(extra))
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def _encoding(ds):
    enc = {}
    for name, var in ds.variables.items():
        if name in ds.coords:
            if var.dtype.kind == "f":
                enc[name] = {"_FillValue": None}
        elif var.dtype.kind in "fiu" and var.ndim >= 1:
            enc[name] = {"zlib": True, "complevel": 4, "shuffle": True}
    return enc


def combine(parts: Sequence[xr.Dataset]) -> xr.Dataset:
    """Join the time chunks of one run (``coarse_grain(..., snapshots=slice(a, b))``).

    Chunks share their boundary snapshot (``slice(0, 101)``, ``slice(100, 201)``), so
    that every interval is in one chunk: fields keep one copy, intervals are
    renumbered, and the temperatures are recombined from their per-chunk sums
    (a chunk that starts after snapshot 0 leaves its first snapshot to the
    previous chunk's time averages, so each snapshot counts once).
    """
    if not parts:
        raise CoarseGrainError("parts: nothing to combine")
    parts = sorted(parts, key=lambda p: float(p.time[0]) if "time" in p.dims else 0.0)
    fields = [p[[v for v in p.data_vars if "time" in p[v].dims]] for p in parts]
    out = []
    seen = -math.inf
    for f in fields:
        if "time" in f.dims:
            keep = f.time.values > seen
            out.append(f.isel(time=keep))
            seen = float(f.time.values[-1])
    ds = xr.concat(out, "time", data_vars="all", coords="minimal", compat="override") if out else xr.Dataset()
    bal = [p[[v for v in p.data_vars if "interval" in p[v].dims]] for p in parts if "interval" in p.dims]
    if bal:
        b = xr.concat(bal, "interval", coords="minimal", compat="override")
        b = b.assign_coords(interval=np.arange(b.sizes["interval"]))
        ds = xr.merge([ds, b])
    temp_names = [v for v in parts[0].data_vars if v.startswith("temperature_samples")]
    for tn in temp_names:
        sfx = tn[len("temperature_samples"):]
        n = sum(p[tn] for p in parts)
        ke = sum(p["kinetic_temperature_sum" + sfx] for p in parts)
        t1 = sum(p["t1_sum" + sfx] for p in parts)
        v = sum(p["velocity_time_mean" + sfx] * p[tn] for p in parts) / n.where(n > 0, 1)
        d = parts[0].sizes["component"]
        m = float(parts[0].attrs.get("mean_grain_mass", 1.0))
        nn = n.where(n > 0)
        t2c = ke / nn - m * v * v
        t1c = t1 / nn
        ds["T1" + sfx] = t1c.sum("component", skipna=False) / d
        ds["T2" + sfx] = t2c.sum("component", skipna=False) / d
        if d == 3:
            ds["T1_xy" + sfx] = t1c.isel(component=[0, 1]).sum("component", skipna=False) / 2
            ds["T1_z" + sfx] = t1c.isel(component=2)
            ds["T2_xy" + sfx] = t2c.isel(component=[0, 1]).sum("component", skipna=False) / 2
            ds["T2_z" + sfx] = t2c.isel(component=2)
        for name in ("T1", "T2", "T1_xy", "T1_z", "T2_xy", "T2_z"):
            if name + sfx in parts[0]:
                ds[name + sfx].attrs = parts[0][name + sfx].attrs
        cnt = [int(p["number_time_mean" + sfx].attrs.get("snapshots", 0)) for p in parts]
        ds["number_time_mean" + sfx] = sum(p["number_time_mean" + sfx] * c for p, c in zip(parts, cnt)) / max(sum(cnt), 1)
        ds["number_time_mean" + sfx].attrs = dict(parts[0]["number_time_mean" + sfx].attrs, snapshots=sum(cnt))
        ds[tn] = n
        ds["kinetic_temperature_sum" + sfx] = ke
        ds["t1_sum" + sfx] = t1
        ds["velocity_time_mean" + sfx] = v
        for name in (tn, "kinetic_temperature_sum" + sfx, "t1_sum" + sfx, "velocity_time_mean" + sfx):
            ds[name].attrs = parts[0][name].attrs
    # grid coordinates (cell bounds, components) that the per-variable subsets dropped
    keep = {c: parts[0].coords[c] for c in parts[0].coords
            if c not in ds.coords and not ({"time", "interval"} & set(parts[0].coords[c].dims))}
    ds = ds.assign_coords(keep)
    ds.attrs = dict(parts[0].attrs)
    ds.attrs["snapshots"] = ",".join(p.attrs.get("snapshots", "?") for p in parts)
    w = [p.sizes.get("time", 0) for p in parts]
    ds.attrs["kinetic_temperature"] = float(np.average([p.attrs["kinetic_temperature"] for p in parts], weights=w))
    return derived(ds)


def _collect_fields(series, f, sfx_list):
    for key in ("pressure_kinetic", "heat_flux_kinetic"):
        if key in f:
            series.setdefault(key, []).append(f[key] / f["_cell_volume"])
    if not sfx_list:
        return
    for sfx in sfx_list:
        N = f["number" + sfx]
        Nk = np.where(N > 0, N, 1.0)
        series.setdefault("mass" + sfx, []).append(f["mass" + sfx])
        series.setdefault("momentum" + sfx, []).append(f["momentum" + sfx])
        series.setdefault("kinetic_energy" + sfx, []).append(f["ke_comp" + sfx].sum(-1))
        if "potential_energy" + sfx in f:
            series.setdefault("potential_energy" + sfx, []).append(f["potential_energy" + sfx])
        series.setdefault("number" + sfx, []).append(N)
        series.setdefault("velocity" + sfx, []).append(np.where((N > 0)[:, None], f["nv" + sfx] / Nk[:, None], 0.0))
    series.setdefault("center_of_mass", []).append(f["com"])
    series.setdefault("center_of_mass_point", []).append(f["com_point"])


# ---------------------------------------------------------------- derived
def _diag(t, d):
    return sum(t.isel(component=a, component2=a) for a in range(d))


def _gradient(u, axis_dim, h, periodic):
    """Centred differences of ``u`` along a cell dimension (periodic: wrapped; else one-sided at the ends)."""
    if periodic:
        return (u.roll({axis_dim: -1}, roll_coords=False) - u.roll({axis_dim: 1}, roll_coords=False)) / (2 * h)
    ax = u.get_axis_num(axis_dim)
    if u.sizes[axis_dim] < 2:
        return xr.zeros_like(u)
    return u.copy(data=np.gradient(u.values, h, axis=ax))


def derived(ds: xr.Dataset, only_new: bool = False) -> xr.Dataset:
    """Totals, scalar pressures, the equation-of-state comparison and the viscosities (PHYSICS.md §5–§7).

    Computed from the per-interval stresses of a coarse-grained Dataset (also after
    :func:`combine`).  With ``only_new`` only the new variables are returned.
    """
    q = ds.attrs.get("quantities", "").split(",")
    d = int(ds.attrs.get("dimension", 2))
    cdims = [f"cell_{AXES[a]}" for a in range(d)]
    h = [float(x) for x in np.atleast_1d(ds.attrs.get("cell_size", [1.0] * d))]
    Ac = float(np.prod(h))
    periodic = [bool(p) for p in np.atleast_1d(ds.attrs.get("periodic", [0] * d))]
    m = float(ds.attrs.get("mean_grain_mass", 1.0))
    Vg = float(ds.attrs.get("grain_volume", math.pi / 4))
    D = float(ds.attrs.get("grain_diameter", 1.0))
    P_units = _units("P", d)
    out = {}
    if "pressure_kinetic_mean" in ds:
        out["p_kinetic"] = (_diag(ds["pressure_kinetic_mean"], d) / d).assign_attrs(
            units=P_units, long_name="scalar kinetic pressure Tr(P_kin)/d")
        n = ds["number_time_mean"] / Ac if "number_time_mean" in ds else None
        if n is not None:
            phi = n * Vg
            ref = _st.henderson(phi) if d == 2 else _st.carnahan_starling(phi)
            out["eos_reference"] = ref.assign_attrs(units="1", long_name=(
                "Henderson H(phi)" if d == 2 else "Carnahan-Starling") + " at the cell's mean packing fraction")
        # the kinetic stress about the time-mean flow U of each cell, the one a pressure gauge
        # (and the equation of state) sees: <Σ δ (v - U)(v - U) I>/A_c
        if "momentum_flux_kinetic" in ds and "velocity_time_mean" in ds:
            U = ds["velocity_time_mean"]
            U2 = U.rename(component="component2")
            g = ds["momentum_density_mean"]
            g2 = g.rename(component="component2")
            kin = ds["momentum_flux_kinetic"] - U * g2 - g * U2 + ds["mass_density_mean"] * U * U2
            out["pressure_kinetic_flow"] = kin.transpose(*ds["momentum_flux_kinetic"].dims).assign_attrs(
                units=P_units, long_name="kinetic pressure tensor about the cell's time-mean velocity")
        else:
            kin = ds["pressure_kinetic_mean"]
        for name in ("thesis", "ik", "ik_volume"):
            key = f"pressure_collisional_{name}"
            if key not in ds:
                continue
            tot = kin + ds[key]
            out[f"pressure_total_{name}"] = tot.assign_attrs(units=P_units, long_name=(
                f"kinetic (about the time-mean flow) + collisional ({name}) pressure tensor"))
            p = _diag(tot, d) / d
            out[f"p_{name}"] = p.assign_attrs(units=P_units, long_name=f"scalar pressure Tr(P)/d, collisional part {name}")
            if n is not None and "T2" in ds:
                # p/(n T) = 1 + p_col/(n T): the kinetic part of the equation of state is n T2,
                # the kinetic pressure about the time-mean flow (the thesis's P_kin, 3.16, is
                # taken about the instantaneous cell mean and is n T1 on average)
                pc = _diag(ds[key], d).mean("interval") / d
                eos = 1.0 + pc / (n * ds["T2"])
                out[f"eos_{name}"] = eos.assign_attrs(units="1", long_name=(
                    f"p/(n T2) = 1 + p_col/(n T2) per cell, collisional part {name} (fig. 4.27)"))
    if "energy_flux_kinetic" in ds and "velocity_time_mean" in ds:
        # the kinetic heat flux about the cell's time-mean velocity U:
        # Σ δ (|v-U|²/2)(v-U) I = E3 - K U - S·U + (U·P) U + (U²/2) P - (U²/2) M U
        U = ds["velocity_time_mean"]
        S = ds["momentum_flux_kinetic"]
        SU = (S * U.rename(component="component2")).sum("component2")
        P = ds["momentum_density_mean"]
        UP = (U * P).sum("component")
        U2 = (U * U).sum("component")
        K = ds["kinetic_energy_density_mean"]
        M = ds["mass_density_mean"]
        qk = ds["energy_flux_kinetic"] - K * U - SU + UP * U + 0.5 * U2 * P - 0.5 * U2 * M * U
        out["heat_flux_kinetic_flow"] = qk.transpose(*ds["energy_flux_kinetic"].dims).assign_attrs(
            units=_units("Q", d), long_name="kinetic heat flux density about the cell's time-mean velocity")
        if "heat_flux_collisional" in ds:
            out["heat_flux_total"] = (out["heat_flux_kinetic_flow"] + ds["heat_flux_collisional"]).assign_attrs(
                units=_units("Q", d), long_name="kinetic (about the time-mean flow) + collisional heat flux density")
    if "viscosity" in q and "velocity_time_mean" in ds:
        u = ds["velocity_time_mean"]
        grad = {}
        for a in range(2):
            for b in range(2):
                grad[a, b] = _gradient(u.isel(component=a), cdims[b], h[b], periodic[b])  # d u_a / d x_b
        T = ds["T2"]
        dt = float((ds["interval_end"] - ds["interval_start"]).mean()) if "interval_end" in ds else 1.0
        eta_units = "grain_mass time-1" if d == 2 else "grain_mass diameter-1 time-1"
        for name in ("thesis", "ik"):
            key = f"pressure_total_{name}"
            tot = out.get(key, ds.get(key))
            if tot is None:
                continue
            Pm = tot.mean("interval")
            pxx, pyy = Pm.isel(component=0, component2=0), Pm.isel(component=1, component2=1)
            pxy = Pm.isel(component=0, component2=1) + Pm.isel(component=1, component2=0)
            out[f"eta_d1_{name}"] = ((pxx - pyy) / (2 * (grad[1, 1] - grad[0, 0]))).assign_attrs(
                units=eta_units, long_name=f"shear viscosity eta_D1 (3.23), {name} stress")
            out[f"eta_d2_{name}"] = (-pxy / (2 * (grad[0, 1] + grad[1, 0]))).assign_attrs(
                units=eta_units, long_name=f"shear viscosity eta_D2 (3.24), {name} stress")
            series = 0.5 * (tot.isel(component=0, component2=1) + tot.isel(component=1, component2=0))
            x = series.transpose("interval", *cdims).values
            for est, fn, half in (("unbiased", _st.autocorr_thesis_unbiased, False),
                                  ("biased", _st.autocorr_thesis_biased, False),
                                  ("covariance", _st.autocov_fft, True)):
                gk = _st.green_kubo(fn(x), dt, kappa=0.5, half_first=half)
                eta = Ac / T.transpose(*cdims).values * gk
                long = {"unbiased": "Green-Kubo, thesis's 'unbiased' correlation (3.27)",
                        "biased": "Green-Kubo, thesis's 'biased' normalised correlation (3.28)",
                        "covariance": "Green-Kubo, mean-subtracted covariance (FFT), half weight at lag 0"}[est]
                out[f"eta_gk_{est}_{name}"] = xr.DataArray(eta, dims=cdims, attrs={
                    "units": eta_units if est != "biased" else "grain_mass diameter2 time-1 (normalised C)",
                    "long_name": f"shear viscosity per cell, {long}, {name} stress, kappa = 0.5"})
        if d == 2:
            out["eta_theory"] = (1.0 / (2.0 * D) * np.sqrt(m * T / math.pi)).assign_attrs(
                units=eta_units, long_name="dilute hard-disc viscosity (1/(2D)) sqrt(m T/pi) (4.21)")
        if "box_stress_integral" in ds and all(periodic):
            A = ds["box_stress_integral"].values
            Tk = float(ds.attrs["kinetic_temperature"])
            n_part = int(ds.attrs["particles"])
            n_coll = float(ds["box_collisions"].sum())
            tau = n_part * dt * A.shape[0] / max(2.0 * n_coll, 1.0)  # mean free time
            window = (5.0 * tau, 20.0 * tau)
            eta, lags, eta_t = _st.einstein_helfand(A, dt, float(ds.attrs["box_volume"]), Tk, window=window)
            out["eta_box"] = xr.DataArray(eta, attrs={"units": eta_units, "long_name": (
                "shear viscosity of the periodic box, Einstein-Helfand from the exactly integrated stress, "
                "slope of the mean square integrated stress over lags of 5-20 mean free times"), "mean_free_time": tau,
                "lag_window": list(window)})
            out["helfand_msd"] = xr.DataArray(eta_t, dims=("lag",), coords={"lag": ("lag", lags, {"units": "time", "long_name": "lag"})},
                                              attrs={"units": eta_units + " time", "long_name": "Einstein-Helfand <dG^2>/(2 V T)"})
    new = xr.Dataset(out)
    if only_new:
        return new
    # recomputed from the (possibly combined) inputs: the new values replace old ones
    stale = [v for v in list(new.data_vars) + list(new.coords) if v in ds.variables and v not in ds.dims]
    return xr.merge([ds.drop_vars(stale), new], combine_attrs="override")


# ------------------------------------------------------------------ error
def error_measures(a: xr.DataArray, b: xr.DataArray, dim: str = "interval") -> xr.Dataset:
    """The thesis's error measures between two series (4.7–4.9), per cell and averaged.

    ``Er = mean|A − B|``, ``Er2 = mean(|A| − |B|)`` (its sign says which side is
    smaller), ``ECM = sqrt(mean((A − B)²))``, the means over ``dim``; the
    ``*_mean`` variables average them over every other dimension (the cells).
    """
    if dim not in a.dims or dim not in b.dims:
        raise CoarseGrainError(f"dim: both series need the dimension {dim!r} (they have {a.dims} and {b.dims})")
    er = np.abs(a - b).mean(dim)
    er2 = (np.abs(a) - np.abs(b)).mean(dim)
    ecm = np.sqrt(((a - b) ** 2).mean(dim))
    units = a.attrs.get("units", "")
    ds = xr.Dataset({"Er": er, "Er2": er2, "ECM": ecm})
    for k in list(ds.data_vars):
        ds[f"{k}_mean"] = ds[k].mean()
    for k, long in (("Er", "mean absolute difference (4.7)"), ("Er2", "mean difference of magnitudes (4.8)"),
                    ("ECM", "root mean square difference (4.9)")):
        ds[k].attrs.update(units=units, long_name=long)
        ds[f"{k}_mean"].attrs.update(units=units, long_name=long + ", averaged over cells")
    return ds


# ------------------------------------------------------------------ output
def to_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` compressed (netCDF4, zlib) via a temporary file and rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=_encoding(ds))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
