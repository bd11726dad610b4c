"""A finished run whose analysis did not finish gets its numbers at the next `fibreflow run DIR`,
and a run started over with --force is not "already finished" until it is (reference engine)."""
import json
import math

import pytest

from fibreflow import rundir as rd
from fibreflow.run import run_scene
from fibreflow.scene import resolve


def _tiny():
    return resolve({"name": "tiny", "scene": "pour", "engine": "reference", "seed": 2,
                    "fibre": {"aspect_ratio": 10.0, "n_elem": 3}, "vessel": {"diameter": 0.21, "height": 1.0},
                    "pour": {"count": 12},
                    "run": {"max_time": 2.0, "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi}})


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    s = run_scene(_tiny(), out)
    assert s["status"] in ("settled", "max_time") and "vf_sensor" in s
    return out, s


def test_a_finished_run_without_its_analysis_is_analysed_not_skipped_bare(finished, tmp_path):
    import shutil

    src, first = finished
    out = tmp_path / "run"
    shutil.copytree(src, out)
    bare = {k: v for k, v in json.loads((out / rd.SUMMARY).read_text()).items()
            if k not in ("vf_sensor", "vf_sensor_err", "vf_bed", "vf_larger", "s2")}
    rd.write_json(out / rd.SUMMARY, bare)  # as a run whose analysis died after the summary was written
    (out / "results.h5").unlink()
    again = run_scene(_tiny(), out)
    assert again["_skipped"] and again["_analysed_now"]
    assert again["vf_sensor"] == pytest.approx(first["vf_sensor"]) and (out / "results.h5").exists()
    assert json.loads((out / rd.SUMMARY).read_text())["vf_sensor"] == pytest.approx(first["vf_sensor"])


def test_force_forgets_the_old_result_before_it_starts(finished, tmp_path, monkeypatch):
    import shutil

    import fibreflow.run as run_mod

    src, _ = finished
    out = tmp_path / "run"
    shutil.copytree(src, out)

    real = run_mod.engine("reference")

    class Dies:  # the new run is interrupted before it writes anything of its own
        check = staticmethod(real.check)

        def run(self, *a, **k):
            raise KeyboardInterrupt

    monkeypatch.setattr(run_mod, "engine", lambda name: Dies())
    with pytest.raises(KeyboardInterrupt):
        run_scene(_tiny(), out, force=True)
    assert not (out / rd.SUMMARY).exists() and not (out / "results.h5").exists()


def test_a_dump_cut_short_before_its_checkpoint_is_said_when_the_run_resumes(tmp_path):
    """Frames lost before the checkpoint (a full disk, a crash): the resumed run finishes, and its
    summary and last lines say that the series has a gap, instead of a silent 52 of 81 frames."""
    import signal
    import subprocess
    import sys
    import time

    from fibreflow import dumps
    from fibreflow.scene import dumps_toml

    scene = tmp_path / "s.toml"
    raw = _tiny().to_dict()
    raw["run"].update(checkpoint_interval=0.05, dump_interval=0.05, max_time=6.0)
    raw["pour"]["count"] = 40
    scene.write_text(dumps_toml(raw))
    out = tmp_path / "run"
    cli = [sys.executable, "-m", "fibreflow"]
    p = subprocess.Popen(cli + ["run", str(scene), "--out", str(out)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        ck = rd.read_json(out / rd.CHECKPOINT) if (out / rd.CHECKPOINT).exists() else None
        if ck and ck["step"] * rd.read_json(out / rd.PLAN)["timestep"] > 0.5:
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=90) == 130 and not (out / rd.SUMMARY).exists()
    dumps.truncate(out / rd.DUMP, 3)  # the dump cut back to its first frames: the rest lost
    r = subprocess.run(cli + ["run", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / rd.SUMMARY).read_text())
    assert "lost frames before the checkpoint" in s["resume_warnings"][0]
    assert "lost frames before the checkpoint" in r.stderr
