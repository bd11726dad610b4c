"""fibreflow.analysis.wakes.late_strike on a dump written by hand: which fibres slept as the late
fibre came in, which it woke, which woken fibre nothing links to the strike, how many moved and
how far (docs/model.md, "Sleeping fibres": a sleeper's velocities are exactly zero in the dump)."""
import numpy as np

from fibreflow import dumps
from fibreflow.analysis.wakes import late_strike

D = 0.01
BOX = np.array([[-1.0, 1.0], [-1.0, 1.0], [0.0, 1.0]])


def _frame(step, centres, speeds, released):
    """Four one-element fibres along x, 0.1 m long, centred at ``centres``, moving along x."""
    c = np.asarray(centres, float)
    half = np.array([0.05, 0.0, 0.0])
    v = np.column_stack([speeds, np.zeros(4), np.zeros(4)])
    return dumps.frame_text(step, BOX, np.arange(1, 5), np.arange(1, 5), np.ones(4), c, c - half, c + half, v,
                            D / 2, released)


def test_the_strike_wakes_its_island_and_a_far_fibre_woken_is_not_of_it(tmp_path):
    # fibres 1 and 2 side by side (1.2 d apart), 3 far off, 4 the late one, above fibre 1
    bed = [[0.0, 0.0, D / 2], [0.0, 1.2 * D, D / 2], [0.5, 0.5, D / 2], [0.0, 0.0, 0.3]]
    text = _frame(0, bed, [0.0, 0.0, 0.0, 0.0], [1, 1, 1, 0])  # the bed asleep, the late fibre not in
    landed = [list(p) for p in bed]
    landed[3] = [0.0, 0.0, 1.3 * D]  # on fibre 1
    text += _frame(10, landed, [0.0, 0.0, 0.0, -1.0], [1, 1, 1, 1])
    landed[0] = [0.002, 0.0, D / 2]  # fibre 1 pushed 0.2 d along x, and 2 beside it a little
    landed[1] = [0.0002, 1.2 * D, D / 2]
    landed[2] = [0.5, 0.5, D / 2]  # fibre 3 woken where nothing reached it, not moved
    text += _frame(20, landed, [0.02, 0.007, 1e-9, -0.1], [1, 1, 1, 1])
    (tmp_path / "dump.lammpstrj").write_text(text)
    hit = late_strike(tmp_path, 1, D, speeds=(0.005, 0.01), shifts=(0.01, 0.1))
    assert hit == {"bed_fibres": 3, "asleep_before": 3, "woken": 3, "unreached": 1,
                   "moved": {0.005: 2, 0.01: 1}, "shifted": {0.01: 2, 0.1: 1}}
