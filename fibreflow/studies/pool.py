"""Running a sweep on this machine: a pool of workers, each run in its own process (``fibreflow run
DIR``), finished runs skipped, interrupted ones resumed from their checkpoints, a failed run recorded
with its reason and retried only on request, never blocking the others."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

from .. import rundir as rd
from ..lifetime import child_env
from .sweep import Sweep

# measured throughput for the plan's cost estimate (benchmarks/engines.py, one core): fibre-steps
# per second of a flexible lambda = 10 chain; an upper bound, as runs end when the bed is at rest
FIBRE_STEPS_PER_S = {"lammps": 2.1e5, "reference": 1.3e6}
SWEEP_FILE = "sweep.toml"


def run_dir(out: Path, sweep: Sweep, run) -> Path:
    """Where a sweep run under ``out`` makes its run (out/NAME/case_seed)."""
    return Path(out) / sweep.name / run.dirname


def run_in(sweep_dir: Path, run) -> Path:
    """A run's directory in the sweep directory that holds it (its sweep.toml beside): a kept copy
    may be named otherwise than its sweep, and its runs are its own, not those of a directory of
    the sweep's name beside it."""
    return Path(sweep_dir) / run.dirname


def state_of(d: Path) -> str:
    """done, failed, started (a checkpoint or partial files, or a finished pour not yet analysed) or new."""
    try:
        s = rd.read_summary(d)
    except Exception:  # a summary cut short: run it again from its checkpoint
        s = None
    if s:
        if s.get("status") == "failed":
            return "failed"
        if "vf_sensor" not in s and (d / rd.FINAL_DUMP).exists() and (s.get("resolved_scene") or {}).get("scene") == "pour":
            return "started"  # the pour finished but its analysis did not (killed in it): `fibreflow run` makes it
        return "done"
    # between rotating the last checkpoint and writing the next, only the previous one is there
    return "started" if (d / rd.CHECKPOINT).exists() or (d / rd.PREV_CHECKPOINT).exists() else "new"


def run_cost_s(run) -> float:
    """Upper bound of one run's cost in core-seconds (to its max_time at the engine's measured speed)."""
    from ..plan.fibre import fibre_spec

    sc = run.scene
    n = sc["pour"]["count"] if sc.kind == "pour" else 1
    dt = sc["run"]["timestep"] if sc["run"]["timestep"] != "auto" else 5e-5
    steps = sc["run"]["max_time"] / dt if sc.kind == "pour" else 2e5
    return n * steps / FIBRE_STEPS_PER_S[run.engine] * (fibre_spec(sc).bodies_per_fibre / 3)


def estimate_s(sweep: Sweep) -> float:
    """Upper bound of the sweep's cost in core-seconds (every run to its max_time)."""
    from ..engines import engine  # noqa: F401  (engines import only when run)

    return sum(run_cost_s(r) for r in sweep.runs)


def run_order(sweep: Sweep, todo: list) -> list:
    """Runs already under way (a checkpoint in their directory) first: they finish soonest and hold
    work done. Then every case's first seed first, so that a sweep stopped half-way has seen every
    case; within a seed the costliest runs first, so that the long ones start while the machine is
    there (a sweep that goes on over several sessions loses the runs cut short at the end of each)
    and the pool's last runs are short ones."""
    def key(rd_):
        r, d = rd_
        return (d is None or state_of(d) != "started", sweep.seeds.index(r.seed), -run_cost_s(r))

    return sorted(todo, key=key)


def finished_as_is(d: Path, scene) -> bool:
    """A finished run (done or failed) whose scene, as recorded (run.json, else scene.toml: a run kept
    by ``collect --keep`` and put back), read by this fibreflow is ``scene``: a run made before a scene
    key was added differs only by that key's default, and counts as the sweep's run. (A run under way
    is claimed as before: resuming it under another scene's keys is refused.)"""
    from ..scene import SceneError, load_scene, resolve

    if not d.is_dir() or state_of(d) not in ("done", "failed"):
        return False
    try:
        if (d / rd.OWNER).is_file():
            owner = rd.read_json(d / rd.OWNER)
            stored = resolve(owner["scene"]) if isinstance(owner, dict) and isinstance(owner.get("scene"), dict) else None
        else:
            stored = load_scene(d / rd.SCENE) if (d / rd.SCENE).is_file() else None
    except (SceneError, rd.RunFileError):
        return False
    return stored is not None and stored.to_dict() == scene.to_dict()


def write_sweep_copy(sweep: Sweep, out: Path) -> Path:
    """The sweep file as run, its base scene beside it, in the sweep's directory: the directory is a
    study of its own. Returns the directory."""
    import re

    base = Path(out) / sweep.name
    base.mkdir(parents=True, exist_ok=True)
    text = re.sub(r'(?m)^base\s*=.*$', 'base = "base_scene.toml"', Path(sweep.path).read_text())
    rd.atomic_write(base / SWEEP_FILE, text)
    shutil.copyfile(sweep.base, base / "base_scene.toml")
    return base


def prepare(sweep: Sweep, out: Path) -> list[tuple[object, Path]]:
    """Each run's directory with its resolved scene (a directory already holding another scene is
    refused by ``fibreflow run``, which names it). Every directory is checked before anything is
    written: a sweep refused for one of its runs leaves the sweep directory as it was."""
    def prepared_never_run(d: Path) -> bool:  # before run.json: prepared anew
        return d.exists() and not (d / rd.OWNER).exists() and state_of(d) == "new"

    for r in sweep.runs:
        d = run_dir(out, sweep, r)
        if not finished_as_is(d, r.scene) and not prepared_never_run(d):
            rd.claim(d, r.scene, check_only=True)
    write_sweep_copy(sweep, out)
    dirs = []
    for r in sweep.runs:
        d = run_dir(out, sweep, r)
        if finished_as_is(d, r.scene):  # nothing will be written there: not claimed anew
            dirs.append((r, d))
            continue
        if prepared_never_run(d):
            (d / rd.SCENE).unlink(missing_ok=True)
        held = rd.claim(d, r.scene)  # refuses a directory holding another scene's run, naming it
        if held == "new" or not (d / rd.SCENE).exists():
            rd.atomic_write(d / rd.SCENE, r.scene.to_toml())
        dirs.append((r, d))
    return dirs


def run_pool(sweep: Sweep, out: Path, jobs: int = 1, ranks: int = 1, retry_failed: bool = False,
             log=print) -> dict:
    """Run every run of the sweep that is not done; returns {state: count} at the end."""
    todo = [(r, d) for r, d in prepare(sweep, out)
            if state_of(d) in ("new", "started") or (retry_failed and state_of(d) == "failed")]
    todo = run_order(sweep, todo)
    done0 = len(sweep.runs) - len(todo)
    log(f"sweep {sweep.name}: {len(sweep.runs)} runs, {done0} already finished or failed, {len(todo)} to run "
        f"on {jobs} worker(s) of {ranks} rank(s)")
    procs: dict = {}
    stopping = threading.Event()

    def one(r, d):
        if stopping.is_set():  # interrupted before this run started
            return r, d, None
        who = rd.in_use(d)
        if who:  # another sweep or a hand runs it now: left to that one (its own run would refuse)
            log(f"{d.name}: in use by another fibreflow run ({who}); left to it")
            return r, d, "in use"
        cmd = [sys.executable, "-m", "fibreflow.cli", "run", str(d), "--np", str(ranks)]
        if retry_failed and state_of(d) == "failed":
            cmd.append("--force")
        with open(d / "run.out", "a") as fh:
            # its own session (Ctrl-C reaches the pool, which stops each run at a checkpoint), and
            # ending with the pool should the pool itself be killed outright (fibreflow.lifetime)
            p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True,
                                 env=child_env())
            procs[d] = p
            rc = p.wait()
        procs.pop(d, None)
        return r, d, rc

    def _terminate(signum, frame):  # kill (SIGTERM) as Ctrl-C: the runs stop at a checkpoint, not orphaned
        raise KeyboardInterrupt

    try:
        old_term = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # not the main thread: leave SIGTERM as it is
        old_term = None
    t0 = time.monotonic()
    finished = 0
    ex = ThreadPoolExecutor(max_workers=jobs)
    try:
        futs = {ex.submit(one, r, d) for r, d in todo}
        while futs:
            ready, futs = wait(futs, return_when=FIRST_COMPLETED)
            for f in ready:
                r, d, rc = f.result()
                finished += 1
                el = time.monotonic() - t0
                eta = el / finished * (len(todo) - finished)
                log(f"[{finished}/{len(todo)}] {d.name}: {state_of(d)} (exit {rc}); {el:.0f} s so far, "
                    f"about {eta:.0f} s left")
    except KeyboardInterrupt:
        # no new run starts; each running one gets SIGINT (its own session: the terminal's does not
        # reach it), writes its checkpoint and exits; one that does not within a minute is killed
        stopping.set()
        ex.shutdown(wait=False, cancel_futures=True)
        deadline, sent = time.monotonic() + 60.0, set()
        while procs and time.monotonic() < deadline:
            for d, p in list(procs.items()):
                if d not in sent:  # once: a second SIGINT would cut its checkpoint short
                    sent.add(d)
                    try:
                        os.killpg(p.pid, signal.SIGINT)
                    except ProcessLookupError:
                        pass
            time.sleep(0.2)
        for p in list(procs.values()):
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        raise
    finally:
        ex.shutdown(wait=True)
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    counts: dict = {}
    for r in sweep.runs:
        s = state_of(run_dir(out, sweep, r))
        counts[s] = counts.get(s, 0) + 1
    return counts


def emit_slurm(sweep: Sweep, out: Path, ranks: int = 1, mem_mb: int = 2048, hours: float | None = None,
               partition: str | None = None, account: str | None = None, max_running: int | None = None,
               stop_before_s: int | None = None) -> Path:
    """A Slurm job-array script for the sweep (templates/slurm_array.sh.j2) in its directory, with the
    list of run directories it takes one by one; the time limit per task is the plan's upper bound
    for the costliest run (or ``hours``). A LAMMPS run on ``ranks`` ranks asks for that many tasks
    (on any nodes; its worker is started by srun), a reference run for one task of ``ranks`` CPUs (its
    threads); a sweep of both engines for ``ranks`` tasks on one node, which serves either. Slurm
    signals the script ``stop_before_s`` before the limit (default: 120 s, at most a quarter of
    the limit): the run stops at its last checkpoint and the task is requeued to resume from it.
    ``max_running`` caps the array's tasks running at once."""
    import sys

    from .. import __version__
    from ..render import environment

    worst = max(run_cost_s(r) for r in sweep.runs) / ranks
    limit = hours * 3600 if hours else max(600.0, 1.5 * worst)
    h, rem = divmod(int(limit), 3600)
    stop = stop_before_s if stop_before_s is not None else int(min(120.0, limit / 4))
    if stop > limit / 2:  # before any directory is prepared
        from .sweep import SweepError

        raise SweepError(f"--stop-before = {stop}: allowed: at most half the time limit per task ({int(limit)} s); "
                         "a longer limit (--hours) or a shorter stop")
    engines = {r.engine for r in sweep.runs}
    # LAMMPS ranks as tasks (with the reference engine too: on one node, where its threads have the
    # tasks' CPUs); the reference engine alone: one task of ``ranks`` CPUs
    tasks, cpus = (ranks, 1) if ranks > 1 and "lammps" in engines else (1, ranks)
    dirs = prepare(sweep, out)
    base = (Path(out) / sweep.name).resolve()
    rd.atomic_write(base / "runs.list", "".join(f"{d.resolve()}\n" for _, d in dirs))
    text = environment().get_template("slurm_array.sh.j2").render(
        name=sweep.name, n_runs=len(dirs), ranks=ranks, tasks=tasks, cpus=cpus, time=f"{h:02d}:{rem // 60:02d}:00",
        mem_mb=mem_mb, sweep_dir=str(base), python=sys.executable, version=__version__, partition=partition,
        account=account, max_running=max_running, stop_before_s=stop, one_node=len(engines) > 1 and ranks > 1)
    path = base / "slurm_array.sh"
    rd.atomic_write(path, text)
    path.chmod(0o755)
    return path
