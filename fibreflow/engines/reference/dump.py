"""Reference-engine dumps in LAMMPS ``dump custom`` format (docs/files.md): one line per element
with its fibre and element ids, its centre, the end points of its axis, its velocity, radius and
whether it has been released. The analysis reads them as it reads the LAMMPS engine's."""
from __future__ import annotations

from pathlib import Path

import numpy as np

COLUMNS = "id mol type elem x y z ax ay az bx by bz vx vy vz radius released"


def frame_text(state, box: np.ndarray) -> str:
    a, b = state.ends()
    n = state.n
    r = state.prm[1]
    cols = np.column_stack([np.arange(1, n + 1), state.fibre, np.ones(n), state.elem, state.x, a, b, state.v,
                            np.full(n, r), state.active])
    head = [f"ITEM: TIMESTEP\n{state.step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff"]
    head += [f"{float(lo)!r} {float(hi)!r}" for lo, hi in box]
    head.append(f"ITEM: ATOMS {COLUMNS}")
    ints = "%d %d %d %d"
    fmt = " ".join([ints] + ["%.17g"] * 13 + ["%d"])
    lines = [fmt % tuple(row) for row in cols]
    return "\n".join(head + lines) + "\n"


def append_frame(path: Path, state, box: np.ndarray) -> None:
    with open(path, "a") as fh:
        fh.write(frame_text(state, box))
        fh.flush()


def write_final(path: Path, state, box: np.ndarray) -> None:
    from ...rundir import atomic_write

    atomic_write(Path(path), frame_text(state, box))
