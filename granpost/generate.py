"""Run a scene with the event-driven engine and write the run file."""

from __future__ import annotations

import math
import os
import time as _time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .engine import EVENT_CHUNK, Engine
from .initial import initial_state
from ._files import WriterLock, check_output
from .io import RunFileError, RunWriter, atomic_save_npz
from .limits import ResourceError, check_run, file_limit, projected_run_bytes
from .scene import Scene, load_scene

__all__ = ["simulate", "Summary", "checkpoint_path"]


@dataclass
class Summary:
    """What a run did (over the recorded window, after the equilibration).

    Attributes
    ----------
    scene, path : str
        The scene's name and the run file.
    n_collisions, n_wall_events, n_events_logged, n_snapshots, n_rebuilds, n_tc_elastic, n_slow_elastic : int
        Counts over the recorded window (``n_slow_elastic``: collisions made elastic by
        ``collapse.elastic_below``).
    wall_time, engine_time : float
        Seconds in all and in the event loop.
    collisions_per_second : float
    temperature, pressure_virial, compressibility, packing_fraction : float
        The run's mean kinetic temperature, virial pressure, ``p/(nT)`` and ``φ``.
    resumed : bool
        Whether the run continued from a checkpoint.
    """

    scene: str
    path: str
    n_collisions: int
    n_wall_events: int
    n_events_logged: int
    n_snapshots: int
    n_rebuilds: int
    n_tc_elastic: int
    n_slow_elastic: int
    wall_time: float
    #: seconds spent in the event loop over the recorded window (the rest of the
    #: recording is snapshots, checkpoints and waiting for the writer)
    engine_time: float
    #: pair collisions per second of the recorded window (written to the log)
    collisions_per_second: float
    temperature: float
    pressure_virial: float
    compressibility: float
    packing_fraction: float
    resumed: bool

    def as_dict(self) -> dict:
        """The summary as a plain dict."""
        return asdict(self)

    def __str__(self) -> str:
        rows = [
            ("scene", self.scene), ("output", self.path),
            ("pair collisions", f"{self.n_collisions:,}"),
            ("wall collisions", f"{self.n_wall_events:,}"),
            ("events logged", f"{self.n_events_logged:,}"),
            ("snapshots", f"{self.n_snapshots:,}"),
            ("wall time", f"{self.wall_time:.2f} s"),
            ("of which in the event loop", f"{self.engine_time:.2f} s"),
            ("collisions / s", f"{self.collisions_per_second:.3e}"),
            ("packing fraction", f"{self.packing_fraction:.4f}"),
            ("mean kinetic temperature", f"{self.temperature:.5g}"),
            ("virial pressure p", f"{self.pressure_virial:.5g}"),
            ("p / (n T)", f"{self.compressibility:.5g}"),
        ]
        w = max(len(k) for k, _ in rows)
        return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


#: wall-clock seconds between checkpoints (GRANPOST_CHECKPOINT_SECONDS overrides; 0: at every
#: time.checkpoint_every)
CHECKPOINT_SECONDS = 60.0


def checkpoint_seconds() -> float:
    """Wall-clock seconds between two checkpoints of a run."""
    raw = os.environ.get("GRANPOST_CHECKPOINT_SECONDS")
    if raw is None:
        return CHECKPOINT_SECONDS
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not value >= 0:
        raise ValueError(f"GRANPOST_CHECKPOINT_SECONDS: expected a number of seconds >= 0, got {raw!r}")
    return value


def checkpoint_path(out: str | Path) -> Path:
    """The checkpoint file of the run file ``out`` (``OUT.ckpt``)."""
    out = Path(out)
    return out.with_name(out.name + ".ckpt")


class _Progress:
    def __init__(self, enabled: bool, t0: float, t1: float, desc: str):
        self.bar = None
        self.t0 = t0
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=round(t1 - t0, 9), desc=desc, unit="t", leave=True,
                            bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} [{elapsed}<{remaining}{postfix}]")
        self.wall0 = _time.perf_counter()
        self.ev0 = None
        self.last = 0.0

    def __call__(self, eng: Engine):
        if self.bar is None:
            return
        now = _time.perf_counter()
        if now - self.last < 0.25:
            return
        self.last = now
        if self.ev0 is None:
            self.ev0 = eng.n_events
        self.bar.n = round(eng.time - self.t0, 9)
        rate = (eng.n_events - self.ev0) / max(now - self.wall0, 1e-9)
        self.bar.set_postfix_str(f"{rate:.3g} events/s", refresh=False)
        self.bar.refresh()

    def close(self):
        if self.bar is not None:
            self.bar.n = self.bar.total
            self.bar.refresh()
            self.bar.close()


def _write_checkpoint(path: Path, eng: Engine, k: int, writer: RunWriter, ke_sum: float,
                      scene_yaml: str):
    atomic_save_npz(path, snapshot=np.array([k]), n_frames=np.array([writer.n_frames]),
                    n_events=np.array([writer.n_events]), ke_sum=np.array([ke_sum]),
                    scene=np.array(scene_yaml), **eng.checkpoint())


def simulate(scene, out: str | Path, *, resume: bool = False, progress: bool = True,
             updates: dict | None = None, overwrite: bool = False) -> Summary:
    """Simulate a scene and write ``out`` (H5MD snapshots + event log).

    Parameters
    ----------
    scene : Scene, str, path or dict
        The scene, an embedded scene name, or a YAML file.
    out : path
        Run file to write (``.h5md``). A checkpoint ``out + ".ckpt"`` is kept while
        the run goes and removed when it completes.
    resume : bool
        Continue from the checkpoint of a killed run; the events are the same as
        those of an uninterrupted run.
    updates : dict
        Dotted-path overrides, e.g. ``{"time.end": 200}``.
    overwrite : bool
        Replace an existing ``out`` (by default it is refused before any work, and so is
        writing over the scene file).
    progress : bool
        A progress bar (silent when not on a terminal).

    Returns
    -------
    Summary

    Raises
    ------
    granpost.OutputError
        Before any work: ``out`` is the scene file, exists (without ``overwrite`` or a
        checkpoint to ``resume``), cannot be written, or is being written by another process.
    granpost.limits.ResourceError
        Before any work: the snapshots would not fit on the disk, or the engine in memory.
    """
    sc: Scene = load_scene(scene)
    if updates:
        sc = sc.with_updates(updates)
    out = Path(out)
    ck_path = checkpoint_path(out)
    scene_file = Path(scene) if isinstance(scene, (str, os.PathLike)) and Path(scene).is_file() else None
    killed = ck_path.exists()
    check_output(out, [scene_file, ck_path], overwrite=overwrite or (resume and killed),
                 hint="or --resume to continue it (a killed run: its checkpoint is there)" if killed else "")
    check_run(sc, out)
    with WriterLock(out):
        return _simulate(sc, out, ck_path, resume=resume, progress=progress)


def _simulate(sc: Scene, out: Path, ck_path: Path, *, resume: bool, progress: bool) -> Summary:
    scene_yaml = sc.to_yaml()
    wall0 = _time.perf_counter()
    n_snap = sc.n_snapshots
    ck_stride = int(round(sc.checkpoint_every / sc.snapshot_every))
    resumed = False
    if resume and ck_path.exists():
        try:
            ck = dict(np.load(ck_path, allow_pickle=False))
            ck_scene, k0, ke_sum = str(ck["scene"]), int(ck["snapshot"][0]), float(ck["ke_sum"][0])
            counts = (int(ck["n_frames"][0]), int(ck["n_events"][0]))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise RunFileError(f"checkpoint {ck_path} is damaged ({exc}); delete it and run with --overwrite to "
                               "start again") from None
        if ck_scene != scene_yaml:
            raise RunFileError(f"checkpoint {ck_path} was written for a different scene; "
                               "run without --resume to start again")
        eng = Engine.from_checkpoint(sc, ck, log_capacity=EVENT_CHUNK)
        writer = RunWriter(out, sc, resume_counts=counts)
        eng.preload_log(writer.resume_tail)
        resumed = True
    else:
        pos, vel = initial_state(sc)
        # one log buffer per chunk of the file: buffers are written whole, never copied
        eng = Engine(sc, pos, vel, t=0.0, log_capacity=EVENT_CHUNK)
        if sc.equilibrate > 0:
            bar = _Progress(progress, 0.0, sc.equilibrate, f"{sc.name} equilibrate")
            try:
                eng.run_until(sc.equilibrate, log_on=False, progress=bar)
            finally:
                bar.close()
        eng.set_time(sc.equilibrate)
        eng.rebuild()
        # the summary and the log cover the recorded window only
        eng.reset_counters()
        writer = RunWriter(out, sc)
        p, v = eng.state_at(sc.equilibrate)
        writer.add_snapshot(sc.equilibrate, p, v, 0)
        ke_sum = 0.5 * sc.mass * float((v * v).sum())
        k0 = 0
        writer.sync()
        _write_checkpoint(ck_path, eng, 0, writer, ke_sum, scene_yaml)

    bar = _Progress(progress, sc.equilibrate, sc.end, sc.name)
    rec0 = _time.perf_counter()
    engine_time = 0.0

    def hand_over(buf):  # a full log buffer to the writer; not event-loop time
        nonlocal engine_time
        h0 = _time.perf_counter()
        writer.add_events(buf, eng.recycle_log)
        engine_time -= _time.perf_counter() - h0

    log_on = sc.log_events
    size_limit = file_limit(out)
    ck_seconds = checkpoint_seconds()
    last_save = _time.perf_counter()
    span = sc.end - sc.equilibrate
    projected = resumed  # a resumed run was probed before it stopped
    why = None
    try:
        for k in range(k0 + 1, n_snap):
            t_k = sc.snapshot_time(k)
            e0 = _time.perf_counter()
            eng.run_until(t_k, log_on=log_on, progress=bar, on_log=hand_over)
            engine_time += _time.perf_counter() - e0
            eng.set_time(t_k)
            p, v = eng.state_at(t_k)
            writer.add_snapshot(t_k, p, v, writer.events_received + eng.n_logged)
            ke_sum += 0.5 * sc.mass * float((v * v).sum())
            too_big = size_limit is not None and os.path.getsize(writer.path) > size_limit
            # after a probe of the first 2 % of the run (at least a second of wall clock), the
            # event rate it showed projects the file's final size: refuse then, not at the disk's end
            if (not projected and size_limit is not None and log_on
                    and (t_k - sc.equilibrate >= 0.02 * span or _time.perf_counter() - rec0 > 1.0)):
                projected = True
                logged = writer.events_received + eng.n_logged
                final = projected_run_bytes(sc, logged, t_k - sc.equilibrate)
                if final > size_limit:
                    too_big = True
                    why = (f"its event log, at the {logged} events of its first {t_k - sc.equilibrate:g} time units, "
                           f"projects a file of {final / 1e9:.3g} GB")
            # every checkpoint_every the engine synchronises and rebuilds its lists (cheap, and
            # what makes a resumed run bit-identical to an uninterrupted one); the checkpoint
            # itself (the log flushed, the file synced, the state saved) only once
            # checkpoint_seconds of wall-clock time have passed since the last one
            at_stride = k % ck_stride == 0
            now = _time.perf_counter()
            save = (at_stride and now - last_save >= ck_seconds) or k == n_snap - 1 or too_big
            if save:
                writer.write_partial(eng.log_view())
            if at_stride or save:
                eng.rebuild()
            if save:
                writer.sync()
                _write_checkpoint(ck_path, eng, k, writer, ke_sum, scene_yaml)
                last_save = _time.perf_counter()
            if too_big and k < n_snap - 1:
                if why is None:
                    why = f"it reached {os.path.getsize(writer.path)} bytes at t = {t_k:g}"
                raise ResourceError(
                    f"run file {out}: {why}, above the {size_limit} bytes it may take (the free disk space less "
                    f"a reserve, or GRANPOST_MAX_FILE_BYTES); it stopped at t = {t_k:g}, readable, with a "
                    f"checkpoint: free space or raise the limit and continue with --resume, or log less "
                    f"(log_events: false, a shorter time.end)")
            bar(eng)
    except BaseException:
        bar.close()
        writer.close()
        raise
    bar.close()

    d, n = sc.dimension, sc.count
    span = sc.end - sc.equilibrate
    temperature = 2.0 * ke_sum / n_snap / (d * n)
    nd = n / sc.box_volume
    p_kin = nd * temperature
    p_col = float(np.trace(eng.virial)) / (d * sc.box_volume * span)
    pressure = p_kin + p_col
    now = _time.perf_counter()
    wall_time = now - wall0
    recording = now - rec0
    summary = Summary(
        scene=sc.name, path=str(out), n_collisions=eng.n_collisions,
        n_wall_events=eng.n_wall_events, n_events_logged=writer.n_events,
        n_snapshots=writer.n_frames, n_rebuilds=eng.n_rebuilds,
        n_tc_elastic=eng.n_tc_elastic, n_slow_elastic=eng.n_slow_elastic, wall_time=wall_time, engine_time=engine_time,
        collisions_per_second=eng.n_collisions / recording if recording > 0 else math.nan,
        temperature=temperature, pressure_virial=pressure,
        compressibility=pressure / p_kin if p_kin > 0 else math.nan,
        packing_fraction=sc.packing_fraction, resumed=resumed,
    )
    attrs = {k: v for k, v in summary.as_dict().items() if k not in ("path", "scene")}
    attrs["virial"] = eng.virial
    attrs["wall_impulse"] = eng.wall_impulse
    writer.finish(attrs)
    ck_path.unlink(missing_ok=True)
    return summary
