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


@pytest.mark.parametrize("sweep, table, values", [
    ("table2", "table2", {0.1, 0.3}), ("table5", "table5", {0.32, 0.48}),
    ("table6", "table6", {2.35e4, 9.4e4}), ("table7", "table7", {0.1, 0.4})])
def test_each_shipped_sweeps_varied_cases_match_their_papers_rows_and_no_other(sweep, table, values):
    """The comparison's matching of a case to the paper's rows, on the shipped sweeps' own scenes:
    each varied case finds exactly its table's rows at its value (one per measure the table gives),
    and the case at the base value finds the base case's rows (reproduces(), as the page uses)."""
    from fibreflow.studies.compare import identity, matches, paper_rows
    from fibreflow.studies.sweep import load_sweep

    rows = paper_rows()
    sw = load_sweep(Path(__file__).parents[1] / "runs" / "sweeps" / f"{sweep}.toml")
    seen = set()
    for case in sw.cases:
        ident = identity(next(r.scene for r in sw.runs if r.case == case))
        got = matches(ident, rows)
        if ident["varied"] == "none":  # the base value: the base case's rows, and its table's row at that value
            assert all(r["varied"] == "none" for r in got)
            assert any(r["table"] == table and reproduces(ident, r) for r in rows)
            continue
        assert got and {r["table"] for r in got} == {table}, (case, got)
        assert {round(float(r["value"]), 6) for r in got} == {round(ident["value"], 6)}
        per_measure = [r["measure"] for r in got]
        assert len(per_measure) == len(set(per_measure))  # one row per measure
        seen.add(round(ident["value"], 6))
    assert seen == {round(v, 6) for v in values}


def test_the_report_gives_z_in_units_of_the_interval(tmp_path):
    """compare's report on hand-made summaries of a Table 5 case (the base case released at 0.32 m/s):
    its sensor-cell row shows the seeds' mean ± 95% half-width and z = (paper − mean) / half-width,
    worked out here from a printed t quantile."""
    from fibreflow import rundir as rd
    from fibreflow.studies.compare import compare
    from fibreflow.studies.pool import prepare
    from fibreflow.studies.sweep import load_sweep

    (tmp_path / "base.toml").write_text('name = "b"\nscene = "pour"\nengine = "reference"\n[fibre]\n'
                                        'aspect_ratio = 20.0\nn_elem = 3\n[vessel]\ndiameter = 0.41\n'
                                        '[pour]\ncount = 20\n')
    (tmp_path / "t5.toml").write_text('name = "t5"\nbase = "base.toml"\nseeds = [1, 2, 3]\n'
                                      '[grid]\n"pour.initial_speed" = [0.32]\n')
    out = tmp_path / "out"
    vals = {1: 0.28, 2: 0.30, 3: 0.29}
    for r, d in prepare(load_sweep(tmp_path / "t5.toml"), out):
        rd.write_json(d / rd.SUMMARY, {"status": "settled", "vf_sensor": vals[r.seed], "vf_larger": vals[r.seed],
                                       "vf_bed": vals[r.seed] - 0.05, "s2": -0.4, "share_within_30_deg": 0.9,
                                       "wall_time_s": 1.0, "resolved_scene": r.scene.to_dict()})
    text = compare(out / "t5").read_text()
    row = next(l for l in text.splitlines() if "| sensor_cell |" in l and "table5" in l)
    cells = [c.strip() for c in row.strip("|").split("|")]
    half = 4.3027 * 0.01 / math.sqrt(3)  # t(0.975, 2) x the seeds' sd / root 3
    assert cells[4] == f"0.290 ± {half:.3f}" and cells[5] == "0.382"
    assert float(cells[7]) == pytest.approx((0.382 - 0.29) / half, abs=0.05)
