"""fibreflow: packing of rigid and flexible fibres poured into a vessel.

Importing the package makes the LAMMPS shared library loadable without any
environment variable: the PyPI ``lammps`` wheel links against ``libmpi.so.12``
from the ``mpich`` wheel but carries no rpath to it, so we load that library
globally first (see ``fibreflow.engines.lammps_lib``).
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("fibreflow")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+src"

from .engines.lammps_lib import preload_mpi as _preload_mpi

_preload_mpi()

__all__ = ["__version__"]
