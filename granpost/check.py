"""``granpost check RUN``: verify a run file end to end.

Every dataset is read whole, chunk by chunk (a chunk that fails its checksum or does not
decompress is named), the counts are compared (events reported against events held, the
per-snapshot event counts), and the event log is replayed against the snapshots: every
event's velocity before it and position at contact must lie on the flight that ends there,
and every flight must end at the next snapshot (the exact balance's own checks,
:func:`granpost.coarse.eventlog.chain`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .io import RunFileError, h5open, open_run

__all__ = ["verify_run", "RunCheck"]


@dataclass(frozen=True)
class RunCheck:
    """What :func:`verify_run` found (it raises on the first damage).

    Attributes
    ----------
    path : str
    complete : bool
        Whether the run finished (a killed run is checked up to what it holds).
    snapshots, events : int
        Snapshots and events held.
    datasets : int
        Datasets read whole.
    """

    path: str
    complete: bool
    snapshots: int
    events: int
    datasets: int

    def __str__(self) -> str:
        state = "complete" if self.complete else "incomplete (killed?), checked up to what it holds"
        return (f"{self.path}: ok, {state}: {self.snapshots} snapshots, {self.events} events, {self.datasets} "
                "datasets read whole; the event log chains with the snapshots")


def _read_all(f: h5py.File) -> int:
    names = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    for name in names:
        ds = f[name]
        k0 = 0
        try:
            if not ds.shape:
                ds[()]
                continue
            step = 16 * (ds.chunks[0] if ds.chunks else max(ds.shape[0], 1))  # whole chunks at a time
            for k0 in range(0, ds.shape[0], step):
                ds[k0 : k0 + step]
        except OSError as exc:
            raise RunFileError(f"{f.filename}: dataset /{name} is damaged near index {k0} ({exc})") from None
    return len(names)


def verify_run(path: str | Path, progress: bool = False) -> RunCheck:
    """Verify the run file at ``path`` end to end (see the module's description).

    Parameters
    ----------
    path : str or pathlib.Path
    progress : bool
        A progress bar over the snapshots while the log is replayed.

    Returns
    -------
    RunCheck

    Raises
    ------
    granpost.io.RunFileError
        Naming the damaged dataset, or the counts that disagree;
        :class:`granpost.coarse.EventLogError` where the log does not match the snapshots.
    """
    from .coarse import CoarseGrain
    from .coarse.eventlog import check_event_count

    run = open_run(path)
    with h5open(run.path) as f:
        n_datasets = _read_all(f)
        counts = f["granpost/snapshot_events"][: run.n_snapshots] if "granpost/snapshot_events" in f else None
    check_event_count(run)
    if counts is not None and len(counts):
        if np.any(np.diff(counts) < 0) or counts[-1] > run.n_events:
            raise RunFileError(f"{run.path}: the per-snapshot event counts are inconsistent (they decrease, or the "
                               f"last, {int(counts[-1])}, exceeds the {run.n_events} events held)")
    if run.scene.log_events and run.n_snapshots >= 2:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # an incomplete run is said in the report
            cg = CoarseGrain(run, (1,) * run.dimension, "balance")
        cg.run(progress=progress)  # replays every event against the snapshots
    return RunCheck(str(run.path), run.complete, run.n_snapshots, run.n_events, n_datasets)
