"""The cross-check (granpost/crosscheck.py): the generator's run of the thesis's system against
LAMMPS soft spheres at two contact times, row by row and as whole-box rates."""

from __future__ import annotations

import numpy as np
import pytest

import granpost
from granpost.crosscheck import crosscheck, draw_crosscheck, table

pytest.importorskip("lammps")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """thermal-walls-300 (walls T = 1 and 5, q = 0.01) over t in [5, 25] by both engines."""
    from granpost.lammps import SoftSpheres, run_lammps

    tmp = tmp_path_factory.mktemp("cc")
    sc = granpost.load_scene("thermal-walls-300").with_updates(
        {"time": {"equilibrate": 5.0, "end": 25.0, "snapshot_every": 0.1}})
    ed = granpost.simulate(sc, tmp / "ed.h5md", progress=False).path
    soft = [run_lammps(sc, tmp / f"lmp{tc}.h5md", soft=SoftSpheres(contact_time=tc), progress=False)
            for tc in (2.5e-3, 5e-3)]
    return sc, ed, soft


def test_the_engines_agree_within_block_errors_and_the_stiffness_allowance(runs, tmp_path):
    sc, ed, soft = runs
    ds = crosscheck(ed, soft, rows=19, blocks=8)
    assert list(ds.contact_time.values) == [0.0, 5e-3, 2.5e-3]  # the generator, then by decreasing t_c
    # rows: two independent trajectories of one steady state, each row's difference against its
    # combined block error (8 blocks: a t-distribution of 7 degrees of freedom, variance 1.4);
    # the mean square over the 19 rows stays below 3 (its expectation 1.4, sd ~0.5)
    for k in ("number_density", "T2", "pressure_kinetic_yy"):
        for s in (1, 2):
            z = (ds[k][s] - ds[k][0]) / np.hypot(ds[f"{k}_error"][s], ds[f"{k}_error"][0])
            assert float((z ** 2).mean()) < 3.0, (k, s, z.values)
    # whole box: soft contacts collide less often and push less, by ~30 % x t_c / tau
    # (measured at t_c / tau = 0.03-0.13 over t in [20, 60]: -28 % and -23 %, docs/lammps.md);
    # allowed 3 combined block errors plus 2 x that bias
    tau = ds.attrs["mean_free_time"]
    assert 0.05 < tau < 0.1  # 13 collisions per disc and unit time, docs/lammps.md
    for k in ("collision_rate", "pressure_collisional_yy"):
        for s in (1, 2):
            dev = float(ds[k][s] - ds[k][0])
            err = float(np.hypot(ds[f"{k}_error"][s], ds[f"{k}_error"][0]))
            bias = 0.3 * float(ds.contact_time[s]) / tau * float(ds[k][0])
            assert abs(dev) <= 3 * err + 2 * bias, (k, s, dev, err, bias)
    assert np.all(ds.cost_per_time > 0)
    tab = table(ds)
    assert list(tab["source"]) == list(ds.source.values)
    assert tab["collision rate dev %"][1] == pytest.approx(100 * float(ds.collision_rate[1] / ds.collision_rate[0] - 1))
    png = draw_crosscheck(ds, tmp_path / "fig.png")
    assert png.stat().st_size > 20_000
    import xarray as xr

    with xr.open_dataset(png.with_suffix(".nc")) as data:
        assert int(data.attrs["text_outside_canvas"]) == 0 and int(data.attrs["panels"]) == 6


def test_the_ed_box_pressure_is_the_engines_virial(runs):
    """The collisional P_yy from the event log (blocks joined) equals the engine's own virial
    over the window: the same impulses, summed in another order (round-off 1e-12)."""
    import h5py

    sc, ed, soft = runs
    from granpost.crosscheck import _ed_box

    n = granpost.open_run(ed).n_snapshots
    rate, pyy, attrs = _ed_box(ed, [np.arange(n)])
    span = sc.end - sc.equilibrate
    assert pyy[0] == pytest.approx(attrs["virial"][1, 1] / (sc.box_volume * span), rel=1e-12)
    assert rate[0] == pytest.approx(2 * attrs["n_collisions"] / (sc.count * span), rel=1e-12)
    with h5py.File(ed) as f:
        assert f["granpost/events/time"].shape[0] > 0


def test_runs_of_another_scene_are_refused(runs, tmp_path):
    sc, ed, soft = runs
    other = granpost.simulate(sc.with_updates({"initial.seed": 7}), tmp_path / "o.h5md", progress=False).path
    with pytest.raises(ValueError, match="lammps_runs: .* is a run of another scene or window"):
        crosscheck(other, soft)
    with pytest.raises(ValueError, match="blocks: 200 blocks need at least 400 snapshots"):
        crosscheck(ed, soft, blocks=200)
