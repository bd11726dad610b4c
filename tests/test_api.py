"""The Python API (docs/api.md): a scene from a dict, a run that returns its summary, the results
as arrays equal to the run's own files, a sweep and its statistics; importing fibreflow changes no
numba setting; the example script runs."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fibreflow as ff

TINY = {"name": "tiny", "scene": "pour", "engine": "reference", "seed": 2,
        "fibre": {"aspect_ratio": 10.0, "n_elem": 3}, "vessel": {"diameter": 0.21, "height": 1.0},
        "pour": {"count": 12},
        "run": {"max_time": 2.0, "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi}}


def test_run_and_open_results_give_the_runs_own_numbers(tmp_path):
    s = ff.run(TINY, out=tmp_path / "run", quiet=True)
    assert s["status"] in ("settled", "max_time") and s["n_fibres"] == 12
    res = ff.open_results(tmp_path / "run")
    written = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert res.vf_sensor == written["vf_sensor"] == s["vf_sensor"] and res.s2 == written["s2"]
    assert res.angles_deg.shape == (12,) and res.joint_bend_deg.shape == (12, 2)
    assert np.mean(res.joint_bend_deg) == pytest.approx(written["joint_bend_mean_deg"])
    assert len(res.series["time"]) == len(res.series["vf_sensor"]) >= 2
    assert res.scene.name == "tiny" and res.profiles["vf_z"].ndim == 1
    assert ff.run(TINY, out=tmp_path / "run", quiet=True)["vf_sensor"] == s["vf_sensor"]  # finished: not rerun


def test_a_bad_scene_or_core_count_is_an_error_before_anything_runs(tmp_path):
    from fibreflow.errors import RunFileError
    from fibreflow.scene import SceneError

    with pytest.raises(SceneError, match="fibre.n_elem = 2"):
        ff.run({**TINY, "fibre": {"n_elem": 2}}, out=tmp_path / "a")
    with pytest.raises(SceneError, match="np = 0"):
        ff.run(TINY, out=tmp_path / "b", np=0)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    with pytest.raises(RunFileError, match="no results.h5"):
        ff.open_results(tmp_path)


def test_load_scene_takes_a_path_a_dict_a_text_or_a_scene():
    path = Path(__file__).parents[1] / "runs" / "pour_small_reference.toml"
    a = ff.load_scene(path)
    assert ff.load_scene(str(path)).to_dict() == a.to_dict() == ff.load_scene(path.read_text()).to_dict()
    assert ff.load_scene(a) is a and ff.load_scene(a.to_dict()).to_dict() == a.to_dict()


def test_a_sweep_and_its_statistics(tmp_path):
    base = tmp_path / "base.toml"
    from fibreflow.scene import dumps_toml

    base.write_text(dumps_toml({**TINY, "pour": {"count": 6, "fill": "layers"}}))
    (tmp_path / "s.toml").write_text('name = "sw"\nbase = "base.toml"\nseeds = [1, 2]\n')
    counts = ff.sweep(tmp_path / "s.toml", out=tmp_path / "out")
    assert sum(counts.values()) == 2
    got = ff.collect(tmp_path / "out" / "sw")
    assert len(got["runs"]) == 2 and len(got["cases"]) == 1 and (tmp_path / "out" / "sw" / "cases.csv").exists()


def test_importing_fibreflow_leaves_numba_as_it_was():
    code = ("import os, sys, fibreflow\n"
            "print(int('numba' in sys.modules), sorted(k for k in os.environ if k.startswith('NUMBA_')))")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "0 []", r.stdout + r.stderr


def test_the_example_script_runs(tmp_path):
    script = Path(__file__).parents[1] / "examples" / "api_quickstart.py"
    if not script.exists():
        pytest.skip("examples/ is not beside the tests (installed package)")
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "run"), "--count", "10"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "sensor cell" in r.stdout and "joints bent" in r.stdout
