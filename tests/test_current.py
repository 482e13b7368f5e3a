"""The transverse-current viscosity (granpost.current; docs/pressure.md, "Transverse-current
viscosity") and Enskog's viscosity (granpost.transport.enskog_viscosity)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import granpost
from granpost import transport
from granpost.current import CurrentError, _origin_blocks, _rate, transverse_current_viscosity

import naive
from conftest import periodic_scene


def test_origin_blocks_are_the_correlation_split_by_time_origin():
    rng = np.random.default_rng(3)
    j = rng.normal(size=(50, 2)) + 1j * rng.normal(size=(50, 2))
    sums, counts = _origin_blocks(j, 4, 25)
    edges = np.linspace(0, 50, 5).astype(int)
    for b in range(4):
        for m in range(2):
            ref, cnt = naive.lagged_correlation_by_origin(j[:, m], edges[b], edges[b + 1], 25)
            np.testing.assert_allclose(sums[b, :, m], ref, rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(counts[b], cnt)


def test_rate_of_a_sampled_exponential():
    # trapezoids over exp(-G t) sampled every dt integrate to (1 - c*) (dt/2) coth(G dt/2) / 1: the
    # estimator returns G / (x coth x), x = G dt / 2, exactly (to rounding)
    G, dt = 0.7, 0.05
    c = np.exp(-G * dt * np.arange(400))
    x = G * dt / 2
    assert _rate(c, dt, 0.2) == pytest.approx(G * math.tanh(x) / x, rel=1e-12)
    assert math.isnan(_rate(np.ones(10), dt, 0.2))  # never falls below the cut


def test_currents_against_the_grain_by_grain_sum(tmp_path):
    # the correlation at lag 0 is <|j|^2>: compare the per-mode current with the naive sum through it
    path = tmp_path / "few.h5md"
    granpost.simulate("few-discs-12", path, progress=False, updates={"time.equilibrate": 1.0, "time.end": 3.0})
    ds = transverse_current_viscosity(path, modes=(1, 2), blocks=4)
    run = granpost.open_run(path)
    s = run.snapshots
    pos, vel = s.position.values, s.velocity.values
    # few-discs-12: x periodic, walls in y that keep the tangential velocity: x momentum, cos modes in y
    assert ds.attrs["currents"] == "j_x(k_y, walls)"
    L = run.scene.box[1]
    for m, n in enumerate((1, 2)):
        j = naive.transverse_currents(pos, vel, run.scene.mass, L, n, a=1, b=0, periodic=False)
        c = naive.lagged_correlation_by_origin(j, 0, len(j), len(j) // 2)[0] / np.arange(len(j), len(j) - len(j) // 2, -1)
        np.testing.assert_allclose(ds.correlation.isel(mode=m).values, c / c[0], rtol=1e-9, atol=1e-12)
    assert float(ds.k[0]) == pytest.approx(math.pi / L)


def _spheres(tmp_path, end, seed):
    # 500 elastic spheres at phi = 0.3 (box 9.6: k_1 = 0.66), snapshots every 0.1: the fastest
    # mode used (n = 3, Gamma ~ 1.7) decays over 6 snapshots
    sc = periodic_scene(3, 500, 0.3, end=end + 10.0, dt=0.1, seed=seed).with_updates({"time.equilibrate": 10.0})
    path = tmp_path / f"s{seed}.h5md"
    granpost.simulate(sc, path, progress=False)
    return path


def test_transverse_current_viscosity_of_hard_spheres(tmp_path):
    # Enskog with the Chapman-Cowling correction gives 0.731 at phi = 0.3 (tests/naive.py);
    # simulations find eta/eta_E within a few per cent of 1 at this density (Alder, Gass &
    # Wainwright, J. Chem. Phys. 53, 3813 (1970); Sigurgeirsson & Heyes, Mol. Phys. 101, 469
    # (2003)). Measured with this estimator, 800 time units, seeds 41, 44, 45: 0.690, 0.727, 0.708
    # (mean 3 % below Enskog, spread 2.6 %, jackknife errors 2-4 %); 10 % is that 3 % and twice
    # the spread with room to spare.
    path = _spheres(tmp_path, 800.0, seed=41)
    ds = transverse_current_viscosity(path, modes=(1, 2, 3))
    eta_e = naive.enskog_viscosity_3d(0.3, T=1.0)
    assert float(ds.eta_transverse) == pytest.approx(eta_e, rel=0.10)
    assert 0 < float(ds.eta_transverse_error) < 0.05 * eta_e
    # the fluid's memory: the apparent viscosity falls with k (0.68, 0.57, 0.50 measured)
    assert np.all(np.diff(ds.eta_k.values) < 0)
    # three periodic axes: six currents j_b(k_a), a != b
    assert ds.attrs["currents"].count("periodic") == 6


@pytest.mark.slow
def test_transverse_current_viscosity_against_the_box_viscosity(tmp_path):
    # the same fluid, 3000 time units: the transverse current (k -> 0) and the Einstein-Helfand
    # viscosity of the whole box (eta_box, from the exactly integrated stress) are independent
    # estimates of one number. eta_box scatters by 10 % between 400-unit runs (0.63, 0.76, 0.68
    # measured), so 3000 units leave about 4 %, the transverse current 1 %: 10 % is twice their sum.
    path = _spheres(tmp_path, 3000.0, seed=43)
    ds = transverse_current_viscosity(path, modes=(1, 2, 3))
    box = granpost.coarse_grain(path, (1, 1, 1), "viscosity")
    assert float(ds.eta_transverse) == pytest.approx(float(box.eta_box), rel=0.10)


def test_bad_arguments(tmp_path):
    sc = periodic_scene(2, 50, 0.3, end=2.0, dt=0.1, log=False)
    path = tmp_path / "p.h5md"
    granpost.simulate(sc, path, progress=False)
    with pytest.raises(CurrentError, match="modes: must be at least two"):
        transverse_current_viscosity(path, modes=(1,))
    with pytest.raises(CurrentError, match="modes: must be at least two"):
        transverse_current_viscosity(path, modes=(1, 2.5))
    with pytest.raises(CurrentError, match="cut: must lie between 0 and 1"):
        transverse_current_viscosity(path, cut=1.5)
    with pytest.raises(CurrentError, match="blocks: need blocks of at least 8 snapshots"):
        transverse_current_viscosity(path, blocks=5)
    with pytest.raises(CurrentError, match="blocks: must be a whole number of at least 2"):
        transverse_current_viscosity(path, blocks=1)
    walls = sc.with_updates({"periodic": [False, False], "walls": {f: {"kind": "hard"} for f in
                                                                   ("x_low", "x_high", "y_low", "y_high")}})
    path2 = tmp_path / "w.h5md"
    granpost.simulate(walls, path2, progress=False)
    with pytest.raises(CurrentError, match="no transverse current"):
        transverse_current_viscosity(path2)


def test_enskog_viscosity_limits():
    T = np.array([0.5, 1.0, 2.0])
    # the dilute limit is the dilute gas's viscosity (docs/pressure.md, eta_theory)
    np.testing.assert_allclose(transport.enskog_viscosity(1e-12, T, dimension=2), np.sqrt(T / math.pi) / 2, rtol=1e-9)
    np.testing.assert_allclose(transport.enskog_viscosity(1e-12, T, dimension=3), 5 / 16 * np.sqrt(T / math.pi),
                               rtol=1e-9)
    # 3D: Chapman & Cowling's, which tests/naive.py writes with the 1.016 higher-Sonine factor
    assert 1.016 * transport.enskog_viscosity(0.3, 1.3, dimension=3) == pytest.approx(
        naive.enskog_viscosity_3d(0.3, T=1.3), rel=1e-12)
    with pytest.raises(ValueError, match="dimension"):
        transport.enskog_viscosity(0.3, 1.0, dimension=4)


def test_running_green_kubo_against_the_loops():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(64, 3))
    run = transport.running_green_kubo(x, 0.1, volume=2.0, T=1.5)
    for m in (0, 1, 10, 40):
        ref = 0.0
        for k in range(3):
            cov = naive.autocorrelations(list(x[:, k]))[2]
            ref += 2.0 * 0.1 / 1.5 * (0.5 * cov[0] + cov[1:m + 1].sum()) / 3
        assert run[m] == pytest.approx(ref, rel=1e-10)
