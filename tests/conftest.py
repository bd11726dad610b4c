import copy

import pytest

from fibreflow.scene import SCHEMA, resolve


def scene_dict(**over):
    """A minimal raw scene (all defaults) with section overrides: scene_dict(fibre={"n_elem": 5})."""
    raw = {"name": "t", "scene": "bend"}
    for k, v in over.items():
        if isinstance(v, dict):
            raw.setdefault(k, {}).update(v)
        else:
            raw[k] = v
    return raw


def make_scene(**over):
    return resolve(copy.deepcopy(scene_dict(**over)))


R = 0.105  # the small pours' vessel radius (Table 3's lambda = 10 vessel)


def pour_scene(count=30, **fibre):
    return resolve({
        "name": "small", "scene": "pour", "seed": 3,
        "fibre": {"aspect_ratio": 10.0, **fibre},
        "vessel": {"diameter": 2 * R, "height": 2.0},
        "pour": {"count": count},
        "run": {"max_time": 3.0},
    })


@pytest.fixture
def lammps_instance():
    from fibreflow.engines.lammps.lib import new_lammps

    lmp = new_lammps(["-log", "none", "-screen", "none", "-nocite"])
    yield lmp
    lmp.close()


def lammps_has(*styles: tuple[str, str]) -> bool:
    """Whether this LAMMPS build has every (category, name) style."""
    from fibreflow.engines.lammps.lib import has_style

    return all(has_style(c, n) for c, n in styles)


# what every LAMMPS deck of fibreflow needs (PyPI lammps[mpi] has them; a custom build may not)
NEEDS_LAMMPS = pytest.mark.skipif(
    not lammps_has(("atom", "bpm/sphere"), ("bond", "bpm/rotational"), ("pair", "granular"), ("fix", "rigid/small"),
                   ("fix", "wall/gran/region")),
    reason="this LAMMPS build lacks the BPM, GRANULAR or RIGID styles fibreflow's decks use")


# a sweep's base scene for the tests of the study machinery (test_sweep_runs, test_collect,
# test_compare, test_bench): layered, six fibres in a vessel narrow enough that none rolls on the
# floor for long (the paper has no rolling friction: in a 0.21 m vessel one fibre of two seeds
# rolled until max_time)
SWEEP_BASE = 'name = "b"\nscene = "pour"\nengine = "reference"\n[fibre]\naspect_ratio = 10.0\n[vessel]\n' \
             'diameter = 0.08\nheight = 1.0\n[pour]\ncount = 6\nfill = "layers"\n[run]\nmax_time = 6.0\n'


def sweep_file(tmp_path, body):
    """A sweep file named "sw" over SWEEP_BASE, with ``body`` (seeds, tables, cases)."""
    (tmp_path / "base.toml").write_text(SWEEP_BASE)
    p = tmp_path / "s.toml"
    p.write_text('name = "sw"\nbase = "base.toml"\n' + body)
    return p


def seed_band(values, k=3.0):
    """A tolerance from a committed table of seeds: their range widened by k of their standard
    deviations each way (the rule the tests that use it state beside their table)."""
    import numpy as np

    sd = float(np.std(values, ddof=1))
    return min(values) - k * sd, max(values) + k * sd


def killed_run(scene, tmp_path, until, timeout=300.0):
    """``fibreflow run`` of ``scene`` in a process of its own, killed with SIGKILL once its
    checkpoint.json satisfies ``until`` (a function of the checkpoint's table); returns its run
    directory, with no summary.json (asserted: the run did not finish first)."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "killed"
    scene_file = tmp_path / "killed.toml"
    scene_file.write_text(scene.to_toml())
    proc = subprocess.Popen([sys.executable, "-m", "fibreflow.cli", "run", str(scene_file), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        try:
            if until(json.loads((out / "checkpoint.json").read_text())):
                break
        except (OSError, ValueError, KeyError):  # not there yet, or being rotated
            pass
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "summary.json").exists(), "the run finished before it could be killed"
    return out
