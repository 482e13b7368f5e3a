"""Writing run files: snapshots and the event log from a background thread."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

from .._version import __version__
from ..scene import FACES, Scene
from .common import (_COMPRESSION, _EVENT_ATTRS, _EVENT_CHUNK, _EVENT_CHUNKS, _EVENT_COMPRESSION, _VECTOR_FIELDS,
                     EVENT_FIELDS, UNITS_NOTE, RunFileError, h5open)

# --------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------
class RunWriter:
    """Append snapshots and events to a run file from a background thread.

    All HDF5 calls go through one worker thread, so the event loop (numba,
    GIL released) keeps running while chunks are written.

    Parameters
    ----------
    path : str or pathlib.Path
        The run file.
    scene : Scene
        The scene being run.
    resume_counts : (int, int), optional
        Snapshots and events of a checkpoint to continue from (``--resume``).
    """

    def __init__(self, path: str | Path, scene: Scene, *, resume_counts: tuple[int, int] | None = None):
        self.path = Path(path)
        self.scene = scene
        self.d = scene.dimension
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="granpost-writer")
        self._pending = []
        self._frames: list[tuple[float, np.ndarray, np.ndarray]] = []
        #: events handed over in whole buffers (they start on chunk boundaries);
        #: a resumed run's partial last chunk is in ``resume_tail`` for the engine
        self.events_received = 0
        self.resume_tail: dict[str, np.ndarray] | None = None
        if resume_counts is None:
            self._create()
        else:
            self._reopen(*resume_counts)
        self.f.swmr_mode = True

    # -- file creation
    def _create(self):
        sc, d, n = self.scene, self.scene.dimension, self.scene.count
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = h5py.File(self.path, "w", libver="latest", rdcc_nbytes=0)
        h = f.create_group("h5md")
        h.attrs["version"] = np.array([1, 1])
        h.create_group("author").attrs["name"] = "granpost"
        cr = h.create_group("creator")
        cr.attrs["name"] = "granpost"
        cr.attrs["version"] = __version__
        traj = f.create_group("particles/trajectory")
        box = traj.create_group("box")
        box.attrs["dimension"] = 3
        bnd = ["periodic" if p else "none" for p in sc.periodic] + ["none"] * (3 - d)
        box.attrs["boundary"] = np.array(bnd, dtype=h5py.string_dtype())
        self._edges3 = np.array(list(sc.box) + [sc.diameter] * (3 - d))
        self._time_series(box.create_group("edges"), (3,), "Angstrom")
        # snapshot precision: float32 halves the snapshots (the event log stays float64)
        prec = np.float32 if sc.snapshot_precision == "float32" else np.float64
        self._time_series(traj.create_group("position"), (n, 3), "Angstrom", prec)
        self._time_series(traj.create_group("velocity"), (n, 3), "Angstrom ps-1", prec)
        self._time_series(f.create_group("observables/kinetic_energy"), (), None)
        g = f.create_group("granpost")
        g.attrs["scene"] = sc.to_yaml()
        g.attrs["version"] = __version__
        g.attrs["dimension"] = d
        g.attrs["units"] = UNITS_NOTE
        g.attrs["complete"] = False
        g.attrs["wall_ids"] = ", ".join(f"{face}={-(k + 1)}" for k, face in enumerate(FACES[:2 * d]))
        se = g.create_dataset("snapshot_events", shape=(0,), maxshape=(None,), dtype=np.int64,
                              chunks=(1024,))
        se.attrs["long_name"] = "number of events logged before the snapshot"
        se.attrs["units"] = "1"
        p = g.create_group("particles")
        p.create_dataset("mass", data=np.full(n, sc.mass))
        p.create_dataset("diameter", data=np.full(n, sc.diameter))
        ev = g.create_group("events")
        for name in EVENT_FIELDS:
            shape = (0, d) if name in _VECTOR_FIELDS else (0,)
            dtype = np.int32 if name in ("i", "j") else np.float64
            ds = ev.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:],
                                   chunks=(_EVENT_CHUNKS[name],) + shape[1:], dtype=dtype,
                                   **_EVENT_COMPRESSION[name])
            ds.attrs["long_name"], ds.attrs["units"] = _EVENT_ATTRS[name]
        f.flush()
        self.f = f
        self._open = {}
        self._raw = {}
        self.n_frames = 0
        self.n_events = 0  # events in the file or queued for it

    @staticmethod
    def _time_series(group, shape, unit, dtype=np.float64):
        group.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
        t = group.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64,
                                 chunks=(1024,))
        t.attrs["unit"] = "ps"
        if len(shape) > 1:
            # snapshots per chunk: each chunk costs HDF5 ~0.1 ms to index and filter,
            # so small systems group frames; at most ~256 KB per chunk so that a
            # reader's 1 MB chunk cache holds it while it reads frame by frame
            per = max(1, min(64, (1 << 18) // (np.dtype(dtype).itemsize * int(np.prod(shape)))))
            chunks = (per,) + shape
            # unfiltered: lzf compresses snapshots 1.5x on 2D runs (their z padding)
            # and 1.05x in 3D, at 135-210 MB/s in the writer thread, which then
            # falls behind the engine of a dense system; unfiltered writes run at
            # 1.6 GB/s (the event log is most of a run file anyway). A Fletcher-32
            # checksum per chunk (no compression work) makes a flipped byte an error
            # on reading instead of a wrong field
            filters = {"fletcher32": True}
        else:
            chunks = (256,) + shape
            filters = _COMPRESSION
        v = group.create_dataset("value", shape=(0,) + shape, maxshape=(None,) + shape,
                                 dtype=dtype, chunks=chunks, **filters)
        if unit is not None:
            v.attrs["unit"] = unit

    def _reopen(self, n_frames: int, n_events: int):
        """Resume: copy what the checkpoint covers into a fresh file, then replace.

        A killed SWMR writer leaves the file flagged as open; HDF5 will read it
        (SWMR read) but not reopen it for writing, so the valid prefix is copied.
        """
        try:
            old = h5open(self.path)
        except OSError as exc:
            raise RunFileError(f"cannot read {self.path} to resume: {exc}") from None
        with old:
            have_frames = old["particles/trajectory/position/value"].shape[0]
            have_events = old["granpost/events/time"].shape[0]
            if have_frames < n_frames or have_events < n_events:
                raise RunFileError(
                    f"{self.path} holds {have_frames} snapshots and {have_events} events, "
                    f"fewer than its checkpoint ({n_frames}, {n_events}); the file does not "
                    "belong to this checkpoint - delete the checkpoint to start again")
            final = self.path
            self.path = final.with_name(final.name + ".resume.tmp")
            self._create()
            step = 256
            traj = old["particles/trajectory"]
            for k0 in range(0, n_frames, step):
                k1 = min(n_frames, k0 + step)
                counts = old["granpost/snapshot_events"][k0:k1]
                frames = [(float(t), p[:, :self.d], v[:, :self.d], int(c)) for t, p, v, c in zip(
                    traj["position/time"][k0:k1], traj["position/value"][k0:k1],
                    traj["velocity/value"][k0:k1], counts)]
                self._write_frames(k0, frames)
            self.n_frames = n_frames
            ev = old["granpost/events"]
            n_al = (n_events // _EVENT_CHUNK) * _EVENT_CHUNK
            for e0 in range(0, n_al, _EVENT_CHUNK * 16):
                e1 = min(n_al, e0 + _EVENT_CHUNK * 16)
                self._write_events(e0, {name: ev[name][e0:e1] for name in EVENT_FIELDS})
            # the partial last chunk is copied too (a resumed run killed before its
            # first checkpoint must still match that checkpoint) and goes back to the
            # engine's log buffer, handed over whole when full
            self.resume_tail = {name: ev[name][n_al:n_events] for name in EVENT_FIELDS}
            if n_events > n_al:
                self._write_events(n_al, self.resume_tail)
            self.events_received = n_al
            self.n_events = n_events
        self.f.close()
        os.replace(self.path, final)
        self.path = final
        self.f = h5py.File(self.path, "r+", libver="latest", rdcc_nbytes=0)
        self._open = {}
        self._raw = {}

    # -- appending (queued to the worker thread)
    def add_snapshot(self, t: float, pos: np.ndarray, vel: np.ndarray, n_events: int, buffer: int = 64):
        """Queue a snapshot (``t``, ``pos``, ``vel``); ``n_events`` is the number of events logged before it.

        Snapshots are written ``buffer`` at a time.

        That count ties the log to the snapshots exactly: the events between
        snapshots ``k`` and ``k + 1`` are ``snapshot_events[k]:snapshot_events[k+1]``
        (an event at exactly a snapshot time may fall on either side).
        """
        self._frames.append((t, pos, vel, int(n_events)))
        if len(self._frames) >= buffer:
            self._flush_frames()

    def _flush_frames(self):
        if not self._frames:
            return
        frames, self._frames = self._frames, []
        k0 = self.n_frames
        self.n_frames += len(frames)
        self._submit(self._write_frames, k0, frames)

    def _write_frames(self, k0, frames):
        d, m = self.d, self.scene.mass
        nt = len(frames)
        n = frames[0][1].shape[0]
        times = np.array([fr[0] for fr in frames])
        counts = np.array([fr[3] for fr in frames], dtype=np.int64)
        steps = np.arange(k0, k0 + nt, dtype=np.int64)
        pos = np.zeros((nt, n, 3))
        vel = np.zeros((nt, n, 3))
        for k, (_, p, v, _c) in enumerate(frames):
            pos[k, :, :d] = p
            vel[k, :, :d] = v
        ke = 0.5 * m * (vel * vel).sum(axis=(1, 2))
        series = [("particles/trajectory/box/edges", np.broadcast_to(self._edges3, (nt, 3))),
                  ("particles/trajectory/position", pos), ("particles/trajectory/velocity", vel),
                  ("observables/kinetic_energy", ke)]
        for grp, value in series:
            for name, data in (("step", steps), ("time", times), ("value", value)):
                ds = self._dataset(f"{grp}/{name}")
                ds.resize(k0 + nt, axis=0)
                ds[k0:k0 + nt] = data
        se = self._dataset("granpost/snapshot_events")
        se.resize(k0 + nt, axis=0)
        se[k0:k0 + nt] = counts

    def add_events(self, buf: dict[str, np.ndarray], recycle=None):
        """Queue a filled event buffer ``buf``; ``recycle`` (``recycle(buf)``) is called once it is written.

        Buffers hold one chunk (the engine's log capacity) and follow each other,
        so each lands on whole, aligned chunks: no copy, no staging. Events of the
        buffer already written by :meth:`write_partial` are not written again. A
        shorter buffer ends the log.
        """
        n = len(buf["time"])
        if n == 0:
            return
        e0 = self.events_received
        if e0 % _EVENT_CHUNK:
            raise RuntimeError(f"event buffer starts at event {e0}, inside a chunk of "
                               f"{_EVENT_CHUNK}: only the last buffer of a log may be short")
        self.events_received += n
        self._submit_events(e0, buf, recycle)

    def write_partial(self, buf: dict[str, np.ndarray]):
        """Write the engine's partly filled buffer ``buf`` (at a checkpoint or the end of a run).

        Only the events logged since the last call are written. The events stay in
        the engine's buffer, which goes on filling and is handed to
        :meth:`add_events` when full; :meth:`sync` must follow before the engine
        appends again.
        """
        self._submit_events(self.events_received, buf, None)

    def _submit_events(self, e0, buf, recycle):
        """Queue the events of ``buf`` (starting at event ``e0``) not yet in the file."""
        n = len(buf["time"])
        skip = min(n, max(0, self.n_events - e0))  # written by an earlier partial call
        self.n_events = max(self.n_events, e0 + n)
        if skip == n:
            if recycle is not None:
                recycle(buf)
            return
        self._submit(self._write_events, e0, buf, skip, recycle)

    def _dataset(self, name: str):
        """An open dataset of the file being written (looking a dataset up by path
        costs about 0.1 ms in h5py, more than writing a batch of frames to it)."""
        ds = self._open.get(name)
        if ds is None:
            ds = self._open[name] = self.f[name]
        return ds

    def _raw_rows(self, ds) -> int:
        """Rows per chunk of ``ds`` if its chunks are stored as written (no filter), else 0."""
        rows = self._raw.get(ds.name)
        if rows is None:
            rows = self._raw[ds.name] = ds.chunks[0] if ds.id.get_create_plist().get_nfilters() == 0 else 0
        return rows

    def _write_events(self, e0, buf, skip=0, recycle=None):
        """Write events ``e0 + skip:e0 + n`` of ``buf`` (events ``e0:e0 + n``).

        An unfiltered field whose rows ``e0:e0 + n`` are whole chunks is written chunk by chunk
        straight to the file (``write_direct_chunk``; the events already written by a partial
        call are written again, unchanged): with an ordinary write's selection and copy the writer
        thread took 0.71-0.75 s of CPU per 3·10^6 3D events instead of 0.56-0.63 s
        (docs/generator.md)."""
        n = len(buf["time"])
        for name in EVENT_FIELDS:
            ds = self._dataset(f"granpost/events/{name}")
            if ds.shape[0] < e0 + n:
                ds.resize(e0 + n, axis=0)
            a = buf[name]
            rows = self._raw_rows(ds)
            if rows and e0 % rows == 0 and n % rows == 0 and a.dtype == ds.dtype and a.flags.c_contiguous:
                tail = (0,) * (a.ndim - 1)
                for k in range(0, n, rows):
                    ds.id.write_direct_chunk((e0 + k,) + tail, a[k:k + rows])
            else:
                ds[e0 + skip:e0 + n] = a[skip:]
        if recycle is not None:
            recycle(buf)

    def _submit(self, fn, *args):
        # bounded memory: never more than a few buffers waiting for the writer
        self._pending = [p for p in self._pending if not p.done()]
        while len(self._pending) >= 4:
            self._pending.pop(0).result()
        self._pending.append(self._pool.submit(fn, *args))

    def sync(self):
        """Write everything queued and flush the file; re-raise a writer error."""
        self._flush_frames()
        for p in self._pending:
            p.result()
        self._pending = []
        self._pool.submit(self.f.flush).result()

    def finish(self, summary: dict):
        """Mark the run complete and store its ``summary``."""
        self.sync()
        self._pool.shutdown()
        self.f.close()
        with h5py.File(self.path, "r+", libver="latest") as f:
            g = f["granpost"]
            for k, v in summary.items():
                g.attrs[k] = v
            g.attrs["complete"] = True

    def close(self):
        """Finish pending writes and close the file (the run stays incomplete unless :meth:`finish` ran)."""
        try:
            self.sync()
        finally:
            self._pool.shutdown()
            self.f.close()
