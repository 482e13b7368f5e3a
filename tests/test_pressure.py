"""Pressure tensors, heat flux and viscosity per cell (docs/physics.md §5-§7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import granpost
import naive
from conftest import periodic_scene
from granpost import Scene, coarse_grain
from granpost import transport as st
from granpost.coarse import stress as cst
from granpost.coarse.eventlog import Collisions, EventRows

CELLS = lambda ds: [d for d in ds.dims if d.startswith("cell_")]  # noqa: E731


def _global(ds, name):
    """Box average of a per-interval cell tensor, weighted by interval length."""
    dt = (ds.interval_end - ds.interval_start)
    return float((ds[name] * dt).mean(CELLS(ds)).sum("interval") / dt.sum())


@pytest.fixture(scope="module")
def periodic_runs(tmp_path_factory):
    runs = {}
    for d, phi in ((2, 0.3), (2, 0.5), (3, 0.3)):
        sc = periodic_scene(d, 1000, phi, end=30.0, dt=1.0, time=dict(equilibrate=10.0, end=40.0, snapshot_every=1.0))
        path = tmp_path_factory.mktemp("p") / f"p{d}{phi}.h5md"
        granpost.simulate(sc, path, progress=False)
        runs[d, phi] = granpost.open_run(path)
    return runs


@pytest.mark.parametrize("key", [(2, 0.3), (3, 0.3)])
def test_line_of_centres_stress_sums_to_the_virial(periodic_runs, key):
    run = periodic_runs[key]
    d = key[0]
    ds = coarse_grain(run, (5,) * d, "pressure")
    Ac = float(np.prod(ds.attrs["cell_size"]))
    dt = ds.interval_end - ds.interval_start
    vir = np.asarray(run.attrs["virial"]).reshape(d, d)
    for name in ("ik", "ik_volume"):
        tot = (ds[f"pressure_collisional_{name}"] * Ac * dt).sum(["interval"] + CELLS(ds)).values
        np.testing.assert_allclose(tot, vir, rtol=0, atol=1e-10 * np.abs(vir).max())
    # the thesis definition sums to zero over the box (sum_c K_c = 0 for every grain): only
    # grains cut by a cell wall contribute, which is why its pressure is far too low
    th = (ds.pressure_collisional_thesis * Ac * dt).sum(["interval"] + CELLS(ds)).values
    assert np.abs(th).max() <= 1e-10 * np.abs(vir).max()


@pytest.mark.parametrize("key,eos", [((2, 0.3), naive.henderson), ((2, 0.5), naive.henderson),
                                     ((3, 0.3), naive.carnahan_starling)])
def test_equation_of_state_with_line_of_centres_stress(periodic_runs, key, eos):
    # Henderson's and Carnahan-Starling's forms are within 0.5 % of simulation data here;
    # 30 time units of 1000 grains give a statistical error near 0.5 %: 2 % tolerance
    run = periodic_runs[key]
    d, phi = key
    ds = coarse_grain(run, (4,) * d, "pressure")
    n = run.scene.count / run.scene.box_volume
    T = ds.attrs["kinetic_temperature"]
    pcol = sum(_global(ds.isel(component=a, component2=a), "pressure_collisional_ik") for a in range(d)) / d
    assert 1 + pcol / (n * T) == pytest.approx(eos(phi), rel=0.02)
    # per cell, the same comparison the thesis draws (fig. 4.27)
    assert float(ds.eos_ik.mean()) == pytest.approx(eos(phi), rel=0.02)
    assert float(ds.eos_reference.mean()) == pytest.approx(eos(phi), rel=0.02)


def test_thesis_definition_misses_the_pressure(tmp_path):
    # the thesis's system, phi = 0.589, 19 x 19 cells
    path = tmp_path / "tw.h5md"
    granpost.simulate("thermal-walls-300", path, progress=False, updates={"time.equilibrate": 20.0, "time.end": 40.0})
    ds = coarse_grain(path, (19, 19), "pressure")
    bulk = dict(cell_y=slice(3, 16))
    th, ik, ref = (float(ds[v].isel(**bulk).mean()) for v in ("eos_thesis", "eos_ik", "eos_reference"))
    # p/(nT) - 1 is the collisional part: the thesis definition recovers well under a fifth of it
    assert th - 1 < 0.2 * (ik - 1)
    assert ik == pytest.approx(ref, rel=0.1)  # inhomogeneous (a temperature gradient): 10 %


def test_pressure_independent_of_cell_size(periodic_runs):
    # fig. 4.25: 3x3 to 18x18 cells; the cell-averaged p/(nT) of each grid agrees with the
    # coarsest within three standard errors of the cell scatter
    run = periodic_runs[2, 0.5]
    vals = {}
    for c in (3, 6, 12, 18):
        e = coarse_grain(run, (c, c), "pressure").eos_ik.values.ravel()
        vals[c] = (e.mean(), e.std(ddof=1) / math.sqrt(e.size))
    m0, s0 = vals[3]
    for c, (m, s) in vals.items():
        assert abs(m - m0) < 3 * math.hypot(s, s0) + 1e-12, (c, m, m0)


def test_bulk_pressure_equals_wall_pressure(tmp_path):
    # chapter 8's piston: elastic discs between hard walls; in the bulk P_yy equals the
    # momentum the walls receive per unit time and length
    doc = dict(name="hard-walls", dimension=2, box=[20.0, 20.0], periodic=[True, False],
               particles=dict(count=150, diameter=1.0), restitution=1.0,
               walls=dict(y_low=dict(kind="hard", restitution=1.0), y_high=dict(kind="hard", restitution=1.0)),
               initial=dict(kind="random", temperature=1.0, seed=4),
               time=dict(equilibrate=10.0, end=210.0, snapshot_every=0.5))
    path = tmp_path / "hw.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    ds = coarse_grain(path, (4, 5), "pressure")
    pw = 0.5 * (ds.pressure_wall_y_low.mean("cell_x") + ds.pressure_wall_y_high.mean("cell_x"))
    for name in ("ik", "ik_volume"):
        pyy = ds[f"pressure_total_{name}"].sel(component="y", component2="y").isel(cell_y=slice(1, 4)).mean(["cell_x", "cell_y"])
        # statistical error from 8 blocks of 25 time units
        diff = (pyy - pw).values
        blocks = np.array([b.mean() for b in np.array_split(diff, 8)])
        err = blocks.std(ddof=1) / math.sqrt(8)
        assert abs(diff.mean()) < 3 * err + 1e-12, (name, diff.mean(), err)
    assert float(pw.mean()) > 0.5


def test_heat_flux_carries_the_wall_input(tmp_path):
    # elastic gas between thermal walls T = 1 (bottom) and 5 (top): no dissipation, so in the
    # steady state the heat crossing every row equals what the hot wall puts in per unit time
    path = tmp_path / "hf.h5md"
    granpost.simulate("thermal-walls-300-elastic", path, progress=False,
                      updates={"time.equilibrate": 100.0, "time.end": 300.0, "time.snapshot_every": 0.5})
    ds = coarse_grain(path, (4, 5), "balance,heat_flux")
    L = 20.0
    dt = (ds.interval_end - ds.interval_start)
    J_in = float(ds.energy_wall.isel(cell_y=-1).sum()) / float(dt.sum())
    J_out = float(ds.energy_wall.isel(cell_y=0).sum()) / float(dt.sum())
    assert J_in > 0 and J_out == pytest.approx(-J_in, rel=0.05)
    q = ds.heat_flux_total.sel(component="y").mean("cell_x") * L  # (interval, cell_y)
    for row in (1, 2, 3):
        x = q.isel(cell_y=row).values + J_in  # zero on average
        blocks = np.array([b.mean() for b in np.array_split(x, 8)])
        err = blocks.std(ddof=1) / math.sqrt(8)
        # statistical error, plus 5 % for the discretisation of a flux through planes by
        # cell averages next to the Knudsen layers
        assert abs(x.mean()) < 3 * err + 0.05 * J_in, (row, x.mean(), err, J_in)
    # collisional transfer dominates at phi = 0.589
    assert abs(float(ds.heat_flux_collisional.sel(component="y").mean())) > abs(
        float(ds.heat_flux_kinetic_flow.sel(component="y").mean()))


def test_elastic_inelastic_split(tmp_path):
    path = tmp_path / "in.h5md"
    granpost.simulate("thermal-walls-300-q010", path, progress=False, updates={"time.equilibrate": 10.0, "time.end": 20.0})
    run = granpost.open_run(path)
    ds = coarse_grain(run, (6, 6), "pressure")
    q = run.scene.inelasticity
    for name in ("thesis", "ik", "ik_volume"):
        el, inel = ds[f"pressure_collisional_{name}_elastic"], ds[f"pressure_collisional_{name}_inelastic"]
        np.testing.assert_allclose(inel, -q * el, atol=1e-10 * float(np.abs(el).max()))  # B.7, constant q
        np.testing.assert_allclose(el + inel, ds[f"pressure_collisional_{name}"], atol=1e-12 * float(np.abs(el).max()))
    # the local energy sink adds up to the energy the collisions lose (B.8), never a gain
    ev = run.events.load()
    pair = ev.j.values >= 0
    dE = 0.5 * ((ev.velocity_i_after**2 - ev.velocity_i_before**2).sum("component")
                + (ev.velocity_j_after**2 - ev.velocity_j_before**2).sum("component")).values[pair]
    sink = float(ds.energy_collision_inelastic.sum())
    assert sink == pytest.approx(dE.sum(), rel=1e-9) and sink < 0
    assert float(np.abs(ds.energy_collision_elastic.sum())) < 1e-9 * abs(sink)  # elastic parts cancel


def test_stresses_against_naive_references():
    rng = np.random.default_rng(5)
    R = 0.5
    edges = [np.linspace(0, 6, 7), np.linspace(0, 4, 5)]
    ri = rng.uniform(1.5, 4.0, (6, 2))
    e = rng.normal(size=(6, 2))
    rij = e / np.linalg.norm(e, axis=1)[:, None]
    dpi = rng.normal(size=(6, 2))
    grid = granpost.geometry.Grid((0.0, 0.0), (6.0, 4.0), (6, 4), (False, False))
    coll = Collisions(i=np.zeros(6, int), j=np.zeros(6, int), ri=ri, rj=ri - rij, rij=rij, dpi=dpi, dpi_el=dpi)

    class Src:
        dimension = 2
        periodic = (False, False)
        box = np.array([6.0, 4.0])
        radius = np.full(1, R)
        volume = np.full(1, math.pi * R * R)
        density = np.full(1, 1 / (math.pi * R * R))
        mass = np.ones(1)

    out = cst.collisional(coll, None, Src, grid, None, {"ik"})
    ref = naive.ik_stress_cells(ri, rij, dpi, edges)
    # the sampled fractions are off by at most 2/n = 1e-4 per crossing
    np.testing.assert_allclose(out["ik"].reshape(ref.shape), ref, atol=4e-4 * np.abs(dpi).max())
    # thesis definition: first moments by quadrature
    rows = EventRows(time=np.zeros(6), particle=np.zeros(6, int), position=ri, wall=np.zeros(6, int), va=dpi,
                     vb=np.zeros((6, 2)), dv_el=dpi)
    th = cst.collisional(coll, rows, Src, grid, None, {"thesis"})["thesis"]
    ref = naive.thesis_stress_cells(ri, dpi, 1 / (math.pi * R * R), R, edges)
    np.testing.assert_allclose(th.reshape(ref.shape), ref, atol=1e-9)


@pytest.mark.parametrize("block_bytes", [0, 16 * 49 * 20, None],
                         ids=["blocks of LAG_BLOCK", "blocks of 20 by their spectra's bytes", "one block"])
def test_correlations_of_more_series_than_a_block_against_direct_loops(block_bytes, monkeypatch):
    """The lagged sums run over the series in blocks of ``LAG_BLOCK`` (``LAG_BLOCK_BYTES`` = 0:
    as a long run's series, whose spectra fill the budget): 3 x 13 cells (39 series, the last
    block partly filled) each give the direct loops' correlations (the FFT's round-off, as for
    one series); with a budget of 20 series' spectra (48 steps are padded to 96, 49 complex
    numbers a spectrum), blocks of 20 and 19; with the default budget, all 39 in one block."""
    if block_bytes is not None:
        monkeypatch.setattr(st, "LAG_BLOCK_BYTES", block_bytes)
    assert 39 % st.LAG_BLOCK and 39 > 2 * st.LAG_BLOCK
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.normal(size=(48, 3, 13)), axis=0) * 0.1 + rng.normal(size=(48, 3, 13))
    got = st.thesis_correlations(x)
    for a in range(3):
        for b in range(13):
            unb, bia, cov = naive.autocorrelations(list(x[:, a, b]))
            for key, ref in (("unbiased", unb), ("biased", bia), ("covariance", cov)):
                np.testing.assert_allclose(got[key][:, a, b], ref, rtol=1e-10, atol=1e-12, err_msg=key)
    # no steps, or no series: empty, in the input's shape
    for shape in ((0, 3), (0,), (5, 0)):
        assert st.autocorr_thesis_unbiased(np.zeros(shape)).shape == shape


def test_green_kubo_and_helfand_against_direct_loops():
    rng = np.random.default_rng(2)
    x = np.cumsum(rng.normal(size=64)) * 0.1 + rng.normal(size=64)
    unb, bia, cov = naive.autocorrelations(list(x))
    np.testing.assert_allclose(st.autocorr_thesis_unbiased(x), unb, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(st.autocorr_thesis_biased(x), bia, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(st.autocov_fft(x), cov, rtol=1e-10, atol=1e-12)
    # the three from one call (two FFTs): the same to the bit, on a set of series
    xs = np.stack([x, x[::-1], 2 * x], axis=1)
    both = st.thesis_correlations(xs)
    np.testing.assert_array_equal(both["unbiased"], st.autocorr_thesis_unbiased(xs))
    np.testing.assert_array_equal(both["biased"], st.autocorr_thesis_biased(xs))
    np.testing.assert_array_equal(both["covariance"], st.autocov_fft(xs))
    assert st.green_kubo(cov, 0.1) == pytest.approx(0.1 * cov[:33].sum())
    A = np.zeros((64, 2, 2))
    A[:, 0, 1] = A[:, 1, 0] = x
    eta, t, msd = st.einstein_helfand(A, 0.1, volume=2.0, T=1.5, window=(0.5, 2.0))
    ref = naive.helfand_msd(x, 20) / (2 * 2.0 * 1.5)
    np.testing.assert_allclose(msd, ref, rtol=1e-12)
    sel = (t >= 0.5) & (t <= 2.0)
    assert eta == pytest.approx(np.polyfit(t[sel], ref[sel], 1)[0], rel=1e-10)


def test_viscosity_of_hard_spheres_against_enskog(tmp_path):
    # Einstein-Helfand from the exactly integrated stress, 256 elastic spheres at phi = 0.3,
    # 1000 time units (about 1.3e6 collisions).  Enskog with the Chapman-Cowling correction
    # gives 0.731 (tests/naive.py); simulations (Alder, Gass & Wainwright, J. Chem. Phys. 53,
    # 3813 (1970); Sigurgeirsson & Heyes, Mol. Phys. 101, 469 (2003)) find eta/eta_E within a
    # few per cent of 1 at this density.  Four independent 500-unit runs gave 0.64-0.80
    # (a spread of 10 %), so 1000 units leave about 7 %: the 15 % of the issue is twice that.
    sc = periodic_scene(3, 256, 0.3, end=1005.0, dt=0.5, log=True).with_updates({"time.equilibrate": 5.0})
    path = tmp_path / "eta.h5md"
    granpost.simulate(sc, path, progress=False)
    ds = coarse_grain(path, (1, 1, 1), "viscosity")
    T = ds.attrs["kinetic_temperature"]
    assert float(ds.eta_box) == pytest.approx(naive.enskog_viscosity_3d(0.3, T=T), rel=0.15)
    assert ds.eta_box.attrs["mean_free_time"] == pytest.approx(0.1, rel=0.1)


def test_viscosity_fields_2d(tmp_path):
    path = tmp_path / "v.h5md"
    granpost.simulate("thermal-walls-300", path, progress=False, updates={"time.equilibrate": 20.0, "time.end": 40.0})
    ds = coarse_grain(path, (5, 5), "viscosity")
    for v in ("eta_d1_ik", "eta_d2_ik", "eta_gk_unbiased_ik", "eta_gk_biased_ik", "eta_gk_covariance_ik",
              "eta_gk_covariance_thesis", "eta_theory", "eta_enskog"):
        assert v in ds and ds[v].dims == ("cell_x", "cell_y") and ds[v].attrs["units"], v
    assert "eta_box" not in ds  # walls: no box viscosity
    assert np.all(ds.eta_theory > 0)
    # at phi ~ 0.6 Enskog's collisional transfer makes the viscosity several times the dilute gas's
    assert np.all(ds.eta_enskog > 2 * ds.eta_theory)


@pytest.mark.parametrize("cells,n", [((5, 4), 40), ((9, 7), 40), ((5, 4), 200)])
def test_volume_line_of_centres_kernel_matches_the_disc_integrals_at_its_nodes(cells, n):
    """``line_of_centres_tensors`` (2D, the lean disc routine) against ``naive.line_of_centres_volume``:
    random contacts in a box periodic in x with walls in y, on cells larger than a diameter and
    smaller (spans of 2 and 3 cells); 200 contacts make several of the kernel's batches of nodes
    (``scatter.NODE_BATCH``) and a short last one.  Each naive integral is a quadrature good to
    ~1e-13 of R² (naive._QUAD); 1e-10 of the tensors' scale leaves room for the sums of a few
    hundred."""
    from granpost._kernels.scatter import line_of_centres_tensors
    from granpost.geometry.grid import _max_span

    rng = np.random.default_rng(11)
    box, periodic, R = np.array([6.0, 5.0]), np.array([True, False]), 0.5
    rj = np.column_stack([rng.uniform(0, box[0], n), rng.uniform(R, box[1] - R, n)])
    ang = rng.uniform(0, 2 * math.pi, n)
    rij = 2 * R * np.column_stack([np.cos(ang), np.sin(ang)])
    # keep both centres (and so every node's disc) inside the walls
    ok = (rj[:, 1] + rij[:, 1] > R) & (rj[:, 1] + rij[:, 1] < box[1] - R)
    rj, rij = rj[ok], rij[ok]
    dpi = rng.normal(size=rij.shape)
    s, w = np.polynomial.legendre.leggauss(6)
    nodes, weights = 0.5 * (s + 1.0), 0.5 * w
    grid = granpost.geometry.Grid.from_box(box, cells, periodic)
    lo, h, shape, per = grid._arrays()
    m = rj.shape[0]
    P, Pe = np.zeros((grid.n_cells, 2, 2)), np.zeros((grid.n_cells, 2, 2))
    line_of_centres_tensors(m, np.array([0, m]), _max_span(R, h), rj, rij, np.zeros(m, np.int64), np.array([R]),
                            np.array([math.pi * R * R]), dpi, dpi, nodes, weights, lo, h, shape, per, box,
                            np.zeros(m, np.int64), P, Pe)
    ref = naive.line_of_centres_volume(rj, rij, dpi, R, nodes, weights, [grid.edges(0), grid.edges(1)], box, periodic)
    np.testing.assert_allclose(P.reshape(ref.shape), ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    np.testing.assert_array_equal(P, Pe)
    # every collision's weights sum to one over the cells (the nodes' discs lie inside)
    np.testing.assert_allclose(P.sum(0), np.einsum("ka,kb->ab", dpi, rij), rtol=1e-12)


def test_running_sums_continue_row_after_row_as_numpy_sums_the_whole_series():
    """_kernels.flow.add_rows continues a running sum block after block: against the entry by
    entry reference, and to the bit against numpy's sum of the whole series along its leading
    axis (what Derivation.add had computed by joining the running sum and the block), for
    float64 blocks and for float32 ones as a file stores them."""
    from granpost._kernels import flow

    rng = np.random.default_rng(3)
    series = rng.normal(size=(700, 9, 2)) * 10.0 ** rng.integers(-3, 4, size=(700, 1, 1))
    for blocks in ([series], np.array_split(series, 5), np.array_split(series.astype(np.float32), 3)):
        total = np.asarray(np.add.reduce(blocks[0].astype(float), axis=0))
        ref = total.copy()
        for blk in blocks[1:]:
            ref = naive.add_rows(ref.reshape(-1), blk.reshape(len(blk), -1)).reshape(total.shape)
            flow.add_rows(total.reshape(-1), np.ascontiguousarray(blk, dtype=float).reshape(len(blk), -1))
        np.testing.assert_array_equal(total, ref)
        whole = np.add.reduce(np.concatenate(blocks).astype(float), axis=0)
        np.testing.assert_array_equal(total, whole)

@pytest.mark.parametrize("d", [2, 3])
def test_fluxes_about_the_flow_match_the_entry_by_entry_reference(d):
    """The derived step's kernels (docs/pressure.md, about the flow) against naive loops, on
    float32 inputs as a file gives them; and a cell whose grains all move with ``U`` carries
    no stress and no heat flux about it."""
    from granpost._kernels import flow

    rng = np.random.default_rng(d)
    n, c = 5, 7
    F = rng.normal(size=(n, c, d, d)).astype(np.float32)
    U = rng.normal(size=(c, d))
    g = rng.normal(size=(n, c, d)).astype(np.float32)
    M = rng.uniform(0.5, 2, size=(n, c)).astype(np.float32)
    E, P, K = (rng.normal(size=s).astype(np.float32) for s in ((n, c, d), (n, c, d), (n, c)))
    out = np.empty((n, c, d, d))
    flow.stress_about_flow(F, U, g, M, out)
    # the same terms in another grouping: round-off of five terms of order 1-10 (1e-15 each)
    np.testing.assert_allclose(out, naive.stress_about_flow(F, U, g, M), rtol=0, atol=1e-13)
    q = np.empty((n, c, d))
    flow.heat_about_flow(E, F, U, P, K, M, q)
    np.testing.assert_allclose(q, naive.heat_about_flow(E, F, U, P, K, M), rtol=0, atol=1e-13)
    # grains of mass density M all at velocity U: g = M U, F = M U U, E = (M U²/2) U, K = M U²/2
    Mf = M.astype(float)
    g1 = Mf[..., None] * U
    F1 = g1[..., :, None] * U[:, None, :]
    K1 = 0.5 * Mf * (U * U).sum(-1)
    E1 = K1[..., None] * U
    flow.stress_about_flow(F1, U, g1, Mf, out)
    flow.heat_about_flow(E1, F1, U, g1, K1, Mf, q)
    scale = float(np.abs(F1).max() * max(1.0, np.abs(U).max()))
    assert np.abs(out).max() < 1e-14 * scale and np.abs(q).max() < 1e-14 * scale
