"""Loading liblammps from the PyPI wheel without LD_LIBRARY_PATH (or a site build: launch.py)."""
from __future__ import annotations

import ctypes
import importlib.metadata as md
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def mpi_library() -> Path | None:
    """Path of libmpi.so.12 installed by the mpich wheel, or None if absent."""
    try:
        files = md.files("mpich") or []
    except md.PackageNotFoundError:
        return None
    for f in files:
        if str(f).endswith("libmpi.so.12"):
            return Path(f.locate()).resolve()
    return None


@lru_cache(maxsize=1)
def preload_mpi() -> bool:
    """Load libmpi globally so that ``import lammps`` resolves it. Idempotent. Not with a site build
    (FIBREFLOW_LAMMPS=site): its own MPI comes with it, through the site's library path."""
    from .launch import lammps_setting

    if lammps_setting() == "site":
        return False
    path = mpi_library()
    if path is None or not path.exists():
        return False
    ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    return True


def bin_dir() -> Path:
    """Directory holding this environment's mpiexec and lmp (the venv's bin)."""
    import sys

    return Path(sys.executable).parent


def new_lammps(args: list[str] | None = None):
    """A LAMMPS instance with the given command-line arguments (MPI started with it; its shared
    memory's names removed at once: unlink_mpi_shm)."""
    preload_mpi()
    import lammps

    lmp = lammps.lammps(cmdargs=list(args or []))
    unlink_mpi_shm()
    return lmp


def lammps_version() -> str:
    try:
        return md.version("lammps")
    except md.PackageNotFoundError:
        return "unknown"


def has_style(category: str, name: str) -> bool:
    lmp = new_lammps(["-log", "none", "-screen", "none", "-nocite"])
    try:
        return bool(lmp.has_style(category, name))
    finally:
        lmp.close()


SHM_PREFIX = "/dev/shm/mpich_shm_"  # MPICH's node-local segment, one per node of an MPI world


def unlink_mpi_shm() -> list[str]:
    """Remove the names of the MPICH shared-memory segments this process has mapped. Call it once
    MPI is initialised (LAMMPS started): MPICH's start-up ends with every rank of a node attached,
    so the memory stays theirs and is freed when the last of them exits, however it ends. Left
    named, a rank killed (Ctrl-C, a requeue, a timeout) leaks its segment in /dev/shm until the node
    reboots, and a Slurm step of the same job and step id (a requeued task) finds the stale one of
    the same name and fails in MPI_Init. Returns the names removed."""
    import os

    try:
        with open("/proc/self/maps") as fh:
            names = {line.split(None, 5)[5].strip() for line in fh if SHM_PREFIX in line}
    except OSError:  # not Linux: nothing fibreflow knows to clean
        return []
    gone = []
    for name in sorted(n.removesuffix(" (deleted)") for n in names):
        try:
            os.unlink(name)
            gone.append(name)
        except OSError:  # another rank of this node was first (or the name is not ours to remove)
            pass
    return gone
