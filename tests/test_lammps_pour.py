"""Pour and settle on LAMMPS: small pours of each fibre model come to rest in the vessel with a
bed height their fibre volume allows; the same seed gives the same bed; the angular-velocity limit
caps a spinning body; a killed run resumes to the same end; two ranks follow one."""
import json
import math

import numpy as np
import pytest

from fibreflow.engines.lammps.model import fibre_model
from fibreflow.plan.fibre import fibre_body
from fibreflow.dumps import LAMMPS_COLUMNS, read_frame as read_dump_frame
from fibreflow.run import run_scene
from fibreflow.scene import SceneError, resolve

from .conftest import NEEDS_LAMMPS, R, pour_scene, seed_band

pytestmark = NEEDS_LAMMPS


PAPER_OMEGA = {"rigid": (4 * math.pi, 0.2 * math.pi), "flexible": (4 * math.pi, 4 * math.pi)}

# test_small_pour_settles_in_the_vessel's scene (30 fibres, lambda 10, 0.21 m vessel, the default
# stream) at seeds 3-6, rigid / joints / beam, measured on main at 4e7e0ef (2026-12-24): the table
# the test's bounds come from
SMALL_STREAM_SEEDS = {
    "s2": [-0.476, -0.471, -0.457, -0.480, -0.459, -0.479, -0.451, -0.484, -0.487, -0.484, -0.436, -0.483],
    "share_within_30_deg": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.967, 1.0],
    "vf_sensor": [0.319, 0.344, 0.335, 0.329, 0.386, 0.337, 0.319, 0.339, 0.396, 0.420, 0.263, 0.421],
}

_band = seed_band


@pytest.mark.parametrize("fibre", [{"model": "rigid"}, {"flex_mode": "joints"}, {"flex_mode": "beam"}],
                         ids=["rigid", "joints", "beam"])
def test_small_pour_settles_in_the_vessel(tmp_path, fibre):
    raw = pour_scene(**fibre).to_dict()
    w_fill, w_settle = PAPER_OMEGA[raw["fibre"]["model"]]  # the paper's limits (rigid fibres roll on without)
    raw["run"].update({"omega_limit_fill": w_fill, "omega_limit_settle": w_settle})
    s = resolve(raw)
    out = run_scene(s, tmp_path)
    assert out["status"] == "settled", out.get("reason")
    beam = raw["fibre"].get("flex_mode") == "beam"  # only a beam chain has the deformation drag, at 'auto'
    assert out["mode_damping"] == (0.1 if beam else 0.0) and (out["mode_drag_per_s"] > 0) == beam
    # the worker's own peak (LAMMPS and the fibres: some tens of MB) within the run's
    assert 20.0 < out["worker_peak_memory_mb"] < out["peak_memory_mb"] < 4096.0
    cols, data = read_dump_frame(tmp_path / "final.dump")
    assert cols == LAMMPS_COLUMNS.split()  # the documented contract (docs/files.md), in this order
    assert len(data) == out["n_atoms"] == 30 * fibre_model(s).n_spheres  # no atom lost
    x, y, z = (data[:, cols.index(c)] for c in "xyz")
    assert np.all(np.hypot(x, y) <= R) and np.all(z >= 0.0)
    # bed height: at least the fibre volume packed solid, at most at a packing fraction of 0.1 plus a length
    vol = 30 * fibre_body(s["fibre"]).volume
    area = math.pi * R * R
    assert vol / area < out["bed_height"] < vol / (0.1 * area) + 0.1
    assert out["max_overlap_over_d"] < s["run"]["max_overlap"]
    from PIL import Image

    assert Image.open(tmp_path / out["snapshot"]).size[0] > 600
    # the run is analysed at its end: results.h5 and the headline numbers
    assert out["vf_sensor_err"] >= 0 and out["contacts_per_fibre"] > 0
    # a stream lays a shallow bed down flat: the bounds are the 12 runs of SMALL_STREAM_SEEDS widened
    # by 3 of their standard deviations (the rule, in code), so a change that stood fibres up fails
    lo_vf, hi_vf = _band(SMALL_STREAM_SEEDS["vf_sensor"])
    assert lo_vf < out["vf_sensor"] < hi_vf and 0.0 < out["vf_bed"] < out["vf_sensor"] + 0.1
    assert out["s2"] < _band(SMALL_STREAM_SEEDS["s2"])[1]
    assert out["share_within_30_deg"] > _band(SMALL_STREAM_SEEDS["share_within_30_deg"])[0]
    import h5py

    with h5py.File(tmp_path / "results.h5") as h5:
        assert h5["final"].attrs["vf_sensor"] == out["vf_sensor"]
        assert len(h5["series/vf_sensor"]) == len(h5["series/time"]) >= 2
        assert h5["orientation/angles_deg"].shape == (30,)
        assert h5["profiles/vf_z"].shape == (s["analysis"]["profile_bins"],)
        # every joint's bend, from the dump's element column: n_elem - 1 a fibre, none when rigid
        joints = 0 if raw["fibre"]["model"] == "rigid" else s["fibre"]["n_elem"] - 1
        bends = h5["flexure/bend_deg"][()]
        assert bends.shape == (30, joints) and h5["flexure"].attrs["n_joints"] == 30 * joints
    if joints:
        assert out["joint_bend_mean_deg"] == pytest.approx(bends.mean()) and 0.0 <= bends.min()
        assert out["joint_bent_share"] == pytest.approx(np.mean(bends > 5.0))
    else:
        written = json.loads((tmp_path / "summary.json").read_text())  # no joints: null, and said so
        assert written["joint_bend_mean_deg"] is None and "joint_bent_share" in written["null_keys"]
    from fibreflow.plots import plot

    names = sorted(p.name for p in plot(tmp_path))
    assert names == ["bed_side.png", "orientation.png", "packing_vs_time.png", "profiles.png"]
    assert all(Image.open(tmp_path / n).size[0] > 300 for n in names)


@pytest.mark.parametrize("fibre", [{"model": "rigid"}, {"flex_mode": "joints"}, {"flex_mode": "beam"}],
                         ids=["rigid", "joints", "beam"])
def test_a_stream_enters_every_fibre_and_its_waiting_fibres_cost_nothing(tmp_path, fibre):
    """A stream on LAMMPS: every fibre enters and the bed comes to rest in the vessel. Until a fibre
    enters it waits parked where it was put: never integrated (its atoms do not move), bonds off,
    out of contact."""
    raw = pour_scene(**fibre).to_dict()
    raw["pour"].update({"fill": "stream", "arrival_rate": 2000.0, "tilt_deg": 90.0})
    raw["run"].update({"dump_interval": 0.01, "profile": True})
    s = resolve(raw)
    out = run_scene(s, tmp_path)
    assert out["status"] == "settled" and out["fibres_released"] == 30, out.get("reason")
    # where the wall time went: LAMMPS's own sections (run.profile) inside the stepping, both within the run
    parts, sections = out["wall_parts_s"], out["lammps_sections_s"]
    assert {"steps", "fill", "checkpoints"} <= set(parts) and sum(parts.values()) <= out["wall_time_s"]
    assert {"Pair", "Bond", "Neigh", "Comm", "Modify"} <= set(sections) and sections["Pair"] > 0
    assert sum(sections.values()) <= parts["steps"] * 1.05 + 0.05  # LAMMPS's clock beside ours
    cols, data = read_dump_frame(tmp_path / "final.dump")
    x, y, z = (data[:, cols.index(c)] for c in "xyz")
    assert np.all(np.hypot(x, y) <= R) and np.all(z >= 0.0) and np.all(data[:, cols.index("released")] == 1)
    # the first frame: the first fibre in, every other one where the data file parks it
    text = (tmp_path / "dump.lammpstrj").read_text().split("ITEM: TIMESTEP")[1]
    rows = np.array([r.split() for r in text.strip().splitlines()[8:]], float)
    parked = rows[rows[:, cols.index("released")] == 0]
    assert len(parked) and np.all(parked[:, cols.index("vz")] == 0.0)
    from fibreflow.engines.lammps.driver import prepare

    _, _, system, _ = prepare(s)
    ids = parked[:, 0].astype(int) - 1
    # (dump text keeps 6 digits)
    assert np.allclose(parked[:, [cols.index(c) for c in "xyz"]], system.x[ids], rtol=1e-5, atol=0), "a waiting fibre moved"
    log = (tmp_path / "log.lammps").read_text()
    if fibre.get("model") != "rigid":
        assert "turned off" in log  # the waiting fibres' bonds


@pytest.mark.parametrize("fibre", [{"model": "rigid"}, {"flex_mode": "joints"}, {"flex_mode": "beam"}],
                         ids=["rigid", "joints", "beam"])
def test_free_fall_is_exact_across_every_setup(tmp_path, fibre):
    """A column integrated from the start, before its lowest fibre reaches the floor: every fibre's
    velocity is u0 + g t at every frame, though runs restart with a full setup after each
    checkpoint (every 4 chunks here). fix rigid/small sums its bodies' forces at a setup in the
    order the fixes were defined; defined before the gravity it lost g dt/2 at each setup."""
    raw = pour_scene(count=6, **fibre).to_dict()
    raw["pour"].update({"fill": "column", "ballistic": False, "drop_height": 2.0, "horizontal_speed": 0.0,
                        "initial_speed": 0.4})
    raw["run"].update({"max_time": 0.15, "checkpoint_interval": 0.01, "dump_interval": 0.01,
                       "allow_partial_fill": True})
    s = resolve(raw)
    out = run_scene(s, tmp_path)
    assert out["max_overlap_over_d"] == 0.0  # nothing touched anything
    text = (tmp_path / "dump.lammpstrj").read_text().split("ITEM: TIMESTEP\n")[1:]
    cols = text[0].splitlines()[7].split()[2:]
    seen = 0
    for frame in text:
        lines = frame.splitlines()
        t = int(lines[0]) * out["timestep"]
        vz = np.array([r.split() for r in lines[8:]], float)[:, cols.index("vz")]
        # the dump keeps 6 digits (1e-5 m/s here); half a step of gravity is 3e-4 m/s
        assert np.allclose(vz, -0.4 - 9.81 * t, rtol=0, atol=1e-5), f"t = {t:.4g} s"
        seen += 1
    assert seen >= 10


def test_same_seed_same_bed(tmp_path):
    s = pour_scene(count=20)
    run_scene(s, tmp_path / "a")
    run_scene(s, tmp_path / "b")
    a = read_dump_frame(tmp_path / "a" / "final.dump")[1]
    b = read_dump_frame(tmp_path / "b" / "final.dump")[1]
    assert np.array_equal(a, b)


@pytest.mark.parametrize("model", ["rigid", "joints"])
def test_the_pair_watch_left_off_while_no_contact_can_reach_the_limit_leaves_the_bed_the_same(tmp_path, model):
    """run.overlap_watch = "auto" watches the closest pair between checks only while the fibres'
    energies could overlap a contact to run.max_overlap: the watch reads and never acts, so the bed is
    the same to the bit as with the pair watched at every 4th step, watched over part of the run."""
    raw = pour_scene(count=20, **({"model": "rigid"} if model == "rigid" else {"flex_mode": "joints"})).to_dict()
    out = {}
    for mode in ("always", "auto"):
        raw["run"]["overlap_watch"] = mode
        out[mode] = run_scene(resolve(raw), tmp_path / mode)
        assert out[mode]["status"] == "settled", out[mode].get("reason")
    assert out["always"]["pair_watch_fraction"] == 1.0
    assert 0.0 < out["auto"]["pair_watch_fraction"] < 1.0
    assert out["auto"]["steps"] == out["always"]["steps"]
    a, b = (read_dump_frame(tmp_path / m / "final.dump")[1] for m in ("always", "auto"))
    assert np.array_equal(a, b)


@pytest.mark.parametrize("model", ["rigid", "joints"])
def test_angular_velocity_limit_caps_a_spinning_body(tmp_path, model, lammps_instance, monkeypatch):
    """One fibre in free flight, spun at about 57 rad/s across and along its axis, is brought down to
    the fill limit (4 pi) within 1000 steps, without being stopped, and then to the settle limit once
    fibreflow switches v_wlim."""
    from fibreflow import rundir as rd
    from fibreflow.engines.lammps.driver import write_inputs

    fib = {"model": "rigid"} if model == "rigid" else {"flex_mode": "joints"}
    raw = pour_scene(count=1, **fib).to_dict()
    raw["pour"]["fill"] = "layers"  # the fibre in from the start, its spin set in the deck's files
    raw["run"].update({"omega_limit_fill": 4 * math.pi, "omega_limit_settle": 0.2 * math.pi})
    write_inputs(resolve(raw), tmp_path)
    w = np.array([40.0, 0.0, 40.0])
    if model == "rigid":  # the infile gives the body its motion: put the spin there, L = I w
        p = tmp_path / rd.RIGID
        lines = p.read_text().splitlines()
        v = lines[2].split()
        I = np.array([[float(v[5]), float(v[8]), float(v[9])], [float(v[8]), float(v[6]), float(v[10])],
                      [float(v[9]), float(v[10]), float(v[7])]])
        v[14:17] = [repr(float(x)) for x in I @ w]
        v[11:14] = ["0.0"] * 3
        lines[2] = " ".join(v)
        p.write_text("\n".join(lines) + "\n")
    monkeypatch.chdir(tmp_path)
    lmp = lammps_instance
    lmp.file(rd.DECK)
    lmp.command("unfix gravity")
    if model == "joints":  # rigid/small takes an element's spin from its atoms' velocities
        lmp.command("variable cx equal xcm(all,x)")
        lmp.command("variable cy equal xcm(all,y)")
        lmp.command("variable cz equal xcm(all,z)")
        lmp.command(f"variable vx atom {-w[2]}*(y-v_cy)")
        lmp.command(f"variable vy atom {w[2]}*(x-v_cx)-{w[0]}*(z-v_cz)")
        lmp.command(f"variable vz atom {w[0]}*(y-v_cy)")
        lmp.command("velocity all set v_vx v_vy v_vz")
    lmp.command("compute wl all property/atom omegax omegay omegaz")
    lmp.command("variable w atom sqrt(c_wl[1]^2+c_wl[2]^2+c_wl[3]^2)")
    lmp.command("compute wmax all reduce max v_w")
    lmp.command("run 0 post no")
    w0 = lmp.extract_compute("wmax", 0, 0)
    assert w0 > 20.0, "the body was spun"
    lmp.command("run 1000 post no")
    w1 = lmp.extract_compute("wmax", 0, 0)
    assert w1 <= 4 * math.pi * 1.02, (w0, w1)
    # capped, not stopped (in joints mode the joints also trade spin between the elements)
    assert w1 >= 4 * math.pi * (0.9 if model == "rigid" else 0.5), "capped, not stopped"
    lmp.command("variable wlim equal 0.2*PI")
    lmp.command("run 1500 post no")
    w2 = lmp.extract_compute("wmax", 0, 0)
    if model == "rigid":
        assert w2 <= 0.2 * math.pi * 1.02
    else:
        # the limit acts on each element; a fibre tumbling as a whole keeps its elements co-rotating
        # through the joints, so its spin comes down more slowly than a rigid body's (docs/model.md)
        assert w2 < 0.2 * w1


@pytest.mark.parametrize("model,fill", [("joints", "stream"), ("rigid", "stream"), ("joints", "layers"),
                                        ("rigid", "layers"), ("beam", "stream")])
def test_kill_minus_9_then_run_the_directory_resumes_and_ends_as_an_uninterrupted_run(tmp_path, model, fill):
    import os
    import signal
    import subprocess
    import sys
    import time

    raw = pour_scene(count=40, **({"model": "rigid"} if model == "rigid" else {"flex_mode": model})).to_dict()
    raw["pour"]["fill"] = fill
    raw["run"].update({"checkpoint_interval": 0.05, "dump_interval": 0.05})
    s = resolve(raw)
    full = run_scene(s, tmp_path / "full")
    assert full["status"] == "settled"
    (tmp_path / "s.toml").write_text(s.to_toml())
    cli = [sys.executable, "-m", "fibreflow.cli", "run"]
    p = subprocess.Popen(cli + [str(tmp_path / "s.toml"), "--out", str(tmp_path / "k")], start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = tmp_path / "k" / "checkpoint.json"
    t0 = time.time()
    def past_half():
        # killed in the second half of the run, when fibres rest on the floor and on each other: the
        # contact and wall histories carried over are what a resume can lose (an early kill, with
        # the fibres still falling free, would pass without them)
        try:
            return json.loads(ck.read_text())["step"] >= full["steps"] // 2
        except (OSError, ValueError, KeyError):  # between the rotation and the new checkpoint
            return False

    while time.time() - t0 < 120 and not past_half():
        time.sleep(0.02)
    os.killpg(p.pid, signal.SIGKILL)  # parent and LAMMPS worker alike
    p.wait()
    assert (ck.exists() or ck.with_name("checkpoint.prev.json").exists()) \
        and not (tmp_path / "k" / "summary.json").exists(), "killed before the end"
    r = subprocess.run(cli + [str(tmp_path / "k")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "resumed from the checkpoint" in r.stdout
    a = read_dump_frame(tmp_path / "k" / "final.dump")[1]
    b = read_dump_frame(tmp_path / "full" / "final.dump")[1]
    if model in ("joints", "beam"):
        # nothing lost, nothing twice: the same final state and the same dump frames as without the kill
        assert np.array_equal(a, b)
        assert (tmp_path / "k" / "dump.lammpstrj").read_bytes() == (tmp_path / "full" / "dump.lammpstrj").read_bytes()
        # the impact record went through the checkpoint (restart.X.impact.npy): every touch as without the kill
        assert (tmp_path / "k" / "impacts.csv").read_text() == (tmp_path / "full" / "impacts.csv").read_text()
    else:
        # rigid bodies restart from LAMMPS's text body file, rounded in the last digit, and the pour
        # is chaotic: the trajectories part, the bed is the same within its run-to-run scatter (its
        # orientation; at 40 fibres one fibre left leaning on the wall moves the bed height by half)
        out = json.loads((tmp_path / "k" / "summary.json").read_text())
        assert out["status"] == "settled" and len(a) == len(b)
        assert out["s2"] == pytest.approx(full["s2"], abs=0.1)
    # the run's wall time counts both sittings: the killed one up to its checkpoint, and this one
    done = json.loads((tmp_path / "k" / "summary.json").read_text())
    assert not done.get("resume_warnings"), done["resume_warnings"]  # no restart data dropped, no dump gap
    assert done["sittings"] == 2 and done["wall_time_total_s"] > done["wall_time_s"] > 0
    assert full["sittings"] == 1 and full["wall_time_total_s"] == full["wall_time_s"]
    steps = [l for l in (tmp_path / "k" / "dump.lammpstrj").read_text().splitlines()]
    frame_steps = [int(steps[i + 1]) for i, l in enumerate(steps) if l.startswith("ITEM: TIMESTEP")]
    assert frame_steps == sorted(set(frame_steps)), "a dump frame written twice"
    # and a finished run is not rerun
    r = subprocess.run(cli + [str(tmp_path / "k")], capture_output=True, text=True, timeout=60)
    assert "already finished" in r.stdout


def test_a_killed_worker_leaves_a_failed_summary_and_the_run_resumes(tmp_path):
    """The worker alone dies (the parent lives on): the summary says failed, with the reason, and
    running the directory again goes on from the checkpoint."""
    import signal
    import threading
    import time

    raw = pour_scene(count=30).to_dict()
    raw["run"].update({"checkpoint_interval": 0.05})
    s = resolve(raw)
    ck = tmp_path / "checkpoint.json"

    def killer():
        import os

        t0 = time.time()
        while time.time() - t0 < 120 and not ck.exists():
            time.sleep(0.02)
        for pid in os.listdir("/proc"):  # only this run's worker: its working directory is tmp_path
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read()
                if b"engines.lammps.worker" in cmd and os.readlink(f"/proc/{pid}/cwd") == str(tmp_path):
                    os.kill(int(pid), signal.SIGKILL)
            except (OSError, ValueError):
                pass

    th = threading.Thread(target=killer)
    th.start()
    out = run_scene(s, tmp_path)
    th.join()
    assert out["status"] == "failed" and "killed by signal 9" in out["reason"]
    again = run_scene(s, tmp_path)
    assert again["status"] == "settled" and again["resumed_from_step"] > 0


def test_a_worker_that_ends_without_its_result_leaves_a_failed_summary(tmp_path, monkeypatch):
    """Should a worker end with exit code 0 and no result.json (mpiexec once said 0 for a failed
    rank), the run is failed with that reason and the worker's standard error is kept; it is never a
    traceback, and the next run of the directory starts it again. Here the worker is a process that
    says something and exits 0."""
    import sys

    from fibreflow.engines.lammps import runner
    from fibreflow.engines.lammps.runner import WORKER_STDERR

    said = [sys.executable, "-c", "import sys; print('what rank 0 said', file=sys.stderr)"]
    monkeypatch.setattr(runner, "worker_command", lambda *a, **k: said)
    out = run_scene(pour_scene(count=30), tmp_path)
    assert out["status"] == "failed" and "without writing result.json" in out["reason"]
    assert (tmp_path / WORKER_STDERR).read_text() == "what rank 0 said\n"


@pytest.mark.mpi
def test_two_ranks_follow_the_one_rank_trajectory(tmp_path):
    """Domain decomposition changes only the order of floating-point sums. In free flight (the first
    0.02 s, before any fibre reaches the floor) 2 ranks put every sphere where 1 rank does, to the
    dump's 6 digits. Through the first impacts (0.08 s, about 1400 steps) contact dynamics amplify
    round-off, so the bound is physical instead: within 0.01 d, a fifth of the overlap the paper
    designs for; a decomposition that lost a contact across ranks would be off by the order of d."""
    def both(max_time, name):
        raw = pour_scene(count=30).to_dict()
        raw["pour"]["fill"] = "layers"  # a whole layer in flight at once, then its impacts
        raw["run"].update({"max_time": max_time, "check_interval": 0.01, "allow_partial_fill": True})
        s = resolve(raw)
        a = run_scene(s, tmp_path / f"{name}_one")
        b = run_scene(s, tmp_path / f"{name}_two", ranks=2)
        assert a["status"] == b["status"] == "max_time" and a["steps"] == b["steps"], \
            (a["status"], a.get("reason"), b["status"], b.get("reason"))
        fa = read_dump_frame(tmp_path / f"{name}_one" / "final.dump")[1]
        fb = read_dump_frame(tmp_path / f"{name}_two" / "final.dump")[1]
        diff = np.abs(fa[:, 4:7] - fb[:, 4:7])
        worst = np.unravel_index(diff.argmax(), diff.shape)
        print(f"{name}: {a['steps']} steps, largest difference {diff.max():.3g} m at atom {int(fa[worst[0], 0])} "
              f"({'xyz'[worst[1]]}); z range {fa[:, 6].min():.4f}..{fa[:, 6].max():.4f} m")
        return fa, diff.max()

    free, d_free = both(0.02, "free")
    assert free[:, 6].min() > 0.005 + 1e-4, "no sphere has reached the floor yet"
    assert d_free <= 2e-7 * max(1.0, np.abs(free[:, 4:7]).max() / 0.1)
    hit, d_hit = both(0.08, "impacts")
    assert hit[:, 9].max() > 0.1, "the fibres have hit the floor and bounced"
    assert d_hit < 0.01 * 0.01


# a sheared granular bed on two ranks split at x = 0, sliding across the split: between list
# builds (a skin of 2 d) spheres change rank, and their contacts carry tangential history
SHEARED_BED = """units si
atom_style sphere
boundary f f f
processors 2 1 1
comm_modify vel yes
region box block -0.1 0.1 -0.03 0.03 0.0 0.1 units box
create_box 1 box
lattice sc 0.0101
region bed block -0.09 0.09 -0.02 0.02 0.005 0.04 units box
create_atoms 1 region bed
set type 1 diameter 0.01
set type 1 density 2500
velocity all set 0.6 0.0 0.0
velocity all create 1e-3 7 loop geom
velocity all ramp vx 0.0 1.2 z 0.005 0.04 sum yes units box
pair_style granular
pair_coeff * * hooke 1.0e4 0.5 tangential linear_history 7.0e3 1.0 0.5 damping coeff_restitution
neighbor 0.02 bin
neigh_modify delay 0 every 1 check yes
fix floor all wall/gran granular hooke 1.0e4 0.5 tangential linear_history 7.0e3 1.0 0.5 damping coeff_restitution zplane 0.0 NULL
fix ends all wall/gran granular hooke 1.0e4 0.5 tangential linear_history 7.0e3 1.0 0.5 damping coeff_restitution xplane -0.1 0.1
fix sides all wall/gran granular hooke 1.0e4 0.5 tangential linear_history 7.0e3 1.0 0.5 damping coeff_restitution yplane -0.03 0.03
fix g all gravity 9.81 vector 0 0 -1
fix move all nve/sphere
timestep 2.0e-5
run 1100 post no
"""


@pytest.mark.mpi
def test_a_checkpoint_on_two_ranks_leaves_every_contact_history_where_it_was(tmp_path):
    """write_restart moves atoms to the ranks that own them now and rebuilds the ghosts, and only
    then does fix neigh/history copy the contact histories out of the pair's neighbour list, built
    before the move: on two ranks they land on the wrong atoms (a 2-rank base case died of it, past
    the end of the arrays). fibreflow's checkpoint step rebuilds the list first on several ranks: a
    sheared bed checkpointed with it runs on exactly as if no restart had been written."""
    from fibreflow.engines.lammps.decks import STEPS_TEMPLATE, pour_context
    from fibreflow.engines.lammps.runner import run_deck
    from fibreflow.render import render_blocks

    ctx, _, _ = pour_context(pour_scene(count=4, flex_mode="joints"))
    (tmp_path / "checkpoint.lmp").write_text(render_blocks(STEPS_TEMPLATE, ctx)["checkpoint"])
    (tmp_path / "bed.lmp").write_text(SHEARED_BED)

    def final(name, middle):
        (tmp_path / f"in.{name}").write_text(
            f"include bed.lmp\n{middle}run 1000 pre yes post no\n"
            f"write_dump all custom {name}.dump id x y z vx vy vz modify sort id format float %.17g\n")
        run_deck(tmp_path, f"in.{name}", f"log.{name}", ranks=2, timeout=300)
        return np.loadtxt((tmp_path / f"{name}.dump").read_text().splitlines()[9:])

    ours = final("ours", "variable ff_restart string restart.x\nvariable ff_ranks equal 2\ninclude checkpoint.lmp\n")
    unwritten = final("unwritten", "run 0 post no\n")  # the same list rebuild, no restart
    assert np.array_equal(ours, unwritten)
    # the hazard is real in this build: the bare write_restart changes the run beyond round-off (if
    # a LAMMPS release no longer does, the checkpoint's run 0 can go)
    bare = final("bare", "write_restart restart.y\n")
    plain = final("plain", "")
    assert np.abs(bare[:, 1:4] - plain[:, 1:4]).max() > 1e-9, "write_restart left this bed alone"


@pytest.mark.mpi
def test_the_overlap_watch_holds_off_from_a_setup_to_the_next_list_build_then_reads_the_bed(tmp_path):
    """The closest-pair watch reads compute pair/local, whose occasional list LAMMPS builds at most
    once per build of the pair's own. On two ranks a sleeping base case stopped on 0.49 d read right
    after a setup at the step of a check (computes read before the setup read a pair that was not
    there; one first read after it read the bed), so the deck's pairs_fresh holds the watch off from
    a setup until the next list build. Here a sheared bed on two ranks, a slab of it lifted across
    the split and a setup: 4 steps later, with no build yet, the watch holds off; once the list is
    built again it reads the bed's closest pair and every pair closer than d, as the dump has them."""
    from scipy.spatial import cKDTree

    from fibreflow.engines.lammps.decks import pour_context
    from fibreflow.engines.lammps.runner import run_deck
    from fibreflow.render import render

    ctx, _, _ = pour_context(pour_scene(count=4))
    deck = render("pour.lmp.j2", ctx)
    fresh = next(line for line in deck.splitlines() if line.startswith("variable        pairs_fresh "))
    (tmp_path / "bed.lmp").write_text(SHEARED_BED)
    (tmp_path / "in.watch").write_text(f"""include bed.lmp
region          slab block -0.03 0.0 INF INF INF INF units box
compute         pdist all pair/local dist
compute         dmin all reduce min c_pdist inputs local
compute         dsum all reduce sum c_pdist inputs local
{fresh}
variable        nb equal nbuild
thermo_style    custom step c_dmin c_dsum v_pairs_fresh v_nb
thermo_modify   format float %.17g
thermo          1000000
fix             built all print 100 "built $(c_dmin)"
run             100 pre yes post no
unfix           built
group           slab region slab
displace_atoms  slab move 0.035 0.0 0.05 units box
run             0 post no
run             4 pre no post no
run             1000 pre no post no
write_dump      all custom later.dump id x y z modify sort id format float %.17g
""")
    run_deck(tmp_path, "in.watch", "log.watch", ranks=2, timeout=300)
    rows = {}
    lines = (tmp_path / "log.watch").read_text().splitlines()
    for k, line in enumerate(lines):
        if line.split()[:1] == ["Step"]:
            for row in lines[k + 1:]:
                f = row.split()
                if len(f) != 5 or not f[0].isdigit():
                    break
                rows[int(f[0])] = (float(f[1]), float(f[2]), float(f[3]), int(float(f[4])))
    assert rows[1200][2:] == (0.0, 0), rows[1200]  # the setup's own build is not counted
    assert rows[1204][2:] == (0.0, 0), rows[1204]  # no build yet: the watch holds off
    _, _, ok, builds = rows[2204]
    assert builds > 0 and ok == 1.0
    x = np.loadtxt((tmp_path / "later.dump").read_text().splitlines()[9:])[:, 1:4]
    pairs = cKDTree(x).query_pairs(0.01, output_type="ndarray")  # pair/local's cut-off: d
    true = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    assert len(true) >= 3, ("the bed has contacts to read", len(true))
    dmin, dsum, _, _ = rows[2204]
    assert dmin == pytest.approx(true.min(), rel=1e-9) and dsum == pytest.approx(true.sum(), rel=1e-9)


def _ghosts_max(log) -> float:
    """The largest per-rank ghost count LAMMPS reported in its run summaries (``Nghost: ave max min``)."""
    rows = [line.split() for line in open(log) if line.startswith("Nghost:")]
    return max(float(r[3]) for r in rows)


@pytest.mark.mpi
@pytest.mark.parametrize("model", ["rigid", "joints", "beam"])
def test_on_two_ranks_a_streams_waiting_fibres_are_not_ghosts(tmp_path, model):
    """A stream's waiting fibres are parked on a grid that a rank boundary cuts through; they take no
    part in anything, so on two ranks only released atoms may be ghosts. Entering fibres straddle the
    boundary (their bonds must still be found), and the run follows the one-rank run."""
    fibre = {"model": "rigid"} if model == "rigid" else {"flex_mode": model}
    raw = pour_scene(count=40, **fibre).to_dict()
    # profile: LAMMPS prints each chunk's summary, with its ghost counts
    raw["run"].update({"max_time": 0.15, "check_interval": 0.01, "allow_partial_fill": True, "profile": True})
    s = resolve(raw)
    a = run_scene(s, tmp_path / "one")
    b = run_scene(s, tmp_path / "two", ranks=2)
    assert a["status"] == b["status"] == "max_time" and a["steps"] == b["steps"], (a["status"], b.get("reason"))
    fa = read_dump_frame(tmp_path / "one" / "final.dump")[1]
    fb = read_dump_frame(tmp_path / "two" / "final.dump")[1]
    assert np.abs(fa[:, 4:7] - fb[:, 4:7]).max() < 0.01 * s["fibre"]["diameter"]
    deck = (tmp_path / "two" / "in.lammps").read_text()
    cut = float(deck.split("comm_modify     vel yes cutoff ")[1].split()[0])
    ceiling = json.loads((tmp_path / "two" / "plan.json").read_text())["feed"]["ceiling"]
    parked = fb[fb[:, 6] > ceiling, 4:7]  # the fibres still waiting, where they were parked
    released = len(fb) - len(parked)
    assert 0 < released and len(parked) > 0, (released, len(parked))
    log = (tmp_path / "two" / "log.lammps").read_text()
    grid = [int(g) for g in log.split(" MPI processor grid")[0].splitlines()[-1].split(" by ")]
    axis = grid.index(2)  # the boundary is the plane x = 0 or y = 0 (the box is centred on the vessel)
    # were parked atoms ghosts, the boundary's band would hold these
    parked_near = int((np.abs(parked[:, axis]) < cut).sum())
    assert parked_near > released, "the test needs more parked atoms by the boundary than released ones"
    assert _ghosts_max(tmp_path / "two" / "log.lammps") <= released


def test_a_rigid_streams_checkpoint_right_after_an_entry_keeps_its_own_bodies(tmp_path):
    """fix rigid/small writes its bodies beside a restart (FILE.rigid) only once they are set up; at
    a check where fibres enter, the bodies are made anew just before the checkpoint. Each kept
    checkpoint's body file must be of its own step and hold every fibre in (before the fix, one
    from an earlier checkpoint was left there and a resume put the bodies back where they were)."""
    raw = pour_scene(count=60, model="rigid").to_dict()
    raw["pour"].update({"fill": "stream", "arrival_rate": 8000.0})
    raw["run"].update({"max_time": 0.3, "check_interval": 0.01, "checkpoint_interval": 0.01,
                       "allow_partial_fill": True})
    out = run_scene(resolve(raw), tmp_path)
    assert out["status"] == "max_time"
    after_entry = 0
    for name in ("checkpoint.json", "checkpoint.prev.json"):
        ck = json.loads((tmp_path / name).read_text())
        head = (tmp_path / (ck["file"] + ".rigid")).read_text().splitlines()
        assert head[0].endswith(f"{len(ck['entered'])} bodies on timestep {ck['step']}"), (name, head[0], ck["step"])
        after_entry += ck["last_release_step"] == ck["step"]
    assert after_entry, "neither kept checkpoint came right after an entry: the test would not see the fault"


def _one_free_beam_fibre(tmp_path, lmp, monkeypatch, mode_damping):
    """One beam fibre (lambda = 20, spheres d/2 apart) of a layered pour, in the deck as rendered, with
    gravity off, moved to the vessel's axis: (x, mass, fibre axis)."""
    from fibreflow import rundir as rd
    from fibreflow.engines.lammps.driver import write_inputs

    raw = pour_scene(count=1, flex_mode="beam", aspect_ratio=20.0, mode_damping=mode_damping).to_dict()
    raw["pour"]["fill"] = "layers"  # the fibre in from the start
    raw["vessel"]["diameter"] = 0.41  # room to tumble
    write_inputs(resolve(raw), tmp_path)
    monkeypatch.chdir(tmp_path)
    lmp.file(rd.DECK)
    lmp.command("unfix gravity")
    x = lmp.numpy.extract_atom("x")
    lmp.command(f"displace_atoms all move {-float(x[:, 0].mean())!r} {-float(x[:, 1].mean())!r} 0.0 units box")  # to the axis
    x = lmp.numpy.extract_atom("x").copy()
    m = lmp.numpy.extract_atom("rmass").copy()
    axis = (x[-1] - x[0]) / np.linalg.norm(x[-1] - x[0])
    return x, m, axis


def _set_velocities(lmp, v):
    lmp.numpy.extract_atom("v")[:] = v


@pytest.mark.parametrize("mode_damping,want", [("auto", 0.1), (0.0, None)])
def test_a_beam_fibres_first_bending_mode_is_damped_at_mode_damping(tmp_path, lammps_instance, monkeypatch,
                                                                    mode_damping, want):
    """A free beam fibre set vibrating in its first free-free bending mode (Euler-Bernoulli's shape,
    with its rigid part taken out) rings down at fibre.mode_damping of critical ('auto': the joint
    damping, 0.1), measured from the decay of its mid-point's deflection; with the drag off, at the
    bonds' own 8e-4 (docs/model.md, "Modal damping")."""
    from fibreflow.plan.single import damping_from_decay

    lmp = lammps_instance
    x, m, axis = _one_free_beam_fibre(tmp_path, lmp, monkeypatch, mode_damping)
    s = (x - x[0]) @ axis
    L = s[-1] - s[0] + 0.01  # the fibre's length: centre line plus both caps (d = 0.01)
    xi = (s + 0.005) / L
    b = 4.730040745
    sig = (math.cosh(b) - math.cos(b)) / (math.sinh(b) - math.sin(b))
    phi = np.cosh(b * xi) + np.cos(b * xi) - sig * (np.sinh(b * xi) + np.sin(b * xi))
    side = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    v = 0.01 * phi[:, None] * side[None, :]
    # take the rigid part out: the mass-weighted mean and the spin about the centre of mass
    v -= (m[:, None] * v).sum(0) / m.sum()
    r = x - (m[:, None] * x).sum(0) / m.sum()
    w = (m[:, None] * np.cross(r, v)).sum(0) / (m * (r * r).sum(1)).sum()
    v -= np.cross(w, r)
    _set_velocities(lmp, v)
    lmp.command("run 0 post no")
    mid, ends = len(x) // 2, [0, len(x) - 1]
    t, y, yv = [], [], []
    step = lmp.extract_global("dt")
    for k in range(int(0.25 / (10 * step)) + 2):  # 0.25 s: about 5.7 periods of 44 ms
        xs, vs = lmp.numpy.extract_atom("x"), lmp.numpy.extract_atom("v")
        t.append(k * 10 * step)
        y.append((xs[mid] - xs[ends].mean(0)) @ side)
        yv.append((vs[mid] - vs[ends].mean(0)) @ side)
        lmp.command("run 10 pre no post no")
        if t[-1] > 0.25:
            break
    zeta, cycles, se = damping_from_decay(np.array(t), np.array(y), np.array(yv))
    assert cycles >= 3
    if want is None:
        assert zeta < 0.005, zeta
    else:  # the drag's 0.1 plus the bonds' 8e-4; the discrete chain's mode is close to the shape above
        assert zeta == pytest.approx(want, rel=0.1), zeta


def test_the_beam_drag_leaves_a_fibres_flight_and_tumbling_alone(tmp_path, lammps_instance, monkeypatch):
    """A straight beam fibre moving and tumbling as a rigid body keeps its momentum exactly and its
    angular momentum within 0.5% over 1000 steps under the deformation drag (mode_damping 'auto'):
    the drag sees only deformation."""
    lmp = lammps_instance
    x, m, axis = _one_free_beam_fibre(tmp_path, lmp, monkeypatch, "auto")
    c = (m[:, None] * x).sum(0) / m.sum()
    w = 20.0 * np.cross(axis, [1.0, 0.0, 0.0]) / np.linalg.norm(np.cross(axis, [1.0, 0.0, 0.0]))
    v = np.array([0.1, 0.0, 0.2]) + np.cross(w, x - c)
    _set_velocities(lmp, v)
    lmp.numpy.extract_atom("omega")[:] = w  # each sphere turns with its fibre
    P0 = (m[:, None] * v).sum(0)
    L0 = (m[:, None] * np.cross(x - c, v)).sum(0)
    lmp.command("run 1000 post no")
    xs, vs = lmp.numpy.extract_atom("x"), lmp.numpy.extract_atom("v")
    cs = (m[:, None] * xs).sum(0) / m.sum()
    P1 = (m[:, None] * vs).sum(0)
    L1 = (m[:, None] * np.cross(xs - cs, vs)).sum(0)
    assert np.allclose(P1, P0, rtol=1e-9, atol=1e-12 * np.abs(P0).max())
    assert np.linalg.norm(L1 - L0) < 0.005 * np.linalg.norm(L0), (L0, L1)
    # and it did turn, as far as 20 rad/s over 1000 steps takes it
    ax1 = (xs[-1] - xs[0]) / np.linalg.norm(xs[-1] - xs[0])
    turned = math.acos(min(1.0, abs(float(ax1 @ axis))))
    assert turned == pytest.approx(20.0 * 1000 * lmp.extract_global("dt"), rel=0.01)
