"""The event-driven engine against analytic collisions and a brute-force reference."""

import math

import numba
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats

import granpost
from granpost import Scene
from granpost._kernels import ed
from granpost.engine import CollapseError, Engine
from granpost.initial import initial_state
from tests import naive
from tests.conftest import compiled_and_interpreted, periodic_scene


def two_body(d, alpha, v1, v2, r1, r2, box=10.0):
    return Scene.from_dict(dict(
        name="two", dimension=d, box=[box] * d, periodic=[True] * d,
        particles=dict(count=2, diameter=1.0), restitution=alpha,
        initial=dict(kind="explicit", positions=[r1, r2], velocities=[v1, v2]),
        time=dict(end=1.0, snapshot_every=1.0)))


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("alpha", [1.0, 0.7])
def test_two_particle_collision_analytic(d, alpha):
    r1 = [2.0, 2.0, 2.0][:d]
    r2 = [4.0, 2.3, 2.0][:d]
    v1 = [1.0, 0.0, 0.2][:d]
    v2 = [-0.5, 0.1, 0.0][:d]
    sc = two_body(d, alpha, v1, v2, r1, r2)
    pos, vel = initial_state(sc)
    eng = Engine(sc, pos, vel)
    eng.run_until(3.0, log_on=True)
    log = eng.take_log()
    assert len(log["time"]) == 1
    # contact time from the quadratic, solved independently
    t_ref = naive.contact_time(np.array(r1), np.array(r2), np.array(v1), np.array(v2), 1.0,
                               sc.box, sc.periodic)
    # round-off of a quadratic root: a few ulps of the times involved
    assert log["time"][0] == pytest.approx(t_ref, rel=1e-13)
    ri, rj = log["position_i"][0], log["position_j"][0]
    assert np.linalg.norm(rj - ri) == pytest.approx(1.0, rel=1e-12)
    i = log["i"][0]
    vi_b, vj_b = log["velocity_i_before"][0], log["velocity_j_before"][0]
    vi_a, vj_a = log["velocity_i_after"][0], log["velocity_j_after"][0]
    ref_i, ref_j = naive.collide(vi_b, vj_b, ri, rj, 1.0, 1.0, alpha)
    np.testing.assert_allclose(vi_a, ref_i, rtol=0, atol=1e-14)
    np.testing.assert_allclose(vj_a, ref_j, rtol=0, atol=1e-14)
    # momentum conserved; energy loss of B.8: -(1 - alpha^2)/4 m ((v_j - v_i).e)^2
    np.testing.assert_allclose(vi_a + vj_a, vi_b + vj_b, rtol=0, atol=1e-14)
    e = (rj - ri) / np.linalg.norm(rj - ri)
    g = (vj_b - vi_b) @ e
    dE = 0.5 * (vi_a @ vi_a + vj_a @ vj_a - vi_b @ vi_b - vj_b @ vj_b)
    assert dE == pytest.approx(-(1 - alpha**2) / 4 * g * g, rel=1e-12, abs=1e-15)
    assert i in (0, 1)


@pytest.mark.parametrize("mi, mj, alpha", [(1.0, 3.0, 0.8), (2.5, 0.5, 1.0)])
def test_collision_rule_general_masses(mi, mj, alpha):
    pos = np.array([[0.0, 0.0, 0.0], [0.6, 0.8, 0.0]])
    vel = np.array([[1.0, 0.5, -0.2], [-0.3, -1.0, 0.4]])
    mass = np.array([mi, mj])
    box = (100.0, 100.0, 100.0)
    periodic = (False, False, False)
    virial = np.zeros((3, 3))
    v0 = vel.copy()
    assert ed._collide_pair(0, 1, pos, vel, mass, box, periodic, alpha, virial, np.empty(3), 0.0) == 1
    ref_i, ref_j = naive.collide(v0[0], v0[1], pos[0], pos[1], mi, mj, alpha)
    np.testing.assert_allclose(vel[0], ref_i, atol=1e-14)
    np.testing.assert_allclose(vel[1], ref_j, atol=1e-14)
    np.testing.assert_allclose(mi * vel[0] + mj * vel[1], mi * v0[0] + mj * v0[1], atol=1e-14)


@pytest.mark.parametrize("below, elastic", [(1.95, False), (2.0, True)])
def test_a_contact_slower_than_elastic_below_is_elastic(below, elastic):
    """collapse.elastic_below compares the normal speed |(v_j - v_i).e|, here
    |(-1.3, -1.5, 0.6).(0.72, 0.96, 0)| / 1.2 = 1.98: thresholds just below and above it."""
    pos = np.array([[0.0, 0.0, 0.0], [0.72, 0.96, 0.0]])
    vel = np.array([[1.0, 0.5, -0.2], [-0.3, -1.0, 0.4]])
    mass = np.array([1.0, 3.0])
    v0 = vel.copy()
    done = ed._collide_pair(0, 1, pos, vel, mass, (100.0,) * 3, (False,) * 3, 0.8, np.zeros((3, 3)), np.empty(3),
                            below * below)
    assert done == (2 if elastic else 1)
    ref_i, ref_j = naive.collide(v0[0], v0[1], pos[0], pos[1], 1.0, 3.0, 1.0 if elastic else 0.8)
    np.testing.assert_allclose(vel[0], ref_i, atol=1e-14)
    np.testing.assert_allclose(vel[1], ref_j, atol=1e-14)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("renumber", [False, True])
def test_event_sequence_matches_brute_force(d, renumber, monkeypatch):
    """The neighbour-list engine finds the same events as checking every pair (also when it
    renumbers the particles along a Morton curve: the log keeps their own numbers)."""
    monkeypatch.setattr(granpost.engine, "RENUMBER_MIN", 0 if renumber else 10**9)
    n = 30 if d == 2 else 40
    sc = Scene.from_dict(dict(
        name="bf", dimension=d, box=[7.0] * d, periodic=[True] + [False] * (d - 1),
        particles=dict(count=n, diameter=1.0), restitution=1.0,
        walls={f: dict(kind="hard") for f in ["y_low", "y_high", "z_low", "z_high"][: 2 * (d - 1)]},
        initial=dict(kind="lattice", temperature=1.0, seed=3),
        time=dict(end=1.0, snapshot_every=1.0), engine=dict(shell=0.3)))
    pos, vel = initial_state(sc)
    # hard-sphere dynamics is chaotic: round-off (1e-16) grows by roughly e per collision
    # of a particle, so compare ~5 collisions per particle at a 1e-8 relative tolerance
    ref = naive.brute_force_events(pos, vel, sc.box, sc.periodic, 1.0, 5 * n)
    eng = Engine(sc, pos, vel)
    assert (np.any(eng.ident != np.arange(n)) == renumber) and sorted(eng.ident) == list(range(n))
    eng.run_until(ref[-1][0] * (1 - 1e-9), log_on=True)
    log = eng.take_log()
    got = [(t, min(i, j) if j >= 0 else i, max(i, j) if j >= 0 else j)
           for t, i, j in zip(log["time"], log["i"], log["j"])]
    want = [(t, i, j) for t, i, j in ref]
    assert len(got) == len(want) - 1 or len(got) == len(want)
    for (tg, ig, jg), (tw, iw, jw) in zip(got, want):
        assert (ig, jg) == (iw, jw)
        assert tg == pytest.approx(tw, rel=1e-8, abs=1e-12)


@pytest.mark.parametrize("d, phi", [(2, 0.6), (3, 0.4)])
def test_elastic_energy_drift_and_no_overlap(d, phi):
    sc = periodic_scene(d, 500, phi)
    pos, vel = initial_state(sc)
    eng = Engine(sc, pos, vel, log_capacity=1 << 17)
    e0 = eng.kinetic_energy()
    min_gap = np.inf

    def check(buf):
        nonlocal min_gap
        pair = buf["j"] >= 0
        dx = buf["position_j"][pair] - buf["position_i"][pair]
        dx -= np.array(sc.box) * np.round(dx / np.array(sc.box))
        min_gap = min(min_gap, np.sqrt((dx**2).sum(1)).min())

    t = 0.0
    while eng.n_collisions < 1_000_000:
        t += 5.0
        eng.run_until(t, log_on=True, on_log=check)
    check(eng.take_log())
    drift = abs(eng.kinetic_energy() / e0 - 1)
    assert drift < 1e-10
    assert min_gap >= 1.0 - 1e-10


@pytest.mark.parametrize("renumber", [False, True])
def test_restart_state_is_exact(renumber, monkeypatch):
    monkeypatch.setattr(granpost.engine, "RENUMBER_MIN", 0 if renumber else 10**9)
    sc = periodic_scene(2, 200, 0.5)
    pos, vel = initial_state(sc)
    a = Engine(sc, pos, vel)
    a.run_until(3.0, log_on=False)
    a.tnow[0] = 3.0
    before = a.state_at(3.0)
    a.rebuild()
    # renumbering moves the particles between slots, not in space
    for x, y in zip(before, a.state_at(3.0)):
        np.testing.assert_array_equal(x, y)
    ck = a.checkpoint()
    # a resumed run keeps its checkpoint's numbering whatever the threshold is now
    monkeypatch.setattr(granpost.engine, "RENUMBER_MIN", 10**9)
    b = Engine.from_checkpoint(sc, ck)
    np.testing.assert_array_equal(a.ident, b.ident)
    a.run_until(6.0, log_on=True)
    b.run_until(6.0, log_on=True)
    la, lb = a.take_log(), b.take_log()
    assert len(la["time"]) > 1000
    for k in la:
        np.testing.assert_array_equal(la[k], lb[k])
    for x, y in zip(a.state_at(6.0), b.state_at(6.0)):
        np.testing.assert_array_equal(x, y)


def test_morton_order_sorts_along_the_z_curve():
    from granpost.engine import morton_order

    # cells of side 1 in a 4 x 4 box: the Z curve visits (0,0) (1,0) (0,1) (1,1) (2,0) ...
    pts = np.array([[2.5, 0.5], [0.5, 1.5], [1.5, 1.5], [0.5, 0.5], [1.5, 0.5], [0.2, 0.3], [3.5, 3.5]])
    order = morton_order(pts, (4.0, 4.0), 1.0)
    np.testing.assert_array_equal(order, [3, 5, 4, 1, 2, 0, 6])  # (0,0) twice, in their order
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 20, (20000, 3))  # 2.5 points per cell, as in a dense fluid
    o = morton_order(p, (20.0,) * 3, 1.0)
    assert sorted(o) == list(range(20000))
    # consecutive points along the curve are neighbours in space: a mean step of about a
    # cell (the curve's rare long jumps included), against 0.66 L = 13 between random points
    step = np.linalg.norm(np.diff(p[o], axis=0), axis=1).mean()
    assert step < 2.0


@pytest.mark.parametrize("plates", [False, True])
def test_particle_arrays_stay_in_one_block(plates, monkeypatch):
    """Every per-particle array (and the calendar's) lives in one allocation, on cache-line
    boundaries, without overlaps, and a renumbering rebuild permutes them in place. In 3D a
    particle's position, velocity, time and radius are one 64-byte record on a cache line."""
    from granpost.engine import _PARTICLE_ARRAYS, _RECORD

    monkeypatch.setattr(granpost.engine, "RENUMBER_MIN", 0)
    sc = granpost.load_scene("vibrated-box-400") if plates else periodic_scene(3, 300, 0.4)
    e = Engine(sc, *initial_state(sc))

    def arrays():
        named = [getattr(e, k) for k in _PARTICLE_ARRAYS if getattr(e, k).size and k not in _RECORD]
        return named + list(e.queue[:6])

    blocks = {id(a.base) for a in arrays()}
    assert len(blocks) == 1 and all(a.base is not None for a in arrays())
    spans = sorted((a.ctypes.data, a.ctypes.data + a.nbytes) for a in arrays())
    assert all(lo % 64 == 0 for lo, _ in spans)
    assert all(hi <= lo for (_, hi), (lo, _) in zip(spans, spans[1:]))
    # the record replaces its four arrays; no plates: pcache is empty
    assert len(spans) == len(_PARTICLE_ARRAYS) - len(_RECORD) + 6 - (0 if plates else 1)
    rec = e.rec
    assert rec.strides == (64, 8) and rec.ctypes.data % 64 == 0
    for name in _RECORD:
        a = getattr(e, name)
        assert np.shares_memory(a, rec) and a.strides[0] == 64
        assert rec.ctypes.data <= a.ctypes.data < rec.ctypes.data + 64  # particle 0's line
    before = e.state_at(0.0)
    e.run_until(1.0, log_on=False)
    e.tnow[0] = 1.0
    moved = e.state_at(1.0)
    e.rebuild()
    assert not np.array_equal(e.ident, np.arange(e.n))  # renumbered
    assert {id(a.base) for a in arrays()} == blocks
    for x, y in zip(moved, e.state_at(1.0)):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(before[0], moved[0])


def thermal_box(tangential, n=40, d=2):
    walls = {"y_low": dict(kind="thermal", temperature=2.0, tangential=tangential),
             "y_high": dict(kind="thermal", temperature=2.0, tangential=tangential)}
    if d == 3:
        walls.update({"z_low": dict(kind="hard"), "z_high": dict(kind="hard")})
    return Scene.from_dict(dict(
        name="tw", dimension=d, box=[10.0] * d, periodic=[True, False, False][:d],
        particles=dict(count=n, diameter=1.0), restitution=1.0, walls=walls,
        initial=dict(kind="lattice", temperature=1.0, seed=5),
        time=dict(end=1.0, snapshot_every=1.0)))


@pytest.mark.parametrize("tangential", ["keep", "diffusive"])
def test_thermal_wall_flux_maxwellian(tangential):
    sc = thermal_box(tangential)
    pos, vel = initial_state(sc)
    eng = Engine(sc, pos, vel, log_capacity=1 << 18)  # the whole log in one buffer
    eng.run_until(600.0, log_on=True, on_log=None)
    log = eng.take_log()
    walls = log["j"] < 0
    assert walls.sum() > 2000
    vn = np.abs(log["velocity_i_after"][walls, 1])
    T, m = 2.0, 1.0
    # flux Maxwellian (4.1): CDF 1 - exp(-m v^2 / 2T)
    ks = stats.kstest(vn, lambda v: 1 - np.exp(-m * v * v / (2 * T)))
    assert ks.pvalue > 1e-3
    vt_b = log["velocity_i_before"][walls, 0]
    vt_a = log["velocity_i_after"][walls, 0]
    if tangential == "keep":
        np.testing.assert_array_equal(vt_a, vt_b)
    else:
        assert stats.kstest(vt_a, stats.norm(0, math.sqrt(T / m)).cdf).pvalue > 1e-3
    # the outgoing velocity points into the box
    side = -log["j"][walls] - 1  # face: 2 = y_low, 3 = y_high
    sign = np.where(side == 2, 1.0, -1.0)
    assert np.all(sign * log["velocity_i_after"][walls, 1] > 0)


def test_gravity_bounce_is_exact():
    g, h, v0 = 1.0, 3.0, 0.0
    sc = Scene.from_dict(dict(
        name="drop", dimension=2, box=[5.0, 10.0], periodic=[True, False], gravity=g,
        particles=dict(count=1, diameter=1.0), restitution=1.0,
        walls=dict(y_low=dict(kind="hard"), y_high=dict(kind="hard")),
        initial=dict(kind="explicit", positions=[[2.5, h]], velocities=[[0.3, v0]]),
        time=dict(end=1.0, snapshot_every=1.0)))
    pos, vel = initial_state(sc)
    eng = Engine(sc, pos, vel)
    eng.run_until(10.0, log_on=True)
    log = eng.take_log()
    t_fall = math.sqrt(2 * (h - 0.5) / g)
    expect = t_fall + 2 * t_fall * np.arange(len(log["time"]))
    np.testing.assert_allclose(log["time"], expect, rtol=1e-12)
    np.testing.assert_allclose(log["velocity_i_before"][:, 1], -g * t_fall, rtol=1e-12)
    p, v = eng.state_at(10.0)
    assert 0.5 * v[0] @ v[0] + g * p[0, 1] == pytest.approx(0.5 * 0.09 + g * h, rel=1e-12)


def test_collapse_is_stopped_with_advice():
    sc = Scene.from_dict(dict(
        name="zeno", dimension=2, box=[5.0, 10.0], periodic=[True, False], gravity=1.0,
        particles=dict(count=1, diameter=1.0),
        walls=dict(y_low=dict(kind="hard", restitution=0.5), y_high=dict(kind="hard")),
        initial=dict(kind="explicit", positions=[[2.5, 3.0]], velocities=[[0.0, 0.0]]),
        time=dict(end=1.0, snapshot_every=1.0),
        collapse=dict(max_events_per_particle_per_time=1e4)))
    pos, vel = initial_state(sc)
    eng = Engine(sc, pos, vel)
    with pytest.raises(CollapseError, match="collapse.tc"):
        eng.run_until(20.0, log_on=False, batch=10_000)


def test_tc_model_tames_collapse():
    doc = dict(
        name="zeno-tc", dimension=2, box=[5.0, 10.0], periodic=[True, False], gravity=1.0,
        particles=dict(count=1, diameter=1.0),
        walls=dict(y_low=dict(kind="hard", restitution=0.5), y_high=dict(kind="hard")),
        initial=dict(kind="explicit", positions=[[2.5, 3.0]], velocities=[[0.0, 0.0]]),
        time=dict(end=1.0, snapshot_every=1.0),
        collapse=dict(tc=1e-3, max_events_per_particle_per_time=1e4))
    sc = Scene.from_dict(doc)
    pos, vel = initial_state(sc)
    eng = Engine(sc, pos, vel)
    eng.run_until(20.0, log_on=False, batch=10_000)
    assert eng.stats[ed.S_TC] > 0


def test_gravity_pairs_meet_at_contact(tmp_path):
    """Under gravity each particle's velocity is stored at its own last update: the pair
    prediction must bring both to the same time (a bug once let grains overlap by 0.18 D)."""
    doc = dict(name="g", dimension=2, box=[12.0, 20.0], periodic=[True, False],
               particles=dict(count=100, diameter=1.0), restitution=0.9, gravity=1.0,
               walls=dict(y_low=dict(kind="thermal", temperature=2.0), y_high=dict(kind="hard", restitution=1.0)),
               initial=dict(kind="random", temperature=2.0, seed=3),
               time=dict(equilibrate=5.0, end=55.0, snapshot_every=0.5))
    path = tmp_path / "g.h5md"
    granpost.simulate(Scene.from_dict(doc), path, progress=False)
    run = granpost.open_run(path)
    ev = run.events.load()
    pair = ev.j.values >= 0
    assert pair.sum() > 1000
    dr = ev.position_i.values[pair] - ev.position_j.values[pair]
    dr[:, 0] -= 12.0 * np.round(dr[:, 0] / 12.0)
    # positions at contact are exact to the round-off of a flight of a few time units
    np.testing.assert_allclose(np.linalg.norm(dr, axis=1), 1.0, atol=1e-9)
    pos = run.snapshots.position.values
    for p in pos:
        d = p[:, None, :] - p[None, :, :]
        d[..., 0] -= 12.0 * np.round(d[..., 0] / 12.0)
        dist = np.sqrt((d**2).sum(-1)) + 10 * np.eye(len(p))
        assert dist.min() > 1.0 - 1e-9


@pytest.mark.slow  # about 150 s: recompiles the event loop to inspect its LLVM
@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="inspects compiled code")
def test_event_loop_does_no_reference_counting():
    """The event loop is compiled without numba's runtime (granpost/_numba.py): with
    it, each array handed to an inlined helper cost an atomic incref and decref, which
    was most of the time of a prediction. This guards the flag: the loop is compiled
    afresh (cached code cannot be inspected) with the kernel's own options."""
    sc = two_body(2, 1.0, [1.0, 0.0], [-1.0, 0.0], [2.0, 2.0], [4.0, 2.2])
    pos, vel = initial_state(sc)
    Engine(sc, pos, vel).run_until(1.0, log_on=True)
    kernel = ed.run_events
    fresh = numba.njit(**kernel.targetoptions)(kernel.py_func)
    sig = kernel.signatures[0]
    fresh.compile(sig)
    llvm = fresh.inspect_llvm(sig)
    assert "run_events" in llvm  # the real code, not the placeholder of cached code
    assert "NRT_incref" not in llvm and "NRT_decref" not in llvm
    # the check can fail: the (smaller) rebuild kernel compiled with the runtime does
    # count the references of the arrays it hands to its inlined helpers
    rebuild = ed.rebuild_all
    with_nrt = numba.njit(**{**rebuild.targetoptions, "_nrt": True})(rebuild.py_func)
    with_nrt.compile(rebuild.signatures[0])
    assert "NRT_incref" in with_nrt.inspect_llvm(rebuild.signatures[0])


def _queue_contents(queue, n):
    """Every particle exactly once, where qbin says (tree, a bucket list or overflow)."""
    heap, hpos, qbin, qnext, qprev, qhead, qint, qflt = queue
    where = np.full(n, -2)
    for k in range(qint[ed.Q_SIZE]):
        assert hpos[heap[k]] == k
        where[heap[k]] = ed.Q_TREE
    listed = 0
    for slot in range(len(qhead)):
        i, prev = qhead[slot], -1
        while i >= 0:
            assert where[i] == -2 and qprev[i] == prev
            where[i] = slot
            listed += slot < len(qhead) - 1
            prev, i = i, qnext[i]
    np.testing.assert_array_equal(where, qbin)
    assert listed == qint[ed.Q_LISTED]


@given(n=st.integers(1, 30), per_bucket=st.sampled_from([0.3, 8.0, 200.0]),
       ops=st.lists(st.tuples(st.integers(0, 10**6),
                              st.sampled_from(["near", "edge", "far", "huge", "inf", "now"]),
                              st.floats(0.0, 1.0)), min_size=1, max_size=200))
def test_event_calendar_pops_in_time_order(n, per_bucket, ops):
    """The calendar's top is always an earliest event (the obvious reference: the
    minimum of all keys), through ties, events about one list span ahead (at the
    edge of the bucket lists and the overflow), far beyond it, beyond the range of
    bucket numbers (still finite), at infinity, and jumps over empty buckets."""
    key = np.random.default_rng(n).exponential(1.0, n)
    queue = ed.queue_arrays(n)
    ed.queue_build(queue, key, 0.0, per_bucket)
    now = 0.0

    span = (len(queue[5]) - 1) * queue[7][1]  # buckets x width

    def later(kind, u):
        return {"near": now + 2.0 * u, "edge": now + span * (0.9 + 0.2 * u),
                "far": now + 1e3 * span * (1.0 + u), "huge": now + 1e30 * span * (1.0 + u),
                "inf": math.inf, "now": now}[kind]

    for who, kind, u in ops:
        _queue_contents(queue, n)
        top = ed.queue_top(queue, key)
        if top < 0:
            assert np.isinf(key).all()
        else:
            assert key[top] == key.min()
            now = key[top]
            key[top] = later(kind, u)  # the event happened: its particle is rescheduled
            ed.queue_update(queue, key, top)
        j = who % n  # and a partner or neighbour with it
        key[j] = later(["near", "edge", "far", "now", "inf", "huge"][who % 6], u)
        ed.queue_update(queue, key, j)


@pytest.mark.parametrize("scene", ["periodic-2d", "periodic-3d", "walls-3d"])
def test_neighbour_lists_hold_every_pair_within_reach(scene):
    """After many single-particle rebuilds (shell events), the lists hold exactly the
    pairs whose shell centres are within sigma + 2 shell: the cell scan (which skips
    cells beyond that reach) against all pairs."""
    sc = {"periodic-2d": lambda: periodic_scene(2, 300, 0.3),
          "periodic-3d": lambda: periodic_scene(3, 300, 0.35),
          "walls-3d": lambda: thermal_box("keep", n=200, d=3)}[scene]()
    pos, vel = initial_state(sc)
    eng = Engine(sc, pos, vel)
    eng.run_until(5.0, log_on=False)
    assert eng.stats[ed.S_SHELL] > 5 * sc.count  # every list rebuilt several times
    lists = {(min(i, j), max(i, j)) for i in range(sc.count) for j in eng.nbr[i, :eng.nnbr[i]]}
    for i in range(sc.count):  # symmetric, no duplicates
        row = list(eng.nbr[i, :eng.nnbr[i]])
        assert len(set(row)) == len(row) and all(i in eng.nbr[j, :eng.nnbr[j]] for j in row)
    reach = sc.diameter + 2 * eng.shell
    assert lists == naive.neighbour_pairs(eng.cpos, eng.box, eng.periodic, reach)


def test_pure_python_engine_matches_compiled():
    """The event loop runs unchanged as plain Python (NUMBA_DISABLE_JIT=1, for coverage):
    the same events, walls and gravity included."""
    code = (
        "import json, numpy as np; from granpost import Scene; from granpost.engine import Engine;"
        "from granpost.initial import initial_state;"
        "sc=Scene.from_dict(dict(name='g', dimension=2, box=[8.0, 8.0], periodic=[True, False],"
        " particles=dict(count=20, diameter=1.0), restitution=0.9, gravity=0.5,"
        " walls=dict(y_low=dict(kind='thermal', temperature=1.0), y_high=dict(kind='hard')),"
        " initial=dict(kind='lattice', temperature=1.0, seed=3), time=dict(end=1.0, snapshot_every=1.0)));"
        "p,v=initial_state(sc); e=Engine(sc,p,v); e.run_until(3.0, log_on=True); L=e.take_log();"
        "print(json.dumps([L['i'].tolist(), L['j'].tolist(), L['time'].tolist(),"
        " L['velocity_i_after'].tolist()]))"
    )
    (ia, ja, ta, va), (ib, jb, tb, vb) = compiled_and_interpreted(code)
    assert len(ia) > 50 and min(ja) < 0  # pairs and walls
    assert ia == ib and ja == jb
    # compiled and interpreted arithmetic are both plain IEEE (no fastmath): equal to
    # round-off accumulated over the run
    np.testing.assert_allclose(ta, tb, rtol=1e-12)
    np.testing.assert_allclose(va, vb, rtol=0, atol=1e-9)


@pytest.mark.parametrize("d, g", [(2, 0.0), (3, 0.0), (2, 1.5), (3, 0.7)])
def test_wall_contact_times_against_naive(d, g):
    """The kernel's wall-contact time (closed forms, stable quadratic) against naive.wall_time
    (np.roots of the flight), for random states inside a box with walls on every axis but x."""
    from granpost._kernels import predict

    rng = np.random.default_rng(11 + d)
    n = 400
    box = (7.0, 5.0, 6.0)[:d]
    R = 0.5
    pos = np.column_stack([rng.uniform(R, L - R, n) for L in box])
    vel = rng.normal(size=(n, d))
    tp = rng.uniform(0.0, 3.0, n)
    rad = np.full(n, R)
    wkind = np.array([ed.WALL_PERIODIC, ed.WALL_PERIODIC] + [ed.WALL_HARD] * (2 * d - 2), np.int64)
    for i in range(n):
        t, face = predict._wall_time(pos, vel, tp, rad, box, wkind, i, g)
        best, best_face = math.inf, -1
        for k in range(1, d):
            gk = g if k == d - 1 else 0.0
            s = naive.wall_time(pos[i, k], vel[i, k], R, box[k] - R, gk)
            if s < best:
                # which wall: where the flight is at contact
                x = pos[i, k] + vel[i, k] * s - 0.5 * gk * s * s
                best, best_face = s, 2 * k + (1 if abs(x - (box[k] - R)) < abs(x - R) else 0)
        # both solve the same quadratic, in different ways: round-off of the roots only
        assert t - tp[i] == pytest.approx(best, rel=1e-9, abs=1e-12), i
        assert face == best_face, i
