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
