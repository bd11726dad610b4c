"""numba's settings for fibreflow's compiled code, applied when a module that compiles with numba
is first imported (geometry, the stream's feeder, the analysis's sampling, the reference engine),
not when ``fibreflow`` is imported: a notebook that imports fibreflow for its API keeps numba as
it was until fibreflow compiles something."""
from __future__ import annotations

_done = False


def configure() -> None:
    """Once per process: the on-disk cache directory and the threading layer (below)."""
    global _done
    if _done:
        return
    _done = True
    _numba_cache_dir()
    _numba_threading()


def _numba_cache_dir() -> None:
    """numba's on-disk cache checks only the file of each compiled function, not the files of the
    functions it calls: after a change to geometry.py the cached reference kernels would still run
    the old contact code. So the cache lives in a directory named by a hash of every source file
    that holds compiled code (unless NUMBA_CACHE_DIR is set, or numba was imported before us)."""
    import hashlib
    import os
    import sys
    from pathlib import Path

    if "NUMBA_CACHE_DIR" in os.environ or "numba" in sys.modules:
        return
    here = Path(__file__).parent
    h = hashlib.sha256()
    for f in sorted([here / "geometry.py", *here.glob("analysis/*.py"), *here.glob("engines/reference/*.py")]):
        h.update(f.read_bytes())
    try:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
        cache = base / "fibreflow" / f"numba-{h.hexdigest()[:12]}"
        cache.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError):  # no writable home: numba's own places (beside the sources)
        return
    os.environ["NUMBA_CACHE_DIR"] = str(cache)


OMP_FIRST = "omp tbb workqueue"


def _numba_threading() -> None:
    """OpenMP first: its threads spin between the many short parallel loops of a reference step,
    TBB's fall asleep (docs/reference.md, "Threads"), unless the user chose a layer or an order.
    numba reads the environment when it is imported; if it already was (a script that imports
    numba before fibreflow), its config is set too: the layer is picked at the first parallel
    launch, which no fibreflow kernel has made yet."""
    import os
    import sys

    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return
    os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = OMP_FIRST
    numba = sys.modules.get("numba")
    if numba is not None and hasattr(numba, "config"):
        numba.config.THREADING_LAYER_PRIORITY = OMP_FIRST.split()
