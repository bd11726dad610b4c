"""Progress outside a terminal (a batch log, a pipe): a line every few percent, not a bar's
carriage returns; fibres in with the fill's time left once its rate is known, then the settling."""
import io

import fibreflow.progress as pr
from fibreflow.progress import pour_bar


def test_a_log_gets_lines_not_a_bar():
    out = io.StringIO()
    bar, progress = pour_bar("x", 1e-3, 10000, stream=out)
    for step in range(0, 10001, 10):
        progress(step, step * 1e-3, 1.0, 0.1, 0.01)
    bar.close()
    err = out.getvalue()
    lines = err.splitlines()
    assert "\r" not in err and 18 <= len(lines) <= 22  # every 5 % of the simulated time
    assert lines[-1].startswith("pour x: 10.000 s simulated (of at most 10.000)")


def test_the_fill_counts_fibres_in_and_says_how_long_it_has_left(monkeypatch):
    """100 fibres entering at 2 a wall second: after the rate is known the line says how long the fill
    has left ((100 - n) / 2 s); once all are in, the bed is settling and the lines follow the time."""
    clock = [0.0]
    monkeypatch.setattr(pr.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    bar, progress = pour_bar("x", 1e-3, 100000, stream=out, n_fibres=100)
    for k in range(0, 101):  # one fibre in every half second of wall time, 0.05 s simulated each
        clock[0] = 0.5 * k
        progress(50 * k, 0.05 * k, 1e-3, 0.5, 0.02, k)
    for k in range(1, 50):  # settling
        clock[0] = 50.0 + k
        progress(5000 + 100 * k, 5.0 + 0.1 * k, 1e-6, 0.01, 0.0, 100)
    lines = out.getvalue().splitlines()
    first = next(l for l in lines if "fibres in" in l and "fill about" in l)
    n = int(first.split(": ")[1].split("/")[0])
    assert f"fill about {(100 - n) / 2:.0f} s more" in first
    assert not any("fill about" in l for l in lines if l.startswith("pour x: 0/"))  # no rate yet, no guess
    assert sum("/100 fibres in" in l for l in lines) >= 18  # every 5% of the fibres
    assert any(l.startswith("pour x: all 100 fibres in, settling; ") for l in lines)
