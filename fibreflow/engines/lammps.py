"""Running rendered decks with LAMMPS: one rank or several through the mpich wheel's mpiexec,
always in a subprocess with a timeout (an error on one rank must never hang the run)."""
from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .lammps_lib import bin_dir


class EngineError(RuntimeError):
    """LAMMPS failed; the message says why."""


@dataclass
class DeckResult:
    wall_time_s: float
    returncode: int
    stderr: str


def worker_command(deck: str, log: str, ranks: int = 1) -> list[str]:
    cmd = [sys.executable, "-m", "fibreflow.engines.lammps_worker", deck, log]
    if ranks > 1:
        cmd = [str(bin_dir() / "mpiexec"), "-n", str(ranks)] + cmd
    return cmd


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


def run_deck(rundir: Path, deck: str, log: str, ranks: int = 1, timeout: float = 3600.0) -> DeckResult:
    """Run ``deck`` in ``rundir``; raise EngineError with LAMMPS's own message if it fails."""
    t0 = time.perf_counter()
    try:
        p = subprocess.run(worker_command(deck, log, ranks), cwd=rundir, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        raise EngineError(f"LAMMPS did not finish within {timeout:.0f} s (killed)") from None
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        msg = last_error(Path(rundir) / log) or p.stderr.strip().splitlines()[-1:] or [f"exit code {p.returncode}"]
        raise EngineError(msg if isinstance(msg, str) else msg[0])
    return DeckResult(wall, p.returncode, p.stderr)
