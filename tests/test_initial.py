"""Initial states (granpost/initial.py): overlaps, impossible lattices, dense lattices."""


import numpy as np
import pytest

from granpost import Scene, SceneError
from granpost.initial import initial_state, lattice_positions
from tests.test_scene import with_


def test_explicit_overlap_is_reported():
    doc = with_(particles__count=2, walls=dict(y_low=dict(kind="hard"), y_high=dict(kind="hard")),
                initial=dict(kind="explicit", positions=[[5.0, 5.0], [5.5, 5.0]],
                             velocities=[[0, 0], [0, 0]]))
    sc = Scene.from_dict(doc)
    with pytest.raises(SceneError, match="particles 0 and 1 overlap"):
        initial_state(sc)


def test_impossible_lattice_request_fails_clearly():
    # below the densest packing but above what a lattice in this box can hold
    doc = with_(particles__count=455)
    sc = Scene.from_dict(doc)
    with pytest.raises(SceneError, match="cannot place 455 particles"):
        initial_state(sc)


@pytest.mark.parametrize("d, phi", [(2, 0.80), (3, 0.68)])
def test_lattice_reaches_high_density(d, phi):
    from tests.conftest import periodic_scene

    sc = periodic_scene(d, 2000 if d == 2 else 4000, phi)
    pos = lattice_positions(sc, np.random.default_rng(0))
    dx = pos[:, None, :] - pos[None, :, :]
    dx -= np.array(sc.box) * np.round(dx / np.array(sc.box))
    r = np.sqrt((dx**2).sum(-1))
    np.fill_diagonal(r, np.inf)
    assert r.min() >= 1.0


@pytest.mark.parametrize("d, phi, periodic", [(2, 0.6, True), (3, 0.5, True), (3, 0.45, False), (2, 0.7, False)])
def test_disordered_start_has_no_overlap_and_no_lattice(d, phi, periodic):
    """kind: disordered pushes the overlaps of uniform random positions apart: no pair closer
    than a diameter, every centre a radius inside the walls, and no lattice (the nearest-neighbour
    distances spread, where a lattice start has one value)."""
    import math

    from granpost.geometry import min_image

    n = 600
    L = (n * (math.pi / 4 if d == 2 else math.pi / 6) / phi) ** (1 / d)
    doc = dict(name="dis", dimension=d, box=[L] * d, periodic=[periodic] * d, particles=dict(count=n, diameter=1.0),
               initial=dict(kind="disordered", temperature=1.0, seed=4),
               time=dict(equilibrate=0.0, end=1.0, snapshot_every=0.5))
    if not periodic:
        doc["walls"] = {f"{a}_{s}": dict(kind="hard") for a in "xyz"[:d] for s in ("low", "high")}
    sc = Scene.from_dict(doc)
    pos, vel = initial_state(sc)
    dx = min_image((pos[:, None, :] - pos[None, :, :]).reshape(-1, d), sc.box, sc.periodic).reshape(n, n, d)
    r = np.sqrt((dx**2).sum(-1)) + 10 * np.eye(n)
    assert r.min() >= 1.0  # pushed to 1 + 2 % and checked at 1 + 4e-9
    if not periodic:
        assert pos.min() >= 0.5 and pos.max() <= L - 0.5
    # no lattice: a lattice gives every grain the same number of neighbours within 1.3
    # diameters (bulk), a disordered state spreads it
    shell = (r < 1.3).sum(axis=1)
    assert shell.std() > 0.5, np.bincount(shell)
    assert vel.shape == (n, d)
    # and it runs: the engine accepts it
    import granpost

    granpost.engine.Engine(sc, pos, vel).run_until(0.5, log_on=False)


def test_disordered_start_refuses_near_random_close_packing():
    doc = dict(name="dis", dimension=3, box=[6.0] * 3, periodic=[True] * 3, particles=dict(count=260, diameter=1.0),
               initial=dict(kind="disordered", temperature=1.0, seed=4),
               time=dict(equilibrate=0.0, end=1.0, snapshot_every=0.5))
    with pytest.raises(SceneError, match="initial.kind: a disordered start is for phi <= 0.58"):
        Scene.from_dict(doc)
