"""Sweeps (fibreflow.studies.sweep, pool): expansion of a sweep file and its errors, subsets,
the order of runs, a small sweep run on the local pool (finished runs skipped, a failed one
recorded without stopping the others), runs in use elsewhere, stops and resumes, the Slurm array."""
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from fibreflow.studies.sweep import SweepError, ci95_half, load_sweep, subset

from .conftest import SWEEP_BASE as BASE, sweep_file

ROOT = Path(__file__).resolve().parents[1]


SHIPPED = sorted((__import__("pathlib").Path(__file__).parents[1] / "runs" / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_sweep_file_expands(path):
    """Each sweep file in runs/sweeps/ loads, every run's scene resolves, and the run directories'
    names are distinct: a study shipped is a study that runs."""
    sw = load_sweep(path)
    assert sw.runs and sw.name == path.stem
    names = [r.dirname for r in sw.runs]
    assert len(set(names)) == len(names)


def _first_checkpoint(out: Path, proc=None, pool_log: Path | None = None) -> Path:
    """The sweep's first run directory, once its first checkpoint is written. The run may start
    late: once, in CI's second pass, it began 2 min after the sweep (a cold numba cache compiles for
    about 40 s on an idle core). A pool that ends first, or a wait that runs out, fails with what the
    pool and the run printed."""
    import time

    first = out / "sw" / "base_s1"
    deadline = time.time() + 300
    while time.time() < deadline and not (first / "checkpoint.json").exists():
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.05)
    if not (first / "checkpoint.json").exists():
        said = [f"pool exit: {None if proc is None else proc.poll()}"]
        if pool_log is not None and pool_log.exists():
            said.append("pool printed:\n" + pool_log.read_text()[-3000:])
        said.append(f"{first}: {sorted(p.name for p in first.iterdir()) if first.is_dir() else 'absent'}")
        if (first / "run.out").exists():
            said.append("run.out:\n" + (first / "run.out").read_text()[-3000:])
        raise AssertionError("the first run wrote no checkpoint\n" + "\n".join(said))
    return first


def test_grid_zip_cases_and_seeds_expand_with_readable_names(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[grid]\n"contact.friction" = [0.1, 0.3]\n'
                                         '[zip]\n"fibre.aspect_ratio" = [10.0, 12.0]\n"pour.count" = [6, 5]\n'
                                         '[[case]]\nlabel = "rigid"\n"fibre.model" = "rigid"\n[[case]]\nlabel = "flex"\n'))
    assert len(sw.runs) == 2 * 2 * 2 * 2 and len(sw.cases) == 8
    r = sw.runs[0]
    assert r.dirname == "rigid-aspect_ratio10_count6_friction0.1_s1" and r.scene["fibre"]["model"] == "rigid"
    assert {(x.scene["fibre"]["aspect_ratio"], x.scene["pour"]["count"]) for x in sw.runs} == {(10.0, 6), (12.0, 5)}
    # paired: every case has the same seeds
    assert all(sorted(x.seed for x in sw.runs if x.case == c) == [1, 2] for c in sw.cases)


def test_a_case_that_names_its_engine_runs_on_it_alone(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "base"\n'
                                         '[[case]]\nlabel = "beam"\nengine = "lammps"\n"fibre.flex_mode" = "beam"\n'))
    assert sw.engines == ["reference", "lammps"]
    assert sw.case_engines == [("base", "reference"), ("beam", "lammps")]
    assert [r.dirname for r in sw.runs] == ["base_reference_s1", "base_reference_s2", "beam_lammps_s1", "beam_lammps_s2"]
    assert all(r.scene["fibre"]["flex_mode"] == "beam" for r in sw.runs if r.case == "beam")
    with pytest.raises(SweepError, match="engine = 'gromacs'"):
        load_sweep(sweep_file(tmp_path, '[[case]]\nlabel = "x"\nengine = "gromacs"\n'))


def test_a_subset_of_engines_and_seeds_keeps_the_directory_names(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\nengines = ["reference", "lammps"]\n'
                                         '[grid]\n"contact.friction" = [0.1, 0.3]\n'))
    part = subset(sw, ["reference"], [1, 3])
    assert [(r.engine, r.seed) for r in part.runs] == [("reference", 1), ("reference", 3)] * 2
    # the same directories as the whole sweep's, so the rest can be run into it later
    assert {r.dirname for r in part.runs} <= {r.dirname for r in sw.runs}
    assert all(r.dirname.endswith(f"_reference_s{r.seed}") for r in part.runs)
    assert len(subset(sw).runs) == len(sw.runs) == 12
    with pytest.raises(SweepError, match=r"--seeds 4: allowed: the sweep's seeds \(1, 2, 3\)"):
        subset(sw, None, [4])


def test_a_subset_of_cases_keeps_the_directory_names_and_refuses_an_unknown_label(tmp_path):
    """`--case LABEL`: a case added to a study later runs alone, into the same directories."""
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "finest"\n[[case]]\nlabel = "rigid coarse"\n'
                                         '"fibre.model" = "rigid"\n[[case]]\nlabel = "other"\n'))
    part = subset(sw, None, None, ["rigid coarse"])
    assert [(r.case, r.seed) for r in part.runs] == [("rigid coarse", 1), ("rigid coarse", 2)]
    assert {r.dirname for r in part.runs} <= {r.dirname for r in sw.runs}
    assert [r.seed for r in subset(sw, None, [2], ["finest", "other"]).runs] == [2, 2]
    with pytest.raises(SweepError, match=r"--case 'rigid': allowed: the sweep's case labels \(finest, rigid coarse, other\)"):
        subset(sw, None, None, ["rigid"])


def test_runs_go_seed_by_seed_and_the_costliest_first_within_a_seed(tmp_path):
    """Every case's first seed before any second seed; within a seed the run of more fibres first (a
    sweep spread over several sessions should start its long runs while the machine is there)."""
    from fibreflow.studies.pool import run_cost_s, run_order

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[zip]\n"pour.count" = [5, 9]\n'))
    order = [(r.seed, r.scene["pour"]["count"]) for r, _ in run_order(sw, [(r, None) for r in sw.runs])]
    assert order == [(1, 9), (1, 5), (2, 9), (2, 5)]
    costs = {r.scene["pour"]["count"]: run_cost_s(r) for r in sw.runs}
    assert costs[9] == pytest.approx(costs[5] * 9 / 5)
    # a run under way (its checkpoint there) goes before all of them: it holds work done
    from fibreflow import rundir as rd
    from fibreflow.studies.pool import prepare

    todo = prepare(sw, tmp_path / "out")
    started = next(d for r, d in todo if r.seed == 2 and r.scene["pour"]["count"] == 5)
    (started / rd.CHECKPOINT).write_text("{}")
    order = [(r.seed, r.scene["pour"]["count"]) for r, _ in run_order(sw, todo)]
    assert order == [(2, 5), (1, 9), (1, 5), (2, 9)]


@pytest.mark.parametrize("body,fragment", [
    ('seeds = [1, 1]\n', "a seed is repeated"),
    ('[grid]\n"fibre.colour" = [1]\n', "'fibre.colour' is not a scene key"),
    ('[grid]\n"fibre.n_elem" = [4]\n', "fibre.n_elem = 4"),
    ('[zip]\n"fibre.n_elem" = [3, 5]\n"pour.count" = [6]\n', "lengths [1, 2]"),
    ('engines = ["gromacs"]\n', "engines = ['gromacs']"),
    ('speed = 3\n', "'speed' is not a sweep key"),
])
def test_a_bad_sweep_file_names_the_key(tmp_path, body, fragment):
    with pytest.raises(SweepError) as e:
        load_sweep(sweep_file(tmp_path, body))
    assert fragment in str(e.value), str(e.value)


def test_a_small_sweep_runs_skips_what_is_done_records_a_failure_and_collects(tmp_path):
    p = sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "ok"\n[[case]]\nlabel = "stops"\n'
                             '"run.max_overlap" = 0.0001\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    r = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "out"), "--jobs", "2"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 1 and "2 done, 2 failed" in r.stdout, r.stdout + r.stderr
    again = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "out")], capture_output=True, text=True,
                           timeout=600)
    assert "4 already finished or failed, 0 to run" in again.stdout
    d = tmp_path / "out" / "sw"
    assert json.loads((d / "stops_s1" / "summary.json").read_text())["reason"].startswith("overlap")
    kept = tmp_path / "kept"
    assert subprocess.run(cli + ["collect", str(d), "--keep", str(kept)], capture_output=True, text=True).returncode == 0
    # what a reader needs, small: the sweep, the CSVs, each run's scene and summary, no dumps
    assert {p.name for p in kept.iterdir()} >= {"sweep.toml", "base_scene.toml", "runs.csv", "cases.csv", "ok_s1"}
    assert {p.name for p in (kept / "ok_s1").iterdir()} == {"scene.toml", "summary.json", "orientation.csv"}
    # the kept histogram is the run's own, and it is what a later compare draws from
    from fibreflow.studies.collect import read_histogram
    import h5py
    import numpy as np
    with h5py.File(d / "ok_s1" / "results.h5") as h5:
        edges, dens = h5["orientation/hist_edges_deg"][()], h5["orientation/hist_density"][()]
    k_edges, k_dens = read_histogram(kept / "ok_s1")
    assert np.allclose(k_edges, edges, rtol=1e-6) and np.allclose(k_dens, dens, rtol=1e-7) and dens.sum() > 0
    cases = {c["case"]: c for c in csv.DictReader(open(d / "cases.csv"))}
    runs = [x for x in csv.DictReader(open(d / "runs.csv")) if x["case"] == "ok"]
    vf = [float(x["vf_sensor"]) for x in runs]
    assert cases["ok"]["settled"] == "2" and cases["stops"]["failed"] == "2"
    assert float(cases["ok"]["vf_sensor"]) == pytest.approx(sum(vf) / 2)
    r = subprocess.run(cli + ["compare", str(d)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    report = (d / "report.md").read_text()
    # the base scene is Table 3's lambda = 10 with 3 elements: the paper's 0.525, theory 2 ln 10 / 10
    row = next(l for l in report.splitlines() if l.startswith("| ok |"))
    assert f"| {sum(vf) / 2:.3f} ± " in row and "| 0.525 | table4 |" in row and "| 0.461 |" in row
    assert (d / "packing_vs_aspect_ratio.png").exists() and "whole bed packs looser" in report
    # the two [[case]]s are neighbours; the failed one has no seed to pair
    assert "| reference | ok | run.max_overlap (base) -> 0.0001 | 0 | - | - | - |" in report
    # on another machine (runs/out is not tracked): the kept runs copied back are done, not run again,
    # and the sweep collects and compares to the same table from them
    import shutil
    shutil.copytree(kept, tmp_path / "elsewhere" / "sw")
    again = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "elsewhere")], capture_output=True,
                           text=True, timeout=600)
    assert "4 already finished or failed, 0 to run" in again.stdout, again.stdout + again.stderr
    e = tmp_path / "elsewhere" / "sw"
    assert subprocess.run(cli + ["compare", str(e)], capture_output=True, text=True).returncode == 0
    assert next(l for l in (e / "report.md").read_text().splitlines() if l.startswith("| ok |")) == row
    assert next(csv.DictReader(open(e / "cases.csv")))["vf_sensor"] == next(csv.DictReader(open(d / "cases.csv")))["vf_sensor"]


def test_a_run_in_use_by_another_sweep_is_left_to_it_and_the_others_run(tmp_path):
    """Two sweeps over one directory (a second terminal, a requeued array task): a run the other
    holds is not started a second time; the pool says so and runs the rest."""
    from fibreflow import rundir as rd
    from fibreflow.studies.pool import prepare, run_dir, run_pool, state_of

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n'))
    out, lines = tmp_path / "out", []
    prepare(sw, out)
    held = run_dir(out, sw, sw.runs[0])
    with rd.Held(held):
        counts = run_pool(sw, out, jobs=1, log=lines.append)
    assert any(f"{held.name}: in use by another fibreflow run (pid " in x for x in lines), lines
    assert state_of(held) == "new" and state_of(run_dir(out, sw, sw.runs[1])) == "done"
    assert counts == {"new": 1, "done": 1}


def test_the_confidence_interval_of_known_values():
    # mean of 1, 2, 3: sd 1, t(0.975, 2) = 4.303
    assert ci95_half([1.0, 2.0, 3.0]) == pytest.approx(4.302653 / math.sqrt(3), rel=1e-6)
    assert math.isnan(ci95_half([1.0]))


def test_the_slurm_array_runs_each_directory_once(tmp_path):
    from fibreflow.studies.pool import emit_slurm

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n'))
    path = emit_slurm(sw, tmp_path / "out", ranks=2, mem_mb=1000)
    text = path.read_text()
    assert "#SBATCH --array=0-2" in text and "#SBATCH --cpus-per-task=2" in text and "--mem=1000M" in text
    listed = (path.parent / "runs.list").read_text().split()
    assert len(listed) == 3 and all((tmp_path / "out" / "sw" / f"base_s{i}").resolve().as_posix() == listed[i - 1]
                                    for i in (1, 2, 3))
    assert subprocess.run(["bash", "-n", str(path)]).returncode == 0


@pytest.mark.slurm
def test_a_sweep_runs_as_a_slurm_job_array(tmp_path):
    """Against a real Slurm (tools/slurm_local.sh starts a one-node one): the emitted array is
    submitted, every task runs its directory, and the result collects as a local sweep does."""
    import shutil
    import time

    if not shutil.which("sbatch"):
        pytest.skip("no Slurm here: tools/slurm_local.sh installs and starts a one-node one")
    p = sweep_file(tmp_path, 'seeds = [1, 2]\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    r = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "out"), "--emit", "slurm", "--hours", "0.2"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    script = tmp_path / "out" / "sw" / "slurm_array.sh"
    job = subprocess.run(["sbatch", "--parsable", str(script)], capture_output=True, text=True, check=True).stdout.strip()
    deadline = time.time() + 900
    while time.time() < deadline and subprocess.run(["squeue", "-h", "-j", job.split(";")[0]], capture_output=True,
                                                    text=True).stdout.strip():
        time.sleep(2)
    d = tmp_path / "out" / "sw"
    logs = "".join(f.read_text() for f in d.glob("slurm-*.out"))
    for s in (1, 2):
        summary = json.loads((d / f"base_s{s}" / "summary.json").read_text())
        assert summary["status"] in ("settled", "max_time"), logs
    kept = tmp_path / "kept"
    assert subprocess.run(cli + ["collect", str(d), "--keep", str(kept)], capture_output=True, text=True).returncode == 0
    # what a reader needs, small: the sweep, the CSVs, each run's scene and summary, no dumps
    assert {p.name for p in kept.iterdir()} >= {"sweep.toml", "base_scene.toml", "runs.csv", "cases.csv", "base_s1"}
    assert {p.name for p in (kept / "base_s1").iterdir()} == {"scene.toml", "summary.json", "orientation.csv"}
    assert len(list(csv.DictReader(open(d / "runs.csv")))) == 2


@pytest.mark.slurm
def test_a_two_task_pour_cut_by_its_time_limit_requeues_and_finishes(tmp_path):
    """Against a real Slurm with CPU binding (tools/slurm_local.sh): a LAMMPS pour on 2 ranks, its
    array task asking for 2 tasks and its worker started by srun on them, needs more than one
    2-minute sitting (8 s simulated). Signalled before the limit, the script stops the run at its last checkpoint
    and requeues the task; the requeued task resumes it, until it finishes. The bed is then the
    same to the bit as an uninterrupted 2-rank run's through the wheel's mpiexec (the ranks'
    domains are the same, and a resume repeats the run's steps exactly: docs/model.md)."""
    import shutil
    import time

    from fibreflow.run import run_scene

    if not shutil.which("sbatch"):
        pytest.skip("no Slurm here: tools/slurm_local.sh installs and starts a one-node one")
    p = tmp_path / "s.toml"
    p.write_text(f'name = "sw"\nbase = "{ROOT / "runs" / "pour_small.toml"}"\nseeds = [1]\n[set]\n'
                 '"pour.count" = 150\n"run.max_time" = 8.0\n"run.checkpoint_interval" = 0.05\n'
                 # never at rest (its bounds out of reach): the run goes on to max_time, several sittings
                 '"settle.ke_per_fibre" = 1e-30\n"settle.max_speed" = 1e-30\n"settle.quiet_ke_per_fibre" = 0.0\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    r = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "out"), "--emit", "slurm", "--np", "2",
                              "--hours", "0.034", "--stop-before", "30"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    d = tmp_path / "out" / "sw"
    script = (d / "slurm_array.sh").read_text()
    assert "#SBATCH --ntasks=2\n" in script and "#SBATCH --time=00:02:00\n" in script
    job = subprocess.run(["sbatch", "--parsable", str(d / "slurm_array.sh")], capture_output=True, text=True,
                         check=True).stdout.strip().split(";")[0]
    deadline = time.time() + 3000  # sittings of 30-90 s, each requeue waiting about 2 minutes
    while time.time() < deadline and subprocess.run(["squeue", "-h", "-j", job], capture_output=True,
                                                    text=True).stdout.strip():
        time.sleep(5)
    logs = "".join(f.read_text() for f in d.glob("slurm-*.out"))
    assert "the task is requeued" in logs and "(restart 1)" in logs, logs
    s = json.loads((d / "base_s1" / "summary.json").read_text())
    assert s["status"] == "max_time" and s["fibres_released"] == 150, logs
    assert s["sittings"] >= 2 and s["launcher"].startswith("srun --mpi=pmi2"), s["launcher"]
    plain = run_scene(load_sweep(p).runs[0].scene, tmp_path / "plain", ranks=2)
    assert plain["status"] == "max_time" and plain["steps"] == s["steps"]
    assert (d / "base_s1" / "final.dump").read_bytes() == (tmp_path / "plain" / "final.dump").read_bytes()


def test_a_sweep_started_in_the_background_still_stops_its_runs_at_a_checkpoint(tmp_path):
    """`fibreflow sweep ... &` starts with SIGINT ignored, and its runs would inherit that: told to
    stop, they would run on until killed a minute later. fibreflow restores SIGINT's handling, so
    the run stops at once and says how to resume."""
    import signal
    import time

    p = sweep_file(tmp_path, 'seeds = [1]\n[set]\n"run.checkpoint_interval" = 0.02\n"run.max_time" = 60.0\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "fibreflow.cli", "sweep", str(p), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    first = _first_checkpoint(out, proc)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=90) == 130
    # the run itself said it was interrupted: it handled its SIGINT (a run killed after the minute
    # prints nothing), so no wall time need be asserted
    assert "interrupted; resume with" in (first / "run.out").read_text()


def test_the_resume_line_repeats_the_runs_workers_and_cores_chosen():
    """An interrupted sweep says how to go on: the same engines, seeds, workers and cores (a bare
    `fibreflow sweep FILE` would run other runs, with other resources)."""
    from fibreflow.cli import _sweep_command, build_parser

    a = build_parser().parse_args(["sweep", "runs/sweeps/table4.toml", "--engine", "lammps", "--seeds", "1,2,3",
                                   "--jobs", "2", "--out", "/tmp/x"])
    assert _sweep_command(a) == "fibreflow sweep runs/sweeps/table4.toml --out /tmp/x --engine lammps --seeds 1,2,3 --jobs 2"
    a = build_parser().parse_args(["sweep", "s.toml", "--np", "2"])
    assert _sweep_command(a) == "fibreflow sweep s.toml --np 2"


def test_a_killed_sweep_stops_its_runs_at_a_checkpoint_and_resumes(tmp_path):
    """kill (SIGTERM) of `fibreflow sweep`: no new run starts, the running one is stopped (its own
    session, so it must be told) and keeps its checkpoint, nothing is left running; the sweep run
    again finishes every run."""
    import signal
    import time

    p = sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[set]\n"run.checkpoint_interval" = 0.02\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    out = tmp_path / "out"
    proc = subprocess.Popen(cli + ["sweep", str(p), "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    first = _first_checkpoint(out, proc)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=90)[1]
    # the interrupt's code and a line saying how to resume, not a traceback
    assert proc.returncode == 130 and "resumes the sweep" in err and "Traceback" not in err, err
    left = subprocess.run(["pgrep", "-f", f"fibreflow.cli run {out}"], capture_output=True, text=True).stdout
    assert not left.strip(), f"runs left running: {left}"
    from fibreflow.studies.pool import state_of

    assert state_of(first) in ("started", "done")
    assert state_of(out / "sw" / "base_s3") == "new" or not (out / "sw" / "base_s3" / "checkpoint.json").exists()
    again = subprocess.run(cli + ["sweep", str(p), "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "runs: 3 done" in again.stdout, again.stdout + again.stderr


def test_a_sweep_killed_outright_takes_its_runs_with_it_and_goes_on(tmp_path):
    """SIGKILL of the pool alone (no chance to stop its runs): each run, in a session of its own,
    still ends (SIGTERM from the kernel when its parent dies: fibreflow.lifetime) with its checkpoint,
    holding nothing, ready to go on."""
    import time

    from fibreflow import rundir as rd
    from fibreflow.studies.pool import state_of

    # runs that cannot come to rest before a minute of simulated time: an orphan would hold its
    # directory long after the pool was killed
    p = sweep_file(tmp_path, 'seeds = [1, 2]\n[set]\n"run.checkpoint_interval" = 0.02\n"run.max_time" = 60.0\n'
                             '"settle.hold_time" = 50.0\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    out = tmp_path / "out"
    log = tmp_path / "pool.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen(cli + ["sweep", str(p), "--out", str(out)], stdout=fh, stderr=subprocess.STDOUT)
    first = _first_checkpoint(out, proc, log)
    proc.kill()
    proc.wait()
    deadline = time.time() + 20
    while time.time() < deadline and rd.in_use(first):
        time.sleep(0.1)
    assert not rd.in_use(first), "the run went on as an orphan after its pool was killed"
    assert state_of(first) == "started"  # stopped at a checkpoint, not finished by an orphan


def test_a_sweep_that_leaves_runs_unfinished_does_not_exit_0(tmp_path, capsys):
    """A run another fibreflow holds is left to it: the sweep says how many are not finished and how
    to go on, with exit 1, never 0."""
    from fibreflow import rundir as rd
    from fibreflow.cli import main
    from fibreflow.studies.pool import prepare, run_dir

    p = sweep_file(tmp_path, 'seeds = [1, 2]\n')
    sw, out = load_sweep(p), tmp_path / "out"
    prepare(sw, out)
    with rd.Held(run_dir(out, sw, sw.runs[0])):
        rc = main(["sweep", str(p), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and "1 run(s) not finished" in err and "the same command goes on" in err, err


def test_a_finished_pour_whose_analysis_was_killed_is_not_done(tmp_path):
    """A summary written, then the analysis killed: the pool runs it again (which only analyses)."""
    import json

    from fibreflow import rundir as rd
    from fibreflow.studies.pool import state_of

    d = tmp_path / "run"
    d.mkdir()
    (d / rd.FINAL_DUMP).write_text("")
    (d / rd.SUMMARY).write_text(json.dumps({"status": "settled", "resolved_scene": {"scene": "pour"}}))
    assert state_of(d) == "started"
    (d / rd.SUMMARY).write_text(json.dumps({"status": "settled", "resolved_scene": {"scene": "pour"}, "vf_sensor": 0.3}))
    assert state_of(d) == "done"
    (d / rd.SUMMARY).write_text(json.dumps({"status": "settled", "resolved_scene": {"scene": "bend"}}))
    assert state_of(d) == "done"


def test_kept_runs_made_before_a_scene_key_was_added_count_as_done(tmp_path):
    """A bench or sweep put back from runs/results (scene.toml and summary.json only) whose scenes were
    written before a key was added (here fibre.mode_damping, added 2026-12-23) counts as finished:
    read by this fibreflow it is the sweep's scene. One whose scene differs in a value is still refused,
    and a run under way with an older scene is claimed as before."""
    import re

    from fibreflow import rundir as rd
    from fibreflow.errors import RunFileError
    from fibreflow.studies.pool import prepare, run_dir, state_of

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[[case]]\nlabel = "a"\n'))
    out = tmp_path / "out"
    for r in sw.runs:
        d = run_dir(out, sw, r)
        d.mkdir(parents=True)
        old = re.sub(r"(?m)^mode_damping = .*\n", "", r.scene.to_toml())
        assert old != r.scene.to_toml()
        (d / rd.SCENE).write_text(old)
        if r.seed != 3:
            rd.write_json(d / rd.SUMMARY, {"status": "settled", "vf_sensor": 0.5})
        else:  # under way: a checkpoint, no summary
            rd.write_json(d / rd.CHECKPOINT, {"step": 10})
    dirs = {r.seed: run_dir(out, sw, r) for r in sw.runs}
    with pytest.raises(RunFileError, match="holds files fibreflow did not write for this scene"):
        prepare(sw, out)  # seed 3: not finished, its older scene is not taken as this one
    assert not (dirs[1] / rd.OWNER).exists()  # the finished ones were left as they are
    for name in (rd.SCENE, rd.CHECKPOINT):
        (dirs[3] / name).unlink()
    got = prepare(sw, out)
    assert [state_of(d) for _, d in got] == ["done", "done", "new"]
    text = (dirs[2] / rd.SCENE).read_text()
    (dirs[2] / rd.SCENE).write_text(text.replace("friction = 0.2\n", "friction = 0.3\n", 1))
    with pytest.raises(RunFileError, match=str(dirs[2].name)):
        prepare(sw, out)
