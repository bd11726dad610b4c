"""Progress outside a terminal (a batch log, a pipe): a line every few percent, not a bar's
carriage returns."""
import io

from fibreflow.progress import pour_bar


def test_a_log_gets_lines_not_a_bar(capsys):
    bar, progress = pour_bar("x", 1e-3, 10000, stream=io.StringIO())
    for step in range(0, 10001, 10):
        progress(step, step * 1e-3, 1.0, 0.1, 0.01)
    bar.close()
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "\r" not in err and 18 <= len(lines) <= 22  # every 5 %
    assert lines[-1].startswith("pour x: 100.0% 10.000/10.000 s simulated")
