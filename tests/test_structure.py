"""The structure factor (granpost/structure.py, thesis appendix C): the kernel transforms'
identities (C.7 and their 3D twins), S^Θ = G² S^δ, and both against direct sums."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

import granpost
from granpost.coarse.source import Source
from granpost.structure import StructureError, kernel_transform, structure_factor, wavevector_axes

import naive


def _source(frames, box, periodic, radius):
    frames = np.asarray(frames, np.float64)
    n, d = frames.shape[1:]
    return Source(name="random", dimension=d, box=np.asarray(box, float), periodic=tuple(periodic),
                  radius=np.broadcast_to(np.asarray(radius, float), (n,)).copy(), mass=np.ones(n), gravity=0.0,
                  walls=not all(periodic), times=np.arange(len(frames), dtype=float),
                  read_frame=lambda k: (frames[k], np.zeros_like(frames[k])), run=None)


def _integral(f, upto):
    """∫_0^upto f by quad on unit pieces (the integrands oscillate with period ~2π)."""
    return sum(integrate.quad(f, a, a + 1.0, epsabs=1e-13)[0] for a in np.arange(0.0, upto, 1.0))


@pytest.mark.parametrize("d, integral, integral_sq", [
    (2, 2.0, 16 / (3 * math.pi)),  # C.7
    (3, 3 * math.pi / 4, 3 * math.pi / 5),  # the same for the ball: ∫(sin x - x cos x)/x³ = π/4, squared π/15
])
def test_the_kernel_transform_integrates_as_c7(d, integral, integral_sq):
    G = lambda x: float(kernel_transform(x, d))  # noqa: E731
    X = 2000.0
    # the tails beyond X: G_2D ~ 2 sqrt(2/π) x^(-3/2) cos(x - 3π/4) and G_3D ~ -3 cos(x)/x² oscillate,
    # so their integral is at most one half-period's, amplitude x X^(-3/2) or X^(-2); G² ~ X^(-3)/X^(-4)
    tail = 2 * math.sqrt(2 / math.pi) * X ** -1.5 if d == 2 else 3 / X ** 2
    assert _integral(G, X) == pytest.approx(integral, abs=tail + 1e-9)
    assert _integral(lambda x: G(x) ** 2, X) == pytest.approx(integral_sq, abs=8 / (math.pi * X * X) + 1e-9)


@pytest.mark.parametrize("d", [2, 3])
def test_the_kernel_transform_is_one_at_zero_and_smooth_across_its_series(d):
    x = np.array([0.0, 1e-6, 0.00999999, 0.01, 0.0100001, 0.5, 3.8317, 20.0])
    g = kernel_transform(x, d)
    assert g[0] == 1.0 and g[1] == pytest.approx(1.0, abs=1e-12)
    # the series and the closed form meet at x = 0.01 to 1e-13 (the series' first omitted term ~x^6/1e4)
    assert abs(g[2] - g[3]) < 1e-9 and abs(g[3] - g[4]) < 1e-9
    if d == 2:
        assert abs(g[6]) < 1e-4  # the first zero of J_1, 3.8317
    assert np.all(np.abs(g) <= 1.0)


def test_allowed_wave_vectors_follow_the_boundaries():
    kx, ky = wavevector_axes((20.0, 10.0), (True, False), 1.0)
    assert np.allclose(kx, 2 * math.pi / 20 * np.arange(-3, 4))  # 2π n / L, n in Z
    assert np.allclose(ky, math.pi / 10 * np.arange(0, 4))  # π m / L across walls (C.21)
    with pytest.raises(StructureError, match="kmax: must be a positive number"):
        wavevector_axes((20.0, 10.0), (True, False), -1.0)


@pytest.mark.parametrize("d", [2, 3])
def test_point_and_volume_structure_factors_against_direct_sums(d):
    rng = np.random.default_rng(5)
    box = (6.0, 5.0) if d == 2 else (5.0, 4.0, 3.0)
    periodic = (True, False) if d == 2 else (True, True, False)
    frames = rng.uniform(0, 1, (2, 12, d)) * np.array(box)
    src = _source(frames, box, periodic, 0.5)
    ds = structure_factor(src, kmax=6.0)
    dims = ["k_x", "k_y", "k_z"][:d]
    picks = [(1, 0, 1), (-2, 3, 0), (3, 5, 2)][:3]
    for p in picks:
        sel = {dim: ds[dim].values[np.argmin(np.abs(ds[dim].values - v * (2 if per else 1) * math.pi / L))]
               for dim, v, L, per in zip(dims, p, box, periodic)}
        k = np.array([sel[dim] for dim in dims])
        if np.linalg.norm(k) > 6.0 or not np.any(k):
            continue
        s_point = np.mean([naive.structure_factor_pairs(f, k) for f in frames])
        s_volume = np.mean([abs(naive.smeared_amplitude(f, np.full(12, 0.5), k)) ** 2 / 12 for f in frames])
        # sums of 144 cosines and quadratures exact to ~1e-13: compared at 1e-10
        assert float(ds.S_point.sel(sel)) == pytest.approx(s_point, rel=1e-10, abs=1e-12)
        assert float(ds.S_volume.sel(sel)) == pytest.approx(s_volume, rel=1e-9, abs=1e-12)
        # equal radii: S^Θ = G(kR)² S^δ (C.5, C.15)
        G = float(kernel_transform(np.linalg.norm(k) * 0.5, d))
        assert float(ds.S_volume.sel(sel)) == pytest.approx(G * G * s_point, rel=1e-10, abs=1e-12)


def test_mixed_radii_weigh_each_grain_by_its_own_transform():
    rng = np.random.default_rng(2)
    box, periodic = (6.0, 6.0), (True, True)
    frames = rng.uniform(0, 6, (1, 10, 2))
    radius = np.where(np.arange(10) % 2 == 0, 0.5, 0.8)
    ds = structure_factor(_source(frames, box, periodic, radius), kmax=5.0)
    k = np.array([2 * math.pi / 6 * 2, 2 * math.pi / 6 * -1])
    want = abs(naive.smeared_amplitude(frames[0], radius, k)) ** 2 / 10
    assert float(ds.S_volume.sel(k_x=k[0], k_y=k[1], method="nearest")) == pytest.approx(want, rel=1e-9)


def test_an_ideal_gas_has_s_of_one():
    """Uncorrelated positions: S^δ(k) = 1 for every k != 0 (each |Σ e^{-ik.r}|²/N is exponential
    with mean 1): over 400 frames x ~120 wave vectors the shell means scatter by ~1/sqrt(400 x
    vectors); the grand mean within 4 of its standard errors."""
    rng = np.random.default_rng(1)
    box = (10.0, 10.0)
    frames = rng.uniform(0, 10, (400, 50, 2))
    ds = structure_factor(_source(frames, box, (True, True), 0.5), kmax=4.0, block=100)
    s = ds.S_point.values[np.isfinite(ds.S_point.values)]
    # ±k are the same number (real positions): half of the vectors are independent
    se = 1.0 / math.sqrt(400 * s.size / 2)
    assert abs(s.mean() - 1.0) < 4 * se
    assert np.isnan(ds.S_point.sel(k_x=0.0, k_y=0.0))


def test_the_thesis_system_has_a_liquid_peak_and_bad_arguments_are_named(tmp_path):
    path = tmp_path / "tw.h5md"
    granpost.simulate("thermal-walls-300", path, progress=False,
                      updates={"time.equilibrate": 5.0, "time.end": 10.0, "time.snapshot_every": 0.5})
    ds = structure_factor(path, kmax=10.0)
    # the walls' density profile dominates S at small k across them: the connected part removes it
    assert float(ds.S_point.sel(k_x=0.0).isel(k_y=1)) > 10 * float(ds.S_point_connected.sel(k_x=0.0).isel(k_y=1))
    shell = ds.S_point_connected_shell.dropna("k")
    # phi = 0.59: a dense liquid, its first peak near 2π/σ ~ 6-7, well above 1
    peak = float(shell.k[int(np.argmax(shell.values))])
    assert 5.5 < peak < 7.5 and float(shell.max()) > 1.5
    # the volume kernel damps it by G(kR)² ~ 0.01 there (kR ~ 3.4, near J_1's first zero); G² is taken
    # at the shell's mean k, and changes by ±10 % across the shell (ΔkR = 0.08 where dG/dx ~ -0.13)
    vol = float(ds.S_volume_connected_shell.sel(k=peak))
    assert vol == pytest.approx(float(ds.G.sel(k=peak)) ** 2 * float(shell.sel(k=peak)), rel=0.1)
    with pytest.raises(StructureError, match="snapshots: .* selects no snapshot"):
        structure_factor(path, snapshots=slice(50, 60))
