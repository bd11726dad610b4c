"""Run-directory layout and atomic writes (docs/files.md).

Nothing is ever half-written: every file goes to a temporary name in the same directory and
is renamed into place.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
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
PREV_CHECKPOINT = "checkpoint.prev.json"  # the one before, whose restart file is the other of the two
OWNER = "run.json"  # which scene this directory holds: written first, checked on every run
LOCK = "run.lock"  # held (flock) by the one process running in this directory
DUMP = "dump.lammpstrj"
FINAL_DUMP = "final.dump"
SNAPSHOT = "snapshot.png"
IMPACTS = "impacts.csv"  # each fibre's speed and tilt at its first touch (plan.impact)
IMPACT_SUFFIX = ".impact.npy"  # LAMMPS: the impact record at a checkpoint, beside its restart file
# what a fresh pour removes first: the outputs of an earlier pour in the same directory (both engines)
POUR_OUTPUTS = (CHECKPOINT, PREV_CHECKPOINT, DUMP, FINAL_DUMP, RESULT, IMPACTS, "restart.a", "restart.b", "restart.a.rigid",
                "restart.b.rigid", "restart.a.npz", "restart.b.npz", "restart.a" + IMPACT_SUFFIX, "restart.b" + IMPACT_SUFFIX)
# every name fibreflow writes in a run directory (docs/files.md); anything else is someone else's
OURS = re.compile(r"(in\.lammps|data\.fibres|rigid_bodies\.txt|rigid_parked\.txt|release_bodies\.txt|log\.lammps|"
                  r"scene\.toml|summary\.json|plan\.json|result\.json|checkpoint(\.prev|\.bad)?\.json|run\.(json|lock)|"
                  r"dump\.lammpstrj|final\.dump|snapshot\.(png|jpg)|results\.h5(\.tmp)?|run\.out|peak_mb\.\d+|"
                  r"restart\.[ab](\.rigid|\.npz|\.impact\.npy)?|release\.tmp(\.rigid)?|(log\.)?resume\d+\.lammps|pour_\w+\.lmp|"
                  r"(bend|torsion)_\w+\.txt|(orientation|packing_vs_time|profiles|bed_side)\.png|orientation\.csv|impacts\.csv|"
                  r"\..+\.tmp|\.snapshot\.tmp\.png|\..*\.npz\.tmp)")


def summary_head(scene, engine: str, fibre_model: str, n_fibres: int, n_atoms: int, n_bonds: int, contact_k: float,
                 notes: dict, ranks: int, versions: dict, **more) -> dict:
    """What every summary.json starts with (docs/summary.md, "Every scene"), whichever engine ran."""
    import platform

    from . import __version__
    from .provenance import commit

    return {"name": scene.name, "scene": scene.kind, "engine": engine, "fibre_model": fibre_model,
            "n_fibres": n_fibres, "n_atoms": n_atoms, "n_bonds": n_bonds, **more,
            "contact_stiffness": contact_k, "model_notes": notes, "ranks": ranks,
            "versions": {"fibreflow": __version__, "fibreflow_commit": commit(), **versions,
                         "python": platform.python_version()},
            "resolved_scene": scene.to_dict()}


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to a temporary name beside ``path`` and rename it into place (a symbolic link
    at ``path`` is replaced, never followed). The file gets the mode any new file would (group and
    others may read it), not the temporary file's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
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


def _finite(o, path: str, bad: list):
    """o with every non-finite number replaced by null (its place noted in ``bad``): strict JSON."""
    if isinstance(o, float) and not math.isfinite(o):
        bad.append(path)
        return None
    if isinstance(o, dict):
        return {k: _finite(v, f"{path}.{k}" if path else str(k), bad) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v, f"{path}[{i}]", bad) for i, v in enumerate(o)]
    return o


def write_json(path: Path, data: dict) -> None:
    """Strict JSON (no NaN or Infinity): a value that is not a finite number is written as null, and
    a table's ``null_keys`` lists where (a producer that knows why adds a ``<key>_note``)."""
    text = json.dumps(data, default=_jsonable)  # numpy values to plain ones first
    bad: list = []
    clean = _finite(json.loads(text), "", bad)
    if bad and isinstance(clean, dict):
        clean["null_keys"] = sorted(set(clean.get("null_keys", [])) | set(bad))
    atomic_write(path, json.dumps(clean, indent=2, sort_keys=False, allow_nan=False) + "\n")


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


MAGIC = {"lammps": b"LammpS RestartT", "reference": b"PK\x03\x04"}  # a LAMMPS restart file; a numpy .npz


def _restart_ok(path: Path, engine: str) -> bool:
    """The restart file is there, fibreflow's kind, and (a .npz) whole."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(MAGIC[engine]))
    except OSError:
        return False
    if head != MAGIC[engine]:
        return False
    if engine == "reference":
        import zipfile

        try:
            with zipfile.ZipFile(path) as z:
                return z.testzip() is None
        except (zipfile.BadZipFile, OSError, EOFError):
            return False
    return True


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sha_ok(path: Path, sha: str | None) -> bool:
    """A restart file whose checkpoint recorded its digest (LAMMPS's binary restarts, which carry no
    check of their own) still has it: a corrupt file is set aside for the previous checkpoint."""
    if sha is None:
        return True
    try:
        return file_sha256(path) == sha
    except OSError:
        return False


def _beside_ok(path: Path, step: int) -> bool:
    """A file written beside a restart file is there and, where it says its step (LAMMPS's rigid
    bodies, FILE.rigid: "... on timestep N"), of the restart's step: fix rigid/small writes it only
    once its bodies are set up, and an older file of the same name would put them back where they
    were then (runs before 2026-12-17 could leave one, templates/pour_steps.lmp.j2)."""
    if not path.is_file():
        return False
    if path.suffix == ".rigid":
        with open(path, errors="replace") as f:
            head = f.readline()
        m = re.search(r"on timestep (\d+)", head)
        return m is not None and int(m.group(1)) == step
    return True


def rotate_checkpoint(rundir: Path) -> None:
    """Before a new restart file is written over the older of the two: the newest checkpoint becomes
    the previous one (its restart file is the other, kept), so a kill at any moment, or a restart
    file found corrupt on resuming, leaves one good checkpoint to go on from."""
    ck = Path(rundir) / CHECKPOINT
    if ck.exists():
        os.replace(ck, Path(rundir) / PREV_CHECKPOINT)


def resumable_checkpoint(rundir: Path, scene_toml: str, engine: str, suffixes: tuple[str, ...] = ("",),
                         log=None) -> dict | None:
    """The newest usable checkpoint of an interrupted run of this very scene (its scene.toml is
    ``scene_toml``): checkpoint.json, or if its restart file is missing or unreadable the previous one
    (said through ``log``), each validated (``plan.rules.check_checkpoint``) with its restart file
    there with each of ``suffixes`` appended. None when there is no checkpoint; RunFileError when
    there are checkpoints and none is usable (nothing is started over silently)."""
    from .plan.rules import check_checkpoint

    rundir = Path(rundir)
    sc = rundir / SCENE
    names = [n for n in (CHECKPOINT, PREV_CHECKPOINT) if (rundir / n).exists()]
    if not names or not sc.exists() or sc.read_text() != scene_toml:
        return None
    why = []
    max_steps = None  # the plan of the run's last start (written before its first step): a checkpoint past it is false
    if (rundir / PLAN).is_file():
        plan = read_json(rundir / PLAN)
        if isinstance(plan, dict) and isinstance(plan.get("max_steps"), int):
            max_steps = plan["max_steps"]
    for name in names:
        state = check_checkpoint(read_json(rundir / name), RESTART_FILES[engine], max_steps, where=str(rundir / name))
        if _sha_ok(rundir / state["file"], state.get("file_sha256")) and all(
                _restart_ok(rundir / (state["file"] + x), engine) if not x else _beside_ok(rundir / (state["file"] + x), state["step"])
                for x in suffixes):
            if why:  # the unusable newest is set aside, so that the next rotation keeps this good one
                os.replace(rundir / CHECKPOINT, rundir / "checkpoint.bad.json")
                os.replace(rundir / name, rundir / CHECKPOINT)
                if log:
                    log(f"{rundir}: {why[0]} (kept as checkpoint.bad.json); going on from the previous checkpoint "
                        f"({state['file']}, step {state['step']})")
            return state
        why.append(f"{name} names {state['file']}, which is missing or unreadable, or whose companion files are not "
                   f"of its step {state['step']}")
    raise RunFileError(f"{rundir}: " + "; ".join(why) + "; no checkpoint is usable: use --force to start over")


# ---------------------------------------------------------------- which scene a directory holds
def scene_hash(scene) -> str:
    return hashlib.sha256(scene.to_toml().encode()).hexdigest()[:16]


def _changed(old: dict, new: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _changed(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k} {shown(repr(a), 30)} -> {shown(repr(b), 30)}")
    return out


def _not_a_file(rundir: Path) -> None:
    if rundir.exists() and not rundir.is_dir():
        raise RunFileError(f"{rundir}: is a file, not a directory; allowed: a directory for the run (--out)")


def claim(rundir: Path, scene, force: bool = False, check_only: bool = False) -> str:
    """Make ``rundir`` the run directory of ``scene``, or refuse (RunFileError naming the directory
    and what is in it). Returns "new" (nothing there), "same" (a run of this very scene: finish or
    resume it) or "replaced" (``force``: fibreflow's files of another run removed, anything else
    left). A directory never silently changes hands: run.json records the scene's content hash.
    ``check_only``: the same refusals, nothing written (a sweep checks all its runs first)."""
    rundir = Path(rundir)
    _not_a_file(rundir)
    if check_only and not rundir.exists():
        return "new"
    try:
        rundir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RunFileError(f"{rundir}: cannot be made: {e.strerror}") from None
    if not os.access(rundir, os.W_OK | os.X_OK):
        raise RunFileError(f"{rundir}: not writable; allowed: a directory you may write in (--out)")
    entries = sorted(os.listdir(rundir))
    for name in entries:
        if OURS.fullmatch(name) and (rundir / name).is_symlink():
            raise RunFileError(f"{rundir / name}: is a symbolic link; fibreflow writes only its own regular "
                               "files in a run directory and will not write through a link")
    mine = {"scene_sha256": scene_hash(scene), "name": scene.name, "scene": scene.to_dict()}
    owner = None
    if OWNER in entries:
        owner = read_json(rundir / OWNER)
        if not (isinstance(owner, dict) and isinstance(owner.get("scene_sha256"), str)
                and isinstance(owner.get("scene"), dict)):
            raise RunFileError(f"{rundir / OWNER}: not a run record fibreflow wrote; use --force to start over")
    foreign = [n for n in entries if not OURS.fullmatch(n)]
    if owner is not None and owner["scene_sha256"] == mine["scene_sha256"]:
        return "same"
    from .scene import same_but_newer_keys

    if owner is not None and same_but_newer_keys(owner["scene"], scene):
        # this very run, written before keys added since (at their defaults here): its records
        # take the scene as written now, so that its checkpoint and summary count as this scene's
        if not check_only:
            write_json(rundir / OWNER, mine)
            if (rundir / SCENE).exists():
                atomic_write(rundir / SCENE, scene.to_toml())
            summary = read_summary(rundir) if (rundir / SUMMARY).exists() else None
            if isinstance(summary, dict) and same_but_newer_keys(summary.get("resolved_scene"), scene):
                summary["resolved_scene"] = scene.to_dict()
                write_json(rundir / SUMMARY, summary)
        return "same"
    if owner is None and set(entries) <= {"run.out", LOCK}:  # empty (a sweep's log and the lock aside)
        if not check_only:
            write_json(rundir / OWNER, mine)
        return "new"
    if owner is None and (rundir / SCENE).exists() and not foreign \
            and (rundir / SCENE).read_bytes() == scene.to_toml().encode():
        if not check_only:
            write_json(rundir / OWNER, mine)  # a run directory from before run.json, of this very scene
        return "same"
    if not force:
        if owner is not None:
            what = _changed(owner["scene"], mine["scene"])
            raise RunFileError(f"{rundir}: holds a run of another scene ({shown(owner.get('name'))!r}; changed: "
                               + "; ".join(what[:8]) + ("; ..." if len(what) > 8 else "")
                               + "); use --force to start over with this one, or another --out")
        listing = ", ".join(shown(n, 40) for n in (foreign or entries)[:6]) + (", ..." if len(entries) > 6 else "")
        raise RunFileError(f"{rundir}: holds files fibreflow did not write for this scene ({listing}); choose "
                           "another --out, or --force to write this run there (fibreflow's files are replaced, "
                           "no other is touched)")
    if check_only:
        return "replaced"
    for name in entries:  # not the lock: this process holds it, a new file would be free to another
        if OURS.fullmatch(name) and name != LOCK and (rundir / name).is_file():
            (rundir / name).unlink()
    write_json(rundir / OWNER, mine)
    return "replaced"


def _holder(path: Path) -> str:
    try:
        return path.read_text(errors="replace").strip()[:200] or "a process that has not said which"
    except OSError:
        return "a process that has not said which"


class Held:
    """The run directory held by this process while it runs there (``with Held(d):``): a second
    ``fibreflow run`` on it, from a second sweep, a requeued array task or a hand, is refused naming
    the holder instead of writing the same checkpoints and dumps at once. An flock on run.lock: the
    system drops it when the process ends, however it ends (no stale lock after a kill -9)."""

    def __init__(self, rundir: Path):
        self.rundir = Path(rundir)
        self.fd: int | None = None
        self.created = False

    def __enter__(self) -> "Held":
        import fcntl
        import socket
        import time

        _not_a_file(self.rundir)
        lock = self.rundir / LOCK
        try:
            self.rundir.mkdir(parents=True, exist_ok=True)
            self.created = not os.path.lexists(lock)
            # O_NOFOLLOW: never lock (or write into) a file a link points at
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666 & ~_umask())
        except OSError as e:
            raise RunFileError(f"{self.rundir / LOCK}: cannot be opened: {e.strerror}; allowed: a directory "
                               "you may write in, without a link of that name (--out)") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunFileError(f"{self.rundir}: in use by another fibreflow run ({_holder(self.rundir / LOCK)}); "
                               "wait for it to end, or stop it (Ctrl-C or kill: it stops at a checkpoint) and "
                               "run again to resume") from None
        except OSError as e:  # a file system without locks (Lustre mounted without flock, some NFS)
            import sys

            print(f"fibreflow: warning: {lock}: cannot be locked ({e.strerror}); nothing stops a second run "
                  "in this directory at the same time", file=sys.stderr)
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()} since "
                     f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is None:
            return
        if self.created and not (self.rundir / OWNER).exists():
            # a directory the run was refused (another program's files): leave it as it was
            (self.rundir / LOCK).unlink(missing_ok=True)
        os.close(self.fd)  # releases the lock; the file stays (removing it would race a new holder)
        self.fd = None


def in_use(rundir: Path) -> str | None:
    """Who holds ``rundir`` (a run going on in it now), or None. A probe: it takes the lock shared
    for an instant, so a run starting at that very instant may be refused once."""
    import fcntl

    try:
        fd = os.open(Path(rundir) / LOCK, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _holder(Path(rundir) / LOCK)
    except OSError:  # no locks on this file system: nothing to tell
        return None
    finally:
        os.close(fd)
    return None
