"""Long physics checks against the paper's tables (marker slow: `python -m pytest -m slow`, several
minutes each on the reference engine). Each pours one of the paper's presets with the default fill
and compares the bed with the paper's numbers at a tolerance worked out from the committed seeds of
the same cell (``one_seed_tolerance``)."""
import csv
import math
from pathlib import Path

import pytest
from scipy import stats

from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve

RUNS = Path(__file__).parents[1] / "runs"
pytestmark = pytest.mark.slow
AGREES = 0.03  # the band in which a cell counts as reproducing the paper (issue 33's rule)


def one_seed_tolerance(table: str, case: str) -> float:
    """The paper's agreement band widened by where one more seed of the cell falls, 95% of the time:
    the t prediction half-width t(0.975, n - 1) sd sqrt(1 + 1/n) over the cell's committed
    reference-engine seeds (runs/results/TABLE/cases.csv), as one seed is poured here."""
    with open(RUNS / "results" / table / "cases.csv") as fh:
        row = next(r for r in csv.DictReader(fh) if r["case"] == case and r["engine"] == "reference")
    n, sd = int(row["settled"]), float(row["vf_sensor_sd"])
    return AGREES + float(stats.t.ppf(0.975, n - 1)) * sd * math.sqrt(1 + 1 / n)


def _pour(name: str, tmp_path, **over) -> dict:
    raw = load_scene(RUNS / f"{name}.toml").to_dict()
    raw["engine"] = "reference"
    for section, values in over.items():
        raw[section] = {**raw.get(section, {}), **values}
    s = run_scene(resolve(raw), tmp_path)
    assert s["status"] == "settled", s.get("reason")
    return s


def test_rigid_lambda_20_lies_near_horizontal_and_packs_as_table_4(tmp_path):
    """Table 1's lambda = 20 (700 rigid fibres): Fig. 10's 'most particles near horizontal', and
    Table 4's sensor-cell fraction 0.238."""
    s = _pour("table1_rigid_l20", tmp_path)
    assert s["s2"] < 0.0 and s["share_within_30_deg"] > 0.5
    assert s["vf_sensor"] == pytest.approx(0.238, abs=one_seed_tolerance("table1_rigid", "aspect_ratio20_diameter0.41_count700"))
    assert s["max_overlap_over_d"] < 0.1


@pytest.fixture(scope="module")
def base_case(tmp_path_factory) -> dict:
    return _pour("table3_flexible_l20", tmp_path_factory.mktemp("base_case"))


def test_flexible_base_case_has_no_net_vertical_alignment(base_case):
    """Table 3's base case (1000 flexible fibres, lambda = 20, n_elem 3): Fig. 16's 'more general
    orientation' has no alignment towards the vertical (S below +0.05)."""
    assert base_case["s2"] < 0.05
    assert base_case["max_overlap_over_d"] < 0.1


@pytest.mark.xfail(strict=True, reason="fibreflow's flexible base case packs looser than the paper's "
                   "(0.29 against 0.361 on the default fill, runs/results/flexible_gap.md); strict: a change that closes the gap "
                   "makes this pass and must update the report")
def test_flexible_base_case_packs_as_table_5(base_case):
    tol = one_seed_tolerance("table4", "aspect_ratio20_diameter0.41_count1000_n_elem3")
    assert base_case["vf_sensor"] == pytest.approx(0.361, abs=tol)
