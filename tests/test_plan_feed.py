"""The stream and the column (fibreflow.plan.fill, plan.feed): where fibres arrive, that a fibre
waiting outside the simulation on its ballistic path is where integration would have put it, that
fibres enter no earlier than they arrive and never inside another, and that a scene that cannot
be fed is refused naming the key."""
import math

import numpy as np
import pytest
from scipy import stats

from fibreflow import mechanics as mech
from fibreflow.plan.fill import column_plan, stream_plan
from fibreflow.run import check
from fibreflow.scene import SceneError, resolve


def stream_scene(**pour):
    return resolve({"name": "s", "scene": "pour", "engine": "reference", "fibre": {"aspect_ratio": 10.0},
                    "vessel": {"diameter": 0.21, "height": 2.0},
                    "pour": {"count": 40, "fill": "stream", "arrival_rate": 2000.0, "tilt_deg": 90.0, **pour},
                    "run": {"max_time": 4.0}})


def test_stream_arrives_at_the_rate_in_the_cone_and_inside_the_vessel():
    s = stream_scene(count=4000, tilt_deg=60.0)
    sp = stream_plan(s)
    area = math.pi * 0.105**2
    assert np.allclose(np.diff(sp["arrival"]), 1 / (2000.0 * area))
    u = sp["axes"]
    assert np.allclose(np.linalg.norm(u, axis=1), 1.0) and np.all(u[:, 2] >= math.cos(math.radians(60)) - 1e-12)
    # directions uniform over the cone: cos(theta) uniform on [cos 60, 1]
    assert stats.kstest(u[:, 2], stats.uniform(loc=0.5, scale=0.5).cdf).pvalue > 0.01
    # every fibre's ends inside the wall
    half = 0.045 * np.hypot(u[:, 0], u[:, 1])
    assert np.all(np.hypot(*sp["xy"].T) + half + 0.005 < 0.105)
    hexes = stream_plan(stream_scene(count=50, pattern="hex", pitch=0.5, tilt_deg=0.0))["xy"]
    d = np.hypot(*(hexes[:, None, :] - hexes[None, :, :]).transpose(2, 0, 1))
    assert np.all((d < 1e-12) | (d > 0.05 - 1e-9)), "hexagonal sites 0.5 L = 0.05 m apart"


def test_late_fibres_arrive_the_delay_after_the_stream_would_have_brought_them():
    """pour.late_count and late_delay: the last fibres of the stream arrive late by exactly the
    delay, the others as before, and the stream's duration holds the delay."""
    on_time, late = stream_plan(stream_scene()), stream_plan(stream_scene(late_count=3, late_delay=2.5))
    assert np.array_equal(late["arrival"][:37], on_time["arrival"][:37])
    assert np.allclose(late["arrival"][37:] - on_time["arrival"][37:], 2.5, rtol=0, atol=1e-15)
    assert late["duration"] == pytest.approx(on_time["duration"] + 2.5, rel=1e-15)
    for k in ("xy", "axes", "v"):  # where and how they arrive is the same stream's
        assert np.array_equal(late[k], on_time[k])


@pytest.mark.parametrize("pour,message", [
    ({"fill": "column", "late_count": 1, "late_delay": 1.0},
     "pour.late_count = 1: only a stream has fibres arriving late (here: pour.fill = 'column'); allowed here: 0"),
    ({"late_count": 40, "late_delay": 1.0}, "pour.late_count = 40: with pour.late_delay = 1.0 the late fibres must "
     "be some but not all of the pour's; allowed: 1 to 39 (pour.count - 1), or late_delay = 0 and late_count = 0"),
    ({"late_count": 0, "late_delay": 1.0}, "pour.late_count = 0: with pour.late_delay = 1.0 the late fibres"),
    ({"late_count": 2}, "pour.late_delay = 0.0: pour.late_count = 2 fibres arrive late only after a delay; "
     "allowed: > 0 s, or late_count = 0"),
    ({"late_count": 2, "late_delay": 4.0}, "40 fibres arrive over 4.58 s (pour.late_delay = 4 s of it), not before "
     "run.max_time = 4 s; allowed: a longer max_time (or run.allow_partial_fill = true)"),
    # 40 fibres in the 0.5 s the delay leaves: 40 / 0.5 / (pi 0.105^2) = 2310 per s and m^2
    ({"late_count": 2, "late_delay": 3.5}, "40 fibres arrive over 4.08 s (pour.late_delay = 3.5 s of it), not before "
     "run.max_time = 4 s; allowed: arrival_rate > 2.31e+03 or a longer max_time"),
])
def test_late_fibres_that_cannot_be_are_refused_naming_the_key(pour, message):
    import re

    with pytest.raises(SceneError, match=re.escape(message)):
        check(stream_scene(**pour))


def test_a_waiting_fibre_is_where_integration_puts_it():
    """Free flight under gravity: the reference engine's kick-drift-kick integrates a constant force
    exactly, so a fibre integrated from the start and the ballistic path of the feeder agree to
    round-off (bit for bit is not to be had: a sum of steps against a closed form)."""
    from fibreflow.engines.reference.model import params, ref_model
    from fibreflow.engines.reference.state import State, fibre_elements

    s = resolve({"name": "c", "scene": "pour", "engine": "reference", "fibre": {"aspect_ratio": 10.0},
                 "vessel": {"diameter": 0.21, "height": 3.0},
                 "pour": {"count": 1, "fill": "column", "initial_speed": 0.4, "horizontal_speed": 0.05,
                          "drop_height": 20.0}})
    cp = column_plan(s)
    m = ref_model(s)
    dt = 5e-5
    el = fibre_elements(m, cp["starts"], cp["axes"], cp["v"])
    st = State(active=np.ones(3), mode=np.zeros(3), prm=params(m, s, dt, vessel_radius=0.105, floor=True,
                                                                 gravity=mech.G_ACCEL), **el)
    st.run(8000)
    t = 8000 * dt
    start = cp["starts"][0] + cp["v"][0] * t + np.array([0.0, 0.0, -0.5 * mech.G_ACCEL * t * t])
    expect = fibre_elements(m, start[None], cp["axes"], (cp["v"][0] + [0, 0, -mech.G_ACCEL * t])[None])
    assert np.allclose(st.x, expect["x"], rtol=0, atol=1e-12)
    assert np.allclose(st.v, expect["v"], rtol=0, atol=1e-12)


def test_stream_fibres_enter_after_they_arrive_and_never_inside_another(monkeypatch, tmp_path):
    from fibreflow.engines.reference import pour as rpour
    from fibreflow.geometry import segment_segment_closest
    from fibreflow.run import run_scene

    seen = []
    orig = rpour._feed

    def watch(state, m, plan, feeder, mon, vmax, chunk_time, *rest):
        before = set(mon.entered)
        a, b = state.ends()
        on = state.active.astype(bool)
        orig(state, m, plan, feeder, mon, vmax, chunk_time, *rest)
        t = state.step * plan["timestep"]
        a2, b2 = state.ends()
        for f in [f for f in mon.entered if f not in before]:
            mine = slice(f * m.n_elem, (f + 1) * m.n_elem)
            gap = np.inf
            if on.any():
                for i in range(mine.start, mine.stop):
                    dist = segment_segment_closest(np.repeat(a2[i:i + 1], on.sum(), 0), np.repeat(b2[i:i + 1], on.sum(), 0),
                                                   a[on], b[on])[4]
                    gap = min(gap, float(dist.min()))
            seen.append((f, t, gap))

    monkeypatch.setattr(rpour, "_feed", watch)
    s = stream_scene()
    out = run_scene(s, tmp_path)
    arrival = stream_plan(s)["arrival"]
    assert out["fibres_released"] == 40 and sorted(f for f, _, _ in seen) == list(range(40))
    assert all(t >= arrival[f] - 1e-9 for f, t, _ in seen)
    assert min(g for _, _, g in seen) >= 0.01, "a fibre let go inside another"


@pytest.mark.parametrize("pour,fragments", [
    ({"column_spacing": -1.0}, ["pour.column_spacing = -1.0", "(0, 1000]"]),
    ({"column_spacing": 0.01}, ["pour.column_spacing = 0.01", "allowed: >="]),
    ({"tilt_deg": 90.0, "fill": "layers"}, ["pour.tilt_deg = 90.0", "[0, 30]"]),
    ({"arrival_rate": 1.0, "fill": "stream"}, ["pour.arrival_rate = 1.0", "max_time"]),
    ({"entry_gap": 0.0}, ["pour.entry_gap = 0.0", "(0, 100]"]),
])
def test_a_fill_that_cannot_be_fed_is_refused_naming_the_key(pour, fragments):
    raw = {"name": "x", "scene": "pour", "fibre": {"aspect_ratio": 10.0}, "vessel": {"diameter": 0.21, "height": 3.0},
           "pour": {"count": 100, "fill": "column", **pour}}
    with pytest.raises(SceneError) as e:
        check(resolve(raw))
    for f in fragments:
        assert f in str(e.value), str(e.value)


def test_horizontal_fibres_wider_than_the_vessel_are_refused():
    with pytest.raises(SceneError) as e:
        check(resolve({"name": "x", "scene": "pour", "fibre": {"aspect_ratio": 30.0}, "vessel": {"diameter": 0.21},
                       "pour": {"count": 10, "fill": "stream", "tilt_deg": 90.0}, "run": {"max_time": 100.0}}))
    assert "pour.tilt_deg = 90.0" in str(e.value) and "allowed: tilt_deg <" in str(e.value)


def test_stream_never_lets_a_fibre_go_above_one_in_free_flight(monkeypatch, tmp_path):
    """A fibre just let go moves at the initial speed, gaining g dt by the next check: it must count
    as falling there, whatever the drop height (a drop of 0.06 m, lambda = 30's 0.2 L, once made
    it look like bed and the stream stacked fibres into towers metres high)."""
    from fibreflow.engines.reference import pour as rpour
    from fibreflow.run import run_scene

    entries = []
    orig = rpour._feed

    def watch(state, m, plan, feeder, mon, vmax, chunk_time, *rest):
        before = set(mon.entered)
        orig(state, m, plan, feeder, mon, vmax, chunk_time, *rest)
        a, b = state.ends()
        for f in [f for f in mon.entered if f not in before]:
            mine = slice(f * m.n_elem, (f + 1) * m.n_elem)
            entries.append(float(min(a[mine, 2].min(), b[mine, 2].min())))

    monkeypatch.setattr(rpour, "_feed", watch)
    s = stream_scene(arrival_rate=20000.0, drop_height=0.6)  # 0.06 m: impact/2 > v0 + g x check
    s.data["run"]["max_time"] = 1.0
    s.data["run"]["allow_partial_fill"] = True
    run_scene(s, tmp_path)
    assert len(entries) == 40
    # 40 fibres of lambda = 10 in a 0.21 m vessel make a bed a few cm deep; each is let go
    # 0.06 m above it: nothing may enter above 0.25 m
    assert max(entries) < 0.25, f"entries up to {max(entries):.2f} m: fibres let go above falling ones"


def _stream_as_python(feeder, t, tops):
    """The stream's attempts as plain Python and numpy, the way fibreflow ran them before they were
    compiled (plan.feed._place): the oracle for the compiled loop, to the bit. Independent of the
    compiled helpers: the cells under the axis from ``axis_points`` and the map's own ``cells_of``,
    and the number of places tried as docs/model.md states it (the planned one and 19 others)."""
    from fibreflow.plan.feed import axis_points

    ATTEMPTS = 20

    def _under(start, u, axis_length, cell, x0, y0, ground, fall):
        s, pts = axis_points(start, u, axis_length, cell)
        ci, cj = tops.cells_of(pts[:, :2])
        rise = s * u[2]
        return ci, cj, rise, (ground[ci, cj] - rise).max(), (fall[ci, cj] - rise).max()

    p, d = feeder.plan, feeder.d
    reach = d + tops.cell
    ground, fall = tops.dilated("ground", reach), tops.dilated("fall", reach)
    out = []
    for f in np.flatnonzero(feeder.waiting & (np.asarray(p["arrival"]) <= t + 1e-12)):
        u = feeder.axes[f]
        rng = None
        for attempt in range(ATTEMPTS):
            if attempt == 0:
                xy = np.asarray(p["xy"][f], float)
            else:
                rng = rng or np.random.default_rng([int(p["seed"]), int(f), int(round(t * 1e6))])
                room = p["R"] - 0.75 * d - 0.5 * feeder.axis_length * math.hypot(u[0], u[1])
                r, ph = room * math.sqrt(rng.random()), 2 * math.pi * rng.random()
                xy = np.array([r * math.cos(ph), r * math.sin(ph)])
            start0 = np.array([*xy, 0.0]) - u * feeder.axis_length / 2
            ci, cj, rise, g_max, f_max = _under(start0, u, feeder.axis_length, tops.cell, tops.x0, tops.y0, ground, fall)
            low = max(float(g_max) + d, d / 2) + p["drop"]
            if float(f_max) + d < low:
                break
        else:
            continue
        start = start0 + np.array([0.0, 0.0, low - start0[2]])
        k = int(math.ceil(reach / tops.cell))
        for i, j, z in zip(ci, cj, low + rise):
            sl = (slice(max(i - k, 0), i + k + 1), slice(max(j - k, 0), j + k + 1))
            np.maximum(fall[sl], z, out=fall[sl])
        out.append((int(f), start))
    return out


def test_the_compiled_stream_places_every_fibre_where_the_python_loop_did():
    """Over maps with a bed and fibres falling on it, many due fibres at once: the same fibres enter,
    at the same places to the last bit, and the same wait (some of them blocked on every attempt)."""
    from fibreflow.plan.feed import Feeder, TopMap
    from fibreflow.plan.fibre import fibre_spec
    from fibreflow.plan.pour import feed_plan

    s = stream_scene(count=300, tilt_deg=60.0)
    plan = feed_plan(s, fibre_spec(s))
    rng = np.random.default_rng(7)
    blocked = placed = 0
    for trial in range(12):
        t = plan["arrival"][60 + 20 * trial]
        tops = TopMap.empty(plan["R"], plan["cell"])
        n = tops.all_top.shape[0]
        tops.ground_top[:] = rng.uniform(0.0, 0.03, (n, n))
        # falling fibres over a share of the cross-section that grows with the trial
        tops.fall_top[:] = np.where(rng.random((n, n)) < 0.0005 * trial, rng.uniform(0.05, 0.3, (n, n)), -1e30)
        a, b = Feeder(plan, []), Feeder(plan, [])
        a.waiting[rng.choice(len(a.waiting), 30, replace=False)] = False
        b.waiting[:] = a.waiting
        want = _stream_as_python(a, t, tops)
        got = b._stream(t, tops)
        assert [f for f, _ in want] == [f for f, *_ in got]
        for (_, x), (_, y, *_) in zip(want, got):
            assert x.tobytes() == y.tobytes(), (x, y)
        due = int((a.waiting & (plan["arrival"] <= t + 1e-12)).sum())
        placed += len(got)
        blocked += due - len(got)
    assert placed > 50 and blocked > 20, (placed, blocked)
