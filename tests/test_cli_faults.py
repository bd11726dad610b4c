"""The command line under faults: a reader that stops early, an output that cannot be written,
kill (SIGTERM) during a LAMMPS pour on two ranks. The command's work is never lost, its exit code
never says success for work not done, and no worker outlives it."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fibreflow.scene import dumps_toml

from .conftest import NEEDS_LAMMPS

CLI = [sys.executable, "-m", "fibreflow"]


def _scene(tmp_path, engine, count, name="faults", max_time=2.0, partial=False):
    d = {"name": name, "scene": "pour", "engine": engine, "seed": 2,
         "fibre": {"aspect_ratio": 10.0, "n_elem": 3}, "vessel": {"diameter": 0.21, "height": 1.0},
         "pour": {"count": count}, "run": {"max_time": max_time, "checkpoint_interval": 0.05,
                                           "allow_partial_fill": partial}}
    p = tmp_path / f"{name}.toml"
    p.write_text(dumps_toml(d))
    return p


def test_a_reader_that_stops_early_does_not_stop_the_work(tmp_path):
    """`fibreflow sweep F | head -1`: the sweep's first line is read, the rest of its output goes
    nowhere, and its run is made and analysed all the same."""
    scene = _scene(tmp_path, "reference", 12)
    (tmp_path / "s.toml").write_text(f'name = "piped"\nbase = "{scene.name}"\nseeds = [1]\n')
    r = subprocess.run(" ".join(CLI + ["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "|",
                                       "head", "-1"]), shell=True, capture_output=True, text=True,
                       executable="/bin/bash")
    (run,) = (tmp_path / "out" / "piped").glob("*_s1")
    s = json.loads((run / "summary.json").read_text())
    assert s["status"] in ("settled", "max_time") and "vf_sensor" in s  # finished and analysed
    assert r.stdout.startswith("sweep piped:") and "Traceback" not in r.stderr


def test_output_that_cannot_be_written_is_an_error_after_the_work_is_done(tmp_path):
    scene = _scene(tmp_path, "reference", 12)
    with open("/dev/full", "w") as full:
        r = subprocess.run(CLI + ["run", str(scene), "--out", str(tmp_path / "run")], stdout=full,
                           stderr=subprocess.PIPE, text=True)
    assert r.returncode == 1 and "could not be written" in r.stderr and "Traceback" not in r.stderr
    assert "vf_sensor" in json.loads((tmp_path / "run" / "summary.json").read_text())


def test_more_cores_than_the_machine_has_are_refused_before_anything_runs(tmp_path):
    scene = _scene(tmp_path, "lammps", 12)
    r = subprocess.run(CLI + ["run", str(scene), "--out", str(tmp_path / "run"), "--np", "1000"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--np = 1000" in r.stderr and "at most" in r.stderr
    assert not (tmp_path / "run").exists()


def _processes_in(d: Path) -> list[int]:
    """Processes whose working directory is ``d`` (a LAMMPS worker and its ranks run there)."""
    pids = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if Path(os.readlink(p / "cwd")) == d:
                    pids.append(int(p.name))
            except OSError:
                pass
    return pids


@NEEDS_LAMMPS
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="two MPI ranks need two cores")
def test_kill_during_a_two_rank_pour_leaves_no_rank_behind_and_resumes(tmp_path):
    scene = _scene(tmp_path, "lammps", 30, max_time=0.6, partial=True)  # the resume ends at max_time
    out = (tmp_path / "run").resolve()
    p = subprocess.Popen(CLI + ["run", str(scene), "--out", str(out), "--np", "2"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "checkpoint.json").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert (out / "checkpoint.json").exists(), "no checkpoint within 2 minutes"
    assert _processes_in(out), "the worker runs in the run directory"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "resume with" in err
    time.sleep(1.0)
    assert _processes_in(out) == [], "a LAMMPS rank outlived fibreflow"
    r = subprocess.run(CLI + ["run", str(out), "--np", "2"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["sittings"] == 2


def test_a_deep_or_endless_or_bad_file_is_one_line_not_a_traceback(tmp_path, capsys):
    from fibreflow.cli import main

    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert main(["validate", str(deep)]) == 2
    assert "nested too deeply" in capsys.readouterr().err
    assert main(["validate", "/dev/zero"]) == 2
    assert "not a regular file" in capsys.readouterr().err
    (tmp_path / "s.toml").write_text(f'name = "s"\nbase = "/dev/zero"\nseeds = [1]\n')
    assert main(["sweep", str(tmp_path / "s.toml"), "--plan"]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_an_impossible_thread_count_is_refused_before_numba_sees_it(monkeypatch, capsys):
    from fibreflow.cli import main

    monkeypatch.setenv("NUMBA_NUM_THREADS", "0")
    assert main(["validate", str(Path(__file__).parents[1] / "runs" / "pour_small.toml")]) == 2
    assert "NUMBA_NUM_THREADS = '0'" in capsys.readouterr().err


def test_an_ascii_only_output_gets_the_path_escaped_not_a_traceback(tmp_path):
    out = tmp_path / "grün"
    r = subprocess.run(CLI + ["init", str(out / "s.toml")], capture_output=True, env={**os.environ,
                       "PYTHONIOENCODING": "ascii:strict"})
    assert r.returncode == 2 and b"Traceback" not in r.stderr and b"gr\\xfcn" in r.stderr  # no such folder, said


def _tmpfs(path: Path, size: str):
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if r.returncode:
        pytest.skip(f"no tmpfs to fill here ({r.stderr.decode().strip()})")


def test_a_full_disk_is_one_line_that_says_what_to_do(tmp_path):
    full = tmp_path / "full"
    _tmpfs(full, "300k")
    try:
        scene = _scene(tmp_path, "reference", 12)
        r = subprocess.run(CLI + ["run", str(scene), "--out", str(full / "run")], capture_output=True, text=True)
        assert r.returncode == 1 and "Traceback" not in r.stderr
        (line,) = [l for l in r.stderr.splitlines() if l.startswith("error:")]
        assert "No space left on device" in line and "free some space" in line and "goes on from" in line
    finally:
        subprocess.run(["umount", str(full)])


def test_hdf5s_own_report_of_a_full_disk_is_one_line_with_the_reason_and_what_to_do():
    """h5py raises OSError with no errno, the system's inside HDF5's text over several lines."""
    from types import SimpleNamespace

    from fibreflow.cli import _os_error

    e = OSError("Can't close file (file write failed: time = Thu Dec 24 13:31:10 2026\n, filename = 'results.h5.tmp', "
                "file descriptor = 7, errno = 28, error message = 'No space left on device', buf = 0x1, "
                "total write size = 4096, bytes this sub-write = 4096, bytes actually written = "
                "18446744073709551615, offset = 0)")
    line = _os_error(e, SimpleNamespace(cmd="run", out="runs/out/x", scene="s.toml"))
    assert "\n" not in line and line.startswith("runs/out/x: No space left on device")
    assert "free some space" in line and "goes on from its last checkpoint" in line
