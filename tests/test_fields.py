"""Cell fields at a snapshot (granpost/coarse/fields.py) against brute-force quadrature (tests/naive.py)."""

from __future__ import annotations

import numpy as np
import pytest

from granpost.coarse import CoarseGrain, Source
from tests import naive


def _source(pos, vel, box, periodic, R=0.5, m=1.0):
    n, d = pos.shape
    return Source(name="hand-made", dimension=d, box=np.asarray(box, float), periodic=tuple(periodic),
                  radius=np.full(n, R), mass=np.full(n, m), gravity=0.0, walls=not all(periodic),
                  times=np.zeros(1), read_frame=lambda _k: (pos.copy(), vel.copy()), run=None)


def test_cell_fields_against_quadrature():
    # five discs on a 3 x 2 grid of a 3 x 2 box: across cell walls, in a corner, across
    # the periodic x boundary, one wholly inside a cell
    pos = np.array([[1.0, 0.7], [1.9, 1.05], [0.2, 1.4], [2.5, 0.5], [1.5, 1.5]])
    vel = np.array([[1.0, -0.5], [0.3, 0.2], [-1.2, 0.7], [0.0, 2.0], [0.5, 0.5]])
    src = _source(pos, vel, (3.0, 2.0), (True, False))
    ds = CoarseGrain(src, (3, 2), "fields").run(progress=False).results
    # the disc across x = 0 contributes on both sides: the reference sums its two images
    images = np.concatenate([pos, pos[[2]] + [3.0, 0.0]])
    vimg = np.concatenate([vel, vel[[2]]])
    edges = [np.linspace(0, 3, 4), np.linspace(0, 2, 3)]
    M, P, K, N = naive.cell_fields(images, vimg, 0.5, 1.0, edges)
    # the quadrature of disc_box is exact to about 1e-10 of a disc's area
    tol = 1e-8
    np.testing.assert_allclose(ds.mass.isel(time=0).values, M, atol=tol)
    np.testing.assert_allclose(ds.momentum.isel(time=0).values, P, atol=tol)
    np.testing.assert_allclose(ds.kinetic_energy.isel(time=0).values, K, atol=tol)
    np.testing.assert_allclose(ds.number.isel(time=0).values, N, atol=tol)
    # point kernel: each disc wholly in the cell of its centre
    dp = CoarseGrain(src, (3, 2), "fields", kernel="point").run(progress=False).results
    cell = np.floor(pos / [1.0, 1.0]).astype(int)
    Mp = np.zeros((3, 2))
    for ix, iy in cell:
        Mp[ix, iy] += 1.0
    np.testing.assert_array_equal(dp.mass_point.isel(time=0).values, Mp)


@pytest.mark.parametrize("d", [2, 3])
def test_end_sums_kernel_against_the_pair_by_pair_reference(d):
    """``_kernels.scatter.end_sums`` (the exact balance's terms at an interval's ends) against
    ``naive.end_sums`` on random pairs of grains of two densities, with a cell no pair reaches.
    The same sums in the same order, ``|v|²`` grouped as the reference's dot product or not:
    round-off, 1e-13 of each sum's scale (a few hundred terms of order one)."""
    from granpost._kernels.scatter import end_sums

    rng = np.random.default_rng(5 + d)
    nc, n_rows, n_grains = 6, 400, 30
    cell = rng.integers(0, nc - 1, n_rows)  # the last cell stays empty
    particle = rng.integers(0, n_grains, n_rows)
    vol = rng.uniform(0.0, 0.5, n_rows)
    vel = rng.normal(size=(n_grains, d))
    density = np.where(np.arange(n_grains) % 2, 1.0, 2.5)
    got = np.zeros(nc), np.zeros((nc, d)), np.zeros(nc)
    end_sums(cell, particle, vol, density, vel, *got)
    for g, r, name in zip(got, naive.end_sums(cell, particle, vol, density, vel, nc), ("M", "P", "K")):
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-13 * np.abs(r).max(), err_msg=name)
        assert not np.any(g[-1])


@pytest.mark.parametrize("d", [2, 3])
def test_pair_fields_kernel_against_the_entry_by_entry_reference(d):
    """``_kernels.scatter.pair_fields`` (the fields and kinetic stresses of stored pairs, a
    snapshot at a time) against ``naive.pair_fields`` on random pairs of two snapshots, two grain
    sizes and a cell no pair reaches.  The same sums in the same order, the products grouped
    differently: round-off, 1e-13 of each variable's scale (a few hundred terms of order one).
    The outputs start uninitialised: the kernel writes every cell."""
    from granpost._kernels.scatter import pair_fields

    rng = np.random.default_rng(3 + d)
    F, nc, n_rows, n_grains = 2, 7, 300, 40
    particle = np.sort(rng.integers(0, F * n_grains, n_rows))  # grain f n + i: the pairs grain by grain
    cell = rng.integers(0, nc - 1, n_rows)  # the last cell stays empty
    vol = rng.uniform(0.0, 0.5, n_rows)
    vel = rng.normal(size=(F * n_grains, d))
    density = np.where(np.arange(n_grains) % 2, 1.0, 2.5)
    volume = np.where(np.arange(n_grains) % 2, 0.8, 1.9)
    shapes = dict(mass=(), momentum=(d,), ke_components=(d,), number=(), number_velocity=(d,),
                  pressure_kinetic=(d, d), heat_flux_kinetic=(d,), lab_momentum_flux=(d, d), lab_energy_flux=(d,))
    got = {k: np.full((F * nc,) + sh, np.nan) for k, sh in shapes.items()}
    bounds = np.searchsorted(particle, np.arange(F + 1) * n_grains).astype(np.int64)
    pair_fields(bounds, n_grains, cell, particle, vol, vel, density, volume, 3, got["mass"], got["momentum"],
                got["ke_components"], got["number"], got["number_velocity"], np.empty((nc, 2 + 5 * d + 2 * d * d)),
                np.empty((nc, d)), got["pressure_kinetic"], got["heat_flux_kinetic"], got["lab_momentum_flux"],
                got["lab_energy_flux"])
    for f in range(F):
        sel = slice(bounds[f], bounds[f + 1])
        ref = naive.pair_fields(cell[sel], particle[sel], particle[sel] - f * n_grains, vol[sel], vel, density, volume,
                                nc)
        for key, val in ref.items():
            np.testing.assert_allclose(got[key][f * nc:(f + 1) * nc], val, rtol=0, atol=1e-13 * np.abs(val).max(),
                                       err_msg=f"{key}, snapshot {f}")
        assert got["mass"][(f + 1) * nc - 1] == 0.0 and not got["pressure_kinetic"][(f + 1) * nc - 1].any()


@pytest.mark.parametrize("d", [2, 3])
def test_by_column_is_numpy_reduction_to_the_bit(d):
    """``_arrays.by_column`` (a short last axis reduced a column at a time, used for the kinetic
    energy, the collision normals' lengths and the log's checks) gives numpy's ``sum`` and
    ``max`` over that axis to the bit, NaN included."""
    from granpost.coarse._arrays import by_column

    rng = np.random.default_rng(5 + d)
    x = rng.normal(size=(4, 1000, d)) * 10.0 ** rng.integers(-8, 8, size=(4, 1000, d))
    x[1, 7, d - 1] = np.nan
    np.testing.assert_array_equal(by_column(x, np.add), x.sum(-1))
    np.testing.assert_array_equal(by_column(np.abs(x), np.maximum), np.abs(x).max(-1))
    np.testing.assert_array_equal(np.sqrt(by_column(x * x, np.add)), np.linalg.norm(x, axis=-1))


@pytest.mark.parametrize("d", [2, 3])
def test_prepared_block_against_grain_by_grain(d):
    """``prepare_block`` (one kernel pass per block) against ``naive.prepared_block``: the
    wrapped positions to the bit (``np.mod`` is Python's float ``%``); the centre of mass with
    the periodic caps by quadrature, to 1e-12 of the box (the quadrature's 1e-13 and the sums'
    round-off over 40 grains of ~10); the kinetic energy to 1e-14 relative (summation order);
    the walls' check naming the same first snapshot.  12 spheres in 3D, two across x = 0: a
    sphere cut by the boundary costs the quadrature 0.4 s."""
    from granpost.coarse.fields import prepare_block

    rng = np.random.default_rng(10 + d)
    F, n = 4, (40 if d == 2 else 12)
    box = np.array([6.0, 5.0, 7.0][:d])
    periodic = (True, False, True)[:d]
    R = rng.uniform(0.3, 0.6, n)
    mass = rng.uniform(0.5, 2.0, n)
    src = Source(name="t", dimension=d, box=box, periodic=periodic, radius=R, mass=mass, gravity=0.0, walls=True,
                 times=np.arange(F, dtype=float), read_frame=None, run=None)
    pos = np.empty((F, n, d))
    for a in range(d):  # periodic: unwrapped (images and grains across the boundary); walls: inside
        pos[:, :, a] = rng.uniform(-box[a], 2 * box[a], (F, n)) if periodic[a] else rng.uniform(R, box[a] - R, (F, n))
    k = 5 if d == 2 else 2
    pos[:, :k, 0] = rng.uniform(-0.5, 0.5, (F, k))  # across x = 0 (= L) once wrapped
    pos[2, 7, 1] = box[1] - R[7] + 1e-3  # snapshot 2 reaches beyond the top wall of y
    pos[3, 8, 1] = R[8] - 1e-3  # and snapshot 3 the bottom one
    vel = rng.normal(size=(F, n, d))
    got = prepare_block(src, pos, vel, 1e-9)
    out, com, com_point, ke, outside = naive.prepared_block(pos, vel, box, periodic, R, mass, src.density, 1e-9,
                                                           np.zeros(d))
    np.testing.assert_array_equal(got.pos, out)
    np.testing.assert_allclose(got.com, com, rtol=0, atol=1e-12 * box.max())
    np.testing.assert_allclose(got.com_point, com_point, rtol=0, atol=1e-14 * box.max())
    np.testing.assert_allclose(got.kinetic_energy, ke, rtol=1e-14)
    assert got.outside == outside == 2
    # the caps matter: without them the volume-kernel centre differs
    assert np.abs(got.com - got.com_point)[:, 0].min() > 1e-6
    assert prepare_block(src, pos[:2], vel[:2], 1e-9).outside == -1


@pytest.mark.parametrize("d", [2, 3])
def test_centre_of_mass_sums_the_grains_in_order(d):
    """The lab-frame part of the centre of mass (no periodic axis) is Σ_i m_i x_i / M, each
    component summed over the grains in their order: to the bit the plain loop."""
    from granpost.coarse.fields import prepare_block

    rng = np.random.default_rng(d)
    F, n = 5, 237
    box = np.full(d, 20.0)
    mass = rng.uniform(0.5, 2.0, n)
    src = Source(name="t", dimension=d, box=box, periodic=(False,) * d, radius=np.full(n, 0.5), mass=mass,
                 gravity=0.0, walls=True, times=np.arange(F, dtype=float), read_frame=None, run=None)
    pos = rng.uniform(0.5, 19.5, (F, n, d))
    p = prepare_block(src, pos, rng.normal(size=pos.shape))
    com, com_point = p.com, p.com_point
    M = mass.sum()
    for f in range(F):
        for a in range(d):
            s = 0.0
            for i in range(n):
                s += mass[i] * pos[f, i, a]
            assert com[f, a] == s / M and com_point[f, a] == s / M


@pytest.mark.parametrize("d", [2, 3])
def test_temperature_sums_kernel_against_numpy_snapshot_by_snapshot(d):
    """``TemperatureSums.add`` of a block (one kernel pass) against ``naive.temperature_sums``
    (numpy, one snapshot at a time): the same bits, empty cells included, from ``start`` on,
    and a lone snapshot as a block of one."""
    from granpost.coarse.fields import CellFields
    from granpost.coarse.temperature import TemperatureSums

    rng = np.random.default_rng(3 + d)
    F, nc = 6, 50
    N = rng.uniform(0.0, 3.0, (F, nc))
    N[rng.random((F, nc)) < 0.3] = 0.0  # empty cells
    fields = CellFields(mass=rng.uniform(0.5, 2.0, (F, nc)) * (N > 0), momentum=rng.normal(size=(F, nc, d)),
                        ke_components=rng.uniform(0.0, 2.0, (F, nc, d)), number=N,
                        number_velocity=rng.normal(size=(F, nc, d)))
    got = TemperatureSums.zeros(nc, d)
    got.add(fields, start=2)
    got.add(CellFields(**{k: v[1] for k, v in vars(fields).items() if v is not None}))
    want = TemperatureSums.zeros(nc, d)
    args = (fields.number, fields.mass, fields.momentum, fields.ke_components, fields.number_velocity)
    naive.temperature_sums(*args, 2, want.samples, want.number, want.t1, want.ke, want.velocity)
    naive.temperature_sums(*(a[1:2] for a in args), 0, want.samples, want.number, want.t1, want.ke, want.velocity)
    for k in ("samples", "number", "t1", "ke", "velocity"):
        np.testing.assert_array_equal(getattr(got, k), getattr(want, k), err_msg=k)
    assert got.count == 5
    assert got.samples.min() < 5 == got.samples.max()  # some cells empty in some snapshots, some never


@pytest.mark.parametrize("d", [2, 3])
def test_contact_velocity_against_the_grid_cell_of_each_contact(d):
    """The heat flux's local mean velocity at each contact point (one kernel pass) against
    ``naive.contact_velocity`` (``Grid.cell_of`` point by point): the same bits, for contacts
    across a periodic boundary, beyond a wall (clipped), and in several replicas."""
    from granpost.coarse.eventlog import Collisions
    from granpost.coarse.fields import VolumeFields
    from granpost.coarse.stress import _local_velocity
    from granpost.geometry import Grid

    rng = np.random.default_rng(7 + d)
    grains, F = 20, 3
    box = (6.0, 5.0, 4.0)[:d]
    periodic = (True, False, True)[:d]
    grid = Grid.from_box(box, (4, 3, 2)[:d], periodic)
    n = 200
    i = rng.integers(0, grains * F, n)
    j = (i // grains) * grains + rng.integers(0, grains, n)  # a partner in the same replica
    rad = rng.uniform(0.3, 0.6, grains * F)
    rj = rng.uniform(-1.0, np.array(box) + 1.0, (n, d))  # some outside: wrapped or clipped
    rij = rng.normal(size=(n, d))
    N = rng.uniform(0.0, 2.0, F * grid.n_cells)
    N[::4] = 0.0
    nv = rng.normal(size=(F * grid.n_cells, d))
    z = np.zeros((n, d))
    coll = Collisions(i=i, j=j, ri=z, rj=rj, rij=rij, dpi=z, dpi_el=z)
    src = Source(name="t", dimension=d, box=np.array(box), periodic=periodic, radius=rad[:grains], mass=np.ones(grains),
                 gravity=0.0, walls=True, times=np.arange(2.0), read_frame=None, run=None).stacked(F)
    assert np.array_equal(src.radius, np.tile(rad[:grains], F))
    rad = src.radius
    fields = VolumeFields(mass=N, momentum=nv, ke_components=nv, number=N, number_velocity=nv)
    got = _local_velocity(coll, src, grid, fields)
    np.testing.assert_array_equal(got, naive.contact_velocity(i, j, rj, rij, rad, grid, grains, N, nv))
