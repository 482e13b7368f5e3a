"""Vibrating plates (docs/generator.md, "Vibrating plates"): the contact search against a
brute-force time-stepped reference and the bouncing-ball map, no grain through a plate, the
TC model's least rebound, the scene's checks and the exact balances of a vibrated 3D box."""

from __future__ import annotations

import math

import numpy as np
import pytest

import granpost
from granpost import Scene
from granpost._kernels import ed
from granpost._kernels import predict as pk
from granpost.engine import Engine
from granpost.scene import SceneError
from tests import naive

# the search stops within 1e-12 (1 + L) of the plate (predict.py); the time of a contact with
# approach speed w is then off by tol / w, and the bisected reference is exact to round-off
TOL = 1e-12 * (1.0 + 10.0)


def _box(amp=0.05, omega=10.0, alpha_p=1.0, height=10.0, top="hard", g=1.0, count=1, pos=None, vel=None,
         **extra):
    walls = dict(z_low=dict(kind="vibrating", amplitude=amp, omega=omega, restitution=alpha_p))
    walls["z_high"] = (dict(kind="vibrating", amplitude=amp, omega=omega, restitution=alpha_p) if top == "vibrating"
                       else dict(kind="hard"))
    doc = dict(name="plate", dimension=3, box=[4.0, 4.0, height], periodic=[True, True, False],
               particles=dict(count=count, diameter=1.0), gravity=g, walls=walls,
               time=dict(equilibrate=0.0, end=1.0, snapshot_every=1.0))
    if pos is not None:
        doc["initial"] = dict(kind="explicit", positions=pos, velocities=vel)
    doc.update(extra)
    return Scene.from_dict(doc)


def _search(x, v, t0, r, g, side, z0, amp, om, ph, horizon):
    """The engine's search, followed through its check events, as the event loop does."""
    s_tot = 0.0
    for _ in range(10_000):
        s, contact = pk._plate_time(x, v, t0, r, g, side, z0, amp, om, ph, TOL, horizon - s_tot)
        if contact or not math.isfinite(s):
            return s_tot + s
        x, v, t0, s_tot = x + v * s - 0.5 * g * s * s, v - g * s, t0 + s, s_tot + s
    raise AssertionError("the search made no progress")


@pytest.mark.parametrize("amp,omega,g", [(0.01, 10.0, 1.0), (0.05, 10.0, 1.0), (0.2, 3.0, 0.0), (0.02, 40.0, 1.0)])
def test_plate_search_finds_the_earliest_contact(amp, omega, g):
    # random flights near a floor and a ceiling plate, grazing ones included: the engine's contact
    # is the first touch of the brute-force stepping (dt = 1e-5), never a later one
    rng = np.random.default_rng(int(amp * 1000 + omega))
    r, horizon, checked = 0.5, 3.0, 0
    for trial in range(60):
        side = trial % 2
        z0 = amp if side == 0 else 4.0 - amp
        t0 = rng.uniform(0.0, 50.0)
        ph = rng.uniform(0.0, 2 * math.pi)
        # start inside the box, within a few amplitudes of the plate; slow flights graze
        zw = z0 + amp * math.sin(omega * t0 + ph)
        x = zw + r + rng.uniform(0.0, 4 * amp) if side == 0 else zw - r - rng.uniform(0.0, 4 * amp)
        v = rng.normal(0.0, 0.3) if trial % 3 else rng.normal(0.0, 0.02)
        gk = g if side == 0 else -g  # the ceiling case: a flight pushed towards it
        got = _search(x, v, t0, r, gk, side, z0, amp, omega, ph, horizon)
        coarse, ref = naive.plate_contact_time(x, v, t0, r, gk, side, z0, amp, omega, ph, horizon)
        if not math.isfinite(ref):
            assert got > horizon - 1e-5, trial
            continue
        checked += 1
        # never later than the first step that touches, and at a touch: gap 0, approaching
        assert got <= coarse + 1e-12, trial
        h = naive.plate_gap(got, x, v, t0, r, gk, side, z0, amp, omega, ph)
        assert abs(h) <= 2 * TOL, (trial, h)
        # the stepped reference sees the same contact: no earlier root skipped by either
        assert got == pytest.approx(ref, abs=1e-5), trial
    assert checked >= 20  # most trials touch within the horizon (the rest are checked to miss)


@pytest.mark.parametrize("amp,omega,g", [(0.01, 10.0, 1.0), (0.05, 10.0, 1.0), (0.2, 3.0, 0.0), (0.02, 40.0, -1.0)])
def test_plate_bounds_bracket_the_earliest_contact(amp, omega, g):
    # predict() searches only when a plate can come first: the bounds must hold the brute-force
    # earliest contact on either plate, lo <= contact <= hi. Half the flights start at a plate
    # moving away from it (just bounced: lo is then the re-entry into the band, _leave_time; some
    # too slowly to leave it before the plate catches them), the rest within a few amplitudes of
    # it, slow ones grazing
    rng = np.random.default_rng(int(amp * 1000 + omega) + 7)
    r, height, horizon = 0.5, 2.0, 3.0
    box = (4.0, 4.0, height)
    wkind = np.array([ed.WALL_PERIODIC] * 4 + [ed.WALL_VIBRATING] * 2)
    checked = departed = 0
    for trial in range(60):
        ph = rng.uniform(0.0, 2 * math.pi)
        wvib = np.zeros((6, 4))
        wvib[4] = (amp, amp, omega, ph)
        wvib[5] = (height - amp, amp, omega, ph)
        t0 = rng.uniform(0.0, 50.0)
        side = trial % 2
        sgn = 1.0 if side == 0 else -1.0
        zw = wvib[4 + side, 0] + amp * math.sin(omega * t0 + ph)
        u = amp * omega * math.cos(omega * t0 + ph)
        if trial % 4 == 0:  # at the plate, leaving it
            x = zw + sgn * r
            v = u + sgn * abs(rng.normal(0.0, 0.3))
        elif trial % 4 == 1:  # leaving a little faster than the plate can move, slowed by gravity
            x = zw + sgn * r
            aw, room = amp * omega, amp - (zw - wvib[4 + side, 0]) * sgn
            v = sgn * rng.uniform(aw, math.sqrt(aw * aw + 2 * abs(g) * room))
        else:
            x = zw + sgn * (r + rng.uniform(0.0, 4 * amp))
            v = rng.normal(0.0, 0.3) if trial % 3 else rng.normal(0.0, 0.02)
        lo, hi = pk._plate_bounds(np.array([[2.0, 2.0, x]]), np.array([[0.0, 0.0, v]]), np.array([t0]),
                                  np.array([r]), box, wkind, wvib, 0, g)
        ref = min(naive.plate_contact_time(x, v, t0, r, g, f, wvib[4 + f, 0], amp, omega, ph, horizon)[1]
                  for f in (0, 1))
        if not math.isfinite(ref):
            assert hi - t0 > horizon - 1e-5, trial  # no contact is certain before the horizon
            continue
        checked += 1
        departed += lo > t0
        # the reference is bisected to round-off; the bounds are exact roots of the flight
        assert lo - t0 <= ref + 1e-9, (trial, lo - t0, ref)
        assert ref <= hi - t0 + 1e-9, (trial, hi - t0, ref)
    assert checked >= 20 and departed >= 3  # most flights touch; some lo come after a departure


def test_single_sphere_every_bounce_against_the_bouncing_ball_map():
    # one sphere on the thesis's plate (A = 0.01, omega = 10, alpha_p = 1, g = 1), ceiling far away
    sc = _box(amp=0.01, omega=10.0, height=50.0, pos=[[2.0, 2.0, 1.2]], vel=[[0.0, 0.0, 0.3]])
    eng = Engine(sc, np.array([[2.0, 2.0, 1.2]]), np.array([[0.0, 0.0, 0.3]]), log_capacity=10_000)
    eng.rebuild()
    eng.advance(60.0, 10**6, True)
    n = eng.n_logged
    L = eng.log
    t, z, zw = L["time"][:n], L["position_i"][:n, 2], L["position_j"][:n, 2]
    vb, va, u = L["velocity_i_before"][:n, 2], L["velocity_i_after"][:n, 2], L["velocity_j_before"][:n, 2]
    assert n > 20
    np.testing.assert_allclose(z - 0.5, zw, atol=2 * TOL)  # every bounce at the plate
    np.testing.assert_allclose(va, 2 * u - vb, atol=1e-12)  # elastic relative to the plate
    for k in range(n - 1):
        # the map from the engine's bounce k: the next impact and the velocity after it
        t1, v1 = naive.bouncing_ball_map(float(t[k]), float(va[k]), 0.01, 10.0, 1.0, z0=0.01)
        # the stepped detection is exact to dt = 1e-5 before bisection; bisected, round-off is
        # amplified by 1/(approach speed) ~ 10: 1e-9 is a wide margin
        assert t[k + 1] == pytest.approx(t1, abs=1e-9), k
        assert va[k + 1] == pytest.approx(v1, abs=1e-8), k


def test_no_sphere_crosses_a_plate_in_a_million_wall_events():
    # 16 spheres shaken hard (Gamma = A omega^2 / g = 5) between two plates moving together
    sc = _box(amp=0.05, omega=10.0, height=2.5, top="vibrating", count=16, restitution=0.9,
              initial=dict(kind="random", temperature=1.0, seed=4))
    pos, vel = granpost.initial.initial_state(sc)
    eng = Engine(sc, pos, vel, log_capacity=1 << 16)
    eng.rebuild()
    walls = worst = 0
    t = 0.0
    while walls < 1_000_000:
        t += 2.0
        eng.advance(t, 10**8, True)
        n = eng.n_logged
        L = eng.log
        plate = L["j"][:n] < 0
        z, zw = L["position_i"][:n, 2][plate], L["position_j"][:n, 2][plate]
        low = L["j"][:n][plate] == -5
        gap = np.where(low, z - 0.5 - zw, zw - z - 0.5)
        worst = min(worst, float(gap.min()))
        walls += int(plate.sum())
        eng.log_count[0] = 0
        # and between events: every sphere inside both plates at this instant
        p, _ = eng.state_at(eng.time)
        lo, hi = sc.wall_position("z_low", eng.time), sc.wall_position("z_high", eng.time)
        assert p[:, 2].min() >= lo + 0.5 - 2 * TOL and p[:, 2].max() <= hi - 0.5 + 2 * TOL, t
    assert worst >= -2 * TOL, worst


def test_a_resumed_plate_run_repeats_the_uninterrupted_one():
    # the plates' prediction cache is not in a checkpoint: a rebuild resets it, so a run resumed
    # from a checkpoint (taken right after a rebuild, as the run driver does) makes the same
    # events, bit for bit, as the run that went on; ten resumptions, 5 time units each
    sc = _box(amp=0.05, omega=10.0, height=2.5, top="vibrating", count=16, restitution=0.9,
              initial=dict(kind="random", temperature=1.0, seed=5))
    pos, vel = granpost.initial.initial_state(sc)
    a = Engine(sc, pos, vel, log_capacity=1 << 16)
    a.advance(5.0, 10**7, False)
    events = 0
    for k in range(10):
        a.rebuild()
        b = Engine.from_checkpoint(sc, a.checkpoint(), log_capacity=1 << 16)
        t = a.time + 5.0
        for e in (a, b):
            e.log_count[0] = 0
            e.advance(t, 10**7, True)
        n = a.n_logged
        assert b.n_logged == n, k
        for key in ("time", "i", "j", "velocity_i_after", "position_j"):
            np.testing.assert_array_equal(a.log[key][:n], b.log[key][:n], err_msg=f"{key}, resumption {k}")
        events += n
    assert events > 3000


def test_tc_bounds_a_sphere_caught_by_an_inelastic_plate():
    # alpha_p = 0.5 at Gamma = 1: without the TC model the flights shrink to nothing (inelastic
    # collapse onto the plate: a million bounces before t = 10); with t_c every flight lasts
    # about t_c or more
    pos, vel = [[2.0, 2.0, 1.0]], [[0.0, 0.0, 0.0]]
    stuck = _box(amp=0.01, omega=10.0, alpha_p=0.5, height=3.0, pos=pos, vel=vel)
    eng = Engine(stuck, np.array(pos), np.array(vel), log_capacity=10**6)
    eng.rebuild()
    assert eng.advance(10.0, 10**6, False) == ed.ST_MAX_EVENTS and eng.time < 10.0
    tc = 1e-3
    held = _box(amp=0.01, omega=10.0, alpha_p=0.5, height=3.0, pos=pos, vel=vel, collapse=dict(tc=tc))
    eng = Engine(held, np.array(pos), np.array(vel), log_capacity=10**6)
    eng.rebuild()
    assert eng.advance(20.0, 10**6, True) == ed.ST_REACHED
    n = eng.n_logged
    dt = np.diff(eng.log["time"][:n])
    # the least rebound w = t_c (g + A omega^2)/2 flies at least 2 w / (g + A omega^2) = t_c
    assert dt.min() >= tc * (1 - 1e-9) and n < 20.0 / tc


@pytest.mark.parametrize("change,key", [
    ({"walls": {"x_low": {"kind": "vibrating", "amplitude": 0.1, "omega": 1.0}}}, "walls.x_low"),
    ({"walls.z_low.amplitude": -0.01}, "walls.z_low.amplitude"),
    ({"walls.z_low.amplitude": float("inf")}, "walls.z_low.amplitude"),
    ({"walls.z_low.omega": -10.0}, "walls.z_low.omega"),
    ({"walls.z_low.omega": float("nan")}, "walls.z_low.omega"),
    ({"walls.z_low.phase": float("inf")}, "walls.z_low.phase"),
    ({"walls.z_low.temperature": 1.0}, "walls.z_low.temperature"),
    ({"walls.z_low.amplitude": 0.5}, "walls.z_high.amplitude"),  # the plates leave no room
    ({"walls.z_high.omega": 11.0}, "walls.z_high.amplitude"),  # not together: they can meet
])
def test_bad_plates_are_refused_naming_the_key(change, key):
    base = _box(amp=0.3, omega=10.0, height=2.0, top="vibrating").to_dict()  # together: a gap of 1.4
    if "walls" in change:
        base["walls"].update(change["walls"])
        change = {}
    sc = dict(base)
    with pytest.raises(SceneError, match=key.replace(".", r"\.")):
        Scene.from_dict(sc).with_updates(change) if change else Scene.from_dict(sc)


def test_a_start_overlapping_a_plate_is_refused():
    # the floor plate sits at A + A sin(0) = A at t = 0: a sphere at z = 0.5 + A/2 overlaps it
    with pytest.raises(SceneError, match=r"initial\.positions\[0\].*between its plates"):
        granpost.initial.initial_state(_box(amp=0.1, pos=[[2.0, 2.0, 0.55]], vel=[[0.0, 0.0, 0.0]]))


def test_balances_of_a_vibrated_box_close_with_the_plates_as_sources(tmp_path):
    # the thesis's box, short: cells of half a diameter and two layers in z (a sphere spans up to
    # 27 cells), plate events in the log; the exact estimator closes every balance to round-off
    path = tmp_path / "vib.h5md"
    granpost.simulate("vibrated-box-400", path, progress=False,
                      updates={"time.equilibrate": 20.0, "time.end": 21.0})
    run = granpost.open_run(path)
    ds = granpost.coarse_grain(run, (40, 40, 2), "fields,balance")
    cells = [d for d in ds.dims if d.startswith("cell_")]
    for name in ("mass", "momentum", "energy", "potential_energy"):
        terms = [v for v in ds.data_vars if v.startswith(name + "_") and not v.endswith(("_euler", "_residual"))]
        scale = max(float(np.abs(ds[v]).max()) for v in terms)
        # a sum of a few hundred terms of the size of the largest, each exact to round-off
        assert float(np.abs(ds[f"{name}_residual"]).max()) <= 1e-10 * scale, name
    # every sphere lies in the box [0, L] at all times (the plates sweep [0, 2A] inside it): the
    # cells hold the whole mass, to round-off
    np.testing.assert_allclose(ds.mass.sum(cells), 400.0, rtol=1e-12)
    # the plates' input: vertical momentum only, and it is what the run's wall impulses say
    wall = ds.momentum_wall.sum(cells + ["interval"])
    assert float(np.abs(wall.sel(component=["x", "y"])).max()) == 0.0
    assert float(wall.sel(component="z")) > 0.0
    # the whole box: no grain collision changes the total momentum, so the change of the vertical
    # momentum is the plates' push less gravity's pull
    grav = float(ds.momentum_gravity.sum(cells + ["interval"]).sel(component="z"))
    change = float(ds.momentum_change.sum(cells + ["interval"]).sel(component="z"))
    np.testing.assert_allclose(change, float(wall.sel(component="z")) + grav, atol=1e-10 * abs(grav))
