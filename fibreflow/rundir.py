"""Run-directory layout and atomic writes (docs/files.md).

Nothing is ever half-written: every file goes to a temporary name in the same directory and
is renamed into place.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from .errors import RunFileError, shown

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
# what a fresh pour removes first: the outputs of an earlier pour in the same directory (both engines)
POUR_OUTPUTS = (CHECKPOINT, DUMP, FINAL_DUMP, RESULT, "restart.a", "restart.b", "restart.a.rigid", "restart.b.rigid",
                "restart.a.npz", "restart.b.npz")


def summary_head(scene, engine: str, fibre_model: str, n_fibres: int, n_atoms: int, n_bonds: int, contact_k: float,
                 notes: dict, ranks: int, versions: dict, **more) -> dict:
    """What every summary.json starts with (docs/summary.md, "Every scene"), whichever engine ran."""
    import platform

    from . import __version__

    return {"name": scene.name, "scene": scene.kind, "engine": engine, "fibre_model": fibre_model,
            "n_fibres": n_fibres, "n_atoms": n_atoms, "n_bonds": n_bonds, **more,
            "contact_stiffness": contact_k, "model_notes": notes, "ranks": ranks,
            "versions": {"fibreflow": __version__, **versions, "python": platform.python_version()},
            "resolved_scene": scene.to_dict()}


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


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def read_json(path: Path) -> object:
    """A JSON file fibreflow wrote, read back strictly (no NaN); RunFileError names the file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
        return json.loads(text, parse_constant=_no_constant)
    except OSError as e:
        raise RunFileError(f"{path}: cannot be read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise RunFileError(f"{path}: not a text file (not UTF-8)") from None
    except ValueError as e:
        raise RunFileError(f"{path}: not valid JSON ({shown(e, 120)}); fibreflow did not write it, or it was cut short") from None


def read_summary(rundir: Path) -> dict | None:
    p = Path(rundir) / SUMMARY
    if not p.exists():
        return None
    s = read_json(p)
    if not isinstance(s, dict) or not isinstance(s.get("status"), str):
        raise RunFileError(f"{p}: expected a table with a status; use --force to start the run over")
    return s


# the restart files each engine writes, alternately; a checkpoint may name only these
RESTART_FILES = {"lammps": ("restart.a", "restart.b"), "reference": ("restart.a.npz", "restart.b.npz")}


def resumable_checkpoint(rundir: Path, scene_toml: str, engine: str, suffixes: tuple[str, ...] = ("",)) -> dict | None:
    """checkpoint.json of an interrupted run of this very scene (its scene.toml is ``scene_toml``),
    validated (``plan.rules.check_checkpoint``), whose restart file exists with each of
    ``suffixes`` appended, or None."""
    from .plan.rules import check_checkpoint

    rundir = Path(rundir)
    ck, sc = rundir / CHECKPOINT, rundir / SCENE
    if not ck.exists() or not sc.exists() or sc.read_text() != scene_toml:
        return None
    state = check_checkpoint(read_json(ck), RESTART_FILES[engine], where=str(ck))
    return state if all((rundir / (state["file"] + x)).is_file() for x in suffixes) else None
