"""From per-frame and per-interval arrays to xarray Datasets, and back together.

* :func:`chunk_dataset` builds the Dataset of a run of consecutive snapshots and the
  intervals they close, with the registry's dims and attributes;
* :func:`final_dataset` the time means (temperatures), the grid coordinates and the
  provenance attributes;
* :func:`combine` joins time chunks by each variable's declared aggregation
  (:attr:`granpost.coarse.registry.Variable.aggregate`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import xarray as xr

from .._version import __version__
from ..geometry import Grid
from . import registry
from .errors import CoarseGrainError
from .plan import Plan
from .source import Source
from .temperature import TemperatureSums, temperature_variables, temperatures

__all__ = ["ChunkRows", "chunk_dataset", "final_dataset", "grid_coords", "combine", "AXES"]

AXES = "xyz"
_COMP_DIMS = {0: (), 1: ("component",), 2: ("component", "component2")}


def cell_dims(d: int) -> tuple[str, ...]:
    """The cell dimensions of a ``d``-dimensional grid: ``("cell_x", "cell_y"[, "cell_z"])``."""
    return tuple(f"cell_{AXES[a]}" for a in range(d))


def grid_coords(grid: Grid) -> dict:
    """Cell centres, cell bounds and the component coordinates of ``grid``."""
    d = grid.dimension
    coords = {}
    length = registry.unit_string(0, 1, 0)
    for ax in range(d):
        name = f"cell_{AXES[ax]}"
        e = grid.edges(ax)
        coords[name] = (name, 0.5 * (e[1:] + e[:-1]),
                        {"units": length, "long_name": f"cell centre, {AXES[ax]}", "axis": AXES[ax].upper(),
                         "bounds": f"{name}_bounds"})
        coords[f"{name}_bounds"] = ((name, "bound"), np.stack([e[:-1], e[1:]], -1),
                                    {"units": length, "long_name": f"cell bounds, {AXES[ax]}"})
    coords["component"] = ("component", list(AXES[:d]), {"long_name": "vector component"})
    coords["component2"] = ("component2", list(AXES[:d]), {"long_name": "second tensor index"})
    return coords


def _variable(name: str, arr: np.ndarray, lead: str, n: int, grid: Grid):
    """``(dims, values, attrs)`` of a registry variable from its flat-cell array."""
    d = grid.dimension
    var, _, _ = registry.lookup(name)
    attrs = registry.attrs(name, d)
    cdims = cell_dims(d)
    if var.dims in ("system", "box"):
        return (lead,) + _COMP_DIMS[var.rank], arr, attrs
    if var.dims == "wall":
        ax = AXES.index(name[len("pressure_wall_")])
        return (lead,) + tuple(c for a, c in enumerate(cdims) if a != ax), arr, attrs
    tail = arr.shape[2:] if lead else arr.shape[1:]
    shape = ((n,) if lead else ()) + grid.shape + tail
    return ((lead,) if lead else ()) + cdims + _COMP_DIMS[len(tail)], arr.reshape(shape), attrs


class ChunkRows:
    """The rows of one time chunk's variables, gathered from the blocks that compute them.

    Each variable is one array of the chunk's ``n`` rows (snapshots or intervals, along its
    first axis).  A block whose rows are the whole chunk gives its own array (a view of it, not
    copied); otherwise the chunk's array is allocated at the first block's rows and each
    block's rows are copied in as they come, so that a block's arrays are free before the next
    block is computed and their memory serves it (:meth:`CoarseGrain.iter_chunks` lets them go).  Collected block by block and joined at the
    end (``np.concatenate``), the chunk held every block's arrays and then took as much fresh
    memory again for the joined copies: on our virtual machines fresh memory costs about 1 ms
    per megabyte to fault in, ten times what copying it costs (docs/fields.md, "Stop 41").
    The values are the same bits either way.

    Parameters
    ----------
    n : int
        The chunk's rows of each variable.
    """

    def __init__(self, n: int):
        self.n = int(n)
        self._arrays: dict[str, np.ndarray] = {}
        self._filled: dict[str, int] = {}

    def add(self, key: str, values: np.ndarray, a: int, b: int) -> None:
        """Rows ``a:b`` of a block's array ``values`` are the variable ``key``'s next rows."""
        m = b - a
        got = self._filled.get(key, 0)
        if got + m > self.n:
            raise ValueError(f"{key}: {got + m} rows given to a chunk of {self.n}")
        if key not in self._arrays:
            if m == self.n:
                self._arrays[key] = values[a:b]  # the whole chunk in one block: a view
                self._filled[key] = m
                return
            self._arrays[key] = np.empty((self.n,) + values.shape[1:], values.dtype)
        self._arrays[key][got : got + m] = values[a:b]
        self._filled[key] = got + m

    def arrays(self) -> dict[str, np.ndarray]:
        """Every variable's ``(n, ...)`` array, each given all of its rows."""
        short = [k for k, m in self._filled.items() if m != self.n]
        if short:
            raise ValueError(f"{short[0]}: {self._filled[short[0]]} of the chunk's {self.n} rows were given")
        return dict(self._arrays)


def chunk_dataset(grid: Grid, fields: ChunkRows, intervals_rows: ChunkRows | None, times, intervals,
                  first_interval: int) -> xr.Dataset:
    """The Dataset of consecutive snapshots (``time``) and the intervals they close (``interval``).

    ``fields``: the per-snapshot variables' rows, ``intervals_rows`` the per-interval ones
    (None without intervals), each a :class:`ChunkRows` of the chunk."""
    times = np.asarray(times)
    coords = {"time": ("time", times, {"units": "time", "long_name": "snapshot time", "axis": "T"})}
    data = {key: _variable(key, arr, "time", len(times), grid) for key, arr in fields.arrays().items()}
    if intervals_rows is not None:
        iv = np.asarray(intervals, float).reshape(-1, 2)
        coords["interval"] = ("interval", np.arange(first_interval, first_interval + len(iv)),
                              {"long_name": "interval between snapshots"})
        coords["interval_start"] = ("interval", iv[:, 0], {"units": "time", "long_name": "interval start"})
        coords["interval_end"] = ("interval", iv[:, 1], {"units": "time", "long_name": "interval end"})
        for key, arr in intervals_rows.arrays().items():
            data[key] = _variable(key, arr, "interval", len(iv), grid)
    return xr.Dataset(data, coords=coords)


def describe_selection(frames: Sequence[int]) -> str:
    """The ``snapshots`` attribute of a selection: ``"first:last+1"``."""
    return f"{frames[0]}:{frames[-1] + 1}"


def final_dataset(plan: Plan, src: Source, grid: Grid, sums: dict[str, TemperatureSums], frames: range,
                  kinetic_temperature: float) -> xr.Dataset:
    """Temperatures (time averages), grid coordinates and provenance attributes."""
    d = src.dimension
    mean_mass = float(src.mass.mean())
    data = {}
    for sfx, acc in sums.items():
        for name, arr in temperature_variables(acc, mean_mass, d).items():
            dims, values, attrs = _variable(name + sfx, arr, "", 0, grid)
            if name == "number_time_mean":
                attrs["snapshots"] = int(acc.count)
            data[name + sfx] = (dims, values, attrs)
    ds = xr.Dataset(data, coords=grid_coords(grid))
    ds.attrs.update({
        "Conventions": "CF-1.10",
        "title": f"granpost coarse-grained fields of {src.name}",
        "source": f"granpost {__version__}",
        "history": f"granpost {__version__} coarse_grain(cells={list(grid.shape)}, "
                   f"quantities={list(plan.quantities)}, estimator={plan.estimator!r}, kernel={plan.kernel!r})",
        "granpost_version": __version__,
        "scene": src.scene_yaml or src.name,
        "scene_name": src.name,
        "quantities": ",".join(plan.quantities),
        "quantities_added": "; ".join(f"{q}: {why}" for q, why in plan.added) if plan.added else "nothing",
        "estimator": plan.estimator if plan.balance else "none",
        "kernel": plan.kernel,
        "balance_kernel": "volume",
        "cells": list(grid.shape),
        "cell_size": grid.spacing.tolist(),
        "box": src.box.tolist(),
        "periodic": [int(p) for p in src.periodic],
        "dimension": d,
        "snapshots": describe_selection(frames),
        "mean_grain_mass": mean_mass,
        "grain_volume": float(src.volume.mean()),
        "grain_diameter": float(2 * src.radius.mean()),
        "box_volume": float(np.prod(src.box)),
        "particles": src.n,
        "kinetic_temperature": kinetic_temperature,
        "skipped": "; ".join(plan.skipped) if plan.skipped else "nothing",
        "units": "reduced: diameter D = 1, grain mass m = 1, k_B T_ref = 1",
    })
    return ds


def _aggregation(name: str) -> str:
    try:
        return registry.lookup(name)[0].aggregate
    except KeyError:
        return "static"


def combine(parts: Sequence[xr.Dataset], threads: int = 1) -> xr.Dataset:
    """Join the time chunks of one run (``coarse_grain(..., snapshots=slice(a, b))``).

    Chunks share their boundary snapshot (``slice(0, 101)``, ``slice(100, 201)``), so
    that every interval is in one chunk.  Each variable joins by its declared
    aggregation (:mod:`granpost.coarse.registry`): fields are concatenated along
    ``time`` (one copy of each shared snapshot), interval terms along ``interval``
    (renumbered), the temperatures recomputed from their summed accumulators, the
    mean numbers averaged weighted by snapshots, and the derived variables recomputed
    from the joined dataset.

    Parameters
    ----------
    parts : sequence of xarray.Dataset
        The chunks, in any order.
    threads : int
        Threads for the derived variables (:func:`granpost.coarse.derived.derived`).

    Returns
    -------
    xarray.Dataset
        The whole run, equal to coarse-graining it in one call.
    """
    from .derived import derived

    if not parts:
        raise CoarseGrainError("parts: nothing to combine")
    parts = sorted(parts, key=lambda p: float(p.time[0]) if "time" in p.dims else 0.0)
    first = parts[0]
    by = {}
    for v in first.data_vars:
        by.setdefault(_aggregation(v), []).append(v)
    out = []
    seen = -math.inf
    for p in parts:
        f = p[[v for v in by.get("time", []) if v in p]]
        if "time" in f.dims:
            out.append(f.isel(time=f.time.values > seen))
            seen = float(f.time.values[-1])
    ds = xr.concat(out, "time", data_vars="all", coords="minimal", compat="override") if out else xr.Dataset()
    bal = [p[[v for v in by.get("interval", []) if v in p]] for p in parts if "interval" in p.dims]
    if bal:
        b = xr.concat(bal, "interval", coords="minimal", compat="override")
        b = b.assign_coords(interval=np.arange(b.sizes["interval"]))
        ds = xr.merge([ds, b])
    for name, val in join_summaries(parts).items():
        ds[name] = val
    # grid coordinates (cell bounds, components) that the per-variable subsets dropped
    keep = {c: first.coords[c] for c in first.coords
            if c not in ds.coords and not ({"time", "interval"} & set(first.coords[c].dims))}
    ds = ds.assign_coords(keep)
    ds.attrs = dict(first.attrs)
    ds.attrs.update(join_attrs(parts))
    return derived(ds, threads=threads)


def join_summaries(parts: Sequence[xr.Dataset]) -> dict[str, xr.DataArray]:
    """The variables of time chunks ``parts`` (in time order) that join by summed accumulators
    (``recompute``: the temperatures and their sums) or by a mean weighted by snapshots.

    The sums run over the chunks' :class:`xarray.Variable` objects, which broadcast by
    dimension name without aligning coordinates (every chunk has the grid's): the same numpy
    operations in the same order as on the DataArrays, to the bit, at a tenth of their cost
    (xarray's alignment took 0.2 s of the thesis's long run in 40 chunks, in the serial tail
    after the last one)."""
    first = parts[0]
    by = {}
    for v in first.data_vars:
        by.setdefault(_aggregation(v), []).append(v)
    ds = {}
    d = int(first.attrs.get("dimension", first.sizes.get("component", 2)))
    m = float(first.attrs.get("mean_grain_mass", 1.0))

    def total(name):
        return sum(p[name].variable for p in parts)

    def array(name, var, named=True):
        ref = first[name]
        return xr.DataArray(var.transpose(*ref.dims), coords=ref.coords, attrs=ref.attrs, name=name if named else None)

    for tn in [v for v in by.get("recompute", []) if v.startswith("temperature_samples")]:
        sfx = tn[len("temperature_samples"):]
        vn = "velocity_time_mean" + sfx
        n = total(tn)
        ke = total("kinetic_temperature_sum" + sfx)
        t1 = total("t1_sum" + sfx)
        v = sum(p[vn].variable * p[tn].variable for p in parts) / xr.Variable(n.dims, np.where(n.values > 0, n.values, 1))
        v = v.transpose(*ke.dims)
        for name, arr in temperatures(n.values, ke.values, t1.values, v.values, m, d).items():
            if name + sfx in first:
                ds[name + sfx] = xr.DataArray(arr, dims=n.dims, attrs=first[name + sfx].attrs)
        for name, val in ((tn, n), ("kinetic_temperature_sum" + sfx, ke), ("t1_sum" + sfx, t1)):
            ds[name] = array(name, val)
        ds[vn] = array(vn, v, named=False)  # a product of two variables has no name
    for name in by.get("weighted_mean", []):
        cnt = [int(p[name].attrs.get("snapshots", 0)) for p in parts]
        ds[name] = array(name, sum(p[name].variable * c for p, c in zip(parts, cnt)) / max(sum(cnt), 1))
        ds[name].attrs = dict(first[name].attrs, snapshots=sum(cnt))
    return ds


def join_attrs(parts: Sequence[xr.Dataset]) -> dict:
    """The attributes of time chunks ``parts`` joined: the selections, and the mean kinetic
    temperature weighted by the snapshots each chunk counted (a chunk after the first does not
    count the snapshot it shares with the previous one)."""
    w = [p.attrs.get("kinetic_temperature_snapshots", p.sizes.get("time", 0)) for p in parts]
    return {"snapshots": ",".join(p.attrs.get("snapshots", "?") for p in parts),
            "kinetic_temperature": float(np.average([p.attrs["kinetic_temperature"] for p in parts], weights=w)),
            "kinetic_temperature_snapshots": int(sum(w))}
