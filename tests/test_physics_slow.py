"""Long physics checks against the paper's tables (marker slow: `python -m pytest -m slow`, several
minutes each on the reference engine). Each pours one of the paper's presets with the default fill
and compares the bed with the paper's numbers at a stated tolerance: the spread of three seeds in
runs/results/fill_study.md, doubled, as one seed is poured here."""
from pathlib import Path

import pytest

from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve

RUNS = Path(__file__).parents[1] / "runs"
pytestmark = pytest.mark.slow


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
    assert s["vf_sensor"] == pytest.approx(0.238, abs=0.04)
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
                   "(0.29 against 0.361, runs/results/fill_study.md); strict: a change that closes the gap "
                   "makes this pass and must update the report")
def test_flexible_base_case_packs_as_table_5(base_case):
    assert base_case["vf_sensor"] == pytest.approx(0.361, abs=0.04)
