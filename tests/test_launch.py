"""How the LAMMPS worker's ranks are started (fibreflow.engines.lammps.launch, docs/model.md "Ranks,
launchers and a site's MPI") and the Slurm array script's stop-and-requeue near its time limit
(templates/slurm_array.sh.j2, docs/sweeps.md "On a Slurm cluster")."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fibreflow.dumps import read_frame
from fibreflow.engines.lammps import launch
from fibreflow.engines.lammps.runner import worker_command
from fibreflow.errors import FibreflowError
from fibreflow.run import run_scene
from fibreflow.scene import resolve
from fibreflow.studies.sweep import load_sweep

from .conftest import pour_scene, sweep_file

BIN = Path(sys.executable).parent
WORKER = [sys.executable, "-m", "fibreflow.engines.lammps.worker", "in.x", "log.x"]


@pytest.fixture
def env(monkeypatch):
    monkeypatch.delenv(launch.LAUNCHER_ENV, raising=False)
    monkeypatch.delenv(launch.LAMMPS_ENV, raising=False)
    return monkeypatch


def test_one_rank_needs_no_launcher_and_several_get_the_wheels_mpiexec_by_default(env):
    assert worker_command("in.x", "log.x", 1) == WORKER
    assert worker_command("in.x", "log.x", 3) == [str(BIN / "mpiexec"), "-n", "3"] + WORKER
    assert launch.describe(3) == "the mpich wheel's mpiexec; the PyPI lammps wheel"


def test_srun_and_a_sites_command_put_the_ranks_where_they_say(env, tmp_path):
    fake = tmp_path / "srun"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    env.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    env.setenv(launch.LAUNCHER_ENV, "srun")
    assert worker_command("in.x", "log.x", 4) == ["srun", "--mpi=pmi2", "--kill-on-bad-exit=1", "--cpu-bind=cores",
                                                  "-n", "4"] + WORKER
    assert launch.stop_signal(4) == signal.SIGTERM and launch.stop_signal(1) == signal.SIGINT
    env.setenv(launch.LAUNCHER_ENV, f"{BIN / 'mpiexec'} -np {{n}} -bind-to core")
    assert worker_command("in.x", "log.x", 2) == [str(BIN / "mpiexec"), "-np", "2", "-bind-to", "core"] + WORKER
    assert launch.stop_signal(2) == signal.SIGINT
    assert launch.describe(2) == f"{BIN / 'mpiexec'} -np 2 -bind-to core; the PyPI lammps wheel"


@pytest.mark.parametrize("var,value,said", [
    (launch.LAUNCHER_ENV, "mpirun -np 2", "a command with {n}"),
    (launch.LAUNCHER_ENV, "no-such-launcher -n {n}", "'no-such-launcher' is not on PATH"),
    (launch.LAMMPS_ENV, "conda", "allowed: 'wheel'"),
])
def test_a_launcher_setting_that_cannot_start_the_ranks_is_refused_before_anything_is_written(env, tmp_path, var,
                                                                                             value, said):
    env.setenv(var, value)
    with pytest.raises(FibreflowError) as e:
        run_scene(pour_scene(count=4), tmp_path / "run", ranks=2)
    assert var in str(e.value) and said in str(e.value)
    assert not (tmp_path / "run").exists()


def test_a_site_lammps_on_several_ranks_asks_for_the_sites_launcher(env, tmp_path):
    env.setenv(launch.LAMMPS_ENV, "site")
    with pytest.raises(FibreflowError, match=f"needs the site's launcher: set {launch.LAUNCHER_ENV}"):
        run_scene(pour_scene(count=4), tmp_path / "run", ranks=2)
    assert launch.describe(1) == "one process; a site lammps module"


@pytest.mark.mpi
def test_a_sites_launcher_command_runs_the_same_pour_as_the_default(env, tmp_path):
    """The same two-rank pour through the default launcher and through a launcher command (here the
    same mpiexec, given as a site's would be): the same bed to the bit, and summary.json says which."""
    raw = pour_scene(count=20).to_dict()
    raw["run"].update(max_time=0.3, allow_partial_fill=True)
    s = resolve(raw)
    a = run_scene(s, tmp_path / "default", ranks=2)
    env.setenv(launch.LAUNCHER_ENV, f"{BIN / 'mpiexec'} -n {{n}}")
    b = run_scene(s, tmp_path / "site", ranks=2)
    assert a["status"] == b["status"] == "max_time" and a["steps"] == b["steps"]
    assert a["launcher"].startswith("the mpich wheel's mpiexec") and b["launcher"].startswith(f"{BIN / 'mpiexec'} -n 2")
    fa, fb = (read_frame(tmp_path / d / "final.dump")[1] for d in ("default", "site"))
    assert np.array_equal(fa, fb)


def _script(tmp_path, body, out="out", **opts):
    from fibreflow.studies.pool import emit_slurm

    sw = load_sweep(sweep_file(tmp_path, body))
    return emit_slurm(sw, tmp_path / out, **opts)


def test_the_array_script_asks_for_tasks_for_ranks_cpus_for_threads_and_the_sites_options(tmp_path):
    lam = _script(tmp_path, 'seeds = [1, 2]\nengines = ["lammps"]\n', ranks=4, hours=2.0, partition="short",
                  account="proj7", max_running=5, stop_before_s=300).read_text()
    for line in ("--array=0-1%5", "--ntasks=4", "--cpus-per-task=1", "--time=02:00:00", "--requeue",
                 "--signal=B:USR1@300", "--open-mode=append", "--partition=short", "--account=proj7"):
        assert f"#SBATCH {line}\n" in lam, line
    assert "export FIBREFLOW_MPI_LAUNCHER=${FIBREFLOW_MPI_LAUNCHER:-srun}" in lam and "--nodes" not in lam
    ref = _script(tmp_path, 'seeds = [1]\n', "ref", ranks=2, hours=1.0).read_text()
    assert "#SBATCH --ntasks=1\n" in ref and "#SBATCH --cpus-per-task=2\n" in ref and "--array=0-0\n" in ref
    assert "FIBREFLOW_MPI_LAUNCHER" not in ref and "--partition" not in ref and "--account" not in ref
    assert "#SBATCH --signal=B:USR1@900\n" not in ref and "#SBATCH --signal=B:USR1@120\n" in ref
    both = _script(tmp_path, 'seeds = [1]\nengines = ["lammps", "reference"]\n', "both", ranks=2, hours=1.0).read_text()
    assert "#SBATCH --ntasks=2\n#SBATCH --nodes=1\n#SBATCH --cpus-per-task=1\n" in both
    short = _script(tmp_path, 'seeds = [1]\n', "short", hours=0.1).read_text()
    assert "#SBATCH --signal=B:USR1@90\n" in short  # a quarter of a 6-minute limit
    for text in (lam, ref, both):
        p = tmp_path / "x.sh"
        p.write_text(text)
        assert subprocess.run(["bash", "-n", str(p)]).returncode == 0


def test_a_stop_before_longer_than_half_the_limit_is_refused(tmp_path):
    from fibreflow.studies.sweep import SweepError

    with pytest.raises(SweepError, match="at most half the time limit per task"):
        _script(tmp_path, 'seeds = [1]\n', hours=0.05, stop_before_s=100)


def test_the_scripts_signal_stops_the_run_at_a_checkpoint_requeues_the_task_and_the_next_sitting_finishes(tmp_path):
    """The array script as Slurm would run it (its variables set, scontrol a stand-in that records
    what it was asked): SIGUSR1 stops the run, which keeps its checkpoint, and requeues this task;
    the script run again (the requeued task) resumes the run from that checkpoint and finishes it."""
    # never at rest (the bounds out of reach): the run goes to max_time, so the signal finds it running
    path = _script(tmp_path, 'seeds = [1]\n[set]\n"run.checkpoint_interval" = 0.02\n"run.max_time" = 8.0\n'
                             '"settle.ke_per_fibre" = 1e-30\n"settle.max_speed" = 1e-30\n"settle.quiet_ke_per_fibre" = 0.0\n',
                   hours=1.0)
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    (bin_ / "scontrol").write_text(f"#!/bin/sh\necho \"$@\" >> {tmp_path / 'scontrol.log'}\n")
    (bin_ / "scontrol").chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_}{os.pathsep}{os.environ['PATH']}", SLURM_ARRAY_TASK_ID="0",
               SLURM_ARRAY_JOB_ID="41", SLURM_RESTART_COUNT="0")
    run_dir = tmp_path / "out" / "sw" / "base_s1"
    first = subprocess.Popen(["bash", str(path)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (run_dir / "checkpoint.json").exists():
        time.sleep(0.2)
    assert (run_dir / "checkpoint.json").exists(), "no checkpoint within 120 s"
    first.send_signal(signal.SIGUSR1)
    said = first.communicate(timeout=120)[0]
    assert first.returncode == 0, said
    assert "time limit near" in said and "interrupted; resume with" in said
    assert (tmp_path / "scontrol.log").read_text() == "requeue 41_0\n"
    assert not (run_dir / "summary.json").exists() or json.loads((run_dir / "summary.json").read_text())["status"] \
        not in ("settled", "max_time")
    # the newest checkpoint (a stop inside a rotation leaves the one before it named)
    ck = json.loads(next(p for p in (run_dir / "checkpoint.json", run_dir / "checkpoint.prev.json") if p.exists())
                    .read_text())
    again = subprocess.run(["bash", str(path)], env=dict(env, SLURM_RESTART_COUNT="1"), capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["status"] == "max_time" and s["resumed_from_step"] == ck["step"] and s["sittings"] == 2
    assert (tmp_path / "scontrol.log").read_text() == "requeue 41_0\n"  # the finishing sitting did not requeue


@pytest.mark.mpi
def test_a_killed_two_rank_worker_leaves_no_shared_memory_behind(tmp_path):
    """MPICH names a shared-memory segment per node in /dev/shm and removes it only at MPI_Finalize:
    every killed rank (Ctrl-C, a requeue, a timeout) used to leak 1 MB until the node rebooted, and a
    requeued Slurm task (the same job and step id, so the same name) then failed in MPI_Init on the
    stale segment. The names are removed as soon as LAMMPS has started (lib.unlink_mpi_shm)."""
    from fibreflow.engines.lammps.runner import RANKS_ENV

    shm = Path("/dev/shm")
    if not shm.is_dir():
        pytest.skip("no /dev/shm here")
    (tmp_path / "in.long").write_text(
        "units si\nregion b block 0 1 0 1 0 1\ncreate_box 1 b\ncreate_atoms 1 random 500 7 NULL\nmass 1 1.0\n"
        "pair_style zero 0.1\npair_coeff * *\nvelocity all create 1e-20 3\nfix f all nve\nthermo_modify flush yes\n"
        "run 100000000\n")
    before = set(shm.glob("mpich_shm_*"))
    p = subprocess.Popen(worker_command("in.long", "log.long", 2), cwd=tmp_path, env=dict(os.environ, **{RANKS_ENV: "2"}),
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and "Step" not in ((tmp_path / "log.long").read_text()
                                                    if (tmp_path / "log.long").exists() else ""):
        time.sleep(0.2)
    assert p.poll() is None, "the worker ended before it was killed"
    os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    time.sleep(0.5)
    left = set(shm.glob("mpich_shm_*")) - before
    assert not left, f"left in /dev/shm: {sorted(map(str, left))}"


def test_a_site_lammps_that_cannot_load_is_refused_before_anything_is_written(tmp_path):
    """FIBREFLOW_LAMMPS=site where no site build is on the library path (the PyPI wheel's lammps
    module alone, without its libmpi preloaded): one line naming the variable and what to do, exit
    2, no run directory (in a fresh process: this one has MPI loaded already)."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", launch.LAUNCHER_ENV)}
    env[launch.LAMMPS_ENV] = "site"
    scene = tmp_path / "s.toml"
    scene.write_text(pour_scene(count=4).to_toml())
    r = subprocess.run([sys.executable, "-m", "fibreflow", "run", str(scene), "--out", str(tmp_path / "run")],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert f"{launch.LAMMPS_ENV}=site: the lammps module cannot be loaded" in r.stderr
    assert not (tmp_path / "run").exists()
