"""Running rendered decks with LAMMPS: one rank or several through the mpich wheel's mpiexec (or
the launcher that launch.py is told of), always in a subprocess with a timeout (an error on one rank must never hang the run)."""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ...rundir import RESULT
from .lib import bin_dir


class EngineError(RuntimeError):
    """LAMMPS failed; the message says why."""


@dataclass
class DeckResult:
    wall_time_s: float
    returncode: int
    stderr: str
    warnings: list = field(default_factory=list)
    peak_memory_mb: float = 0.0  # the ranks' peak resident memory, summed


WORKER_STDERR = "worker.stderr"  # a failed worker's standard error (docs/files.md)
WORKER_FAILED = "LAMMPS error:"  # how the worker (any rank) begins the line that says why it failed
RANKS_ENV = "FIBREFLOW_RANKS"  # the ranks the worker was started on, which it checks LAMMPS sees


STOP_GRACE_S = 30.0  # what a worker told to stop is given to end its chunk before it is killed


def _die_with_parent() -> None:
    """In the child before exec (Linux): SIGKILL when the process that started it dies (elsewhere,
    the session's group stop below still holds)."""
    import signal

    from ...lifetime import signal_on_parent_death

    signal_on_parent_death(signal.SIGKILL)


def stop_group(p: subprocess.Popen, grace: float = STOP_GRACE_S, first: int | None = None) -> None:
    """Stop a worker started in its own session, with everything it started (mpiexec's proxies and
    ranks): SIGINT (or ``first``) to the group, then SIGKILL if it is still there after ``grace`` seconds."""
    import signal

    first = signal.SIGINT if first is None else first
    for sig, wait in ((first, grace), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(p.pid, sig)
        except (ProcessLookupError, PermissionError):
            return
        try:
            p.wait(timeout=wait)
            if sig == first:  # the leader is gone; take any straggler of its group with it
                os.killpg(p.pid, signal.SIGKILL)
            return
        except subprocess.TimeoutExpired:
            continue
        except (ProcessLookupError, PermissionError):
            return


def worker_command(deck: str, log: str, ranks: int = 1, plan: str | None = None) -> list[str]:
    """The worker's command line, on ``ranks`` ranks through the launcher of fibreflow.engines.lammps.launch."""
    from .launch import prefix

    cmd = [sys.executable, "-m", "fibreflow.engines.lammps.worker", deck, log] + ([plan] if plan else [])
    return prefix(ranks, bin_dir()) + cmd


def last_error(log_path: Path) -> str:
    """The ERROR line of a LAMMPS log, if any."""
    try:
        lines = Path(log_path).read_text(errors="replace").splitlines()
    except OSError:
        return ""
    for line in reversed(lines):
        if "ERROR" in line:
            return line.strip()
    return ""


def log_warnings(rundir: Path, logs: list[str]) -> dict:
    """LAMMPS's own WARNING lines of the run's logs: how many, and each distinct message once (its
    source location left out), for summary.json and the end of the run."""
    import re

    count, seen = 0, {}
    for name in logs:
        try:
            text = (Path(rundir) / name).read_text(errors="replace")
        except OSError:
            continue
        for line in text.splitlines():
            if line.startswith("WARNING:"):
                count += 1
                msg = re.sub(r"\s*\(src/[^)]*\)\s*$", "", line[len("WARNING:"):].strip())
                seen.setdefault(msg, None)
    return {"count": count, "messages": list(seen)[:20]}


def unused_restart_fixes(rundir: Path, log: str) -> list[str]:
    """The fixes whose data in the restart file LAMMPS dropped unread ("Unused restart file ... fix
    info"): a fix defined after a command that initialises the system (delete_bonds, say) starts
    afresh, its history (wall contacts) lost. As "style ID", each once."""
    import re

    try:
        text = (Path(rundir) / log).read_text(errors="replace")
    except OSError:
        return []
    found: dict[str, None] = {}
    for block in re.findall(r"Unused restart file (?:global|peratom) fix info:\n((?:  fix style: .*\n)+)", text):
        for style, fid in re.findall(r"fix style: (\S+), fix ID: (\S+)", block):
            found.setdefault(f"{style} {fid}", None)
    return list(found)


def log_sections(rundir: Path, logs: list[str]) -> dict:
    """LAMMPS's own timing breakdown (the "Section | min time | avg time ..." table printed after a
    run with post yes), the average over ranks summed over every run of the logs, by section (Pair,
    Bond, Neigh, Comm, Output, Modify, Other), s. Empty when the runs printed none."""
    total: dict[str, float] = {}
    for name in logs:
        try:
            lines = (Path(rundir) / name).read_text(errors="replace").splitlines()
        except OSError:
            continue
        inside = False
        for line in lines:
            if line.startswith("Section |"):
                inside = True
                continue
            if inside and line.startswith("---"):
                continue
            parts = [c.strip() for c in line.split("|")]
            if inside and len(parts) == 6:
                try:
                    total[parts[0]] = total.get(parts[0], 0.0) + float(parts[2])
                except ValueError:
                    inside = False
            else:
                inside = False
    return {k: round(v, 3) for k, v in total.items()}


def run_deck(rundir: Path, deck: str, log: str, ranks: int = 1, timeout: float = 3600.0,
             plan: str | None = None, progress=None) -> DeckResult:
    """Run ``deck`` in ``rundir``; raise EngineError with LAMMPS's own message if it fails.

    ``progress(step, time, ke_per_fibre, vmax, overlap[, fibres_in])`` is called for every progress line.
    """
    t0 = time.perf_counter()
    # stdin from /dev/null: the worker reads none, and mpiexec would otherwise forward the caller's
    # (a terminal, a pipe, pytest's) to rank 0
    # its own session, so that mpiexec, its proxies and the ranks can be stopped as one group; and
    # killed by the kernel if this process dies without a word (SIGKILL)
    p = subprocess.Popen(worker_command(deck, log, ranks, plan), cwd=rundir, stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ, **{RANKS_ENV: str(ranks)}), start_new_session=True,
                         preexec_fn=_die_with_parent)
    killed = threading.Event()

    def kill():
        killed.set()
        try:
            os.killpg(p.pid, 9)  # the whole group: mpiexec's ranks with it
        except (ProcessLookupError, PermissionError):
            pass

    killer = threading.Timer(timeout, kill)
    killer.start()
    warnings = []
    try:
        for line in p.stdout:
            if line.startswith("PROGRESS") and progress:
                _, step, t, ke, vmax, ov, *rest = line.split()
                progress(int(step), float(t), float(ke), float(vmax), float(ov), *(int(r) for r in rest[:1]))
            elif line.startswith("WARNING"):
                warnings.append(line.strip())
        stderr = p.stderr.read()
        rc = p.wait()
    except BaseException:  # Ctrl-C, SIGTERM (as KeyboardInterrupt) or an error here: no worker left behind
        from .launch import stop_signal

        stop_group(p, first=stop_signal(ranks))
        raise
    finally:
        killer.cancel()
    wall = time.perf_counter() - t0
    peak = 0.0
    from ...memory import PEAK_FILE

    for f in Path(rundir).glob(PEAK_FILE.format(rank="*")):
        try:
            peak += float(f.read_text())
        except ValueError:
            pass
        f.unlink()
    if killed.is_set():
        raise EngineError(f"LAMMPS did not finish within {timeout:.0f} s (killed)")
    if rc == 0 and WORKER_FAILED in stderr:
        # mpiexec (the mpich wheel's hydra) does not always pass on the exit code of a rank that
        # failed after the others finished: measured, a rank exiting 3 gave mpiexec's 0 in about half
        # of tries. Every rank's failure is also printed, so that line decides.
        rc = 3
    missing = rc == 0 and plan is not None and not (Path(rundir) / RESULT).exists()  # a driven pour writes it last
    if (rc != 0 or missing) and stderr.strip():  # what the worker (or MPI) said as it died, kept for a post-mortem
        (Path(rundir) / WORKER_STDERR).write_text(stderr)
    if rc < 0:
        raise EngineError(f"the LAMMPS worker was killed by signal {-rc}; the last checkpoint, if any, is kept")
    if rc != 0:
        said = [l for l in stderr.splitlines() if l.startswith(WORKER_FAILED)]
        msg = last_error(Path(rundir) / log) or (said or stderr.strip().splitlines() or [f"exit code {rc}"])[-1]
        raise EngineError(msg)
    if missing:  # never expected, but then the run failed and must say so
        raise EngineError(f"the LAMMPS worker ended with exit code 0 without writing {RESULT}; its standard "
                          f"error is in {WORKER_STDERR}")
    return DeckResult(wall, rc, stderr, warnings, peak)
