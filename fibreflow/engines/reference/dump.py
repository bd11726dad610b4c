"""The reference engine's frames in fibreflow's dump format (fibreflow.dumps): one element row each,
with its axis end points."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ... import dumps


def frame_text(state, box: np.ndarray) -> str:
    a, b = state.ends()
    return dumps.frame_text(state.step, box, np.arange(1, state.n + 1), state.fibre, state.elem, state.x, a, b,
                            state.v, state.prm[1], (state.active > 0).astype(np.uint8))  # asleep (2) is released


def append_frame(path: Path, state, box: np.ndarray) -> None:
    dumps.append_frame(path, frame_text(state, box))


def write_final(path: Path, state, box: np.ndarray) -> None:
    from ...rundir import atomic_write

    atomic_write(Path(path), frame_text(state, box))
