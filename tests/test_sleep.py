"""Sleeping fibres on the reference engine (run.sleep; kernels.py "Sleep", docs/reference.md
"Sleeping fibres"): a sleeper is held exactly where it is until pushed or struck awake; the
mechanism leaves a pour where nothing sleeps the same to the bit; a pour with sleepers is the same
on one thread and two and resumes bit for bit; it is refused where it does not exist."""
import json
import math

import numpy as np
import pytest

from fibreflow.engines.reference.model import P_G, P_WAKE, P_WAKEV, params, ref_model
from fibreflow.plan.sleep import wake_thresholds
from fibreflow.engines.reference.state import State, fibre_elements
from fibreflow.run import run_scene
from fibreflow.scene import SceneError, resolve

from .conftest import killed_run


def _pour(name, count=40, **run):
    return {"name": name, "scene": "pour", "engine": "reference", "seed": 4,
            "fibre": {"model": "flexible", "aspect_ratio": 10.0, "n_elem": 3},
            "vessel": {"diameter": 0.21, "height": 1.0}, "pour": {"count": count},
            "run": {"max_time": 3.0, "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi,
                    "checkpoint_interval": 0.05, "dump_interval": 0.1, **run}}


# loose enough that fibres of a small pour do sleep (and are woken) within its 3 s
SLEEPY = {"sleep": True, "sleep_speed": 0.05, "sleep_hold_time": 0.02}


def _on_the_floor(sc, starts, axes, velocities=None, gravity=9.81):
    """The scene's fibres (rigid or flexible) from ``starts`` along ``axes`` on the floor of its
    vessel, all awake, at a 2 us step, with run.sleep's wake thresholds as the pour sets them."""
    m = ref_model(sc)
    el = fibre_elements(m, np.array(starts), np.array(axes), None if velocities is None else np.array(velocities))
    n = len(el["x"])
    st = State(active=np.ones(n), mode=np.zeros(n), prm=params(m, sc, 2e-6, vessel_radius=sc["vessel"]["diameter"] / 2,
                                                                floor=True, gravity=gravity), **el)
    st.prm[P_WAKE], st.prm[P_WAKEV] = wake_thresholds(sc["run"], m.body.mass)
    return st


def _two_fibres(wake: bool):
    """A fibre lying asleep on the floor and a second one falling crosswise onto its middle."""
    sc = resolve({"name": "s", "scene": "pour", "engine": "reference", "fibre": {"aspect_ratio": 10.0, "n_elem": 3},
                  "vessel": {"diameter": 0.3, "height": 1.0}, "pour": {"count": 2}})
    m = ref_model(sc)
    L = 3 * m.L_e
    st = _on_the_floor(sc, [[-L / 2, 0.0, m.r], [0.0, -L / 2, m.r + 1.2 * m.d]],  # 2 mm apart
                       [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0, 0.0, 0.0], [0.0, 0.0, -0.5]])
    st.prm[P_WAKE], st.prm[P_WAKEV] = (5 * m.body.mass * 9.81, 0.01) if wake else (1e30, 1e30)
    st.sleep_fibres([1])
    return st


def test_a_sleeper_is_held_exactly_until_something_strikes_it_awake():
    held = _two_fibres(wake=False)
    x0 = held.x[:3].copy()
    held.run(10000)  # 20 ms: the falling fibre lands on the sleeper (4 ms) and bounces off it
    assert np.array_equal(held.x[:3], x0) and np.all(held.active[:3] == 2) and held.wakes == 0
    assert held.v[3:, 2].max() > 0.0, "the falling fibre has not come back up off the sleeper"
    woken = _two_fibres(wake=True)
    woken.run(10000)
    assert np.all(woken.active == 1) and woken.wakes == 1
    assert np.abs(woken.x[:3] - x0).max() > 1e-7, "the struck fibre did not move once woken"
    assert 0 < woken.slept < 3 * 10000 and woken.live == 6 * 10000  # 3 elements asleep until the strike


def _loaded_sleeper(weights: float, wake_force: float | None = None, carried: bool = True):
    """A rigid fibre asleep on the floor with a second lying still across its middle at the very
    overlap that carries it, gravity raised so that the contact presses the sleeper with ``weights``
    of its own weights; the wake force is the scene key's (its default unless given), no strike rule.
    ``carried``: the load was on it when it fell asleep (one step awake under it first); else the
    load is new to the sleeper."""
    run = {} if wake_force is None else {"sleep_wake_force": wake_force}
    sc = resolve({"name": "s", "scene": "pour", "engine": "reference", "fibre": {"model": "rigid", "aspect_ratio": 10.0},
                  "vessel": {"diameter": 0.3, "height": 1.0}, "pour": {"count": 2}, "run": {"sleep": True, **run}})
    m = ref_model(sc)
    L = m.n_elem * m.L_e
    g = weights * 9.81
    delta = m.body.mass * g / m.contact_k  # the upper fibre's weight carried by one linear spring
    st = _on_the_floor(sc, [[-L / 2, 0.0, m.r], [0.0, -L / 2, m.r + m.d - delta]],
                       [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], gravity=g)
    st.prm[P_WAKEV] = 1e30
    if carried:
        st.run(1)
    st.sleep_fibres([1])
    return st


def test_a_sleeper_wakes_on_a_change_of_its_load_not_on_the_load_it_fell_asleep_under():
    """A rested bed's contacts carry many weights (the bench's bed: a median of one, 1% above 16, the
    largest 28; docs/reference.md). A sleeper that fell asleep under 30 of its weights sleeps on
    under them at a wake force of one weight; the same load new to it wakes it at the first step,
    and so does its old load grown by 2 weights (an upper fibre's weight raised)."""
    calm = _loaded_sleeper(30.0, wake_force=1.0)
    calm.run(2000)
    assert calm.wakes == 0 and np.all(calm.active[:calm.n // 2] == 2)
    assert abs(calm.v[calm.n // 2:, 2]).max() < 1e-3, "the upper fibre was not lying still on the sleeper"
    new = _loaded_sleeper(30.0, wake_force=20.0, carried=False)
    new.run(1)
    assert new.wakes == 1 and np.all(new.active == 1)
    grown = _loaded_sleeper(30.0, wake_force=1.0)
    grown.run(500)
    assert grown.wakes == 0
    grown.prm[P_G] *= 32.0 / 30.0
    grown.run(2000)
    assert grown.wakes == 1 and np.all(grown.active == 1)


def test_a_checkpoint_from_before_the_contacts_reference_force_resumes_with_none(tmp_path):
    """A checkpoint written when a pair's history held only its tangential spring (3 columns)
    loads with the reference forces at zero, as for contacts made since, and steps on."""
    from fibreflow.engines.reference import kernels as kn

    st = _loaded_sleeper(30.0, wake_force=1.0)
    st.run(10)
    st.save(tmp_path / "new.npz")
    with np.load(tmp_path / "new.npz") as z:
        old = {k: z[k] for k in z.files}
    old["phist"] = old["phist"][:, :3]
    np.savez(tmp_path / "old.npz", **old)
    back = State.load(tmp_path / "old.npz")
    assert back.phist.shape == (len(st.phist), kn.NH)
    assert np.array_equal(back.phist[:, :3], st.phist[:, :3]) and not back.phist[:, 3:].any()
    back.run(1)  # the 30-weight load is new to the sleeper now: it wakes, as a new contact would
    assert back.wakes == st.wakes + 1


def test_a_fibre_falling_on_a_sleeping_bed_wakes_the_fibres_it_moves_and_no_others():
    """Three rigid fibres asleep on the floor, two of them side by side touching (A, B) and one far
    off (C), and a fourth falling at 1 m/s across A's middle: A wakes as it is struck, B as A is
    driven into it, C sleeps on where it lay, to the bit."""
    sc = resolve({"name": "s", "scene": "pour", "engine": "reference", "fibre": {"model": "rigid", "aspect_ratio": 10.0},
                  "vessel": {"diameter": 0.6, "height": 1.0}, "pour": {"count": 4}, "run": {"sleep": True}})
    m = ref_model(sc)
    L = m.n_elem * m.L_e
    st = _on_the_floor(sc, [[-L / 2, 0.0, m.r], [-L / 2, 0.999 * m.d, m.r], [-L / 2, 0.2, m.r],
                            [0.0, -L / 2, m.r + 1.05 * m.d]],
                       [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                       [[0.0, 0.0, 0.0]] * 3 + [[0.0, 0.0, -1.0]])
    st.sleep_fibres([1, 2, 3])
    x_c = st.x[st.fibre == 3].copy()
    st.run(5000)  # 10 ms: the strike (0.5 ms in) and what it drives
    assert st.wakes == 2
    assert np.all(st.active[st.fibre == 1] == 1) and np.all(st.active[st.fibre == 2] == 1)
    assert np.all(st.active[st.fibre == 3] == 2) and np.array_equal(st.x[st.fibre == 3], x_c)


def test_a_pour_where_nothing_sleeps_is_the_pour_without_sleep_to_the_bit(tmp_path):
    off = run_scene(resolve(_pour("off")), tmp_path / "off")
    # sleep on, but a speed no fibre is ever slower than: every sleep path runs, nothing sleeps
    on = run_scene(resolve(_pour("on", sleep=True, sleep_speed=1e-12)), tmp_path / "on")
    assert on["sleep_share"] == 0.0 and on["wakes"] == 0 and on["steps"] == off["steps"]
    assert (tmp_path / "on" / "final.dump").read_text() == (tmp_path / "off" / "final.dump").read_text()


def test_a_sleeping_pour_is_the_same_on_one_thread_and_two(tmp_path):
    one = run_scene(resolve(_pour("one", **SLEEPY)), tmp_path / "one", ranks=1)
    two = run_scene(resolve(_pour("one", **SLEEPY)), tmp_path / "two", ranks=2)
    assert one["sleep_share"] > 0.05 and one["wakes"] > 0, (one["sleep_share"], one["wakes"])
    assert (one["steps"], one["sleep_share"], one["wakes"]) == (two["steps"], two["sleep_share"], two["wakes"])
    assert (tmp_path / "one" / "final.dump").read_text() == (tmp_path / "two" / "final.dump").read_text()


def test_a_killed_sleeping_pour_resumes_to_the_same_end(tmp_path):
    # at rest by the settle rule only once every fibre sleeps (its kinetic energy then exactly 0):
    # a long run, so the kill finds it running
    raw = {**_pour("resume", **SLEEPY), "settle": {"ke_per_fibre": 1e-30, "max_speed": 1e-30, "quiet_ke_per_fibre": 0.0}}
    whole = run_scene(resolve(raw), tmp_path / "whole")
    half = whole["steps"] // 2  # killed past its middle, with fibres asleep in the checkpoint
    out = killed_run(resolve(raw), tmp_path, lambda ck: ck["step"] >= half)
    s = run_scene(resolve(raw), out)
    assert s["sittings"] == 2 and s["resumed_from_step"] >= half and s["status"] == whole["status"]
    assert s["steps"] == whole["steps"]
    assert (s["sleep_share"], s["wakes"]) == (whole["sleep_share"], whole["wakes"])
    assert (out / "final.dump").read_text() == (tmp_path / "whole" / "final.dump").read_text()


def late_drop(engine: str, sleep: bool, **run) -> dict:
    """The hard case of run.sleep: 99 flexible fibres of lambda 10 poured and at rest (asleep, with
    sleep) long before a 100th arrives 3 s late and strikes the bed; dumps every 10 ms."""
    return {"name": "late", "scene": "pour", "engine": engine, "seed": 1,
            "fibre": {"model": "flexible", "aspect_ratio": 10.0, "n_elem": 3},
            "vessel": {"diameter": 0.21, "height": 3.0},
            "pour": {"count": 100, "arrival_rate": 4000.0, "late_count": 1, "late_delay": 3.0},
            "run": {"max_time": 10.0, "sleep": sleep, "dump_interval": 0.01,
                    "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi, **run}}


def check_late_drop(tmp_path, engine: str, **run) -> None:
    """A fibre dropped onto the bed long after it fell asleep wakes an island of it (every fibre
    woken is reached from the strike through woken fibres within 1.5 d; none far off) at least half
    as large as the set of fibres the strike moves faster than twice the sleep speed awake, the
    sleeping bed moves at least 0.3 as many of them (a sleeper pressed below the wake rule holds
    still where, awake, it would give a little: seed 1, reference engine 81 woken and 43 moving
    against 48; the 200-fibre study's seeds 0.52-0.84 moving, 0.9-1.5 woken,
    runs/results/sleep_late_drop.md), and the beds at rest agree to 0.01 in the whole bed's
    packing and 0.02 in S (seeds of this bed scatter by about 0.02 in both)."""
    from fibreflow.analysis.wakes import late_strike

    scene = resolve(late_drop(engine, True, **run))
    awake = run_scene(resolve(late_drop(engine, False)), tmp_path / "awake")
    sleep = run_scene(scene, tmp_path / "sleep")
    fast, d = 2 * scene["run"]["sleep_speed"], scene["fibre"]["diameter"]
    hit, twin = (late_strike(tmp_path / r, 1, d, speeds=(fast,)) for r in ("sleep", "awake"))
    assert awake["status"] == sleep["status"] == "settled"
    assert hit["asleep_before"] >= 0.95 * hit["bed_fibres"], hit  # the strike finds the bed asleep
    assert hit["woken"] >= 10 and hit["unreached"] == 0, hit
    assert twin["asleep_before"] == 0 and twin["woken"] == 0, twin  # nothing sleeps in the awake twin
    assert hit["woken"] >= 0.5 * twin["moved"][fast], (hit, twin)
    assert 0.3 * twin["moved"][fast] <= hit["moved"][fast] <= 1.5 * twin["moved"][fast], (hit, twin)
    assert sleep["asleep_at_end"] >= 0.95 * 100 and sleep["wakes"] >= hit["woken"]
    assert sleep["vf_bed"] == pytest.approx(awake["vf_bed"], abs=0.01)
    assert sleep["s2"] == pytest.approx(awake["s2"], abs=0.02)


def test_a_fibre_dropped_on_a_bed_long_asleep_wakes_its_island_and_leaves_the_awake_bed(tmp_path):
    check_late_drop(tmp_path, "reference")


@pytest.mark.parametrize("raw,message", [
    ({"name": "x", "scene": "bend", "engine": "reference", "run": {"sleep": True}},
     "run.sleep = true: fibres sleep only in a pour (here: a bend test); allowed here: false"),
    ({"name": "x", "scene": "pour", "engine": "lammps", "run": {"sleep": True}, "pour": {"fill": "layers"}},
     "run.sleep = true on the LAMMPS engine needs fibres that enter one by one (pour.fill 'stream' or 'column'; "
     "here: 'layers'); or use the reference engine"),
])
def test_sleep_is_refused_where_fibres_cannot_sleep(raw, message):
    import re

    with pytest.raises(SceneError, match=re.escape(message)):
        resolve(raw)


def test_each_engine_refuses_the_other_engines_wake_key_but_reads_its_former_default_as_today_s():
    """A wake key of the other engine, set, is refused naming the engine's own; a kept scene that
    records the other engine's key at its former default (run.sleep_wake_force 50 and
    run.sleep_wake_push 1, which never acted there) loads as the same scene as one written now."""
    lam = {"name": "x", "scene": "pour", "engine": "lammps", "run": {"sleep": True}}
    with pytest.raises(SceneError, match=r"run.sleep_wake_force = 3.0: the lammps engine wakes a sleeping fibre "
                                         r"on run.sleep_wake_push .*allowed with engine = 'lammps': 0.3"):
        resolve({**lam, "run": {"sleep": True, "sleep_wake_force": 3.0}})
    kept = resolve({**lam, "run": {"sleep": True, "sleep_wake_force": 50.0}})
    assert kept.to_dict() == resolve(lam).to_dict()
    ref = {"name": "x", "scene": "pour", "engine": "reference", "run": {"sleep": True}}
    with pytest.raises(SceneError, match=r"run.sleep_wake_push = 2.0: the reference engine"):
        resolve({**ref, "run": {"sleep": True, "sleep_wake_push": 2.0}})
    assert resolve({**ref, "run": {"sleep": True, "sleep_wake_push": 1.0}}).to_dict() == resolve(ref).to_dict()
    # on its own engine a former default is a value like any other
    assert resolve({**ref, "run": {"sleep": True, "sleep_wake_force": 50.0}})["run"]["sleep_wake_force"] == 50.0


def test_lammps_refuses_sleep_in_a_column_that_is_all_in_from_the_start():
    """A column whose fibres are all in the simulation from the start has no entries at which the
    worker makes its bodies anew: the LAMMPS engine's check refuses sleep there, before any run."""
    from fibreflow.engines.lammps import driver

    sc = resolve({"name": "x", "scene": "pour", "engine": "lammps", "run": {"sleep": True},
                  "pour": {"fill": "column", "ballistic": False, "count": 20}})
    with pytest.raises(SceneError, match="the whole column in from the start"):
        driver.check(sc)


def test_a_run_written_before_keys_added_since_is_the_same_run(tmp_path):
    """A run directory whose records lack keys fibreflow has added since (here the sleep keys, at
    their defaults) is this scene's: a finished run is not run again, and its records take the
    scene as written now; a run that differs in a key it had is still refused."""
    from fibreflow.errors import RunFileError

    sc = resolve(_pour("old", count=6, max_time=0.3, allow_partial_fill=True))
    first = run_scene(sc, tmp_path / "r")
    new_keys = [k for k in sc.to_dict()["run"] if k.startswith("sleep")]
    assert new_keys
    for name in ("run.json", "summary.json"):
        rec = json.loads((tmp_path / "r" / name).read_text())
        scene = rec["scene"] if name == "run.json" else rec["resolved_scene"]
        for k in new_keys:
            scene["run"].pop(k)
        if name == "run.json":
            rec["scene_sha256"] = "0" * 16
        (tmp_path / "r" / name).write_text(json.dumps(rec))
    again = run_scene(sc, tmp_path / "r")
    assert again.get("_skipped") and again["steps"] == first["steps"]
    assert json.loads((tmp_path / "r" / "run.json").read_text())["scene"] == sc.to_dict()
    other = resolve(_pour("old", count=6, max_time=0.4, allow_partial_fill=True))
    with pytest.raises(RunFileError, match="holds a run of another scene"):
        run_scene(other, tmp_path / "r")
