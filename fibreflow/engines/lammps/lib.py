"""Loading liblammps from the PyPI wheel without LD_LIBRARY_PATH."""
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
    """Load libmpi globally so that ``import lammps`` resolves it. Idempotent."""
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
    """A LAMMPS instance with the given command-line arguments."""
    preload_mpi()
    import lammps

    return lammps.lammps(cmdargs=list(args or []))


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
