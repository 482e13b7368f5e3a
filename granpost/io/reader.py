"""Reading run files: snapshots and events as lazy xarray Datasets, MDAnalysis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
import yaml
from xarray.backends import BackendArray
from xarray.core import indexing

from ..scene import SceneError, Scene
from .common import EVENT_FIELDS, _EVENT_ATTRS, _VECTOR_FIELDS, RunFileError, h5open

# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------
class _H5Array(BackendArray):
    """Lazily indexed view of an HDF5 dataset; ``trim`` keeps the first components
    of the last axis (2D runs are stored padded to 3 components)."""

    def __init__(self, path, name, trim=None, length=None):
        self.path = path
        self.name = name
        with h5open(path) as f:
            ds = f[name]
            shape = ds.shape
            self.dtype = ds.dtype
        if length is not None:
            shape = (min(length, shape[0]),) + shape[1:]
        self.shape = shape[:-1] + (trim,) if trim else shape

    def __getitem__(self, key):
        return indexing.explicit_indexing_adapter(
            key, self.shape, indexing.IndexingSupport.OUTER_1VECTOR, self._raw)

    def _raw(self, key):
        key = tuple(key) + (slice(None),) * (len(self.shape) - len(tuple(key)))
        # bound every slice by the presented shape (the file may hold more components)
        key = tuple(slice(*k.indices(n)) if isinstance(k, slice) else k
                    for k, n in zip(key, self.shape))
        with h5open(self.path) as f:
            return np.asarray(f[self.name][key])


def _lazy(path, name, dims, trim=None, attrs=None, length=None):
    arr = indexing.LazilyIndexedArray(_H5Array(path, name, trim, length))
    return xr.Variable(dims, arr, attrs=attrs or {})


class Run:
    """A run file at ``path`` opened for reading (see :func:`open_run`)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise RunFileError(f"run file {self.path} does not exist")
        try:
            with h5open(self.path) as f:
                if "granpost" not in f or "particles/trajectory/position" not in f:
                    raise RunFileError(f"{self.path} is not a granpost run file "
                                       "(no /granpost or /particles/trajectory/position)")
                g = f["granpost"]
                self.scene = Scene.from_stored_yaml(g.attrs["scene"])
                self.attrs = {k: (v.item() if getattr(v, "size", 0) == 1 else v) for k, v in g.attrs.items()}
                # a killed writer may have grown some datasets before others:
                # what is readable is the prefix that every dataset holds
                traj = f["particles/trajectory"]
                self.n_snapshots = min(traj[f"{g}/{n}"].shape[0] for g in ("position", "velocity")
                                       for n in ("time", "value"))
                if "snapshot_events" in g:
                    self.n_snapshots = min(self.n_snapshots, g["snapshot_events"].shape[0])
                self.n_events = min(f[f"granpost/events/{n}"].shape[0] for n in EVENT_FIELDS)
        except RunFileError:
            raise
        except KeyError as exc:
            raise RunFileError(f"run file {self.path} is damaged: {exc.args[0] if exc.args else exc} "
                               "(a dataset or attribute is missing)") from None
        except SceneError as exc:
            raise RunFileError(f"run file {self.path} is damaged: its scene attribute does not validate ({exc})") from None
        except yaml.YAMLError as exc:
            where = getattr(exc, "problem_mark", None)
            at = f" at line {where.line + 1}, column {where.column + 1}" if where is not None else ""
            what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise RunFileError(f"run file {self.path} is damaged: its scene attribute (/granpost attrs['scene']) "
                               f"is not valid YAML ({what}{at})") from None
        except (OSError, ValueError) as exc:
            raise RunFileError(f"run file {self.path} is damaged: {exc}") from None
        self.complete = bool(self.attrs.get("complete", False))

    @property
    def dimension(self) -> int:
        return self.scene.dimension

    @property
    def n_collisions(self) -> int:
        """Pair collisions in the log (counted from the file for an incomplete run)."""
        if self.complete and "n_collisions" in self.attrs:
            return int(self.attrs["n_collisions"])
        with h5open(self.path) as f:
            return int((f["granpost/events/j"][: self.n_events] >= 0).sum())

    @property
    def n_wall_events(self) -> int:
        if self.complete and "n_wall_events" in self.attrs:
            return int(self.attrs["n_wall_events"])
        with h5open(self.path) as f:
            return int((f["granpost/events/j"][: self.n_events] < 0).sum())

    @property
    def snapshots(self) -> xr.Dataset:
        """Snapshots as a lazily loaded Dataset: ``time``, ``position``, ``velocity``."""
        d, p = self.dimension, str(self.path)
        with h5open(self.path) as f:
            time = f["particles/trajectory/position/time"][: self.n_snapshots]
        comp = list("xyz"[:d])
        ds = xr.Dataset(
            {
                "position": _lazy(p, "particles/trajectory/position/value",
                                  ("time", "particle", "component"), trim=d,
                                  length=self.n_snapshots,
                                  attrs={"units": "diameter", "long_name": "particle centre"}),
                "velocity": _lazy(p, "particles/trajectory/velocity/value",
                                  ("time", "particle", "component"), trim=d,
                                  length=self.n_snapshots,
                                  attrs={"units": "diameter/time", "long_name": "particle velocity"}),
            },
            coords={"time": ("time", time, {"units": "time", "long_name": "time"}),
                    "particle": np.arange(self.scene.count), "component": comp},
            attrs={"scene": self.scene.name, "box": list(self.scene.box)},
        )
        return ds

    @property
    def events(self) -> xr.Dataset:
        """The whole event log as a lazily loaded Dataset on dimension ``event``."""
        return self._events_dataset(None)

    def iter_events(self, chunk: int = 1 << 20):
        """Yield the event log in Datasets of at most ``chunk`` events (bounded memory)."""
        for start in range(0, self.n_events, chunk):
            yield self._events_dataset(slice(start, min(start + chunk, self.n_events))).load()

    def _events_dataset(self, sl):
        d, p = self.dimension, str(self.path)
        comp = list("xyz"[:d])
        data = {}
        for name in EVENT_FIELDS:
            dims = ("event", "component") if name in _VECTOR_FIELDS else ("event",)
            long_name, units = _EVENT_ATTRS[name]
            data[name] = _lazy(p, f"granpost/events/{name}", dims,
                               attrs={"long_name": long_name, "units": units},
                               length=self.n_events)
        ds = xr.Dataset(data, coords={"component": comp}, attrs={"scene": self.scene.name})
        return ds.isel(event=sl) if sl is not None else ds

    def to_universe(self):
        """An MDAnalysis Universe over the snapshots, in the run's reduced units."""
        import warnings

        import MDAnalysis as mda

        with warnings.catch_warnings():
            # an empty topology has no names to guess types or masses from
            warnings.filterwarnings("ignore", message="there is no reference attributes")
            u = mda.Universe.empty(self.scene.count, trajectory=True)
        u.load_new(str(self.path), format="H5MD", convert_units=False)
        return u

    def __repr__(self):
        state = "complete" if self.complete else "incomplete"
        return (f"<granpost.Run {self.path.name}: scene {self.scene.name!r}, "
                f"{self.n_snapshots} snapshots, {self.n_events} events, {state}>")


def open_run(path: str | Path) -> Run:
    """Open the run file at ``path`` (written by :func:`granpost.simulate`).

    Parameters
    ----------
    path : str or pathlib.Path

    Returns
    -------
    Run
        Snapshots (``run.snapshots``), events (``run.events``), the scene and the summary.
    """
    return Run(path)
