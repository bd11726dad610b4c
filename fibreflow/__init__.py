"""fibreflow: packing of rigid and flexible fibres poured into a vessel (docs/layout.md).

Importing the package loads no engine: the LAMMPS engine loads its library when it starts one
(fibreflow.engines.lammps.lib), the reference engine compiles its kernels when first used.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("fibreflow")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+src"


from . import run  # noqa: E402  (a callable module: fibreflow.run(scene, out=...) is fibreflow.api.run)
from .api import Results, collect, load_scene, open_results, sweep  # noqa: E402

__all__ = ["__version__", "load_scene", "run", "open_results", "Results", "sweep", "collect"]
