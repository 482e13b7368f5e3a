"""Exact balance terms (granpost/coarse/balance.py) against a brute-force time integral (tests/naive.py)."""

from __future__ import annotations

import numpy as np

import granpost
from granpost import Scene
from tests import naive


def test_exact_momentum_flux_of_free_flights_against_the_midpoint_rule(tmp_path):
    # one disc, no walls on its way: a free flight between two snapshots crossing two cell walls
    doc = dict(name="one", dimension=2, box=[6.0, 6.0], periodic=[True, True], particles=dict(count=2, diameter=1.0),
               restitution=1.0, initial=dict(kind="explicit", positions=[[1.2, 1.7], [4.5, 4.6]],
                                            velocities=[[1.3, 0.4], [-0.2, -0.1]]),
               time=dict(equilibrate=0.0, end=1.0, snapshot_every=1.0))
    path = tmp_path / "one.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    run = granpost.open_run(path)
    assert run.n_events == 0  # free flights only
    ds = granpost.coarse_grain(run, (3, 3), "balance")
    s = run.snapshots
    grid = granpost.geometry.Grid.from_box((6.0, 6.0), (3, 3), (True, True))
    for c in range(grid.n_cells):
        lo, hi = grid.cell_box(c)
        ref = sum(naive.flight_momentum_flux(s.position[0, i].values, s.velocity[0, i].values, 1.0, 0.5, 1.0, lo, hi,
                                              steps=4000)
                  for i in range(2))
        ix, iy = grid.unravel(c)
        got = ds.momentum_flux.isel(interval=0, cell_x=int(ix), cell_y=int(iy)).values
        # midpoint rule with h = 2.5e-4: the integrand has square-root kinks where the disc's
        # edge touches a cell wall, so the error is O(h^1.5) ~ 4e-6 of the flux scale (~1)
        np.testing.assert_allclose(got, ref, atol=1e-5)
