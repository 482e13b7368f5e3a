"""The coarse-graining as an analysis object: :class:`CoarseGrain`, and the functions over it.

:class:`CoarseGrain` has the shape of MDAnalysis's ``AnalysisBase``: parameters in
``__init__`` (the trajectory, the cells and the :class:`~granpost.coarse.plan.Plan`),
``run(start, stop, step, frames, progress)`` over the snapshots with
``_prepare`` / ``_single_frame`` / ``_conclude``, and the result in :attr:`CoarseGrain.results`
(an ``xarray.Dataset``).  Time chunks join by the aggregation that the variable
registry declares for each variable (:func:`granpost.combine`), so a chunked run, a
whole run and chunks run in parallel agree by construction.
"""

from __future__ import annotations

import copy
import threading
import warnings
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import xarray as xr

from .._allocator import keep_freed_memory
from .._files import check_output
from ..limits import check_grid
from .._numba import serial_only
from .._numba import threads as _threads
from ..geometry import Grid
from .balance import COLLISIONS, ELASTIC, EXACT_FLUX, THESIS_STRESS, interval_balance, row_terms
from .dataset import AXES, ChunkRows, chunk_dataset, combine, describe_selection, final_dataset, grid_coords
from .derived import derived, derived_blocks
from .errors import CoarseGrainError
from .eventlog import EventReader, chain, check_event_count, pair_collisions, participants
from .fields import (Frame, as_replicas, block_frames, block_slice, frame_variables, join_blocks, prepare_block,
                     snapshot_block)
from .netcdf import join_chunks, write_chunks
from .plan import Plan, resolve_plan
from .registry import lookup
from .source import Source, open_source
from .stress import interval_stress
from .temperature import TemperatureSums

__all__ = ["CoarseGrain", "coarse_grain", "coarse_grain_to_netcdf", "make_grid"]


def make_grid(src: Source, cells) -> Grid:
    """The grid of ``cells`` covering the box of ``src`` (a :class:`Source`), validated once."""
    d = src.dimension
    try:
        raw = list(cells)
    except TypeError:
        raise CoarseGrainError(f"cells: expected {d} whole numbers, got {cells!r}") from None
    counts = []
    for c in raw:
        try:
            v = float(c)
        except (TypeError, ValueError):
            raise CoarseGrainError(f"cells: expected {d} whole numbers, got {cells!r}") from None
        if not np.isfinite(v) or v != int(v):
            raise CoarseGrainError(f"cells: expected whole numbers of cells, got {c!r}")
        counts.append(int(v))
    if len(counts) != d:
        raise CoarseGrainError(f"cells: the run is {d}-D, so give {d} counts "
                               f"(cell_{', cell_'.join(AXES[:d])}), got {len(counts)}: {tuple(counts)}")
    for ax, c in enumerate(counts):
        if c < 1:
            raise CoarseGrainError(f"cells: axis {AXES[ax]} needs at least one cell, got {c}")
    for ax in range(d):
        if src.periodic[ax] and np.any(2 * src.radius > src.box[ax]):
            raise CoarseGrainError(f"diameter: a grain is wider than the periodic axis {AXES[ax]} of the box "
                                   f"({src.box[ax]}); it would overlap its own image")
    return Grid.from_box(tuple(src.box), tuple(counts), src.periodic)


class CoarseGrain:
    """Coarse-grain a trajectory on a regular grid of cells.

    Parameters
    ----------
    source : path, granpost.io.Run, MDAnalysis.Universe or Source
        A granpost run (snapshots and event log), or any trajectory with positions and
        velocities (for a Universe pass ``dimension``, ``diameter`` and, where the
        trajectory lacks them, ``box``, ``periodic``, ``mass``, ``gravity``).
    cells : sequence of int
        Cells per axis, covering the box.
    plan : Plan, str or sequence of str
        A resolved :class:`~granpost.coarse.plan.Plan`, or the quantities to compute
        (resolved with ``estimator`` and ``kernel``): ``"fields"``, ``"balance"``,
        ``"temperature"``, ``"pressure"``, ``"heat_flux"``, ``"viscosity"``.
    estimator : {"exact", "euler", "both"}
        Time integrals of the balance: along the event log (exact) or the thesis's Euler rule.
    kernel : {"volume", "point", "both"}
        Heaviside (the thesis's), Dirac, or both (point twins suffixed ``_point``).
    **source_options
        ``dimension``, ``box``, ``periodic``, ``diameter``, ``mass``, ``gravity`` for a Universe
        or a LAMMPS dump, and ``dt`` for a dump (see :func:`coarse_grain`).

    Attributes
    ----------
    source : Source
    grid : granpost.geometry.Grid
    plan : Plan
    results : xarray.Dataset
        After :meth:`run` (reading it before raises).

    Examples
    --------
    >>> cg = CoarseGrain("run.h5md", (19, 19), "fields,balance").run(stop=101)  # doctest: +SKIP
    >>> cg.results.mass_residual.max()  # doctest: +SKIP
    """

    def __init__(self, source, cells: Sequence[int], plan: Plan | str | Iterable[str] = ("fields",), *,
                 estimator: str = "exact", kernel: str = "volume", **source_options):
        self.source = open_source(source, **source_options)
        self.grid = make_grid(self.source, cells)
        self.plan = plan if isinstance(plan, Plan) else resolve_plan(plan, estimator, kernel, self.source)
        self._results: xr.Dataset | None = None
        self._warned_outside = False
        #: snapshots read and turned into fields together: about 2^18 grains and 2^19 cell-snapshots
        #: at a time (a block's interval terms are per cell), and no more than a chunk
        #: (:meth:`iter_chunks`).  Up to 2026-12 at most 256: the thesis system's block then held
        #: arrays under numpy's 4 MB threshold for huge pages, each freshly faulted in, and a run of
        #: 1001 snapshots was cut into four blocks joined by copies (4-10 % of every quantity)
        self.block_size = max(1, min((1 << 18) // self.source.n, (1 << 19) // self.grid.n_cells))
        run = self.source.run
        if run is not None and not run.complete:
            warnings.warn(f"run: {run.path} is incomplete (its writer stopped): it holds {run.n_snapshots} of the "
                          f"scene's {run.scene.n_snapshots} snapshots and {run.n_events} events, and only those are "
                          "coarse-grained (simulate --resume completes it)", UserWarning, stacklevel=3)

    @property
    def results(self) -> xr.Dataset:
        """The coarse-grained Dataset (after :meth:`run`)."""
        if self._results is None:
            raise CoarseGrainError("results: call run() first")
        return self._results

    # ---------------------------------------------------------------- frames
    def _frames(self, start, stop, step, frames) -> Sequence[int]:
        n = len(self.source.times)
        if frames is not None:
            if start is not None or stop is not None or step is not None:
                raise CoarseGrainError("frames: give either frames or start/stop/step, not both")
            sel = [int(k) for k in frames]
            if any(k < 0 or k >= n for k in sel):
                raise CoarseGrainError(f"frames: indices must lie in 0..{n - 1}")
            if any(b <= a for a, b in zip(sel, sel[1:])):
                raise CoarseGrainError("frames: indices must increase")
        else:
            if step is not None and step < 1:
                raise CoarseGrainError(f"snapshots: the step must be a positive whole number, got {step}")
            sel = range(n)[slice(start, stop, step)]
        if len(sel) == 0:
            raise CoarseGrainError(f"snapshots: selects no snapshot of the {n} in the run")
        if self.plan.needs_intervals and len(sel) < 2:
            q = next(q for q in ("balance", "pressure", "heat_flux", "viscosity") if q in self.plan.quantities)
            raise CoarseGrainError(f"snapshots: {q!r} needs at least two snapshots (one interval)")
        return sel

    # ------------------------------------------------------- the frame loop
    def _prepare(self) -> None:
        keep_freed_memory()  # a block's freed arrays serve the next (granpost/_allocator.py)
        src, plan = self.source, self.plan
        self._reader = None
        if plan.reads_events:
            check_event_count(src.run)
            self._reader = EventReader(src.run, src.n, src.dimension)
        nc, d = self.grid.n_cells, src.dimension
        self._sums = {sfx: TemperatureSums.zeros(nc, d) for sfx in plan.suffixes} if plan.temperature else {}
        self._ke_sum, self._ke_count, self._ke_shared = 0.0, 0, 0.0
        self._prev: Frame | None = None
        self._prev_k = -1

    def _single_frame(self, k: int, first: bool):
        """Fields of snapshot ``k`` and, with an event log, the terms of the interval it closes
        (``{name: values}``; None where it closes none)."""
        block, (terms, opens) = self._block([k], first)
        return block_frames(block)[0], (None if terms is None or opens else {name: v[0] for name, v in terms.items()})

    def _block(self, ks: Sequence[int], first: bool) -> tuple[Frame, tuple[dict | None, int]]:
        """:meth:`_single_frame` of the consecutive selected snapshots ``ks``: one read and one
        set of field kernels for all of them (``first``: ``ks[0]`` opens the selection).

        Returns the block :class:`Frame` (arrays with a leading snapshot axis) and
        ``(terms, opens)``: the terms of the intervals the block's snapshots close, each
        variable an array with a leading interval axis, whose row ``f - opens`` is the interval
        closed by snapshot ``f`` (``opens`` is 1 where the block's first snapshot opens the
        selection and closes none); ``terms`` is None without an event log."""
        src, plan, grid = self.source, self.plan, self.grid
        pos, vel = src.block(ks)
        prep = prepare_block(src, pos, vel, self._INSIDE_TOL)
        if prep.outside >= 0:  # the message from that snapshot
            f = prep.outside
            self._check_inside(ks[f:f + 1], pos[f:f + 1])
        block = snapshot_block(plan, src, grid, src.times[np.asarray(ks)], pos, vel, prep)
        if block.volume is not None:
            self._check_mass(ks, block.volume.mass)
        ke = prep.kinetic_energy
        # a chunk that starts after snapshot 0 shares its first snapshot with the previous
        # chunk, which already counted it in the time averages
        shared = 1 if first and ks[0] > 0 else 0
        if shared:
            self._ke_shared = float(ke[0])
        for x in ke[shared:].tolist():  # one by one, as the sum of a one-snapshot block
            self._ke_sum += x
        self._ke_count += len(ks) - shared
        for sfx, acc in self._sums.items():
            acc.add(block.kernel(sfx), start=shared)
        F = len(ks)
        if self._reader is None:
            return block, (None, F)
        # the intervals closed by the block's snapshots: A -> B, A the snapshot before each
        opens = 0 if self._prev is not None else 1  # the selection's first snapshot closes none
        terms = None
        if F > opens:
            B = block_slice(block, opens, F)
            A = block_slice(block, 0, F - 1)
            ka = list(ks[: F - 1])
            if not opens:
                A = join_blocks(self._prev, A) if F > 1 else self._prev
                ka = [self._prev_k] + ka
            terms = self._intervals(A, B, ka, list(ks[opens:]))
        self._prev, self._prev_k = block_slice(block, F - 1, F), ks[-1]
        return block, (terms, opens)

    def _intervals(self, A: Frame, B: Frame, ka: list[int], kb: list[int]) -> dict[str, np.ndarray]:
        """The terms of the consecutive intervals ``ka[f] -> kb[f]`` from the snapshots of block
        ``A`` to those of block ``B``, stacked as replicas of one system
        (:mod:`granpost.coarse.stack`): one pass of the interval kernels for all.

        Each variable is one array with a leading axis of the intervals: a chunk takes its
        rows (:class:`~granpost.coarse.dataset.ChunkRows`), none copied where a chunk is the
        whole block."""
        src, reader = self.source, self._reader
        ev = reader.interval(ka[0], kb[-1])
        F = len(kb)
        if F == 1:
            (a,), (b,) = block_frames(A), block_frames(B)
            return {key: val[None] for key, val in self._interval(src, a, b, ev).items()}
        n, nc = src.n, self.grid.n_cells
        first = int(reader.counts[ka[0]])
        ends = reader.counts[np.asarray(kb)]
        rep = np.searchsorted(ends, first + np.arange(ev["time"].shape[0]), side="right")
        ev = dict(ev)
        ev["i"] = ev["i"].astype(np.int64) + rep * n
        j = ev["j"].astype(np.int64)
        ev["j"] = np.where(j >= 0, j + rep * n, j)
        out = self._interval(src.stacked(F), as_replicas(A, nc), as_replicas(B, nc), ev)
        # per box or wall: a leading replica axis; per cell: the replicas' cells one after another
        return {key: (val if lookup(key)[0].dims in ("wall", "box") else val.reshape((F, nc) + val.shape[1:]))
                for key, val in out.items()}

    #: a grain may reach a wall to round-off of the event times (the run file's walls keep
    #: centres a radius away): beyond that, part of it lies outside the cells
    _INSIDE_TOL = 1e-9
    #: Σ_c M_c = Σ m to round-off: the cell integrals telescope (docs/geometry.md)
    _MASS_TOL = 1e-10

    def _outside(self, message: str) -> None:
        if self.source.run is not None:
            raise CoarseGrainError(message + "; the run file may be damaged (granpost check RUN)")
        if not self._warned_outside:
            warnings.warn(message + "; their outside part is missing from the fields (give the box= that holds "
                          "them, or make that axis periodic=)", UserWarning, stacklevel=4)
            self._warned_outside = True

    def _check_inside(self, ks: Sequence[int], pos: np.ndarray) -> None:
        """Grains reaching beyond a wall lose their outside part: refuse (a run file) or warn (a trajectory).

        ``pos``: the positions of snapshots ``ks``, shape ``(F, n, d)``.
        """
        src = self.source
        R = src.radius
        for ax in range(src.dimension):
            if src.periodic[ax]:
                continue
            beyond = np.maximum(R - pos[:, :, ax], pos[:, :, ax] + R - src.box[ax])
            bad = beyond > self._INSIDE_TOL * R + 2 * src.snapshot_eps * src.box[ax]
            if np.any(bad):
                f = int(np.argmax(bad.any(axis=1)))
                worst = int(np.argmax(beyond[f]))
                self._outside(f"run: snapshot {ks[f]}: {int(bad[f].sum())} grain(s) reach beyond the walls of axis "
                              f"{AXES[ax]} (worst: grain {worst}, {float(beyond[f, worst]):.3g} beyond the box "
                              f"[0, {src.box[ax]:g}])")
                return

    def _check_mass(self, ks: Sequence[int], cell_mass: np.ndarray) -> None:
        """``cell_mass``: the cell masses of snapshots ``ks``, shape ``(F, nc)``."""
        total = float(self.source.mass.sum())
        got = cell_mass.sum(axis=1)
        bad = np.abs(got - total) > self._MASS_TOL * total
        if np.any(bad):
            f = int(np.argmax(bad))
            self._outside(f"run: snapshot {ks[f]}: the cells hold a mass of {float(got[f]):.12g}, the grains "
                          f"{total:.12g}")

    def _floats_per_cell(self) -> int:
        """Numbers held per cell and snapshot by the plan (an estimate for the memory check)."""
        plan, d = self.plan, self.source.dimension
        n = (3 + 2 * d) * max(len(plan.suffixes), 1) if plan.fields else 0
        if plan.balance:
            n += (4 + 4 * d) * (2 if plan.estimator == "both" else 1)
        if plan.pressure:
            n += 12 * d * d + 4 * d + 6
        if plan.heat_flux:
            n += 5 * d
        return max(n, 1)

    def _check_memory(self, snapshots_held: int) -> None:
        check_grid(self.grid, float(self.source.radius.max()), self.source.n, snapshots_held, self._floats_per_cell())

    def _interval(self, src: Source, A: Frame, B: Frame, ev: dict) -> dict[str, np.ndarray]:
        plan, grid = self.plan, self.grid
        coll = pair_collisions(ev, src.dimension, src.box, src.periodic, src.mass) if plan.collisional else None
        rows = participants(ev, src.dimension, coll, src.mass)
        flights = chain(A, B, rows, src) if (plan.exact or plan.eta_box) else None
        # every per-cell sum over the grains' overlaps at their events, in one pass for the
        # balance and the stresses (the thesis's collisional stress also needs their first moments)
        want = 0
        if plan.balance:
            want |= COLLISIONS | (EXACT_FLUX if plan.exact else 0)
        if plan.pressure:
            want |= COLLISIONS | ELASTIC | THESIS_STRESS
        terms = row_terms(src, grid, rows, flights, want) if want else None
        out = {}
        if plan.balance:
            out.update(interval_balance(plan, src, grid, A, B, rows, flights, terms))
        if plan.pressure or plan.heat_flux:
            out.update(interval_stress(plan, src, grid, A, B, coll, rows, flights, terms))
        return out

    def _conclude(self, frames) -> xr.Dataset:
        # a lone shared snapshot (counted by the previous chunk) still gives its own value
        ke = self._ke_sum / self._ke_count if self._ke_count else self._ke_shared
        kt = 2.0 * ke / (self.source.dimension * self.source.n)
        ds = final_dataset(self.plan, self.source, self.grid, self._sums, frames, kt)
        ds.attrs["kinetic_temperature_snapshots"] = self._ke_count
        return ds

    def iter_chunks(self, frames: Sequence[int], chunk: int, progress: bool = False) -> Iterator[xr.Dataset]:
        """Datasets of ``chunk`` consecutive snapshots of ``frames`` and the intervals they close
        (a bar if ``progress``).

        After the last one, :meth:`_conclude` gives the time means and attributes.
        """
        self._prepare()
        if self._reader is not None and len(frames):
            self._reader.read_until(max(frames))
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(frames), desc=f"coarse-grain {self.source.name}", unit="snapshot", disable=None)
        cv = self.grid.cell_volume
        with_intervals = self._reader is not None
        n_interval = 0

        def rows_of(c0):
            """The collectors of the chunk that starts at ``frames[c0]``: its snapshots, and the
            intervals they close (the selection's first snapshot closes none)."""
            m = min(chunk, len(frames) - c0)
            return ChunkRows(m), (ChunkRows(m - (c0 == 0)) if with_intervals else None)

        fields, terms = rows_of(0)
        times, ivals = [], []

        def flush():
            return chunk_dataset(self.grid, fields, terms, times, ivals, n_interval)

        try:
            size = max(1, min(self.block_size, chunk))
            for b in range(0, len(frames), size):
                ks = frames[b : b + size]
                block, (closed, opens) = self._block(ks, first=b == 0)
                variables = frame_variables(block, self.plan, cv)
                a = 0
                while a < len(ks):  # the block's snapshots, cut where a chunk ends
                    e = min(len(ks), a + chunk - len(times))
                    times.extend(block.t[a:e].tolist())
                    for key, val in variables.items():
                        fields.add(key, val, a, e)
                    f0 = max(a, opens)  # snapshots f0:e close the intervals of rows f0 - opens:e - opens
                    if closed is not None and e > f0:
                        for key, val in closed.items():
                            terms.add(key, val, f0 - opens, e - opens)
                        starts = self.source.times[np.asarray(frames[b + f0 - 1 : b + e - 1])]
                        ivals.extend(zip(starts.tolist(), block.t[f0:e].tolist()))
                    if bar is not None:
                        bar.update(e - a)
                    a = e
                    if len(times) >= chunk:
                        yield flush()
                        n_interval += len(ivals)
                        fields, terms = rows_of(b + e)
                        times, ivals = [], []
                del block, closed, variables  # their memory serves the next block
            if times or ivals:
                yield flush()
        finally:
            if bar is not None:
                bar.close()

    def run(self, start: int | None = None, stop: int | None = None, step: int | None = None,
            frames: Sequence[int] | None = None, progress: bool = True, threads: int | None = None) -> CoarseGrain:
        """Coarse-grain the selected snapshots; the result is in :attr:`results`.

        Parameters
        ----------
        start, stop, step : int, optional
            Snapshot indices, as a slice: a time chunk of a long run, or with a step,
            every k-th snapshot (intervals then join the chosen snapshots and collect
            every event between them: the error-versus-Δt series).  Let chunks overlap
            by one snapshot (``stop=101``, then ``start=100``) and join them with
            :func:`granpost.combine`.
        frames : sequence of int, optional
            Increasing snapshot indices, instead of ``start``/``stop``/``step``.
        progress : bool
            A progress bar (silent when not on a terminal).
        threads : int, optional
            Cores to use.  With 2 or more (and at least :data:`MIN_SNAPSHOTS_PER_WORKER`
            snapshots per core, from a run file) the snapshots are cut into time chunks,
            coarse-grained side by side by that many threads on one core each, and joined
            by :func:`granpost.combine` (the same result to round-off); otherwise the
            threads of the parallel kernels (default: numba's setting, the cores).

        Returns
        -------
        CoarseGrain
            ``self``.
        """
        sel = self._frames(start, stop, step, frames)
        self._check_memory(len(sel))
        pieces = self._pieces(sel, threads, len(sel))
        if len(pieces) > 1:
            workers = self._workers(sel, threads)
            self._results = combine(list(_in_threads(self, pieces, workers, progress)), threads=workers)
            self._results.attrs["snapshots"] = describe_selection(sel)
            return self
        with _threads(threads):
            self._results = derived(self._assemble(sel, progress))
        return self

    def _assemble(self, sel: Sequence[int], progress: bool) -> xr.Dataset:
        """The Dataset of the snapshots ``sel``, without the derived variables."""
        parts = list(self.iter_chunks(sel, chunk=1 << 62, progress=progress))
        final = self._conclude(sel)
        ds = xr.merge(parts + [final], combine_attrs="override") if parts else final
        ds.attrs = dict(final.attrs)
        return ds

    def _workers(self, sel: Sequence[int], threads: int | None) -> int:
        """Worker threads for a split in time: ``threads``, at most one per
        :data:`MIN_SNAPSHOTS_PER_WORKER` snapshots; 1 for a source read one snapshot at a time
        (an MDAnalysis Universe has one cursor)."""
        if threads is None or int(threads) <= 1 or self.source.read_block is None:
            return 1
        return max(1, min(int(threads), (len(sel) - 1) // MIN_SNAPSHOTS_PER_WORKER))

    def _pieces(self, sel: Sequence[int], threads: int | None, size: int) -> list[list[int]]:
        """``sel`` cut into consecutive time chunks of about ``size`` snapshots (and at least one
        per worker), each sharing its first snapshot with the end of the one before; one piece
        when the run is not split (:meth:`_workers`)."""
        sel = list(sel)
        w = self._workers(sel, threads)
        if w == 1:
            return [sel]
        n = max(w, -(-(len(sel) - 1) // max(int(size), 1)))
        cut = [round(i * (len(sel) - 1) / n) for i in range(n + 1)]
        return [sel[a : b + 1] for a, b in zip(cut, cut[1:])]

    def to_netcdf(self, out: str | Path, start=None, stop=None, step=None, frames=None, *, chunk: int = 256,
                  progress: bool = True, threads: int | None = None, overwrite: bool = False) -> Path:
        """Coarse-grain and write ``out`` in time chunks of ``chunk`` snapshots (bounded memory).

        The file is written under a temporary name and renamed when complete, so an
        interrupted call leaves no partial netCDF behind.

        Parameters
        ----------
        out : str or pathlib.Path
            The netCDF file.
        start, stop, step, frames, progress, threads
            As :meth:`run`.
        chunk : int
            Snapshots held in memory at a time.
        overwrite : bool
            Replace an existing ``out`` (never the run itself).

        Returns
        -------
        pathlib.Path

        Raises
        ------
        granpost.OutputError
            Before any work, when ``out`` is the run, exists (without ``overwrite``) or
            cannot be written.
        """
        run_path = self.source.run.path if self.source.run is not None else None
        check_output(out, [run_path], overwrite=overwrite)
        sel = self._frames(start, stop, step, frames)
        chunk = max(int(chunk), 2)
        pieces = self._pieces(sel, threads, chunk)
        workers = self._workers(sel, threads)
        self._check_memory(min(len(sel), chunk) * (2 * workers if len(pieces) > 1 else 1))
        if len(pieces) > 1:
            return join_chunks(out, _in_threads(self, pieces, workers, progress), grid_coords(self.grid),
                               describe_selection(sel), threads=workers)
        with _threads(threads):
            return self._write(out, sel, max(int(chunk), 2), progress, derive=True)

    def _write(self, out, sel: Sequence[int], chunk: int, progress: bool, derive: bool) -> Path:
        """:meth:`to_netcdf` of the snapshots ``sel`` (``derive``: with the derived variables)."""
        chunks = self.iter_chunks(sel, chunk=chunk, progress=progress)
        extra = derived_blocks if derive else None
        return write_chunks(out, chunks, grid_coords(self.grid), lambda: (self._conclude(sel), extra))


#: the fewest snapshots a worker thread of a split run gets (below it the pieces' shared
#: boundary snapshots and the joining cost more than the second core gives)
MIN_SNAPSHOTS_PER_WORKER = 64


class _Cores:
    """``n`` cores handed out first come, first served: a thread that gives one back and asks
    again queues behind the threads already waiting, so the writing thread is not starved by
    the workers it shares the cores with."""

    def __init__(self, n: int):
        self._free = n
        self._lock = threading.Lock()
        self._waiting: deque[threading.Event] = deque()

    def __enter__(self):
        with self._lock:
            if self._free and not self._waiting:
                self._free -= 1
                return self
            e = threading.Event()
            self._waiting.append(e)
        e.wait()
        return self

    def __exit__(self, *exc):
        with self._lock:
            if self._waiting:
                self._waiting.popleft().set()  # handed over: the count stays taken
            else:
                self._free += 1


def _in_threads(cg: CoarseGrain, pieces: list, workers: int, progress: bool) -> Iterator[xr.Dataset]:
    """The Datasets (without derived variables) of consecutive time chunks ``pieces`` of ``cg``,
    in order, computed by ``workers`` threads.

    Each thread coarse-grains its piece with a copy of ``cg`` (its own accumulators and event
    reader) and the kernels on its own thread alone (:func:`granpost._numba.serial_only`): the
    kernels release the GIL, so the threads run side by side on one core each, never more
    threads than asked, and none spins waiting.  At most ``workers + 1`` pieces are in flight
    beyond the one the caller holds, so memory stays bounded by them: one waits for a worker
    while the others compute.  With ``2 * workers`` in flight (until 2026-12-25) the thesis's long
    run on two threads held 1.21-1.25 GB at its peak and took 133 000-145 000 page faults,
    against 1.17-1.19 GB and 111 000-119 000 now, 2-5 % faster (docs/fields.md, "Stop 41").

    The caller, while it holds a chunk (writing it to a file), holds one of the ``workers``
    cores (:class:`_Cores`): a worker that finishes a piece hands its core over and waits.
    With three runnable threads on two cores the workers' CPU time grew by 40 %; with the
    hand-off, on thermal-walls-300's 1000 time units,
    the workers took 22.4-23.0 s of CPU instead of 28.2 s, and the run 22-23 s instead of
    28 s (2 threads, 2026-12-19, single runs).
    """
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(len(p) for p in pieces), desc=f"coarse-grain {cg.source.name} ({workers} threads)",
                   unit="snapshot", disable=None)

    keep_freed_memory()  # before the workers start: their arrays then come from the main heap (granpost/_allocator.py)
    cores = _Cores(workers)

    def work(frames):
        serial_only()
        with cores:
            return copy.copy(cg)._assemble(frames, progress=False)

    pool = ThreadPoolExecutor(workers)
    try:
        ahead = workers + 1
        futures = [pool.submit(work, p) for p in pieces[:ahead]]
        for i in range(len(pieces)):
            ds = futures[i].result()
            futures[i] = None
            if i + ahead < len(pieces):
                futures.append(pool.submit(work, pieces[i + ahead]))
            if bar is not None:
                bar.update(len(pieces[i]))
            # the caller (writing the chunk) takes a core from the workers while it holds ds
            with cores:
                yield ds
    finally:
        # on an error (or an abandoned write) the chunks not yet started are dropped
        pool.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()


def _selection(snapshots):
    if snapshots is None:
        return None, None, None
    if not isinstance(snapshots, slice):
        raise CoarseGrainError(f"snapshots: expected a slice, got {type(snapshots).__name__}")
    return snapshots.start, snapshots.stop, snapshots.step


def coarse_grain(run, cells: Sequence[int], quantities: Iterable[str] | str = ("fields",), estimator: str = "exact",
                 kernel: str = "volume", *, snapshots: slice | None = None, progress: bool = False,
                 threads: int | None = None, dimension: int | None = None, box: Sequence[float] | None = None,
                 periodic: Sequence[bool] | None = None, diameter=None, mass=None,
                 gravity: float = 0.0, dt: float | None = None, format: str | None = None,
                 topology=None) -> xr.Dataset:
    """Coarse-grain a run on a regular grid of ``cells`` (the whole result in memory).

    Parameters
    ----------
    run : path, granpost.io.Run or MDAnalysis.Universe
        A granpost run (snapshots and event log), a LAMMPS text dump (a path; ``dt``,
        ``dimension``, ``diameter`` as below), or any trajectory MDAnalysis reads with
        positions and velocities (``fields``, ``temperature`` and the kinetic parts of
        ``pressure`` and ``heat_flux``).
    cells : sequence of int
        Cells per axis, ``(nx, ny[, nz])``, covering the box.
    quantities : str or sequence of str
        Any of ``"fields"``, ``"balance"``, ``"temperature"``, ``"pressure"``,
        ``"heat_flux"``, ``"viscosity"`` (a list or a comma-separated string); what
        they need is added (``attrs["quantities_added"]``).
    estimator : {"exact", "euler", "both"}
        ``exact``: free-flight integration along the event log; ``euler``: the thesis's;
        ``both``: the Euler flux and gravity terms then end in ``_euler``.
    kernel : {"volume", "point", "both"}
        Heaviside (the thesis's), Dirac, or both (point twins suffixed ``_point``).
        Balance terms and stresses use the volume kernel.
    snapshots : slice, optional
        Snapshot indices (see :meth:`CoarseGrain.run`).
    progress : bool
        Show a progress bar (silent when not on a terminal).
    threads : int, optional
        Threads of the parallel kernels (default: numba's setting, the cores).
    dimension : int or str, optional
        Dump or Universe: 2, 3, ``"2d"`` or ``"3d"`` (a dump: inferred, 2 when every z is
        equal; a Universe: default 3).
    box : sequence of float, optional
        Dump or Universe: box lengths, where the trajectory has none.
    periodic : sequence of bool, optional
        Dump or Universe: periodic axes (a dump: its boundary flags; a Universe: all).
    diameter : float or array, optional
        Dump or Universe: grain diameters, where the trajectory has no radius/diameter column.
    mass : float or array, optional
        Dump or Universe: grain masses (default the trajectory's, else 1).
    gravity : float
        Dump or Universe: gravitational acceleration along the last axis, downwards.
    dt : float, optional
        Dump only: the LAMMPS timestep (time = timestep x dt), required unless the dump
        has ``ITEM: TIME`` (``dump_modify time yes``).
    format, topology : optional
        A path MDAnalysis reads: its ``format`` and ``topology`` as ``MDAnalysis.Universe``
        takes them (a path that is neither a granpost run nor a LAMMPS dump is tried with
        MDAnalysis even without them).

    Returns
    -------
    xarray.Dataset
        Dims ``time``, ``interval`` (with ``interval_start``/``interval_end``),
        ``cell_x``, ``cell_y`` [, ``cell_z``], ``component``; see docs/fields.md.
        For runs too long for memory use :func:`coarse_grain_to_netcdf`.

    Raises
    ------
    CoarseGrainError
        Naming the argument that is wrong; :class:`EventLogError` for a log that does
        not match the snapshots.
    """
    opts = dict(dimension=dimension, box=box, periodic=periodic, diameter=diameter, mass=mass, gravity=gravity, dt=dt,
                format=format, topology=topology)
    cg = CoarseGrain(run, cells, quantities, estimator=estimator, kernel=kernel, **opts)
    start, stop, step = _selection(snapshots)
    return cg.run(start, stop, step, progress=progress, threads=threads).results


def coarse_grain_to_netcdf(run, out: str | Path, cells: Sequence[int], quantities: Iterable[str] | str = ("fields",),
                           estimator: str = "exact", kernel: str = "volume", *, chunk: int = 256,
                           snapshots: slice | None = None, progress: bool = False, threads: int | None = None,
                           overwrite: bool = False, dimension: int | None = None,
                           box: Sequence[float] | None = None, periodic: Sequence[bool] | None = None,
                           diameter=None, mass=None, gravity: float = 0.0, dt: float | None = None,
                           format: str | None = None, topology=None) -> Path:
    """Coarse-grain and write ``out`` (netCDF4, compressed) in time chunks: bounded memory.

    The file is written under a temporary name and renamed when complete, so an
    interrupted call leaves no partial netCDF behind.

    Parameters
    ----------
    run, cells, quantities, estimator, kernel, snapshots, progress, threads
        As :func:`coarse_grain`.
    out : str or pathlib.Path
        The netCDF file.
    chunk : int
        Snapshots held in memory at a time.
    overwrite : bool
        Replace an existing ``out`` (never the run itself; by default an existing ``out``
        is refused before any work).
    dimension, box, periodic, diameter, mass, gravity, dt, format, topology
        As :func:`coarse_grain` (third-party trajectories only).

    Returns
    -------
    pathlib.Path
        ``out``.
    """
    opts = dict(dimension=dimension, box=box, periodic=periodic, diameter=diameter, mass=mass, gravity=gravity, dt=dt,
                format=format, topology=topology)
    cg = CoarseGrain(run, cells, quantities, estimator=estimator, kernel=kernel, **opts)
    start, stop, step = _selection(snapshots)
    return cg.to_netcdf(out, start, stop, step, chunk=chunk, progress=progress, threads=threads, overwrite=overwrite)
