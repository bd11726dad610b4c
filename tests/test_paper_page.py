"""The page of how well fibreflow reproduces the paper: regenerated from the committed studies, it
must equal the committed page (a study kept without `fibreflow paper` leaves it stale); its verdicts
and its matching of the paper's rows, on constructed cases."""
import math
from pathlib import Path

import pytest

from fibreflow.studies.paper_page import PAGE, page, reproduces, verdict

RESULTS = Path(__file__).parents[1] / "runs" / "results"


def test_the_committed_page_is_current():
    text, points = page(RESULTS)
    assert (RESULTS / PAGE).read_text() == text, "stale: run `fibreflow paper` and commit runs/results/paper_comparison.*"
    assert points and all(p["engine"] in ("reference", "lammps") for p in points)


@pytest.mark.parametrize("diff, half, word", [
    (-0.029, math.nan, "agrees"),  # within the tolerance, whatever the interval
    (-0.031, 0.005, "looser by 0.031"),
    (-0.08, 0.041, "agrees"),  # within twice the half-width: the seeds cannot tell
    (0.05, 0.02, "denser by 0.050"),
    (math.nan, math.nan, "not run"),
])
def test_verdicts_in_words(diff, half, word):
    assert verdict(diff, half) == word


def _ident(varied="none", value=None, model="flexible", n=3, lam=20.0):
    return {"model": model, "aspect_ratio": lam, "n_elem": n, "varied": varied, "value": value}


def _row(varied, value, table="table7", model="flexible", n="3", lam="20"):
    return {"table": table, "model": model, "aspect_ratio": lam, "n_elem": n, "varied": varied,
            "value": "" if value is None else str(value), "measure": "larger_cell", "vf": "0.3"}


def test_a_row_varied_at_the_base_value_is_the_base_case():
    assert reproduces(_ident(), _row("friction", 0.2))  # Table 7's friction 0.2 is the base case
    assert reproduces(_ident(), _row("initial_speed", 0.40, table="table5"))
    assert reproduces(_ident(), _row("stiffness", 4.7e4, table="table6"))
    assert not reproduces(_ident(), _row("friction", 0.4))
    assert reproduces(_ident("friction", 0.4), _row("friction", 0.4))
    assert not reproduces(_ident(n=5), _row("friction", 0.2))
    assert not reproduces(_ident(model="rigid", n=1), _row("friction", 0.2))


def test_seeds_count_what_ran_and_cases_read_in_the_papers_terms():
    from fibreflow.studies.compare import _label, _seeds

    # 3 of 5 planned seeds run, all at rest: not "3/5", which reads as two failures
    assert _seeds({"settled": 3, "ran": 3, "runs": 5}) == "3/3 (5 planned)"
    assert _seeds({"settled": 2, "ran": 3, "runs": 3}) == "2/3"
    assert _label({"ident": _ident(n=5, lam=30.0)}) == "λ 30, n_elem 5"
    assert _label({"ident": _ident("friction", 0.4, model="rigid", n=1)}) == "λ 20, rigid, friction 0.4"
