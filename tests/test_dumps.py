"""The dump format (fibreflow.dumps): frames cut at a step keep whole frames only."""
from fibreflow.dumps import truncate as truncate_dump


def test_truncate_dump_keeps_whole_frames_before_the_step(tmp_path):
    frame = "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\nITEM: ATOMS id x\n1 0.1\n2 0.2\n"
    p = tmp_path / "d.lammpstrj"
    p.write_text(frame.format(0) + frame.format(100) + frame.format(200) + frame.format(300)[:-12])
    assert truncate_dump(p, 200) == 2
    assert p.read_text() == frame.format(0) + frame.format(100)
    p.write_text(frame.format(0) + frame.format(100)[:-5])  # a frame cut short by a kill
    assert truncate_dump(p, 10**9) == 1


import numpy as np
import pytest

from fibreflow import dumps
from fibreflow.errors import RunFileError

HEAD = "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff\n-1 1\n-2 2\n0 {top}\nITEM: ATOMS id mol x v\n"


def _frame(step, rows, top=3, sep=" ", end=""):
    return HEAD.format(step=step, n=len(rows), top=top) + "".join(sep.join(map(str, r)) + end + "\n" for r in rows)


def test_the_frame_index_holds_each_frame_and_its_rows_read_as_numbers(tmp_path):
    a = [(2, 1, 0.25, -1e-7), (1, 1, 0.125, 3.5)]
    b = [(1, 1, 1.5e-3, 0), (2, 1, -0.75, 2)]
    p = tmp_path / "d.lammpstrj"
    p.write_text(_frame(0, a) + _frame(40, b, top=2.5))
    fr = dumps.index(p, 2)
    assert [(f.step, f.n, f.columns) for f in fr] == [(0, 2, ["id", "mol", "x", "v"]), (40, 2, ["id", "mol", "x", "v"])]
    assert fr[1].box.tolist() == [[-1, 1], [-2, 2], [0, 2.5]]
    buf = p.read_bytes()
    assert np.array_equal(dumps.rows(buf, fr[0]), np.array(a, float))  # exact: the same decimal parse
    assert np.array_equal(dumps.rows(buf, fr[1]), np.array(b, float))
    assert dumps.verify(p, 2) == 2
    # a peer's dump may pad its fields: the slow check takes it
    p.write_text(_frame(0, a, sep="  ", end=" "))
    assert np.array_equal(dumps.rows(p.read_bytes(), dumps.index(p)[0]), np.array(a, float))


@pytest.mark.parametrize("cut", [5, 12, 30])
def test_a_frame_cut_short_or_of_another_size_is_a_clear_error(tmp_path, cut):
    rows = [(i, 1, 0.5 * i, 0) for i in range(1, 5)]
    p = tmp_path / "d.lammpstrj"
    text = _frame(0, rows) + _frame(10, rows)
    p.write_text(text[:-cut])
    with pytest.raises(RunFileError, match="step 10 is cut short"):
        dumps.index(p)
    p.write_text(text)
    with pytest.raises(RunFileError, match="holds 4 of the run's 5"):
        dumps.index(p, 5)
    p.write_text(text.replace("\n2 1 1.0 0\n", "\n2 1 1.0\n", 1))  # a row short of a field
    with pytest.raises(RunFileError, match=r"step 0 is cut short \(3 of 4 whole rows\)"):
        dumps.index(p)
    p.write_text(text.replace("ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n4\n", "ITEM: TIMESTEP\n10\nITEM: NUMB"))
    with pytest.raises(RunFileError, match="header is incomplete"):
        dumps.index(p)
    p.write_text(text.replace("\n3 1 1.5 0\n", "\n3 1 x.5 0\n", 1))  # not a number: the parse tells
    with pytest.raises(RunFileError, match="does not read as 4 rows of 4 numbers"):
        dumps.rows(p.read_bytes(), dumps.index(p)[0])
