"""The batched coarse-graining (snapshots read and turned into fields together, intervals
stacked as replicas, granpost/coarse/stack.py) gives the datasets of the snapshot-by-snapshot
path: the batching only reorders work between kernel calls, never the sums within a cell."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr

import granpost
from granpost.coarse.analysis import CoarseGrain

ALL = "fields,balance,temperature,pressure,heat_flux,viscosity"


@pytest.fixture(scope="module")
def gravity_run(tmp_path_factory):
    """3D, gravity, a hard inelastic wall, a thermal floor and a periodic axis: every term."""
    sc = granpost.Scene.from_dict(dict(
        name="g3", dimension=3, box=[5.0, 5.0, 7.0], periodic=[True, False, False], gravity=0.5, restitution=0.9,
        particles=dict(count=40, diameter=1.0),
        walls=dict(y_low=dict(kind="hard", restitution=0.8), y_high=dict(kind="hard"),
                   z_low=dict(kind="thermal", temperature=2.0), z_high=dict(kind="hard")),
        initial=dict(kind="lattice", temperature=1.0, seed=3),
        time=dict(equilibrate=0.5, end=2.5, snapshot_every=0.05)))
    out = tmp_path_factory.mktemp("g3") / "g3.h5md"
    granpost.simulate(sc, out, progress=False)
    return out


def _both(run, cells, block, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # empty cells: NaN temperatures by design
        one = CoarseGrain(run, cells, ALL, **kw)
        one.block_size = 1  # snapshot by snapshot, one interval at a time
        many = CoarseGrain(run, cells, ALL, **kw)
        many.block_size = block
        return one.run(progress=False).results, many.run(progress=False).results


@pytest.mark.parametrize("block", [7, 256])
def test_batched_equals_one_by_one_2d(small_run, block):
    a, b = _both(small_run[0], (6, 6), block, estimator="both", kernel="both")
    assert a.sizes["interval"] > block or block == 256
    # identical, not merely close: same rows, same order in every cell sum
    xr.testing.assert_identical(a, b)


def test_batched_equals_one_by_one_3d_gravity(gravity_run):
    a, b = _both(gravity_run, (3, 3, 4), 16, estimator="both", kernel="both")
    assert float(np.abs(a.momentum_gravity).max()) > 0  # gravity terms present
    xr.testing.assert_identical(a, b)


@pytest.mark.parametrize("which", ["2d", "3d"])
def test_parallel_row_kernels_equal_one_by_one(small_run, gravity_run, which, monkeypatch):
    """The row kernels (event rows, line-of-centres segments and nodes) run their blocks of whole
    intervals side by side: every build parallel (no size threshold) on two threads, the
    batched dataset is still the one-by-one dataset to the bit."""
    import numba

    import granpost._numba as nb

    monkeypatch.setattr(nb, "PARALLEL_MIN_ITEMS", 0)
    before = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        run, cells = (small_run[0], (6, 6)) if which == "2d" else (gravity_run, (3, 3, 4))
        a, b = _both(run, cells, 8, estimator="both", kernel="both")
    finally:
        numba.set_num_threads(before)
    assert a.sizes["interval"] > 8
    xr.testing.assert_identical(a, b)


def test_batched_with_a_step_and_a_universe(small_run):
    run = granpost.open_run(small_run[0])
    one = CoarseGrain(run, (5, 5), "fields,balance")
    one.block_size = 1
    many = CoarseGrain(run, (5, 5), "fields,balance")
    xr.testing.assert_identical(one.run(step=3, progress=False).results, many.run(step=3, progress=False).results)
    # a trajectory without a block reader (an MDAnalysis Universe) reads its snapshots one by one
    u = run.to_universe()
    src = granpost.coarse.source.open_source(u, dimension=2, periodic=(True, False), diameter=1.0)
    assert src.read_block is None
    pos, vel = src.block([0, 2, 5])
    for f, k in enumerate([0, 2, 5]):
        p, v = src.frame(k)
        np.testing.assert_array_equal(pos[f], p)
        np.testing.assert_array_equal(vel[f], v)


def test_a_damaged_snapshot_inside_a_block_is_named(small_run, tmp_path):
    """A block read that fails is retried snapshot by snapshot, so the error names the snapshot."""
    import shutil

    import h5py

    path = tmp_path / "d.h5md"
    shutil.copy(small_run[0], path)
    with h5py.File(path, "r+") as f:
        f["particles/trajectory/position/value"][3, 0, 0] = np.nan
    with pytest.raises(granpost.CoarseGrainError, match=r"snapshot 3 \(t=.*\) has non-finite positions"):
        granpost.coarse_grain(path, (4, 4), "fields")


@pytest.mark.parametrize("which", ["2d walls", "3d periodic"])
def test_fields_without_pairs_equal_the_pairs_sums(small_run, make_periodic, tmp_path, which, monkeypatch):
    """Fields alone (and temperatures) go through one kernel that stores no (grain, cell) pairs;
    it gives the sums of the pairs to the bit."""
    import granpost.coarse.fields as F

    if which == "2d walls":
        run, cells = small_run[0], (6, 6)
    else:
        run, cells = tmp_path / "p3.h5md", (3, 4, 5)
        granpost.simulate(make_periodic(3, 300, 0.3, end=2.0, dt=0.1), run, progress=False)
    calls = []
    fused_fields = F._fused_volume_fields
    monkeypatch.setattr(F, "_fused_volume_fields", lambda *a: calls.append(1) or fused_fields(*a))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fused = granpost.coarse_grain(run, cells, "fields,temperature")
        assert calls  # the kernel without pairs ran
        monkeypatch.setattr(F, "_needs_pairs", lambda _plan: True)
        pairs = granpost.coarse_grain(run, cells, "fields,temperature")
    xr.testing.assert_identical(fused, pairs)


def test_blocks_keep_to_their_budgets_and_a_chunk(small_run, tmp_path, monkeypatch):
    """A block holds about 2^18 grains and 2^19 cell-snapshots, and never more snapshots than
    a chunk of the netCDF writer (its memory bound); the blocks read are those sizes."""
    run = small_run[0]
    coarse = CoarseGrain(run, (6, 6), "fields")
    assert coarse.block_size == min((1 << 18) // 100, (1 << 19) // 36)
    fine = CoarseGrain(run, (400, 400), "fields")  # 1.6e5 cells: the cell budget binds
    assert fine.block_size == (1 << 19) // 160_000 < (1 << 18) // 100
    sizes = []
    block = CoarseGrain._block

    def spy(self, ks, first):
        sizes.append(len(ks))
        return block(self, ks, first)

    monkeypatch.setattr(CoarseGrain, "_block", spy)
    n = granpost.open_run(run).n_snapshots
    CoarseGrain(run, (6, 6), "fields").run(progress=False)
    assert sizes == [n]  # the whole run in one block: under both budgets
    sizes.clear()
    CoarseGrain(run, (6, 6), "fields").to_netcdf(tmp_path / "f.nc", chunk=7, progress=False)
    assert max(sizes) == 7 and sum(sizes) == n


def test_chunk_rows_join_blocks_as_concatenate_does():
    """A chunk's rows gathered block by block are ``np.concatenate`` of the blocks' slices, to
    the bit; one block holding the whole chunk is taken as it is (a view, no copy); a chunk
    given too many or too few rows is an error naming the variable."""
    from granpost.coarse.dataset import ChunkRows

    rng = np.random.default_rng(7)
    blocks = [rng.normal(size=(m, 5, 2)) for m in (4, 6, 3)]
    cuts = [(1, 4), (0, 6), (0, 2)]  # the first block's first row and the last's last belong elsewhere
    rows = ChunkRows(sum(b - a for a, b in cuts))
    for blk, (a, b) in zip(blocks, cuts):
        rows.add("v", blk, a, b)
    got = rows.arrays()["v"]
    want = np.concatenate([blk[a:b] for blk, (a, b) in zip(blocks, cuts)])
    assert got.dtype == want.dtype and np.array_equal(got, want)
    whole = ChunkRows(4)
    whole.add("v", blocks[1], 1, 5)
    assert np.shares_memory(whole.arrays()["v"], blocks[1]) and np.array_equal(whole.arrays()["v"], blocks[1][1:5])
    over = ChunkRows(3)
    with pytest.raises(ValueError, match="v: 4 rows given to a chunk of 3"):
        over.add("v", blocks[0], 0, 4)
    short = ChunkRows(5)
    short.add("w", blocks[0], 0, 4)
    with pytest.raises(ValueError, match="w: 4 of the chunk's 5 rows"):
        short.arrays()
