"""The viscosity profile (granpost.current.viscosity_profile; docs/pressure.md, "Viscosity
profile"): its pieces against loops, the estimator on a process whose profile is known, and the
profile of a uniform fluid against Enskog's and the box's viscosity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import cholesky, expm

import granpost
from granpost import transport
from granpost.coarse.source import open_source
from granpost.current import (CurrentError, _matrix_origin_blocks, _profile_amplitudes, _profile_basis,
                              _profile_estimate, _windows, viscosity_profile)

import naive
from conftest import periodic_scene


def test_matrix_origin_blocks_against_the_loops():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(40, 3, 2))
    sums, counts = _matrix_origin_blocks(a, 4, 12)
    edges = np.linspace(0, 40, 5).astype(int)
    for b in range(4):
        ref, cnt = naive.matrix_lagged_sums(a, edges[b], edges[b + 1], 12)
        np.testing.assert_allclose(sums[b], ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(counts[b], cnt)


@pytest.mark.parametrize("periodic", [True, False])
def test_amplitudes_and_mass_matrix_against_the_loops(tmp_path, periodic):
    # few-discs-12 has walls in y (cos modes), a periodic scene has sin and cos
    if periodic:
        sc = periodic_scene(2, 20, 0.3, end=1.0, dt=0.1, log=False)
        granpost.simulate(sc, tmp_path / "r.h5md", progress=False)
    else:
        granpost.simulate("few-discs-12", tmp_path / "r.h5md", progress=False,
                          updates={"time.equilibrate": 0.5, "time.end": 1.0})
    src = open_source(tmp_path / "r.h5md")
    ks = np.arange(len(src.times))
    amp, gm = _profile_amplitudes(src, ks, 1, [0], 3, periodic)
    pos, vel = src.block(ks)
    ref_amp, ref_gm = naive.profile_amplitudes(pos, vel, src.mass, float(src.box[1]), 3, 1, [0], periodic)
    np.testing.assert_allclose(amp, ref_amp, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(gm, ref_gm, rtol=1e-10, atol=1e-10)


def _ou_profile(eta_of_y, rho_of_y, L, modes, periodic, steps, dt, seed):
    """Amplitudes of the Navier-Stokes modes with the viscosity eta_of_y: the exact discrete
    Ornstein-Uhlenbeck process a(t + dt) = E a(t) + noise with E = exp(-S G^-1 dt), the mass
    matrix G of the density rho_of_y (its constant mode eliminated), section L and stationary
    covariance T G (T = 1, fluctuation-dissipation), two momentum components."""
    section = L
    y = (np.arange(4000) + 0.5) * L / 4000
    f, df, _, _ = _profile_basis(y, L, modes, periodic)
    w = L / 4000
    rho = rho_of_y(y)
    g0 = section * (f * rho).sum(1) * w
    gm = section * (f * rho) @ f.T * w - np.outer(g0, g0) / (section * rho.sum() * w)
    s = section * (df * eta_of_y(y)) @ df.T * w
    e = expm(-s @ np.linalg.inv(gm) * dt)
    c0 = gm
    noise = cholesky(c0 - e @ c0 @ e.T, lower=True)
    rng = np.random.default_rng(seed)
    amp = np.empty((steps, len(gm), 2))
    x = cholesky(c0, lower=True) @ rng.normal(size=(len(gm), 2))
    for t in range(steps):
        amp[t] = x
        x = e @ x + noise @ rng.normal(size=(len(gm), 2))
    return amp - amp.mean(0), gm


@pytest.mark.parametrize("periodic, modes", [(True, 3), (False, 6)])
def test_the_estimator_recovers_a_known_profile(periodic, modes):
    # a process that is exactly the model: each row's estimate must be the known profile averaged
    # over the row's window, within its statistical error. 30 000 steps of 0.2 hold about 1 000
    # decay times of the slowest mode; the trapezoids' bias, x coth x - 1 with x = Gamma dt / 2,
    # is under 1 % for the fastest mode (Gamma = 1.6): well inside 4 jackknife errors. Between
    # walls the density varies too (denser in the middle, as the channel), so that the mass matrix
    # is not a multiple of the identity and S = R G~ must be taken in that order.
    L = 20.0

    def eta(y):
        return 1.0 + 0.4 * np.cos(2 * math.pi * y / L) + 0.3 * np.sin(4 * math.pi * y / L) if periodic \
            else 1.0 + 0.5 * np.cos(math.pi * y / L)

    def rho(y):
        return 0.6 + 0.0 * y if periodic else 0.6 * (1.0 - 0.3 * np.cos(2 * math.pi * y / L))

    amp, gm = _ou_profile(eta, rho, L, modes, periodic, 30000, 0.2, seed=7)
    est = _profile_estimate(amp, gm, 0.2, L, L, modes, periodic, rows=8, blocks=8, cut=0.5, smoothing=1.0,
                            mirror=False, extrapolate=False)
    dy = float(est["y"][1] - est["y"][0])
    np.testing.assert_allclose(est["kernel"].sum(1) * dy, 1.0, rtol=1e-9)  # each window has unit weight
    truth = est["kernel"] @ eta(est["y"]) * dy
    # the profile varies by more than its errors, so a flat answer would fail
    assert np.ptp(truth) > 10 * est["eta_err"].max()
    assert np.all(est["eta_err"] < 0.1)
    assert np.all(np.abs(est["eta"] - truth) < 4 * est["eta_err"]), (est["eta"], truth, est["eta_err"])


def test_profile_of_a_uniform_fluid_against_enskog(tmp_path):
    # 250 elastic discs, phi = 0.5, periodic (box 19.8), 3200 time units. The fluid is uniform, so
    # the profile must be flat: every row within 3 of its jackknife errors of the rows' weighted
    # mean. Their mean must lie within 10 % of Enskog's viscosity (first Sonine, 1.154): on this
    # box the k -> 0 transverse current and eta_box give 1.12-1.25 (docs/pressure.md; 2D: the
    # viscosity grows with the box and the time window), and the rows of three runs (3200 and
    # twice 6400 time units) averaged 1.20, 1.17 and 1.14.
    sc = periodic_scene(2, 250, 0.5, end=3220.0, dt=0.2, seed=3, log=False, snapshot_precision="float32")
    sc = sc.with_updates({"time.equilibrate": 20.0})
    path = tmp_path / "p.h5md"
    granpost.simulate(sc, path, progress=False)
    ds = viscosity_profile(path, rows=5)
    eta_e = float(transport.enskog_viscosity(0.5, 1.0, 1.0, 1.0, 2))
    eta, err = ds.eta_profile.values, ds.eta_profile_error.values
    mean = float(np.average(eta, weights=err ** -2))
    assert np.all(err < 0.15 * eta_e)
    assert np.all(np.abs(eta - mean) < 3 * err), (eta, err, mean)
    assert mean == pytest.approx(eta_e, rel=0.10)
    assert ds.attrs["axis"] == "y" and ds.attrs["momentum"] == "x"
    # the windows of a periodic axis are the same for every row, up to the measured variances that
    # weigh them (those of the cos and sin entries are equal only statistically: 0.2 % measured)
    np.testing.assert_allclose(ds.kernel_width.values, ds.kernel_width.values[0], rtol=0.02)


@pytest.mark.slow
def test_profile_of_a_uniform_fluid_against_the_box_viscosity(tmp_path):
    # the same fluid, 6400 time units with the event log: flat (every row within 3 jackknife
    # errors of the rows' mean) and that mean within 10 % of eta_box of the same run
    # (Einstein-Helfand, exact stress). Measured, seed 12: rows 1.08-1.21 (errors 0.04-0.07),
    # mean 1.15, against eta_box 1.25; the box's value integrates the stress over longer times,
    # where the 2D long-time tail still adds to it, than the modes' windows (up to 4 time units).
    sc = periodic_scene(2, 250, 0.5, end=6420.0, dt=0.2, seed=12, snapshot_precision="float32")
    sc = sc.with_updates({"time.equilibrate": 20.0})
    path = tmp_path / "p.h5md"
    granpost.simulate(sc, path, progress=False)
    ds = viscosity_profile(path, rows=5)
    box = float(granpost.coarse_grain(path, (1, 1), "viscosity").eta_box)
    eta, err = ds.eta_profile.values, ds.eta_profile_error.values
    mean = float(np.average(eta, weights=err ** -2))
    assert np.all(np.abs(eta - mean) < 3 * err), (eta, err, mean)
    assert mean == pytest.approx(box, rel=0.10)


def test_bad_arguments(tmp_path):
    sc = periodic_scene(2, 50, 0.3, end=4.0, dt=0.05, log=False)
    path = tmp_path / "p.h5md"
    granpost.simulate(sc, path, progress=False)
    for kw, msg in [(dict(axis="z"), "axis: must be one of"), (dict(modes=0), "modes: must be a whole number"),
                    (dict(rows=0), "rows: must be a whole number"), (dict(cut=0.0), "cut: must lie between"),
                    (dict(smoothing=-1.0), "smoothing: must be a finite number"),
                    (dict(blocks=1), "blocks: must be a whole number")]:
        with pytest.raises(CurrentError, match=msg):
            viscosity_profile(path, **kw)
    hard = sc.with_updates({"periodic": [True, False], "walls": {"y_low": {"kind": "hard"}, "y_high": {"kind": "hard"}}})
    granpost.simulate(hard, tmp_path / "h.h5md", progress=False)
    rough = sc.with_updates({"periodic": [False, False], "walls": {f: {"kind": "hard"} for f in
                                                                   ("x_low", "x_high", "y_low", "y_high")}})
    granpost.simulate(rough, tmp_path / "w.h5md", progress=False)
    with pytest.raises(CurrentError, match="no momentum component is conserved"):
        viscosity_profile(tmp_path / "w.h5md")


@pytest.mark.parametrize("periodic, peak", [(False, 7.0), (True, 0.5)])
def test_window_peak_width_and_side_lobes_of_a_gaussian(periodic, peak):
    # a Gaussian of sigma = 1: full width at half maximum 2 sqrt(2 ln 2) = 2.3548, and the weight
    # beyond one such width from the peak erfc(2.3548 / sqrt 2) = 0.0185 (grid of 0.01: the
    # interpolated crossing is good to 1e-4; the tails cut at the box ends change it by < 1e-6)
    L = 20.0
    y = (np.arange(2000) + 0.5) * 0.01
    d = np.abs(y - peak)
    if periodic:
        d = np.minimum(d, L - d)  # the window wraps around the periodic axis
    a = np.exp(-0.5 * d ** 2)[None, :]
    centre, width, outside = _windows(a, y, L, periodic)
    assert centre[0] == pytest.approx(peak, abs=0.01)
    assert width[0] == pytest.approx(2 * math.sqrt(2 * math.log(2)), abs=1e-3)
    assert outside[0] == pytest.approx(math.erfc(2 * math.sqrt(math.log(2))), abs=1e-3)


def test_profile_of_a_uniform_fluid_between_walls(tmp_path):
    # 200 elastic discs between hard walls (free slip), x periodic, box 19.8, phi = 0.40, 3200
    # time units: flat (every row within 3 jackknife errors of the rows' mean) and the mean
    # within 10 % of Enskog's 0.74. Measured, seed 5: rows 0.59-0.79 (errors 0.02-0.10), mean
    # 0.70; without the k -> 0 step 0.49-0.75, mean 0.60, which this test would fail.
    sc = periodic_scene(2, 200, 0.5, end=3250.0, dt=0.2, seed=5, log=False, snapshot_precision="float32",
                        periodic=[True, False], walls={"y_low": {"kind": "hard"}, "y_high": {"kind": "hard"}})
    sc = sc.with_updates({"time.equilibrate": 50.0, "box": [19.8166, 19.8166]})
    path = tmp_path / "w.h5md"
    granpost.simulate(sc, path, progress=False)
    ds = viscosity_profile(path, rows=10)
    phi = 200 * math.pi / 4 / 19.8166 ** 2
    eta_e = float(transport.enskog_viscosity(phi, 1.0, 1.0, 1.0, 2))
    eta, err = ds.eta_profile.values, ds.eta_profile_error.values
    mean = float(np.average(eta, weights=err ** -2))
    assert np.all(np.abs(eta - mean) < 3 * err), (eta, err, mean)
    assert mean == pytest.approx(eta_e, rel=0.10), (mean, eta_e)
