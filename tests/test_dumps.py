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
