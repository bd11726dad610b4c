"""The dump format, for both engines (docs/files.md, "Dump columns"): LAMMPS ``dump custom`` text,
one frame per ITEM: TIMESTEP block, sorted by id. The LAMMPS engine's rows are spheres, the
reference engine's are elements with the end points of their axes. Everything that writes, reads,
cuts or names these columns asks this module."""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: sphere rows (LAMMPS): the deck's dump and the final write_dump print these fields, renamed so
LAMMPS_FIELDS = "id mol type i_elem x y z vx vy vz radius v_rel"
LAMMPS_RENAMES = "colname i_elem elem colname v_rel released"
LAMMPS_COLUMNS = "id mol type elem x y z vx vy vz radius released"
#: element rows (reference engine): centre, axis end points a and b, velocity of the centre
REFERENCE_COLUMNS = "id mol type elem x y z ax ay az bx by bz vx vy vz radius released"
ENDS = ("ax", "ay", "az", "bx", "by", "bz")


def columns(path: Path) -> list[str]:
    """The column names of a dump file (its first frame)."""
    with open(path) as fh:
        for line in fh:
            if line.startswith("ITEM: ATOMS"):
                return line.split()[2:]
    raise ValueError(f"{path}: no ITEM: ATOMS line: not a dump file")


def read_frame(path: Path) -> tuple[list[str], np.ndarray]:
    """Columns and rows of a single-frame dump file (the final state)."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    head = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    cols = lines[head].split()[2:]
    data = np.loadtxt(lines[head + 1:], ndmin=2)
    return cols, data


def frame_text(step: int, box: np.ndarray, ids, fibre, elem, x, a, b, v, radius: float, released) -> str:
    """One frame of element rows (the reference engine's)."""
    n = len(ids)
    cols = np.column_stack([ids, fibre, np.ones(n), elem, x, a, b, v, np.full(n, radius), released])
    head = [f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff"]
    head += [f"{float(lo)!r} {float(hi)!r}" for lo, hi in box]
    head.append(f"ITEM: ATOMS {REFERENCE_COLUMNS}")
    fmt = " ".join(["%d %d %d %d"] + ["%.17g"] * 13 + ["%d"])
    lines = [fmt % tuple(row) for row in cols]
    return "\n".join(head + lines) + "\n"


def append_frame(path: Path, text: str) -> None:
    with open(path, "a") as fh:
        fh.write(text)
        fh.flush()


def truncate(path: Path, before_step: int) -> int:
    """Keep only the complete frames of a dump file with timestep < ``before_step`` (a resumed run
    writes the rest again). Rewrites the file atomically; returns the number of frames kept."""
    from .rundir import atomic_write

    path = Path(path)
    if not path.exists():
        return 0
    lines = path.read_text().splitlines(keepends=True)
    keep, i, frames = 0, 0, 0
    while i < len(lines) and lines[i].startswith("ITEM: TIMESTEP"):
        try:
            step = int(lines[i + 1])
            n = int(lines[i + 3])
        except (IndexError, ValueError):
            break
        end = i + 9 + n
        if step >= before_step or end > len(lines) or not lines[end - 1].endswith("\n"):
            break
        i = keep = end
        frames += 1
    atomic_write(path, "".join(lines[:keep]))
    return frames


def verify(path: Path, n_atoms: int | None = None) -> int:
    """The number of frames of a dump file, each whole and (if given) of ``n_atoms`` rows; a frame cut
    short or of another size is a RunFileError naming the file and the step."""
    from .errors import RunFileError

    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise RunFileError(f"{path}: cannot be read as a dump: {e}") from None
    i, frames = 0, 0
    while i < len(lines):
        if lines[i] != "ITEM: TIMESTEP":
            raise RunFileError(f"{path}: line {i + 1} is not the start of a frame: not a dump fibreflow wrote")
        try:
            step, n = int(lines[i + 1]), int(lines[i + 3])
            cols = lines[i + 8]
        except (IndexError, ValueError):
            raise RunFileError(f"{path}: the frame at line {i + 1} is cut short (its header is incomplete); "
                               "a run killed while writing it resumes with `fibreflow run DIR`") from None
        rows = lines[i + 9:i + 9 + n]
        width = len(cols.split()) - 2
        if len(rows) < n or any(len(r.split()) != width for r in rows):
            raise RunFileError(f"{path}: the frame of step {step} is cut short ({sum(len(r.split()) == width for r in rows)}"
                               f" of {n} whole rows); a run killed while writing it resumes with `fibreflow run DIR`")
        if n_atoms is not None and n != n_atoms:
            raise RunFileError(f"{path}: the frame of step {step} holds {n} of the run's {n_atoms} atoms (or "
                               "elements): not this run's dump")
        i += 9 + n
        frames += 1
    if not frames:
        raise RunFileError(f"{path}: no frame")
    return frames
