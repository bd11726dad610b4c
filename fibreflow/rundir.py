"""Run-directory layout and atomic writes (docs/files.md).

Nothing is ever half-written: every file goes to a temporary name in the same directory and
is renamed into place.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

DECK = "in.lammps"
DATA = "data.fibres"
RIGID = "rigid_bodies.txt"
LOG = "log.lammps"
SCENE = "scene.toml"
SUMMARY = "summary.json"
PLAN = "plan.json"
RESULT = "result.json"
CHECKPOINT = "checkpoint.json"
DUMP = "dump.lammpstrj"
FINAL_DUMP = "final.dump"
SNAPSHOT_JPG = "snapshot.jpg"
SNAPSHOT = "snapshot.png"


def atomic_write(path: Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _jsonable(o):
    import numpy as np

    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json(path: Path, data: dict) -> None:
    atomic_write(path, json.dumps(data, indent=2, sort_keys=False, default=_jsonable) + "\n")


def read_summary(rundir: Path) -> dict | None:
    p = Path(rundir) / SUMMARY
    if not p.exists():
        return None
    return json.loads(p.read_text())


def resumable_checkpoint(rundir: Path, scene_toml: str, suffixes: tuple[str, ...] = ("",)) -> dict | None:
    """checkpoint.json of an interrupted run of this very scene (its scene.toml is ``scene_toml``)
    whose restart file exists with each of ``suffixes`` appended, or None."""
    rundir = Path(rundir)
    ck, sc = rundir / CHECKPOINT, rundir / SCENE
    if not ck.exists() or not sc.exists() or sc.read_text() != scene_toml:
        return None
    state = json.loads(ck.read_text())
    return state if all((rundir / (state["file"] + x)).exists() for x in suffixes) else None
