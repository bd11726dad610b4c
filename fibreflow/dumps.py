"""The dump format, for both engines (docs/files.md, "Dump columns"): LAMMPS ``dump custom`` text,
one frame per ITEM: TIMESTEP block, sorted by id. The LAMMPS engine's rows are spheres, the
reference engine's are elements with the end points of their axes. Everything that writes, reads,
cuts or names these columns asks this module."""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: sphere rows (LAMMPS): the deck's dump and the final write_dump print these fields, renamed so
LAMMPS_FIELDS = "id mol type i_elem x y z vx vy vz radius v_rel"
LAMMPS_RENAMES = "colname i_elem elem colname v_rel released"
LAMMPS_COLUMNS = "id mol type elem x y z vx vy vz radius released"
#: element rows (reference engine): centre, axis end points a and b, velocity of the centre
REFERENCE_COLUMNS = "id mol type elem x y z ax ay az bx by bz vx vy vz radius released"
ENDS = ("ax", "ay", "az", "bx", "by", "bz")
#: a frame may begin with LAMMPS's "ITEM: UNITS" (`dump_modify units yes`: the first frame a dump
#: command writes; the OVITO export: every frame) and "ITEM: TIME" (s) before its TIMESTEP; the
#: runs' own dumps carry neither (MDAnalysis's stock reader refuses them)
UNITS = "si"
UNITS_ITEM, TIME_ITEM, STEP_ITEM = b"ITEM: UNITS\n", b"ITEM: TIME\n", b"ITEM: TIMESTEP\n"


def _frame_start(buf: bytes, pos: int) -> tuple[str | None, float | None, int]:
    """(units, time, where the TIMESTEP item starts) of a frame beginning at ``pos``: its optional
    UNITS and TIME items read and passed over. ValueError if either is malformed."""
    units = time = None
    if buf.startswith(UNITS_ITEM, pos):
        nl = buf.index(b"\n", pos + len(UNITS_ITEM))
        units = buf[pos + len(UNITS_ITEM):nl].decode().strip()
        pos = nl + 1
    if buf.startswith(TIME_ITEM, pos):
        nl = buf.index(b"\n", pos + len(TIME_ITEM))
        time = float(buf[pos + len(TIME_ITEM):nl])
        pos = nl + 1
    return units, time, pos


def _next_frame(buf: bytes, pos: int) -> int:
    """Where the next frame after ``pos`` (a line start) begins, its UNITS and TIME items included,
    or the end of ``buf``. Found from its TIMESTEP item and looked back from there (a search for
    the rarer items would run on to the end of the file for every frame)."""
    nxt = buf.find(b"\n" + STEP_ITEM, pos - 1)
    if nxt < 0:
        return len(buf)
    start = nxt + 1
    for item in (TIME_ITEM, UNITS_ITEM):  # each a name line and one value line just before
        prev = buf.rfind(b"\n", max(pos - 1, 0), start - 1)  # the start of the value line
        head = buf.rfind(b"\n", max(pos - 1, 0), prev) if prev >= 0 else -1
        if prev >= 0 and head >= pos - 1 and buf.startswith(item, head + 1) and head + 1 + len(item) == prev + 1:
            start = head + 1
    return start


def columns(path: Path) -> list[str]:
    """The column names of a dump file (its first frame)."""
    with open(path) as fh:
        for line in fh:
            if line.startswith("ITEM: ATOMS"):
                return line.split()[2:]
    raise ValueError(f"{path}: no ITEM: ATOMS line: not a dump file")


def first_frame_text(path: Path) -> str:
    """The first frame of a dump file from its TIMESTEP item on, as plain LAMMPS dump text (its
    UNITS and TIME items left out): for readers that expect a frame to begin with TIMESTEP."""
    with open(path, "rb") as fh:
        _, _, at = _frame_start(fh.read(4096), 0)
        fh.seek(at)
        head = [fh.readline() for _ in range(9)]
        try:
            n = int(head[3])
        except (IndexError, ValueError):
            from .errors import RunFileError

            raise RunFileError(f"{path}: its first frame's header is incomplete: not a dump fibreflow wrote") from None
        rows = [fh.readline() for _ in range(n)]
    return b"".join(head + rows).decode()


def read_frame(path: Path) -> tuple[list[str], np.ndarray]:
    """Columns and rows of a single-frame dump file (the final state)."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    head = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    cols = lines[head].split()[2:]
    data = np.loadtxt(lines[head + 1:], ndmin=2)
    return cols, data


def table_frame(step: int, box: np.ndarray, columns: str, table: np.ndarray, time: float | None = None) -> str:
    """One frame of ``table``'s rows under ``columns``: the first four (id mol type elem) and the
    last (released) as integers, the rest at full precision; headed by UNITS and TIME when ``time``
    is given."""
    n = len(table)
    head = [f"ITEM: UNITS\n{UNITS}\nITEM: TIME\n{float(time)!r}"] if time is not None else []
    head += [f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff"]
    head += [f"{float(lo)!r} {float(hi)!r}" for lo, hi in box]
    head.append(f"ITEM: ATOMS {columns}")
    fmt = " ".join(["%d %d %d %d"] + ["%.17g"] * (len(columns.split()) - 5) + ["%d"])
    return "\n".join(head + [fmt % tuple(row) for row in table]) + "\n"


def frame_text(step: int, box: np.ndarray, ids, fibre, elem, x, a, b, v, radius: float, released) -> str:
    """One frame of element rows (the reference engine's)."""
    n = len(ids)
    cols = np.column_stack([ids, fibre, np.ones(n), elem, x, a, b, v, np.full(n, radius), released])
    return table_frame(step, box, REFERENCE_COLUMNS, cols)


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
    buf = path.read_bytes()
    keep, pos, frames = 0, 0, 0
    while pos < len(buf):
        try:
            _, _, at = _frame_start(buf, pos)
            if not buf.startswith(STEP_ITEM, at):
                break
            head, rows_at = [], at
            for _ in range(9):
                nl = buf.index(b"\n", rows_at)
                head.append(buf[rows_at:nl])
                rows_at = nl + 1
            step, n = int(head[1]), int(head[3])
        except (IndexError, ValueError):  # a header cut short
            break
        rows = buf[rows_at:_next_frame(buf, rows_at)]  # its rows (and, after the last frame, any text cut short)
        whole = rows.split(b"\n", n)
        if step >= before_step or len(whole) <= n:
            break  # from here on the run writes again, or the frame is cut short
        pos = keep = rows_at + len(rows) - len(whole[n])
        frames += 1
    atomic_write(path, buf[:keep].decode())
    return frames


def gap_before(path: Path, step: int, every: int) -> str | None:
    """After a resume's ``truncate``: the words for a series that lost frames before the checkpoint
    at ``step`` (a dump cut short by a full disk or a crash, frames written every ``every`` steps),
    or None when its last frame is within two intervals of the checkpoint."""
    frames = index(path) if Path(path).exists() and Path(path).stat().st_size else []
    last = frames[-1].step if frames else None
    if last is not None and last >= step - 2 * every:
        return None
    since = "it has no frame" if last is None else f"its last frame is of step {last}"
    return (f"{Path(path).name} lost frames before the checkpoint of step {step} ({since}; frames every {every} "
            "steps): the packing series has a gap there; the final state and its analysis are whole")


@dataclass(frozen=True)
class Frame:
    """Where one frame of a dump file lies: its step, row count, box bounds (3 x 2), column names,
    and the byte range [start, end) of its rows (whole lines)."""
    step: int
    n: int
    box: np.ndarray
    columns: list
    start: int
    end: int
    time: float | None = None  # the frame's ITEM: TIME, s (None: a dump without it)
    units: str | None = None  # the dump's ITEM: UNITS as last given at or before this frame


def index(path: Path, n_atoms: int | None = None) -> list[Frame]:
    """Every frame of a dump file, each checked whole: its header complete, exactly n rows of as many
    fields as it has columns, and (if given) of ``n_atoms`` rows. A frame cut short or of another size
    is a RunFileError naming the file and the step. One pass of C-level byte searches (no Python
    loop over rows): what the analysis and ``verify`` read the dump through."""
    from .errors import RunFileError

    path = Path(path)
    try:
        buf = path.read_bytes()
    except OSError as e:
        raise RunFileError(f"{path}: cannot be read as a dump: {e}") from None
    frames, pos, line, units = [], 0, 1, None
    while pos < len(buf):
        try:
            said, time, at = _frame_start(buf, pos)
        except ValueError:
            raise RunFileError(f"{path}: the UNITS or TIME item at line {line} is malformed") from None
        units = said if said is not None else units
        line += buf.count(b"\n", pos, at)
        pos = at
        if not buf.startswith(STEP_ITEM, pos):
            raise RunFileError(f"{path}: line {line} is not the start of a frame: not a dump fibreflow wrote")
        head, rows_at = [], pos
        for _ in range(9):
            nl = buf.find(b"\n", rows_at)
            if nl < 0:
                break
            head.append(buf[rows_at:nl])
            rows_at = nl + 1
        try:
            step, n = int(head[1]), int(head[3])
            box = np.array([[float(v) for v in h.split()[:2]] for h in head[5:8]])
            cols = head[8].decode().split()[2:]
            if box.shape != (3, 2) or not head[8].startswith(b"ITEM: ATOMS"):
                raise ValueError
        except (IndexError, ValueError, UnicodeDecodeError):
            raise RunFileError(f"{path}: the frame at line {line} is cut short (its header is incomplete); "
                               "a run killed while writing it resumes with `fibreflow run DIR`") from None
        end = _next_frame(buf, rows_at)
        block = buf[rows_at:end]
        whole = block.count(b"\n")
        # fields per row: single spaces between them is what both engines write (a C count); anything
        # else (a peer's dump) is split to be sure
        spaced = block.count(b" ") == n * (len(cols) - 1)
        if whole != n or (n and not block.endswith(b"\n")) or not (spaced or len(block.split()) == n * len(cols)):
            good = sum(len(r.split()) == len(cols) for r in block.split(b"\n")[:n])
            raise RunFileError(f"{path}: the frame of step {step} is cut short ({good} of {n} whole rows); "
                               "a run killed while writing it resumes with `fibreflow run DIR`")
        if n_atoms is not None and n != n_atoms:
            raise RunFileError(f"{path}: the frame of step {step} holds {n} of the run's {n_atoms} atoms (or "
                               "elements): not this run's dump")
        frames.append(Frame(step, n, box, cols, rows_at, end, time, units))
        pos, line = end, line + 9 + n
    if not frames:
        raise RunFileError(f"{path}: no frame")
    return frames


def rows(buf, frame: Frame) -> np.ndarray:
    """The rows of one indexed frame as an (n, columns) float array, parsed in C. ``buf``: the file's
    bytes (or an mmap of it)."""
    from .errors import RunFileError

    try:
        with warnings.catch_warnings():  # older numpy warns where newer raises
            warnings.simplefilter("error", DeprecationWarning)
            data = np.fromstring(bytes(buf[frame.start:frame.end]).decode("ascii", "replace"), sep=" ")
    except (ValueError, DeprecationWarning):  # a field that is not a number
        data = np.zeros(0)
    if data.size != frame.n * len(frame.columns):
        raise RunFileError(f"the dump frame of step {frame.step} does not read as {frame.n} rows of "
                           f"{len(frame.columns)} numbers")
    return data.reshape(frame.n, len(frame.columns))


def verify(path: Path, n_atoms: int | None = None) -> int:
    """The number of frames of a dump file, each whole and (if given) of ``n_atoms`` rows (``index``)."""
    return len(index(path, n_atoms))
