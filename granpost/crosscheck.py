"""The soft-sphere cross-check: one scene run by the event-driven generator and by LAMMPS at
several contact times, compared row by row and as whole-box rates (docs/lammps.md).

:func:`crosscheck` reads the run files (the generator's, with its event log; LAMMPS's, with
its ``observables``) and returns one dataset over a ``source`` axis (the generator first, its
``contact_time`` 0: the hard-sphere limit, then LAMMPS by decreasing contact time) with, per
row of cells along the last axis, the number density, T1, T2 and the kinetic ``P_yy``, and
for the whole box the collision rate and the collisional ``P_yy``, each with its block error
(the standard error of the means of ``blocks`` consecutive time blocks), and each engine's
cost per simulated time unit. :func:`table` makes the report's table of it and
:func:`draw_crosscheck` its figure.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import xarray as xr

from .coarse import coarse_grain
from .io import open_run

__all__ = ["crosscheck", "table", "draw_crosscheck"]

_ROW_VARS = {
    "number_density": ("number density n", "sigma-d"),
    "T1": ("granular temperature T1 (fluctuations about the instantaneous cell mean)", "m sigma2 tau-2"),
    "T2": ("granular temperature T2 (<v^2> minus the squared time-mean velocity)", "m sigma2 tau-2"),
    "pressure_kinetic_yy": ("kinetic pressure P_yy (Σ δ C_y C_y I / A_c)", "m sigma-d+2 tau-2"),
}


def _blocks(n_snap: int, blocks: int) -> list[np.ndarray]:
    if n_snap < 2 * blocks:
        raise ValueError(f"blocks: {blocks} blocks need at least {2 * blocks} snapshots, the runs have {n_snap}")
    return [b for b in np.array_split(np.arange(n_snap), blocks)]


def _mean_err(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over the first axis (blocks) and its standard error."""
    b = values.shape[0]
    return values.mean(0), values.std(0, ddof=1) / math.sqrt(b)


def _rows(path, rows: int, parts: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Per block and row: n, T1, T2, kinetic P_yy (cells spanning the box along every other axis)."""
    run = open_run(path)
    d = run.dimension
    out = {k: [] for k in _ROW_VARS}
    cells = (1,) * (d - 1) + (rows,)
    ycoord = None
    for part in parts:
        ds = coarse_grain(path, cells, "fields,temperature,pressure", snapshots=slice(int(part[0]), int(part[-1]) + 1))
        last = ("cell_x", "cell_y", "cell_z")[d - 1]
        other = [c for c in ("cell_x", "cell_y", "cell_z")[:d] if c != last]
        ycoord = ds[last].values
        area = float(ds.attrs["box_volume"]) / rows  # each cell spans the box but along the last axis
        out["number_density"].append(ds.number_time_mean.mean(other).values / area)
        out["T1"].append(ds.T1.mean(other).values)
        out["T2"].append(ds.T2.mean(other).values)
        axis = "xyz"[d - 1]
        pk = ds.pressure_kinetic.sel(component=axis, component2=axis)
        out["pressure_kinetic_yy"].append(pk.mean(["time", *other]).values)
    res = {k: np.array(v) for k, v in out.items()}
    res["row"] = ycoord
    return res


def _ed_box(path, parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, dict]:
    """Per block: collisions per particle and unit time, and the collisional P_yy of the box,
    from the event log (each collision's m Δv_i,y (r_i - r_j)_y, as the engine's virial)."""
    run = open_run(path)
    sc = run.scene
    d = sc.dimension
    with h5py.File(path, "r") as f:
        ev = f["granpost/events"]
        if ev["time"].shape[0] == 0:
            raise ValueError(f"{path}: the generator's run has no event log (scene log_events: false); the "
                             "cross-check counts its collisions")
        t, j = ev["time"][:], ev["j"][:]
        pair = j >= 0
        t = t[pair]
        dv = (ev["velocity_i_after"][:, d - 1] - ev["velocity_i_before"][:, d - 1])[pair]
        dy = (ev["position_i"][:, d - 1] - ev["position_j"][:, d - 1])[pair]
        if sc.periodic[d - 1]:
            L = sc.box[d - 1]
            dy -= L * np.round(dy / L)
        times = f["particles/trajectory/position/time"][:]
        attrs = dict(f["granpost"].attrs)
    w = sc.mass * dv * dy
    rate, pyy = [], []
    for part in parts:
        t0, t1 = times[part[0]], times[part[-1]]
        sel = (t > t0) & (t <= t1)
        rate.append(2.0 * sel.sum() / (sc.count * (t1 - t0)))
        pyy.append(w[sel].sum() / (sc.box_volume * (t1 - t0)))
    return np.array(rate), np.array(pyy), attrs


def _lammps_box(path, parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, dict]:
    """Per block: collisions per particle and unit time (2 <pairs in contact> / (N t_c): a contact
    lasts t_c) and LAMMPS's collisional P_yy, from the interval means of the run file."""
    run = open_run(path)
    sc = run.scene
    d = sc.dimension
    with h5py.File(path, "r") as f:
        if "observables/contacts" not in f:
            raise ValueError(f"{path}: not a LAMMPS run of granpost.lammps (no observables/contacts)")
        contacts = f["observables/contacts/value"][:]
        virial = f["observables/collisional_pressure/value"][:, d - 1, d - 1]
        attrs = dict(f["granpost"].attrs)
    tc = float(attrs["contact_time"])
    rate, pyy = [], []
    for part in parts:
        k = part[part > 0]  # interval k ends at snapshot k; none ends at the first
        c, v = contacts[k], virial[k]
        rate.append(2.0 * np.nanmean(c) / (sc.count * tc))
        pyy.append(np.nanmean(v))
    return np.array(rate), np.array(pyy), attrs


def crosscheck(generator_run, lammps_runs, *, rows: int = 19, blocks: int = 8) -> xr.Dataset:
    """Compare a generator run with LAMMPS runs of the same scene and window.

    Parameters
    ----------
    generator_run : path
        The event-driven run (``granpost.simulate``), with its event log.
    lammps_runs : sequence of paths
        LAMMPS runs of the same scene (``granpost.lammps.run_lammps``), any contact times.
    rows : int
        Rows of cells along the last axis (each spans the box along the others).
    blocks : int
        Consecutive time blocks for the block errors.

    Returns
    -------
    xarray.Dataset
        Over ``source`` (generator first, then LAMMPS by decreasing contact time) and ``row``:
        see the module docstring; ``*_error`` the block errors.
    """
    ed = open_run(generator_run)
    sc = ed.scene
    lam = [open_run(p) for p in lammps_runs]
    for p, r in zip(lammps_runs, lam):
        if r.scene.with_updates({"log_events": True}) != sc.with_updates({"log_events": True}):
            raise ValueError(f"lammps_runs: {p} is a run of another scene or window than {generator_run}")
        if r.n_snapshots != ed.n_snapshots:
            raise ValueError(f"lammps_runs: {p} has {r.n_snapshots} snapshots, {generator_run} {ed.n_snapshots}")
    parts = _blocks(ed.n_snapshots, blocks)
    tcs = []
    for p in lammps_runs:
        with h5py.File(p, "r") as f:
            tcs.append(float(f["granpost"].attrs["contact_time"]))
    order = np.argsort(tcs)[::-1]
    paths = [generator_run] + [lammps_runs[i] for i in order]
    prof = [_rows(p, rows, parts) for p in paths]
    box = [_ed_box(generator_run, parts)] + [_lammps_box(lammps_runs[i], parts) for i in order]
    labels = ["generator (ED)"] + [f"LAMMPS t_c = {tcs[i]:g}" for i in order]
    contact = np.array([0.0] + [tcs[i] for i in order])
    data = {}
    for k, (long, unit) in _ROW_VARS.items():
        m, e = zip(*(_mean_err(p[k]) for p in prof))
        data[k] = (("source", "row"), np.array(m), {"long_name": long, "units": unit})
        data[f"{k}_error"] = (("source", "row"), np.array(e), {"long_name": f"block error of {k}", "units": unit})
    for k, idx, long, unit in (("collision_rate", 0, "collisions per particle and unit time", "tau-1"),
                               ("pressure_collisional_yy", 1, "collisional P_yy of the whole box", "m sigma-d+2 tau-2")):
        m, e = zip(*(_mean_err(b[idx]) for b in box))
        data[k] = (("source",), np.array(m), {"long_name": long, "units": unit})
        data[f"{k}_error"] = (("source",), np.array(e), {"long_name": f"block error of {k}", "units": unit})
    cost = np.array([float(b[2]["wall_time"]) / sc.end for b in box])
    data["cost_per_time"] = (("source",), cost, {"long_name": "wall-clock seconds per simulated time unit "
                                                 "(the whole run, equilibration included, one core)", "units": "s"})
    tau = 1.0 / float(data["collision_rate"][1][0])
    data["contact_time_over_tau"] = (("source",), contact / tau,
                                     {"long_name": "contact time over the generator's mean free time", "units": "1"})
    ds = xr.Dataset(data, coords={
        "source": ("source", labels),
        "contact_time": ("source", contact, {"long_name": "LAMMPS contact time (0: the generator, hard spheres)",
                                             "units": "tau"}),
        "row": ("row", prof[0]["row"], {"long_name": f"row centre along {'xyz'[sc.dimension - 1]}",
                                        "units": "sigma"})})
    ds.attrs.update(title=f"granpost cross-check of {sc.name}: event-driven against LAMMPS soft spheres",
                    scene=sc.to_yaml(), blocks=blocks, window=f"t in [{sc.equilibrate:g}, {sc.end:g}]",
                    mean_free_time=tau, units="reduced: diameter, grain mass, k_B T_ref")
    return ds


def table(ds: xr.Dataset):
    """The report's table: per source, the rows' mean relative deviation from the generator (and
    the combined block error it is to be read against), the whole-box rates and the cost."""
    import pandas as pd

    rows = []
    for s in range(ds.sizes["source"]):
        r = {"source": str(ds.source.values[s]), "t_c / tau": float(ds.contact_time_over_tau[s])}
        for k, short in (("number_density", "n"), ("T2", "T2"), ("pressure_kinetic_yy", "P_yy kin")):
            a, b = ds[k].values, ds[f"{k}_error"].values
            dev = np.abs(a[s] - a[0]) / a[0]
            err = np.hypot(b[s], b[0]) / a[0]
            r[f"{short} rows: mean |dev| %"] = 100 * float(dev.mean()) if s else 0.0
            r[f"{short} rows: combined error %"] = 100 * float(err.mean()) if s else 100 * float((b[0] / a[0]).mean())
        for k, short in (("collision_rate", "collision rate"), ("pressure_collisional_yy", "P_yy col")):
            v, e = float(ds[k][s]), float(ds[f"{k}_error"][s])
            r[short] = v
            r[f"{short} error"] = e
            r[f"{short} dev %"] = 100 * (v / float(ds[k][0]) - 1)
        r["s per time unit"] = float(ds.cost_per_time[s])
        rows.append(r)
    return pd.DataFrame(rows)


def draw_crosscheck(ds: xr.Dataset, png: str | Path) -> Path:
    """The cross-check figure: (a)-(c) row profiles of n, T1/T2 and the kinetic P_yy from both
    engines with block errors; (d), (e) collision rate and collisional P_yy against t_c / tau;
    (f) each engine's cost per time unit against its deviation from the t_c -> 0 limit."""
    from .figures.draw import _save, _subplots

    fig, axes = _subplots(2, 3, figsize=(12, 7))
    y = ds.row.values
    n_src = ds.sizes["source"]
    colours = ["k"] + [f"C{i}" for i in range(n_src - 1)]
    for ax, (k, lab, tag) in zip(axes[0], (("number_density", "n", "(a)"), ("T2", "T", "(b)"),
                                            ("pressure_kinetic_yy", "kinetic P_yy", "(c)"))):
        for s in range(n_src):
            style = dict(color=colours[s], lw=1.6 if s == 0 else 1.0, capsize=2)
            name = str(ds.source.values[s])
            ax.errorbar(y, ds[k][s], ds[f"{k}_error"][s], label=name + (" T2" if k == "T2" else ""), **style)
            if k == "T2":
                ax.plot(y, ds.T1[s], color=colours[s], ls=":", lw=1.0, label=name + " T1" if s in (0, n_src - 1)
                        else None)
        ax.set(xlabel="y (row centre)", ylabel=lab, title=f"{tag} {lab} per row")
    axes[0, 1].legend(fontsize=6)
    x = ds.contact_time_over_tau.values
    for ax, (k, lab, tag) in zip(axes[1, :2], (("collision_rate", "collisions per grain and unit time", "(d)"),
                                               ("pressure_collisional_yy", "collisional P_yy (box)", "(e)"))):
        v, e = ds[k].values, ds[f"{k}_error"].values
        ax.errorbar(x[1:], v[1:], e[1:], fmt="o", color="C0", capsize=2, label="LAMMPS")
        ax.errorbar([0.0], v[:1], e[:1], fmt="s", color="k", capsize=2, label="generator (t_c = 0)")
        if len(x) > 2:
            fit = np.polyfit(x[1:], v[1:], 1)
            xx = np.linspace(0, x[1:].max(), 20)
            ax.plot(xx, np.polyval(fit, xx), color="C0", lw=0.8, ls="--",
                    label=f"linear fit: {100 * fit[0] / fit[1]:+.0f} % x t_c/tau")
        ax.set(xlabel="t_c / tau", ylabel=lab, title=f"{tag} {lab.split(' (')[0]} against t_c")
        ax.legend(fontsize=7)
    ax = axes[1, 2]
    p, pe = ds.pressure_collisional_yy.values, ds.pressure_collisional_yy_error.values
    dev = np.abs(p / p[0] - 1)
    cost = ds.cost_per_time.values
    ax.errorbar(cost[1:], 100 * dev[1:], 100 * np.hypot(pe[1:], pe[0]) / p[0], fmt="o-", color="C0", capsize=2,
                label="LAMMPS, |P_yy - P_ED| / P_ED")
    ax.plot(cost[:1], 100 * pe[:1] / p[0], "s", color="k", label="generator: its block error")
    for s in range(1, n_src):
        ax.annotate(f"t_c = {float(ds.contact_time[s]):g}", (cost[s], 100 * dev[s]), fontsize=6,
                    xytext=(3, 3), textcoords="offset points")
    ax.set(xscale="log", xlabel="seconds per simulated time unit", ylabel="deviation from t_c -> 0 (%)",
           title="(f) run time against error")
    ax.legend(fontsize=7)
    caption = (f"Cross-check of {ds.attrs['window']}: the event-driven generator (hard grains, t_c = 0) against "
               "LAMMPS soft grains at several contact times t_c, from the same initial state; bars: block errors "
               f"({ds.attrs['blocks']} blocks). tau = {ds.attrs['mean_free_time']:.3g}, the generator's mean free time.")
    _save(fig, Path(png), ds, caption, "Cross-check: generator against LAMMPS")
    return Path(png)
