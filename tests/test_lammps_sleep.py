"""run.sleep on the LAMMPS engine (docs/model.md, "Sleeping fibres"): fibres at rest leave the
moving group and their pairs with each other leave the lists; the wake watch and the worker's
tests bring them back; a pour where nothing sleeps is the pour without sleep to the bit, and a
killed sleeping pour resumes to the same end."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fibreflow.engines.lammps.sleepers import Sleepers
from fibreflow.run import run_scene
from fibreflow.scene import resolve

from .conftest import killed_run


def _pour(name, model="rigid", count=40, **run):
    fibre = {"model": "rigid", "aspect_ratio": 10.0} if model == "rigid" else \
        {"model": "flexible", "aspect_ratio": 10.0, "n_elem": 3}
    return {"name": name, "scene": "pour", "engine": "lammps", "seed": 4, "fibre": fibre,
            "vessel": {"diameter": 0.21, "height": 1.0}, "pour": {"count": count},
            "run": {"max_time": 3.0, "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi,
                    "checkpoint_interval": 0.05, "dump_interval": 0.1, **run}}


@pytest.mark.parametrize("model", ["rigid", "flexible"])
def test_a_lammps_pour_where_nothing_sleeps_is_the_pour_without_sleep_to_the_bit(tmp_path, model):
    """Sleep on with a speed no fibre is ever slower than: the deck's groups, exclusion and wake
    watch and the worker's checks all run, nothing sleeps, and the bed is the same to the bit."""
    off = run_scene(resolve(_pour("off", model, count=12, max_time=0.6, allow_partial_fill=True)), tmp_path / "off")
    on = run_scene(resolve(_pour("on", model, count=12, max_time=0.6, allow_partial_fill=True, sleep=True,
                                 sleep_speed=1e-12)), tmp_path / "on")
    assert on["sleep_share"] == 0.0 and on["wakes"] == 0 and on["steps"] == off["steps"]
    assert (tmp_path / "on" / "final.dump").read_text() == (tmp_path / "off" / "final.dump").read_text()


# the rigid case (within scatter, not to the bit) is kept out of the default suite's 10 minutes
@pytest.mark.parametrize("model", [pytest.param("rigid", marks=pytest.mark.slow), "flexible"])
def test_a_killed_sleeping_lammps_pour_resumes_to_the_same_end(tmp_path, model):
    raw = _pour("resume", model, sleep=True)
    whole = run_scene(resolve(raw), tmp_path / "whole")
    assert whole["status"] == "settled" and whole["sleep_share"] > 0.05 and whole["wakes"] > 0, whole
    late = int(0.7 * whole["steps"])  # killed late, with fibres asleep in the checkpoint
    out = killed_run(resolve(raw), tmp_path, lambda ck: ck["step"] >= late and ck["extra"]["asleep"])
    s = run_scene(resolve(raw), out)
    assert s["sittings"] == 2 and s["resumed_from_step"] >= late and s["status"] == whole["status"]
    assert not s.get("resume_warnings"), s["resume_warnings"]
    if model == "flexible":
        # the sleepers, their reference forces (d_f0, in the restart file), quiet times and counts
        # all carried over: the same end to the bit
        assert (s["steps"], s["sleep_share"], s["wakes"]) == (whole["steps"], whole["sleep_share"], whole["wakes"])
        assert (out / "final.dump").read_text() == (tmp_path / "whole" / "final.dump").read_text()
    else:
        # rigid bodies restart from LAMMPS's text body file, rounded in the last digit
        # (tests/test_lammps_pour.py): the same bed within its scatter, and sleep went on after it
        assert s["s2"] == pytest.approx(whole["s2"], abs=0.1) and s["sleep_share"] > 0.05


class _State:
    """What Sleepers gathers from LAMMPS (atoms in id order), without LAMMPS."""

    def __init__(self, x, v, f, f0=None):
        f0 = np.zeros_like(f) if f0 is None else f0
        self.a = {"x": x, "v": v, "f": f, "d_f0x": f0[:, 0], "d_f0y": f0[:, 1], "d_f0z": f0[:, 2]}

    def gather_atoms(self, name, dtype, count):
        return self.a[name].ravel().tolist()

    gather = gather_atoms


class _Deck(_State):
    """_State that also takes the worker's commands and scatters: what a move includes and sets."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.commands, self.scattered = [], {}

    def command(self, c):
        self.commands.append(c)

    def scatter(self, name, dtype, count, data):
        self.scattered[name] = list(data)


STEP_FILES = {b: f"pour_{b}.lmp" for b in ("sleep", "wake", "bodies", "sleep_forces")}


def test_a_wake_alone_keeps_every_sleepers_reference_and_makes_no_setup_of_its_own():
    """A woken fibre is at rest, as it slept, and its bonds are its own: no other sleeper's force
    changes at the same positions, so the move wakes it and makes the bodies, and neither runs the
    deck's forces setup nor touches d_f0. A fall does both: its velocities set to zero change the
    contact damping its neighbours feel."""
    x = _row_of_fibres()
    deck = _Deck(x, np.zeros_like(x), np.zeros_like(x))
    book = _book([1, 2])
    book.move(deck, STEP_FILES, 0, wake=[1])
    assert deck.commands[-2:] == ["include pour_wake.lmp", "include pour_bodies.lmp"]
    assert not deck.scattered and book.asleep.tolist() == [False, False, True, False] and book.wakes == 1
    book.move(deck, STEP_FILES, 0, fall=[3])
    assert deck.commands[-2:] == ["include pour_bodies.lmp", "include pour_sleep_forces.lmp"]
    assert set(deck.scattered) == {"d_f0x", "d_f0y", "d_f0z"}


def _book(asleep, n_fibres=4, spheres=3, d=0.01):
    plan = {"n_fibres": n_fibres, "spheres": spheres, "d": d, "model_kind": "joints",
            "sleep": {"speed": 0.005, "hold_time": 0.05, "wake_push": 0.01}}
    return Sleepers(plan, {"asleep": asleep})


def _row_of_fibres(n_fibres=4, spheres=3, d=0.01, gap=3.0):
    """Fibres along x, side by side gap d apart in y (sphere centres d apart along each)."""
    return np.array([[i * d, f * gap * d, d / 2] for f in range(n_fibres) for i in range(spheres)], float)


def test_the_worker_wakes_the_sleepers_pushed_past_their_reference_and_no_other():
    """A sleeping sphere's force is the pushes of awake ones alone; its fibre wakes when that departs
    from the push it carried when it fell asleep (d_f0: here 3 N, many weights) by more than the
    wake push in a component, however large the push itself."""
    book = _book([0, 1, 2])
    x = _row_of_fibres()
    f0 = np.zeros_like(x)
    f0[3:9] = [0.0, 0.0, -3.0]  # fibres 1 and 2 carry the awake fibres resting on them
    f = f0.copy()
    f[4, 2] -= 0.0101  # fibre 1's middle sphere pushed 0.0101 N harder than at its reference
    f[7, 1] += 0.0099  # fibre 2's, just under the wake push
    f[10] = [0.0, 0.0, -5.0]  # fibre 3 is awake: whatever pushes it
    assert book.due_wakes(_State(x, np.zeros_like(x), f, f0)).tolist() == [1]
    assert book.due_wakes(_State(x, np.zeros_like(x), f0, f0)).tolist() == []  # 3 N, as at its reference


def test_the_worker_puts_quiet_fibres_to_sleep_after_the_hold_but_never_the_last_one_awake():
    book = _book([])
    x = _row_of_fibres()
    v = np.zeros_like(x)
    v[0] = [0.006, 0.0, 0.0]  # fibre 0 faster than run.sleep_speed
    st = _State(x, v, np.zeros_like(x))
    on = np.array([True, True, True, False])  # fibre 3 not in yet
    assert book.due_sleep(st, on, 0.03).tolist() == []  # quiet 0.03 s: not yet the 0.05 s hold
    assert book.due_sleep(st, on, 0.03).tolist() == [1, 2]  # 0.06 s
    book.asleep[[1, 2]] = True
    v[0] = 0.0
    assert book.due_sleep(st, on, 0.06).tolist() == []  # fibre 0 is the last one awake


# two whole pours (53 s): out of the default suite's 10 minutes; the overlap watch's guard that let
# it settle is pinned in the default suite (tests/test_lammps_pour.py)
@pytest.mark.mpi
@pytest.mark.slow
def test_a_sleeping_lammps_pour_on_two_ranks_settles_as_on_one(tmp_path):
    """On two ranks fibres fall asleep and wake across the split (their bonds off and on, their
    d_f0 gathered and scattered over both ranks): the pour settles with fibres asleep and woken, and
    its bed is the one-rank bed within its scatter (domain decomposition changes the order of
    floating-point sums, and contacts amplify it)."""
    scene = resolve(_pour("np", "flexible", sleep=True))
    one = run_scene(scene, tmp_path / "one")
    two = run_scene(scene, tmp_path / "two", ranks=2)
    for s in (one, two):
        assert s["status"] == "settled" and s["sleep_share"] > 0.05 and s["wakes"] > 0, s
    assert two["ranks"] == 2 and two["max_overlap_over_d"] < scene["run"]["max_overlap"]
    # the bounds of the rigid resume test above for S; the whole bed to 0.06, a quarter of it: this
    # bed is 3-4 diameters deep, so one fibre more or less on top moves its height by a quarter
    # (seed 4 at the default push: 0.031 m on one rank, 0.039 m on two, whole bed 0.262 and 0.222)
    assert two["s2"] == pytest.approx(one["s2"], abs=0.1)
    assert two["vf_bed"] == pytest.approx(one["vf_bed"], abs=0.06)
    assert two["contacts_per_fibre"] == pytest.approx(one["contacts_per_fibre"], rel=0.2)


@pytest.mark.slow
def test_a_fibre_dropped_on_a_lammps_bed_long_asleep_wakes_its_island_and_leaves_the_awake_bed(tmp_path):
    """The reference engine's hard case (tests/test_sleep.py) on the sphere chain, at the default
    wake push: the strike wakes its island, the sleeping bed answers it as the awake one does, and
    the beds at rest agree."""
    from .test_sleep import check_late_drop

    check_late_drop(tmp_path, "lammps")
