"""How the LAMMPS worker is started on several ranks: the mpich wheel's own mpiexec (the default),
Slurm's srun inside an allocation (a pour across nodes), or a site's launcher given as a command
template; and which LAMMPS it loads (the PyPI wheel's, or a site build first on the path).
Machine settings, not physics: environment variables, so that a Slurm script or a module file sets
them once (docs/model.md, "Ranks, launchers and a site's MPI")."""
from __future__ import annotations

import os
import shlex
import shutil
from pathlib import Path

from ...errors import FibreflowError

LAUNCHER_ENV = "FIBREFLOW_MPI_LAUNCHER"  # "wheel" (default), "srun", or a template with {n}
LAMMPS_ENV = "FIBREFLOW_LAMMPS"  # "wheel" (default) or "site"
SRUN = "srun --mpi=pmi2 --kill-on-bad-exit=1 --cpu-bind=cores -n {n}"


class LaunchError(FibreflowError):
    """A launcher setting that cannot start the worker; the message names the variable."""


def launcher_setting() -> str:
    return os.environ.get(LAUNCHER_ENV, "").strip() or "wheel"


def lammps_setting() -> str:
    value = os.environ.get(LAMMPS_ENV, "").strip() or "wheel"
    if value not in ("wheel", "site"):
        raise LaunchError(f"{LAMMPS_ENV}={value!r}: allowed: 'wheel' (the PyPI build, the default) or 'site' "
                          "(the first `lammps` Python module on the path, with its own MPI)")
    return value


def prefix(ranks: int, bin_dir: Path) -> list[str]:
    """The command words before the worker's for ``ranks`` ranks (none for one rank: the worker is
    then this machine's process, whatever the setting)."""
    if ranks <= 1:
        return []
    value = launcher_setting()
    if value == "wheel":
        if lammps_setting() == "site":
            raise LaunchError(f"{LAMMPS_ENV}=site on {ranks} ranks needs the site's launcher: set {LAUNCHER_ENV} "
                              "to 'srun' or to its command with {n} for the ranks, e.g. 'mpiexec -n {n}'")
        return [str(bin_dir / "mpiexec"), "-n", str(ranks)]
    template = _template(value)
    if "{n}" not in template:
        raise LaunchError(f"{LAUNCHER_ENV}={value!r}: allowed: 'wheel', 'srun', or a command with {{n}} where the "
                          "number of ranks goes, e.g. 'mpiexec -n {n}'")
    words = shlex.split(template.replace("{n}", str(ranks)))
    if not shutil.which(words[0]):
        raise LaunchError(f"{LAUNCHER_ENV}={value!r}: {words[0]!r} is not on PATH"
                          + (" (srun runs inside a Slurm allocation: sbatch or salloc)" if words[0] == "srun" else ""))
    return words


def _template(value: str) -> str:
    """The command template a launcher setting other than 'wheel' stands for."""
    return SRUN if value == "srun" else value


def stop_signal(ranks: int) -> int:
    """The signal that stops the worker's group: SIGINT, but SIGTERM for srun, which answers a lone
    SIGINT with a status report and forwards SIGTERM to its tasks."""
    import signal

    value = launcher_setting()
    srun = ranks > 1 and value != "wheel" and shlex.split(_template(value))[:1] == ["srun"]
    return signal.SIGTERM if srun else signal.SIGINT


def check(ranks: int) -> None:
    """Raise LaunchError now, before anything is written or run, if the settings cannot start
    ``ranks`` ranks."""
    from .lib import bin_dir

    if lammps_setting() == "site":
        from .lib import new_lammps

        try:  # the site's build, with its libraries, must load here too (an instance: its import is lazy)
            new_lammps(["-log", "none", "-screen", "none", "-nocite"]).close()
        except (ImportError, OSError) as e:
            raise LaunchError(f"{LAMMPS_ENV}=site: the lammps module cannot be loaded ({e}); load the site's "
                              "LAMMPS (its module file, or PYTHONPATH and LD_LIBRARY_PATH), or unset it for the "
                              "PyPI wheel's") from None
    prefix(ranks, bin_dir())


def describe(ranks: int) -> str:
    """What summary.json records as the launcher: how the ranks were started, and which LAMMPS."""
    lib = "the PyPI lammps wheel" if lammps_setting() == "wheel" else "a site lammps module"
    if ranks <= 1:
        return f"one process; {lib}"
    value = launcher_setting()
    how = "the mpich wheel's mpiexec" if value == "wheel" else _template(value).replace("{n}", str(ranks))
    return f"{how}; {lib}"
