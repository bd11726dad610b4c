"""The reference spherocylinder engine (issue 5): contact geometry against brute force, the
neighbour list against all pairs, conservation of momentum and energy, restitution, the single-
fibre tests against theory and the LAMMPS engine, and the pour's run directory and resume."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fibreflow import mechanics as mech
from fibreflow.engines.reference import kernels as kn
from fibreflow.engines.reference.model import P_DT, P_G, choose_timestep, params, ref_model
from fibreflow.engines.reference.state import State, fibre_elements
from fibreflow.geometry import closest_params, contact_kind, segment_segment_closest
from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve

from .conftest import seed_band

RUNS = Path(__file__).parents[1] / "runs"


def _scene(**over):
    raw = {"name": "ref", "scene": "pour", "engine": "reference", "pour": {"count": 1},
           "vessel": {"diameter": 0.1, "height": 1.0}}
    for k, v in over.items():
        raw[k] = {**raw.get(k, {}), **v} if isinstance(v, dict) else v
    return resolve(raw)


# ------------------------------------------------------------------ geometry
def _brute(p1, q1, p2, q2, n=257):
    """Closest pair among n samples of each segment (both sampled, ends included)."""
    s = np.linspace(0.0, 1.0, n)
    A = p1 + s[:, None] * (q1 - p1)
    B = p2 + s[:, None] * (q2 - p2)
    D = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2)
    i, j = np.unravel_index(np.argmin(D), D.shape)
    return D[i, j], A[i], B[j]


def _cases(rng, n):
    """Random pairs, plus parallel, crossing, touching end-to-end and end-to-side ones."""
    out = [tuple(rng.normal(size=(4, 3))) for _ in range(n)]
    for _ in range(n // 8):
        p1, u, off = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        u /= np.linalg.norm(u)
        l1, l2, sh = rng.uniform(0.2, 2.0), rng.uniform(0.2, 2.0), rng.uniform(-2.0, 2.0)
        off -= off.dot(u) * u
        p2 = p1 + off * rng.uniform(0.0, 0.5) + sh * u
        out.append((p1, p1 + l1 * u, p2, p2 + l2 * u))  # parallel, overlapping or not
        out.append((p1, p1 + l1 * u, p2 + l2 * u, p2))  # anti-parallel
        v = rng.normal(size=3)
        out.append((p1 - u, p1 + u, p1 - v, p1 + v))  # crossing exactly
        out.append((p1, p1 + u, p1 + u, p1 + u + v))  # touching end to end
        w = np.cross(u, v)
        out.append((p1 - u, p1 + u, p1 + 0.3 * u, p1 + 0.3 * u + w))  # end on the side
    return out


def test_closest_points_match_brute_force_sampling():
    rng = np.random.default_rng(7)
    cases = _cases(rng, 2400)
    assert len(cases) > 3000
    worst_d = worst_p = 0.0
    for p1, q1, p2, q2 in cases:
        s, t = closest_params(tuple(p1), tuple(q1), tuple(p2), tuple(q2))
        assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0
        c1, c2 = p1 + s * (q1 - p1), p2 + t * (q2 - p2)
        dist = np.linalg.norm(c1 - c2)
        bd, b1, b2 = _brute(p1, q1, p2, q2)
        step = (np.linalg.norm(q1 - p1) + np.linalg.norm(q2 - p2)) / 256
        # never further than the sampled minimum, and the sampled minimum is at most a sample step off
        assert dist <= bd + 1e-12
        worst_d = max(worst_d, (bd - dist) / step)
        # the numpy version (analysis) gives the same distance
        assert abs(segment_segment_closest(p1, q1, p2, q2)[4] - dist) < 1e-9 * max(1.0, dist)
        # where the closest pair is unique (not parallel), points and normal agree with brute force
        d1, d2 = (q1 - p1) / np.linalg.norm(q1 - p1), (q2 - p2) / np.linalg.norm(q2 - p2)
        if np.linalg.norm(np.cross(d1, d2)) > 0.1 and dist > 0.05:
            worst_p = max(worst_p, np.linalg.norm(c1 - b1) / step, np.linalg.norm(c2 - b2) / step)
            n_exact, n_brute = (c1 - c2) / dist, (b1 - b2) / np.linalg.norm(b1 - b2)
            assert n_exact @ n_brute > 1 - 0.02
    assert worst_d < 1.0
    assert worst_p < 20.0  # a point is ill-defined along a shallow minimum: a few dozen steps at most


def test_parallel_segments_take_the_middle_of_their_overlap():
    # side by side, 0.3 apart, overlapping on x in [0.5, 1]: the contact is at x = 0.75
    s, t = closest_params((0.0, 0, 0), (1.0, 0, 0), (0.5, 0.3, 0), (2.0, 0.3, 0))
    assert s == pytest.approx(0.75) and t == pytest.approx(0.25 / 1.5)
    # almost parallel: the same, not a jump to one end
    s2, _ = closest_params((0.0, 0, 0), (1.0, 0, 0), (0.5, 0.3, 0), (2.0, 0.3, 1e-7))
    assert s2 == pytest.approx(0.75, abs=1e-6)
    # parallel, no overlap: end to end
    s3, t3 = closest_params((0.0, 0, 0), (1.0, 0, 0), (1.5, 0.1, 0), (2.5, 0.1, 0))
    assert (s3, t3) == (1.0, 0.0)


def test_contact_kinds_of_section_2_3():
    assert contact_kind(*closest_params((-1.0, 0, 0), (1.0, 0, 0), (0.0, -1, 0.5), (0.0, 1, 0.5))) == 0
    assert contact_kind(*closest_params((-1.0, 0, 0), (1.0, 0, 0), (0.0, 0, 0.5), (0.0, 0, 2.0))) == 1
    assert contact_kind(*closest_params((-1.0, 0, 0), (1.0, 0, 0), (1.5, 0, 0), (3.0, 0, 0))) == 2


# ------------------------------------------------------------------ helpers
def _rods(rng, m, n_try, R, zmax, gap=1.1):
    """Rods of the model's element at random places and directions in a cylinder, none touching."""
    placed, axes = [], []
    while len(placed) < n_try:
        for _ in range(200):
            c = np.array([*rng.uniform(-R, R, 2), rng.uniform(m.d, zmax)])
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            a, b = c - m.h * u, c + m.h * u
            if min(a[2], b[2]) < 0.6 * m.d or max(np.hypot(*a[:2]), np.hypot(*b[:2])) > R - 0.6 * m.d:
                continue
            if all(segment_segment_closest(a, b, p - m.h * w, p + m.h * w)[4] > gap * m.d for p, w in zip(placed, axes)):
                placed.append(c)
                axes.append(u)
                break
        else:
            break
    axes = np.array(axes)
    return np.array(placed) - m.h * axes, axes


def _state(m, sc, dt, starts, axes, v=None, **kw):
    el = fibre_elements(m, starts, axes, v)
    n = len(el["x"])
    return State(active=np.ones(n), mode=np.zeros(n), prm=params(m, sc, dt, **kw), **el)


# ------------------------------------------------------------------ neighbour list
def test_neighbour_list_forces_equal_all_pairs():
    sc = _scene(fibre={"model": "flexible", "aspect_ratio": 10.0, "n_elem": 3})
    m = ref_model(sc)
    rng = np.random.default_rng(2)
    starts, axes = _rods(rng, m, 60, 0.04, 0.1, gap=0.8)
    st = _state(m, sc, 1e-5, starts, axes, rng.normal(size=(len(starts), 3)) * 0.2, vessel_radius=0.05, floor=True,
                gravity=9.81)
    st.run(50)  # forces from the cell list
    F, T = st.F.copy(), st.T.copy()
    assert st.stats[6] > 0  # some contacts
    # the same state, every element pair of different fibres listed
    i, j = np.triu_indices(st.n, 1)
    keep = st.fibre[i] != st.fibre[j]
    allp = np.ascontiguousarray(np.column_stack([i[keep], j[keep]]).astype(np.int64))
    hist = kn.carry_history(st.pairs, st.npairs, st.phist, allp, len(allp), st.n)
    F2, T2 = np.zeros_like(F), np.zeros_like(T)
    whist = st.whist.copy()
    # recompute at the state as it was before the final kick: positions are the same, velocities a
    # half step later, so compare with a force evaluation on the cell list at the same point
    kn.compute_forces(st.x, st.u, st.p, st.v, st.L, st.w, st.active, st.mode, allp, len(allp), hist.copy(), whist,
                      st.joints, st.prm, F2, T2, np.zeros(kn.N_STATS))
    F3, T3 = np.zeros_like(F), np.zeros_like(T)
    kn.compute_forces(st.x, st.u, st.p, st.v, st.L, st.w, st.active, st.mode, st.pairs, st.npairs, st.phist.copy(),
                      st.whist.copy(), st.joints, st.prm, F3, T3, np.zeros(kn.N_STATS))
    np.testing.assert_allclose(F3, F2, rtol=0, atol=1e-12 * np.abs(F).max())
    np.testing.assert_allclose(T3, T2, rtol=0, atol=1e-12 * np.abs(T).max())


def _listed_by_rule(x, u, active, fibre, prm):
    """build_pairs' documented members, worked out pair by pair: every pair i < j of different
    fibres, both active, whose enclosing spheres overlap (reach) and whose segments' closest points
    are nearer than d + skin."""
    from fibreflow.engines.reference.model import P_H, P_R, P_SKIN
    r, h, skin = prm[P_R], prm[P_H], prm[P_SKIN]
    reach, cut = 2 * (h + r) + skin, 2 * r + skin
    act = np.flatnonzero(active)
    a, b = x - u * h, x + u * h
    out = set()
    for i in act:
        for j in act[act > i]:
            if fibre[j] == fibre[i] or np.sum((x[i] - x[j]) ** 2) >= reach * reach:
                continue
            s, t = closest_params(a[i], b[i], a[j], b[j])
            dv = (a[i] + s * (b[i] - a[i])) - (a[j] + t * (b[j] - a[j]))
            if dv @ dv < cut * cut:
                out.add((int(i), int(j)))
    return out


@pytest.mark.parametrize("n_elem,count", [(3, 140), (1, 60)])
def test_neighbour_list_is_the_documented_one_in_one_order(n_elem, count):
    """The list's members against the rule worked out pair by pair, on a crowded random bed with
    inactive elements; its order (which fixes the force sums' order and so every run's bits) by
    first element, each pair once, and the same to the bit from the serial and the threaded build
    and from a second build of the same state."""
    sc = _scene(fibre={"model": "flexible" if n_elem > 1 else "rigid", "aspect_ratio": 10.0, "n_elem": n_elem})
    m = ref_model(sc)
    rng = np.random.default_rng(11)
    n = count * n_elem
    x = np.column_stack([rng.uniform(-0.05, 0.05, (n, 2)), rng.uniform(0.0, 0.08, n)])
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    fibre = np.repeat(np.arange(count), n_elem).astype(np.int64)
    active = (rng.uniform(size=n) > 0.15).astype(np.uint8)
    prm = params(m, sc, 1e-5, vessel_radius=0.06, floor=True, gravity=9.81)
    want = _listed_by_rule(x, u, active, fibre, prm)
    assert len(want) > 3 * count  # crowded: many pairs, many per cell
    lists = []
    for par in (False, True, False):
        pairs, npairs = kn.build_pairs(x, u, active, fibre, prm, 16, par)
        got = pairs[:npairs]
        assert {tuple(map(int, p)) for p in got} == want, par
        assert len(got) == len(want), par  # each pair once
        assert np.all(np.diff(got[:, 0]) >= 0), par  # ordered by first element (carry_history relies on it)
        lists.append(got.copy())
    assert np.array_equal(lists[0], lists[1]) and np.array_equal(lists[0], lists[2])


def test_history_carried_over_by_first_element_equals_by_sorting():
    """carry_history's two ways (old list ordered by its first element, as build_pairs makes it,
    or in any order): each new pair takes the old history of the same pair, others start at zero."""
    rng = np.random.default_rng(3)
    n_el = 50
    i, j = np.triu_indices(n_el, 1)
    pick = rng.uniform(size=len(i)) < 0.2
    old = np.column_stack([i[pick], j[pick]]).astype(np.int64)
    hist = rng.normal(size=(len(old), 3))
    new = old[rng.uniform(size=len(old)) < 0.6]
    extra = np.column_stack([i[~pick], j[~pick]])[:40].astype(np.int64)
    new = np.ascontiguousarray(np.concatenate([new, extra])[rng.permutation(len(new) + len(extra))])
    want = np.zeros((len(new), 3))
    where = {tuple(p): q for q, p in enumerate(old)}
    for q, p in enumerate(new):
        if tuple(p) in where:
            want[q] = hist[where[tuple(p)]]
    assert np.array_equal(kn.carry_history(old, len(old), hist, new, len(new), n_el), want)
    shuf = rng.permutation(len(old))  # not ordered by the first element: matched by sorting
    got = kn.carry_history(np.ascontiguousarray(old[shuf]), len(old), np.ascontiguousarray(hist[shuf]), new, len(new),
                           n_el)
    assert np.array_equal(got, want)


def test_threads_give_the_same_steps_to_the_bit():
    """Serial and threaded stepping (kernels.py's fixed summation order) from the same state: every
    array equal to the bit, with contacts, walls, joints, neighbour rebuilds and inactive elements."""
    import copy

    import numba

    sc = _scene(fibre={"model": "flexible", "aspect_ratio": 10.0, "n_elem": 3})
    m = ref_model(sc)
    rng = np.random.default_rng(5)
    starts, axes = _rods(rng, m, 60, 0.04, 0.1, gap=0.8)
    st = _state(m, sc, 1e-5, starts, axes, rng.normal(size=(len(starts), 3)) * 0.5, vessel_radius=0.05, floor=True,
                gravity=9.81)
    st.active[: 3 * 10] = 0  # inactive ones among the active: the loops run over the active lists
    st.refresh()
    twin = copy.deepcopy(st)
    before = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        for _ in range(4):
            st.run(100, par=False)
            twin.run(100, par=True)
    finally:  # no test leaves numba's thread count changed for the tests after it
        numba.set_num_threads(before)
    assert st.stats[5] > 1 and st.stats[6] > 0  # rebuilt, in contact
    for name in ("x", "u", "p", "v", "L", "w", "F", "T", "phist", "whist", "stats"):
        assert np.array_equal(getattr(st, name), getattr(twin, name)), name
    assert st.npairs == twin.npairs and np.array_equal(st.pairs[:st.npairs], twin.pairs[:twin.npairs])


@pytest.mark.parametrize("first", ["numba", "fibreflow"])
def test_numba_takes_openmp_whichever_is_imported_first(first):
    """numba's OpenMP layer is taken for the reference engine's threads (TBB, which numba prefers
    where a system TBB is installed, measured 0.48x on two threads against OpenMP's 2.04x here),
    also when a script imports numba before fibreflow's kernels and numba starts its threads before
    it compiles anything (numba rereads the environment only when it compiles); a layer the user
    sets is kept. (Importing fibreflow alone sets nothing: tests/test_api.py.)"""
    code = (f"import {first}; import numba, fibreflow.engines.reference.kernels\n"
            "try:\n    from numba.np.ufunc import omppool  # noqa: F401\nexcept ImportError:\n"
            "    print('no-omp'); raise SystemExit\n"
            "numba.set_num_threads(1)  # starts the threads, as ThreadChoice does, before any compile\n"
            "from numba import njit, prange\nimport numpy as np\n"
            "@njit(parallel=True)\ndef f(a):\n    for i in prange(a.shape[0]):\n        a[i] += 1.0\n"
            "f(np.zeros(64)); print(numba.threading_layer())")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING_LAYER")}
    got = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert got.returncode == 0, got.stderr
    if got.stdout.strip() == "no-omp":
        pytest.skip("this numba build has no OpenMP layer")
    assert got.stdout.strip() == "omp"
    env["NUMBA_THREADING_LAYER"] = "workqueue"
    kept = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert kept.stdout.strip() == "workqueue", kept.stderr


def _stand_in_clock(monkeypatch, clock):
    """ThreadChoice timed by ``clock[0]`` on two (stand-in) numba threads."""
    import numba

    from fibreflow.engines.reference import threads as th

    monkeypatch.setattr(th.time, "perf_counter", lambda: clock[0])
    monkeypatch.setattr(numba, "set_num_threads", lambda n: None)
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 2)


def test_thread_choice_keeps_the_faster_mode_and_probes_the_other(monkeypatch):
    """ThreadChoice on a stand-in state and clock: threaded chunks cost 1 (then 3 once the machine
    is "busy"), serial ones 2; it keeps the faster, tries the other every 25 chunks, and backs off
    after a lost probe."""
    from fibreflow.engines.reference import threads as th

    clock = [0.0]
    cost = {False: 2.0, True: 1.0}
    modes = []

    class Fake:
        active = np.ones(10, np.uint8)  # a bed that does not grow

        def run(self, n, par=False):
            modes.append(par)
            clock[0] += cost[par] * n

    _stand_in_clock(monkeypatch, clock)
    ch = th.ThreadChoice(2, probe=25, probe_max=400)
    f = Fake()
    for _ in range(60):
        ch.run(f, 10)
    # compile chunk, one serial, one threaded, then threaded with one serial probe every 25 chunks
    assert modes[:3] == [False, False, True]
    assert modes[3:28] == [True] * 25 and modes[28] is False and modes[29:54] == [True] * 25
    # the machine gets busy: threads now cost 3; the next probe (serial) wins and serial stays
    cost[True] = 3.0
    for _ in range(40):
        ch.run(f, 10)
    assert ch.current is False
    assert modes[-10:] == [False] * 10
    assert ch.summary()["threads"] == 2 and 0.5 < ch.summary()["threaded_share"] < 1.0
    # one thread asked: never threaded
    one = th.ThreadChoice(1)
    modes.clear()
    for _ in range(30):
        one.run(f, 10)
    assert not any(modes) and one.summary() == {"threads": 1, "threaded_share": 0.0}


def test_thread_choice_probes_again_as_the_bed_grows(monkeypatch):
    """A pour's fill: one thread wins while few elements are in, threads once more than 100 are
    (stand-in costs: serial n, threaded n/2 + 50 per step). The early lost probes back the wait
    off towards 400 chunks, but a bed grown by a fifth since the last probe is probed at once, so
    the threads take over within that growth of the crossing and keep the rest of the fill."""
    from fibreflow.engines.reference import threads as th

    clock = [0.0]
    sizes, modes = [], []

    class Filling:
        active = np.ones(10, np.uint8)

        def run(self, n, par=False):
            size = int(self.active.sum())
            sizes.append(size)
            modes.append(par)
            clock[0] += (size / 2 + 50 if par else size) * n

    _stand_in_clock(monkeypatch, clock)
    ch = th.ThreadChoice(2, probe=25, probe_max=400)
    f = Filling()
    for k in range(200):
        f.active = np.ones(int(10 * 1.03 ** k), np.uint8)  # 10 elements to about 3700
        ch.run(f, 10)
    first = next(k for k in range(3, 200) if modes[k] and modes[k - 1] and modes[k - 2])  # threads kept
    # a probe at n is timed against the serial chunk before it (n / 1.03): it wins above n = 106.1;
    # the first probe past that comes within a growth of 1.2, then two chunks to see three in a row
    win = 50 / (1 / 1.03 - 0.5)
    assert 100 < sizes[first] <= win * 1.2 * 1.03 ** 4
    after = modes[first:]
    assert sum(after) >= len(after) - len(after) // 20  # serial only as the odd probe
    # without the growth rule the threads would have waited for the backed-off probe
    clock[0], sizes[:], modes[:] = 0.0, [], []
    slow = th.ThreadChoice(2, probe=25, probe_max=400, growth=float("inf"))
    for k in range(200):
        f.active = np.ones(int(10 * 1.03 ** k), np.uint8)
        slow.run(f, 10)
    late = next(k for k in range(3, 200) if modes[k] and modes[k - 1] and modes[k - 2])
    assert sizes[late] > 2 * sizes[first]


# ------------------------------------------------------------------ conservation
@pytest.mark.parametrize("oblique", [False, True])
def test_rod_collisions_conserve_momentum(oblique):
    """Two rigid rods collide (friction and damping on, no gravity, no walls): total linear and
    angular momentum (about the origin) are kept to round-off."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0})
    m = ref_model(sc)
    dt = choose_timestep(sc, m)[0]
    if oblique:
        starts = np.array([[-0.02, -0.045, 0.0], [0.02, 0.0, -0.045]])
        axes = np.array([[0.0, 1.0, 0.2], [0.1, 0.0, 1.0]])
        v = np.array([[0.5, 0.02, 0.0], [-0.4, 0.0, 0.1]])
    else:
        starts = np.array([[-0.1, 0.0, 0.0], [0.01, 0.0, 0.0]])
        axes = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
        v = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    st = _state(m, sc, dt, starts, axes, v)
    st.L[0] = [0.0, 0.0, 2e-5]
    P0, L0 = st.momentum()
    touched = 0.0
    for _ in range(400):
        st.run(5)
        touched = max(touched, st.stats[0])
    assert touched > 1e-3  # they did collide
    P1, L1 = st.momentum()
    scale_p = m.element.mass * 1.0
    np.testing.assert_allclose(P1, P0, rtol=0, atol=1e-12 * scale_p)
    np.testing.assert_allclose(L1, L0, rtol=0, atol=1e-12 * scale_p * 0.1)
    assert not np.allclose(st.v, v)  # and momentum was exchanged


def test_forces_computed_again_at_the_same_state_leave_the_friction_spring_as_it_was():
    """A refresh (fibres entering, a sleeper woken) computes the forces of the state as it stands:
    no time passes, so a sliding contact's tangential spring must not grow by its slip again (it did
    by v_t dt at each refresh before the fix), and every refresh gives the same forces."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0})
    m = ref_model(sc)
    dt = choose_timestep(sc, m)[0]
    # rod 2 lies across rod 1, overlapping it by 1% of d, and slides along it at 1 mm/s (below the
    # Coulomb limit, which would cap the spring whatever it had grown by)
    starts = np.array([[-m.h - m.r, 0.0, 0.0], [0.0, -m.h - m.r, 0.99 * m.d]])
    axes = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    st = _state(m, sc, dt, starts, axes, np.array([[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]]))
    st.run(0)  # the first forces (the list built): no slip yet
    assert st.npairs == 1 and not st.phist[0, :3].any() and st.stats[6] == 1
    st.run(5)  # five steps of slip along x, the dashpot slowing it: at most 5 x 1 mm/s x dt
    spring = st.phist[:st.npairs, :3].copy()
    assert 0.1 * 5e-3 * dt < abs(spring[0, 0]) < 5e-3 * dt
    forces = []
    for _ in range(3):
        st.stale = 1
        st.run(0)
        forces.append(st.F.copy())
    # the same to round-off (the spring is turned into the tangent plane again); one more slip
    # would move it by some 20%. (The forces differ from the step's own: its dashpots saw the
    # velocities of the half step.)
    np.testing.assert_allclose(st.phist[:st.npairs, :3], spring, rtol=1e-9, atol=1e-9 * np.abs(spring).max())
    for f in forces[1:]:
        np.testing.assert_allclose(f, forces[0], rtol=1e-9, atol=1e-9 * np.abs(f).max())


def _fibre_omega(st):
    """The fibre's rigid angular velocity about its centre of mass, I_f^-1 L_f (numpy, its own way)."""
    m, i_ax, i_tr = st.prm[kn.P_M], st.prm[kn.P_IAX], st.prm[kn.P_ITR]
    c, vc = st.x.mean(axis=0), st.v.mean(axis=0)
    lf, inf = np.zeros(3), np.zeros((3, 3))
    for x, v, L, u in zip(st.x, st.v, st.L, st.u):
        r = x - c
        lf += m * np.cross(r, v - vc) + L
        inf += i_tr * np.eye(3) + (i_ax - i_tr) * np.outer(u, u) + m * (r @ r * np.eye(3) - np.outer(r, r))
    return np.linalg.solve(inf, lf)


@pytest.mark.parametrize("on", ["element", "fibre"])
def test_the_limit_on_a_fibre_slows_its_rigid_rotation_and_leaves_its_bending(on):
    """run.omega_limit_on: a straight three-element fibre spinning end over end at three times the
    limit, in free space: on "fibre" one step leaves its rigid rotation at the limit (its centre at
    rest); on "element" each element's spin is slowed but not the fibre's turning. A fibre whose ends
    swing against each other (no rigid rotation) is left as it is, to the bit, on "fibre" alone."""
    sc = _scene(fibre={"model": "flexible", "aspect_ratio": 10.0, "n_elem": 3}, run={"omega_limit_on": on})
    m = ref_model(sc)
    wl = 4 * math.pi
    L = 3 * m.L_e

    def fibre(limit):
        st = _state(m, sc, 1e-6, np.array([[-L / 2, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]), omega_limit=limit)
        return st

    spin = fibre(wl)
    w0 = np.array([0.0, 0.0, 3 * wl])
    spin.v[:] = np.cross(w0, spin.x)
    spin.L[:] = spin.prm[kn.P_ITR] * w0
    np.testing.assert_allclose(_fibre_omega(spin), w0, rtol=1e-12)
    spin.refresh()
    spin.run(1)
    w1 = np.linalg.norm(_fibre_omega(spin))
    if on == "fibre":
        assert w1 == pytest.approx(wl, rel=1e-6)
        np.testing.assert_allclose(spin.v.mean(axis=0), 0.0, atol=1e-12)
    else:
        assert w1 > 2.5 * wl  # the elements' orbits about the centre are not slowed
    swings = []
    for limit in (wl, 0.0):
        st = fibre(limit)
        st.L[0], st.L[2] = st.prm[kn.P_ITR] * w0, -st.prm[kn.P_ITR] * w0  # the ends swing against each other
        st.refresh()
        st.run(1)
        swings.append((st.v.copy(), st.L.copy()))
    same = all(np.array_equal(a, b) for a, b in zip(*swings))
    assert same is (on == "fibre")


def test_the_limit_on_a_fibre_is_refused_on_lammps():
    with pytest.raises(Exception, match="run.omega_limit_on = 'fibre': only the reference engine"):
        resolve({"name": "x", "scene": "pour", "engine": "lammps", "run": {"omega_limit_on": "fibre"}})


def test_many_rod_energy_does_not_drift():
    """No gravity, damping or friction: kinetic plus elastic energy of 50 tumbling rods bouncing off
    each other, the wall and the floor over 10^4 steps. The time step is 0.05 of the stability
    limit: at 0.2 the same system drifts by 1.6e-4 over 2e4 steps, at the default 0.5 by 1.3e-3
    (leap-frog's error at each contact's onset and end, random in sign)."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 5.0},
                contact={"damping": 0.0, "friction": 0.0, "wall_friction": 0.0})
    m = ref_model(sc)
    limit = min(choose_timestep(sc, m)[2].values())
    rng = np.random.default_rng(3)
    starts, axes = _rods(rng, m, 50, 0.045, 0.15)
    st = _state(m, sc, 0.05 * limit, starts, axes, rng.normal(size=(len(starts), 3)) * 1.5,
                vessel_radius=0.05, floor=True, gravity=0.0)
    st.L[:] = rng.normal(size=st.L.shape) * m.element.i_transverse * 5.0
    st.run(0)
    E0 = st.kinetic_energy() + st.elastic_energy()
    E, contacts = [], 0
    for _ in range(100):
        st.run(100)
        E.append(st.kinetic_energy() + st.elastic_energy())
        contacts += st.stats[6]
    E = np.array(E) / E0 - 1.0
    t = np.arange(1, 101)
    slope = np.polyfit(t, E, 1)[0]
    assert contacts > 50  # many collisions happened
    assert abs(slope * 100) < 1e-4  # the secular drift over the 10^4 steps
    assert np.abs(E).max() < 1e-3  # and the bounded fluctuation while contacts are on


def test_restitution_of_a_rod_dropped_end_first():
    """A vertical rod hits the floor on one hemisphere: v_out / v_in = exp(-pi z / sqrt(1 - z^2))."""
    for zeta in (0.1, 0.3):
        sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0}, contact={"damping": zeta})
        m = ref_model(sc)
        # a dashpot on the half-step velocity is first-order in dt: 2.6% low at 0.05 sqrt(m/k), zeta 0.3
        dt = 0.005 * math.sqrt(m.element.mass / m.contact_k)
        st = _state(m, sc, dt, [[0.0, 0.0, 0.0051]], [[0.0, 0.0, 1.0]], [[0.0, 0.0, -1.0]], floor=True)
        while st.v[0, 2] < 0 or st.stats[6] > 0:
            st.run(1)
        assert st.v[0, 2] == pytest.approx(mech.restitution(zeta), rel=5e-3)
        assert np.abs(st.omega()).max() < 1e-9  # on the axis: no spin


# ------------------------------------------------------------------ near-parallel contact
def _rot(u, axis, a):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    return u * np.cos(a) + np.cross(k, u) * np.sin(a) + k * np.dot(k, u) * (1 - np.cos(a))


@pytest.mark.parametrize("spread", [0.02, 0.075, -0.075, 0.095, 0.15])
def test_the_near_parallel_contact_is_the_gradient_of_its_energy(spread):
    """Two rods overlapping at a small angle (spread = L_e sin(angle) / d: line contact, blend,
    the paper's contact): each force and torque equals minus the central difference of the contact
    energy under a shift or a turn of either rod (conservative, the blend's own torque included)."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0})
    m = ref_model(sc)
    th = np.arcsin(spread * m.d / (2 * m.h))
    u0 = np.array([1.0, 0.0, 0.0])
    u1 = _rot(_rot(u0, [0, 1, 0], th), [0, 0, 1], 0.3 * th)
    xs, us = np.array([[0.0, 0.0, 0.0], [0.3 * m.d, 0.01 * m.d, 0.96 * m.d]]), np.array([u0, u1])
    w = kn.near_parallel_weight(1 - np.dot(u0, u1) ** 2, m.h, m.d)[0]
    assert w == {0.02: 1.0, 0.15: 0.0}.get(spread, w) and (0.0 < w < 1.0 or abs(spread) in (0.02, 0.15))

    def energy(xs, us):
        st = _state(m, sc, 1e-6, xs - m.h * us, us)  # at rest: no dashpot, no tangential spring
        st.run(0)
        return st.stats[4], st.F.copy(), st.T.copy()

    E, F, T = energy(xs, us)
    assert E > 0.0
    eps, turn = 1e-7 * m.d, 1e-7
    for b in range(2):
        for a in range(3):
            xp, xm = xs.copy(), xs.copy()
            xp[b, a] += eps
            xm[b, a] -= eps
            assert (energy(xp, us)[0] - energy(xm, us)[0]) / (2 * eps) == pytest.approx(-F[b, a], abs=1e-5 * np.abs(F).max())
            up, um = us.copy(), us.copy()
            up[b], um[b] = _rot(us[b], np.eye(3)[a], turn), _rot(us[b], np.eye(3)[a], -turn)
            assert (energy(xs, up)[0] - energy(xs, um)[0]) / (2 * turn) == pytest.approx(
                -T[b, a], abs=1e-5 * np.abs(F).max() * m.h)


@pytest.mark.parametrize("wall", ["floor", "cylinder"])
@pytest.mark.parametrize("spread", [0.02, 0.075, 0.15])
def test_a_wall_line_contact_is_the_gradient_of_its_energy(wall, spread):
    """A rod lying along a wall (flat on the floor; upright against the cylinder), both end spheres
    in, at a small angle to it (line contact, blend, two end contacts): forces and torques are minus
    the central differences of the energy."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0})
    m = ref_model(sc)
    th = np.arcsin(spread * m.d / (2 * m.h))
    R = 0.05
    if wall == "floor":
        u = _rot(np.array([1.0, 0.0, 0.0]), [0, 1, 0], th)
        xc = np.array([0.0, 0.0, m.r - 0.02 * m.d - m.h * abs(u[2])])  # the higher end 0.02 d in
    else:
        u = _rot(np.array([0.0, 0.0, 1.0]), [0, 1, 0], th)
        xc = np.array([R - m.r + 0.02 * m.d + m.h * abs(u[0]), 0.0, 0.1])

    def energy(xc, u):
        st = _state(m, sc, 1e-6, (xc - m.h * u)[None], u[None], floor=wall == "floor",
                    vessel_radius=R if wall == "cylinder" else 0.0)
        st.run(0)
        return st.stats[4], st.F[0].copy(), st.T[0].copy(), st.stats[6]

    E, F, T, contacts = energy(xc, u)
    assert contacts == 2 and E > 0.0
    for a in range(3):
        dx = np.eye(3)[a] * 1e-7 * m.d
        g = (energy(xc + dx, u)[0] - energy(xc - dx, u)[0]) / (2e-7 * m.d)
        assert g == pytest.approx(-F[a], abs=1e-5 * np.abs(F).max())
        g = (energy(xc, _rot(u, np.eye(3)[a], 1e-7))[0] - energy(xc, _rot(u, np.eye(3)[a], -1e-7))[0]) / 2e-7
        assert g == pytest.approx(-T[a], abs=1e-5 * np.abs(F).max() * m.h)


def test_a_rod_landing_flat_is_one_contact():
    """Flat on the floor the rod rebounds as end first: the paper's one contact (restitution 0.729 at
    damping 0.1), where its two end spheres as two full contacts gave 0.64."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0})
    m = ref_model(sc)
    dt = choose_timestep(sc, m)[0]
    out = []
    for axis in ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]):
        u = np.array(axis)
        low = m.r + 0.01 * m.d
        start = np.array([0.0, 0.0, low]) - (m.h * u if axis[0] else 0.0)
        st = _state(m, sc, dt, start[None] if axis[0] else np.array([[0.0, 0.0, low]]), u[None],
                    np.array([[0.0, 0.0, -0.5]]), floor=True)
        while st.v[0, 2] < 0 or st.stats[6] > 0:
            st.run(1)
        out.append(st.v[0, 2] / 0.5)
    assert out[1] == pytest.approx(out[0], rel=2e-3) and out[0] == pytest.approx(mech.restitution(0.1), rel=0.02)


def test_a_near_parallel_collision_keeps_its_energy():
    """A rod falls flat onto another at 0.05 m/s turning slowly about the transverse axis, so the
    angle between them changes sign during the contact (no damping, friction or gravity). With the
    paper's closest points alone the energy grew by 6.1% at the automatic step (the kink at zero
    angle); with the line contact it changes by 9.6e-4, and by 8.7e-5 at a quarter of the step. The
    bounds are about twice those (docs/reference.md); what rests on no earlier run is the order: a
    quarter of the step leaves at most a quarter of the error (leap-frog is at least first order
    across a contact's onset and end)."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0},
                contact={"damping": 0.0, "friction": 0.0, "wall_friction": 0.0})
    m = ref_model(sc)
    dt0 = choose_timestep(sc, m)[0]
    err = {}
    for fac, bound in ((1.0, 2e-3), (0.25, 3e-4)):
        us = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
        xs = np.array([[0.0, 0.0, 0.0], [0.3 * m.d, 0.0, 1.02 * m.d]])
        st = _state(m, sc, dt0 * fac, xs - m.h * us, us, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.05]]))
        st.L[1] = [0.0, 0.05 * m.element.i_transverse, 0.0]
        st.run(0)
        E0 = st.kinetic_energy() + st.elastic_energy()
        touched = 0
        for _ in range(100):  # 0.01 s: it lands on one end, turns, lands on the other and leaves
            st.run(int(1e-4 / st.prm[P_DT]))
            touched += st.stats[6] > 0
        assert touched > 5
        err[fac] = (st.kinetic_energy() + st.elastic_energy()) / E0 - 1.0
        assert abs(err[fac]) < bound, fac
    assert abs(err[0.25]) <= 0.25 * abs(err[1.0]), err


def test_a_rod_in_a_groove_comes_to_rest():
    """The rocking pair: a rod lies in the groove of two held rods, overhanging by 0.3 d, with
    gravity, damping and friction as in a pour. With the paper's closest points alone it rocked
    about its transverse axis for 6 s at about 1e-9 J (the settle rule's quiet threshold); with the
    line contact it stops within 0.5 s."""
    sc = _scene(fibre={"model": "rigid", "aspect_ratio": 10.0})
    m = ref_model(sc)
    dt = choose_timestep(sc, m)[0]
    d, ls = m.d, 2 * m.h
    starts = np.array([[-ls / 2, -d / 2, d / 2], [-ls / 2, d / 2, d / 2],
                       [-ls / 2 + 0.3 * d, 0.0, d / 2 + d * np.sqrt(3) / 2 + 0.01 * d]])
    axes = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.002]])
    st = _state(m, sc, dt, starts, axes, floor=True, gravity=9.81)
    st.mode[:2] = 1
    st.refresh()
    ke = []
    for _ in range(10):
        st.run(int(0.1 / dt))
        ke.append(st.kinetic_energy())
    assert st.stats[6] >= 2  # resting on both
    assert max(ke[5:]) < 1e-15, ke


# ------------------------------------------------------------------ single-fibre tests
@pytest.fixture(scope="module")
def single_runs(tmp_path_factory):
    out = {}
    for kind in ("bend", "torsion"):
        base = load_scene(RUNS / f"{kind}_base_case.toml").to_dict()
        for engine in ("reference", "lammps"):
            sc = resolve({**base, "engine": engine, "name": f"{kind}_{engine}"})
            out[kind, engine] = run_scene(sc, tmp_path_factory.mktemp(f"{kind}_{engine}"))
    return out


def test_reference_bend_and_torsion_match_theory(single_runs):
    b, t = single_runs["bend", "reference"], single_runs["torsion", "reference"]
    assert b["status"] == "settled" and t["status"] == "settled"
    assert abs(b["relative_error"]) < 0.01
    assert abs(b["period_relative_error"]) < 0.01
    assert abs(t["relative_error"]) < 0.01
    assert abs(t["period_relative_error"]) < 0.01


def test_reference_and_lammps_single_fibre_tests_agree(single_runs):
    """The same static answers within 2%: both models have the paper's joints at k L_e and elements
    of the same mass, centre and transverse inertia."""
    rb, lb = single_runs["bend", "reference"], single_runs["bend", "lammps"]
    rt, lt = single_runs["torsion", "reference"], single_runs["torsion", "lammps"]
    assert rb["measured"] == pytest.approx(lb["measured"], rel=0.02)
    assert rb["theory"] == pytest.approx(lb["theory"], rel=1e-9)
    assert rb["period_measured"] == pytest.approx(lb["period_measured"], rel=0.02)
    # the same joint dashpots: the first mode rings down alike, as the dashpot law says
    assert rb["damping_ratio_measured"] == pytest.approx(lb["damping_ratio_measured"], rel=0.03)
    assert rb["damping_ratio_measured"] == pytest.approx(rb["damping_ratio_theory"], rel=0.03)
    # torsion: the same reaction torque at the same twist (both have G J / L_e per joint)
    assert rt["torque_clamp"] == pytest.approx(lt["torque_clamp"], rel=0.02)
    # its period differs as the elements' axial inertia does: exact here, 0.4 M r^2 in LAMMPS
    ratio = math.sqrt(1.0 / (1.0 + lt["model_notes"]["axial_inertia_deviation"]))
    assert rt["period_measured"] / lt["period_measured"] == pytest.approx(ratio, rel=0.02)


# ------------------------------------------------------------------ pour
def _pour_raw(name, model="flexible", count=30, **over):
    raw = {"name": name, "scene": "pour", "engine": "reference", "seed": 4,
           "fibre": {"model": model, "aspect_ratio": 10.0, "n_elem": 3},
           "vessel": {"diameter": 0.21, "height": 1.0}, "pour": {"count": count},
           "run": {"max_time": 3.0, "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi,
                   "checkpoint_interval": 0.05, "dump_interval": 0.1}}
    for k, v in over.items():
        raw[k] = {**raw.get(k, {}), **v}
    return raw


# test_reference_pour_settles_and_is_analysed's scene (60 fibres of 3 elements, lambda 10, 0.21 m
# vessel, the default stream) at seeds 4-11, measured on main at 0d2412b (2026-12-25, the refresh fix
# in; settled at 2.45-3.08 s simulated; `python benchmarks/ref_pour_seeds.py --seeds 4-11`): the table
# the test's bounds come from (tests/conftest.py: seed_band)
REF_POUR_SEEDS = {"bed_height": [0.0417, 0.0493, 0.0405, 0.0454, 0.0414, 0.0439, 0.0509, 0.0406],
                  "vf_bed": [0.304, 0.260, 0.311, 0.283, 0.305, 0.285, 0.255, 0.313],
                  "s2": [-0.465, -0.437, -0.456, -0.448, -0.471, -0.455, -0.471, -0.449]}


def test_reference_pour_settles_and_is_analysed(tmp_path):
    sc = resolve(_pour_raw("refpour", count=60, run={"max_time": 5.0}))  # seeds 4-11 rest by 3.1 s
    s = run_scene(sc, tmp_path)
    assert s["status"] == "settled", s.get("reason")
    assert s["engine"] == "reference" and s["n_atoms"] == 180 and s["n_bonds"] == 120
    for key in ("n_fibres", "steps", "timestep", "simulated_time", "wall_time_s", "atom_steps_per_s", "ranks",
                "max_overlap_over_d", "versions", "resolved_scene", "vf_sensor", "vf_bed", "s2", "bed_height",
                "peak_memory_mb"):
        assert key in s
    assert 20.0 < s["peak_memory_mb"] < 4096.0
    # the bed: bounds from REF_POUR_SEEDS, their range widened by 3 of their standard deviations
    lo, hi = seed_band(REF_POUR_SEEDS["bed_height"])
    assert lo < s["bed_height"] < hi
    lo, hi = seed_band(REF_POUR_SEEDS["vf_bed"])
    assert lo < s["vf_bed"] < hi
    assert s["s2"] < seed_band(REF_POUR_SEEDS["s2"])[1]  # a stream lays the bed down flat
    assert (tmp_path / "results.h5").exists() and (tmp_path / "snapshot.png").exists()
    import h5py
    with h5py.File(tmp_path / "results.h5") as h5:  # one sitting: its wall time is the run's
        perf = dict(h5["performance"].attrs)
        bends = h5["flexure/bend_deg"][()]  # the element rows' axes: two joints a fibre
    assert bends.shape == (60, 2) and s["joint_bend_mean_deg"] == pytest.approx(bends.mean())
    assert perf["sittings"] == 1 and perf["wall_time_total_s"] == perf["wall_time_s"] == s["wall_time_s"]
    parts = s["wall_parts_s"]  # where the wall time went: accounted within it (no claim on which is larger)
    assert {"steps", "fill", "dumps"} <= set(parts) and sum(parts.values()) <= s["wall_time_s"]
    assert all(v >= 0 for v in parts.values())
    # a finished run is not rerun
    assert run_scene(sc, tmp_path).get("_skipped")


def test_a_tall_drop_waits_for_each_layer_to_fall(tmp_path):
    """Released 3 L above the bed, a layer is let go only after the one before can have fallen
    (at the start of a fall the kinetic energy is below the release bound too)."""
    sc = resolve(_pour_raw("tall", count=120, pour={"drop_height": 3.0, "fill": "layers"}))
    s = run_scene(sc, tmp_path)
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert s["status"] == "settled" and s["layers_released"] == s["layers"] >= 2
    gaps = np.diff([0] + s["release_steps"])
    fall = math.sqrt(2 * 9.81 * 3 * sc["fibre"]["aspect_ratio"] * sc["fibre"]["diameter"] + 0.16) - 0.4
    assert plan["release_min_steps"] == math.ceil(fall / 9.81 / plan["timestep"])
    assert gaps.min() >= plan["release_min_steps"]


def test_one_element_flexible_fibre_is_the_rigid_fibre(tmp_path):
    a = run_scene(resolve(_pour_raw("rigid", model="rigid", count=20)), tmp_path / "a")
    b = run_scene(resolve({**_pour_raw("one", count=20), "fibre": {"model": "flexible", "aspect_ratio": 10.0,
                                                                   "n_elem": 1}}), tmp_path / "b")
    fa = (tmp_path / "a" / "final.dump").read_text()
    fb = (tmp_path / "b" / "final.dump").read_text()
    assert a["steps"] == b["steps"] and fa == fb


def _run_until_checkpoint(tmp_path, raw: dict, out, **popen):
    """`fibreflow run` of ``raw`` into ``out`` in a child process, returned once its first
    checkpoint is written (or after two minutes)."""
    scene_file = tmp_path / f"{raw['name']}.toml"
    scene_file.write_text(resolve(raw).to_toml())
    cmd = [sys.executable, "-m", "fibreflow.cli", "run", str(scene_file), "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, **popen)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "checkpoint.json").exists():
        time.sleep(0.05)
    return proc


def test_killed_reference_pour_resumes_to_the_same_end(tmp_path):
    raw = _pour_raw("resume", count=40)
    whole = run_scene(resolve(raw), tmp_path / "whole")
    out = tmp_path / "killed"
    proc = _run_until_checkpoint(tmp_path, raw, out, stderr=subprocess.DEVNULL)
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "summary.json").exists(), "the run finished before it could be killed"
    # a kill between rotating the checkpoints and writing the new one leaves only the previous
    newest = out / "checkpoint.json" if (out / "checkpoint.json").exists() else out / "checkpoint.prev.json"
    ck = json.loads(newest.read_text())
    s = run_scene(resolve(raw), out)
    assert s["resumed_from_step"] == ck["step"] and s["status"] == whole["status"]
    # the run's wall time: the killed sitting up to its checkpoint, and this one
    assert s["sittings"] == 2 and s["wall_time_total_s"] == pytest.approx(ck["wall_s"] + s["wall_time_s"])
    assert whole["sittings"] == 1 and whole["wall_time_total_s"] == whole["wall_time_s"]
    assert (out / "final.dump").read_text() == (tmp_path / "whole" / "final.dump").read_text()
    assert (out / "dump.lammpstrj").read_text() == (tmp_path / "whole" / "dump.lammpstrj").read_text()
    # the impact record went through the checkpoint: every fibre's touch as without the kill
    assert (out / "impacts.csv").read_text() == (tmp_path / "whole" / "impacts.csv").read_text()
    assert s["impact_fibres"] == 40


def test_reference_refuses_beam_mode():
    from fibreflow.scene import SceneError

    with pytest.raises(SceneError, match="fibre.flex_mode = 'beam'.*allowed with engine = 'reference': 'joints'"):
        resolve({"name": "x", "scene": "bend", "engine": "reference", "fibre": {"flex_mode": "beam"}})


def test_ctrl_c_ends_a_run_cleanly_and_it_resumes(tmp_path):
    """SIGINT (Ctrl-C) during a pour: the message says how to resume, the exit status is an
    interrupt's (130), no traceback, and `fibreflow run DIR` goes on from the last checkpoint."""
    # never at rest by the settle rule: it runs to max_time, long enough to be interrupted
    raw = _pour_raw("ctrlc", count=40, settle={"ke_per_fibre": 1e-30, "quiet_ke_per_fibre": 0.0, "max_speed": 1e-30},
                    run={"max_time": 6.0})
    out = tmp_path / "run"
    # a shell's background job starts with SIGINT ignored, and the child would inherit that: the
    # default disposition, as in a terminal, so that Python turns it into KeyboardInterrupt
    proc = _run_until_checkpoint(tmp_path, raw, out, stderr=subprocess.PIPE, text=True,
                                 preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert not (out / "summary.json").exists(), "the run finished before it could be interrupted"
    assert proc.returncode == 130, err
    assert f"interrupted; resume with `fibreflow run {out}`" in err and "Traceback" not in err
    done = subprocess.run([sys.executable, "-m", "fibreflow.cli", "run", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resumed from the checkpoint at step" in done.stdout
