"""The pour's rules at each check (fibreflow.plan.rules), without an engine."""
import math

import time

import pytest

from fibreflow import rundir as rd
from fibreflow.errors import RunFileError
from fibreflow.plan.rules import WATCH_FIBRES, WATCH_SAFETY, PourMonitor, add_wall_time, check_checkpoint, pair_watch_needed


def _plan(**over):
    plan = {"layers": [{"n_fibres": 10}, {"n_fibres": 10}, {"n_fibres": 5}], "timestep": 1e-4,
            "max_overlap": 0.25, "warn_overlap": 0.05, "max_bond_strain": 0.5, "release_ke": 1.0,
            "release_min_steps": 100, "fill_end_fraction": 0.02, "ke_per_fibre": 1e-7, "max_speed": 0.01,
            "hold_steps": 300, "checkpoint_chunks": 2, "max_steps": 10**6}
    plan.update(over)
    return plan


def test_stops_and_warning():
    m = PourMonitor(_plan())
    assert m.observe(10, 1.0, 1.0, 0.01) is None and not m.warned
    assert m.observe(20, 1.0, 1.0, 0.06) is None and m.warned and len(m.warnings) == 1
    assert m.observe(30, 1.0, 1.0, 0.07) is None and len(m.warnings) == 1  # warned once
    assert "run.max_overlap = 0.25" in m.observe(40, 1.0, 1.0, 0.3)
    assert m.worst == 0.3
    assert "non-finite" in PourMonitor(_plan()).observe(1, math.nan, 1.0, 0.0)
    assert "joint opening 0.6" in PourMonitor(_plan()).observe(1, 1.0, 1.0, 0.0, 0.6, strain_name="joint opening")


def test_release_waits_for_the_energy_and_the_fall():
    m = PourMonitor(_plan())
    assert m.n_released == 10 and m.filling
    assert not m.release_due(50, 0.5)  # low energy, but not yet fallen its height
    assert not m.release_due(150, 2.0)  # fallen, still moving
    assert m.release_due(150, 0.5)
    m.released(150)
    assert m.n_released == 20 and m.release_steps == [150] and m.ke_peak == 0.0
    assert not m.release_due(200, 0.5) and m.release_due(250, 0.5)
    m.released(250)
    assert not m.filling and not m.release_due(10**5, 0.0)


def test_fibre_steps_count_only_the_fibres_in_the_simulation():
    m = PourMonitor(_plan())
    m.observe(100, 1.0, 0.1, 0.0)  # 10 fibres (layer 1) for 100 steps
    m.released(100)
    m.observe(250, 1.0, 0.1, 0.0)  # 20 for 150 more
    assert m.fibre_steps == 10 * 100 + 20 * 150 == m.result("max_time", "", 250)["fibre_steps"]


def test_fill_ends_once_and_settling_holds():
    m = PourMonitor(_plan(layers=[{"n_fibres": 10}]))
    assert not m.fill_over(10, 1.0, False)  # the peak
    assert not m.fill_over(20, 0.5, False)
    assert m.fill_over(30, 0.01, False) and m.fill_end_step == 30
    assert not m.fill_over(40, 0.0, False)  # once
    assert not m.settled(100, 1e-8, 0.001, False)
    assert not m.settled(100, 1e-6, 0.001, False) and m.held == 0  # moved again: the hold starts over
    assert not m.settled(200, 1e-8, 0.001, False)
    assert m.settled(100, 1e-8, 0.001, False)


def test_checkpoint_alternates_and_resumes():
    m = PourMonitor(_plan())
    m.observe(10, 1.0, 1.0, 0.06)
    assert not m.checkpoint_due(10)
    m.observe(20, 1.0, 1.0, 0.0)
    assert m.checkpoint_due(20)
    ck = m.checkpoint("restart", ".npz", 20)
    assert ck["file"] == "restart.a.npz" and ck["step"] == 20 and ck["next_file"] == "b"
    assert m.checkpoint("restart", ".npz", 40)["file"] == "restart.b.npz"
    again = PourMonitor.resume(_plan(), ck)
    assert again.chunks == 2 and again.warned and again.worst == 0.06 and again.next_file == "b"


def test_a_resumed_run_counts_its_sittings_and_their_wall_time(monkeypatch):
    import fibreflow.plan.rules as rules

    clock = [100.0]  # a stand-in clock: no test waits or asserts a wall time of its own
    monkeypatch.setattr(rules.time, "perf_counter", lambda: clock[0])
    first = PourMonitor(_plan())
    clock[0] += 7.5
    ck = check_checkpoint(first.checkpoint("restart", ".npz", 20), rd.RESTART_FILES["reference"])
    assert ck["sittings"] == 1 and ck["wall_s"] == pytest.approx(7.5)  # the first sitting up to its checkpoint
    second = PourMonitor.resume(_plan(), ck)
    clock[0] += 2.0
    ck2 = second.checkpoint("restart", ".npz", 40)
    assert ck2["sittings"] == 2 and ck2["wall_s"] == pytest.approx(9.5)
    summary = second.result("settled", "", 60)
    assert summary["sittings"] == 2
    add_wall_time(summary, 3.0)  # this sitting's wall, as the driver measured it
    assert summary["wall_time_s"] == 3.0 and summary["wall_time_total_s"] == pytest.approx(ck["wall_s"] + 3.0)
    assert "wall_time_earlier_s" not in summary
    fresh = PourMonitor(_plan()).result("settled", "", 60)
    add_wall_time(fresh, 2.0)
    assert fresh["sittings"] == 1 and fresh["wall_time_total_s"] == 2.0


def test_a_checkpoint_of_an_earlier_fibreflow_resumes_with_its_sittings_unknown():
    ck = PourMonitor(_plan()).checkpoint("restart", ".npz", 20)
    for k in ("wall_s", "sittings"):
        del ck[k]
    state = check_checkpoint(ck, rd.RESTART_FILES["reference"])
    assert state["wall_s"] is None and state["sittings"] is None
    summary = PourMonitor.resume(_plan(), state).result("settled", "", 60)
    add_wall_time(summary, 3.0)
    assert summary["sittings"] is None and summary["wall_time_total_s"] is None and summary["wall_time_s"] == 3.0
    with pytest.raises(RunFileError, match="wall_s = -1.*a finite number >= 0 or null"):
        check_checkpoint(ck | {"wall_s": -1.0}, rd.RESTART_FILES["reference"])


def test_a_quiet_bed_is_at_rest_whatever_one_rocking_pair_does():
    m = PourMonitor(_plan(quiet_ke=1e-9, hold_steps=20, layers=[{"n_fibres": 10}]))
    assert not m.settled(10, 5e-8, 0.05, False)  # below the energy bound, but a point too fast
    assert not m.settled(10, 5e-10, 0.05, False) and m.settled(10, 5e-10, 0.05, False)


def test_the_pair_watch_is_on_while_the_largest_fibre_energies_could_fill_a_contact_to_the_limit():
    """run.overlap_watch = "auto": watched while WATCH_SAFETY x (the WATCH_FIBRES largest fibre
    energies + gravity's work on that many fibres over a chunk) reaches a contact's spring energy at
    run.max_overlap; "always": at every check."""
    g = 9.81
    plan = {"chunk_steps": 100, "timestep": 1e-4,
            "pair_watch": {"mode": "auto", "energy": 1.0, "fibre_mass": 0.01}}
    t = 100 * 1e-4
    gain = WATCH_FIBRES * 0.01 * g * (2.0 * t + 0.5 * g * t * t)  # at vmax 2 m/s: 0.0080 J
    just_below = 0.999 / WATCH_SAFETY - gain
    # only the largest WATCH_FIBRES count, whatever their order
    few = [just_below / WATCH_FIBRES] * WATCH_FIBRES
    assert not pair_watch_needed(plan, [1e-9] * 50 + few[::-1], 2.0)
    assert pair_watch_needed(plan, [1e-9] * 50 + few[:-1] + [few[-1] * 1.01], 2.0)
    # a faster bed: gravity adds more before the next check
    assert pair_watch_needed(plan, few, 3.0)
    # one fibre alone with half the spring's energy
    assert pair_watch_needed(plan, [0.5 + 1e-9], 0.0) and not pair_watch_needed(plan, [0.5 - 1e-3], 0.0)
    assert pair_watch_needed(plan, [float("nan")], 0.0)  # a blown-up bed is watched
    assert pair_watch_needed(dict(plan, pair_watch=dict(plan["pair_watch"], mode="always")), [0.0], 0.0)


def test_no_hold_time_is_at_rest_at_one_check_and_never_while_filling_or_moving():
    """settle.hold_time = 0 (its allowed minimum): settled at the first check at rest, not at the first
    check at all (which declared a bed of 2 of 10 fibres settled after 0.01 s)."""
    m = PourMonitor(_plan(hold_steps=0))
    assert not m.settled(100, 1e-8, 0.001, True)  # fibres still to come
    assert not m.settled(100, 1e-3, 0.5, False)  # every fibre in, still moving
    assert m.settled(100, 1e-8, 0.001, False)
