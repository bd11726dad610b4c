"""A run's checkpoints under faults: a LAMMPS restart file corrupted after it was written (its
header intact, so only its recorded digest tells) is set aside for the previous checkpoint, as the
reference engine's are; a checkpoint whose step lies beyond the run's plan is refused, not
believed; on LAMMPS, a killed pour whose newest restart file is then corrupted resumes from the
other and finishes."""
import json
import signal
import subprocess
import sys
import time

import pytest

from fibreflow import rundir as rd
from fibreflow.errors import RunFileError
from fibreflow.plan.rules import PourMonitor

from .conftest import NEEDS_LAMMPS

PLAN = {"layers": [{"n_fibres": 10}], "timestep": 1e-4, "max_overlap": 0.25, "warn_overlap": 0.05,
        "max_bond_strain": 0.5, "release_ke": 1.0, "release_min_steps": 100, "fill_end_fraction": 0.02,
        "ke_per_fibre": 1e-7, "max_speed": 0.01, "hold_steps": 300, "checkpoint_chunks": 2, "max_steps": 1000}
MAGIC = b"LammpS RestartT"


def _run_dir(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    (d / rd.SCENE).write_text("scene")
    rd.write_json(d / rd.PLAN, PLAN)
    m = PourMonitor(dict(PLAN))
    for step in (200, 400):  # restart.a at 200, then restart.b at 400 (the newest)
        ck = m.checkpoint("restart", "", step)
        (d / ck["file"]).write_bytes(MAGIC + bytes(range(256)) * (step // 100))
        ck["file_sha256"] = rd.file_sha256(d / ck["file"])
        rd.rotate_checkpoint(d)
        rd.write_json(d / rd.CHECKPOINT, ck)
    return d


def test_a_corrupt_lammps_restart_is_set_aside_for_the_previous_checkpoint(tmp_path):
    d = _run_dir(tmp_path)
    assert rd.resumable_checkpoint(d, "scene", "lammps")["step"] == 400
    raw = bytearray((d / "restart.b").read_bytes())
    raw[len(MAGIC) + 10] ^= 0xFF  # one byte flipped past the header: the header check alone passes it
    (d / "restart.b").write_bytes(bytes(raw))
    said = []
    state = rd.resumable_checkpoint(d, "scene", "lammps", log=said.append)
    assert state["step"] == 200 and state["file"] == "restart.a"
    assert (d / "checkpoint.bad.json").exists() and "previous checkpoint" in said[0]


def test_a_checkpoint_beyond_the_runs_plan_is_refused(tmp_path):
    d = _run_dir(tmp_path)
    ck = json.loads((d / rd.CHECKPOINT).read_text())
    ck["step"] *= 1000  # tampered: 400000 steps of a run planned for 1000
    rd.write_json(d / rd.CHECKPOINT, ck)
    with pytest.raises(RunFileError, match="step = 400000: beyond the run's 1000 steps"):
        rd.resumable_checkpoint(d, "scene", "lammps")


def test_a_digest_that_is_not_one_is_refused(tmp_path):
    d = _run_dir(tmp_path)
    ck = json.loads((d / rd.CHECKPOINT).read_text())
    ck["file_sha256"] = "../../etc"
    rd.write_json(d / rd.CHECKPOINT, ck)
    with pytest.raises(RunFileError, match="file_sha256"):
        rd.resumable_checkpoint(d, "scene", "lammps")


@NEEDS_LAMMPS
def test_a_killed_lammps_pour_with_its_newest_restart_corrupted_resumes_from_the_other(tmp_path):
    from fibreflow.scene import dumps_toml

    scene = tmp_path / "s.toml"
    scene.write_text(dumps_toml({"name": "ckf", "scene": "pour", "engine": "lammps", "seed": 2,
                                 "fibre": {"aspect_ratio": 10.0}, "vessel": {"diameter": 0.21, "height": 1.0},
                                 "pour": {"count": 80}, "run": {"max_time": 1.2, "checkpoint_interval": 0.05,
                                                                  "allow_partial_fill": True}}))
    out = tmp_path / "run"
    cli = [sys.executable, "-m", "fibreflow"]
    start = ["run", str(scene), "--out", str(out)]
    for _ in range(5):
        p = subprocess.Popen(cli + start, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 180
        while not ((out / rd.PREV_CHECKPOINT).exists() and (out / rd.CHECKPOINT).exists()) \
                and time.monotonic() < deadline:
            time.sleep(0.2)
        assert (out / rd.PREV_CHECKPOINT).exists(), "no two checkpoints within 3 minutes"
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=90) == 130 and not (out / rd.SUMMARY).exists(), "the pour ended before it was killed"
        if (out / rd.CHECKPOINT).exists():
            break
        # Stopped between a rotation and the new checkpoint: the previous one alone is whole, and the
        # next start goes on from it (that is the point of keeping two); try the kill again from there.
        start = ["run", str(out)]
    else:
        pytest.fail("every kill landed inside a checkpoint's rotation")
    newest = json.loads((out / rd.CHECKPOINT).read_text())
    assert "file_sha256" in newest
    raw = bytearray((out / newest["file"]).read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (out / newest["file"]).write_bytes(bytes(raw))
    r = subprocess.run(cli + ["run", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "going on from the previous checkpoint" in r.stdout + r.stderr
    s = json.loads((out / rd.SUMMARY).read_text())
    assert s["status"] in ("settled", "max_time") and s["resumed_from_step"] < newest["step"]
    assert s["steps"] * s["timestep"] == pytest.approx(1.2, rel=0.01) or s["status"] == "settled"  # it went on to the end
