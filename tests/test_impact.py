"""The impact record (fibreflow/plan/impact.py): each fibre's speed and tilt at its first touch,
against free fall worked by hand and on the reference engine."""
import math

import numpy as np
import pytest

from fibreflow.plan.impact import ImpactRecord, read_csv, write_csv
from fibreflow.run import run_scene
from fibreflow.scene import resolve

from .conftest import NEEDS_LAMMPS

NEEDS_LAMMPS_OK = not NEEDS_LAMMPS.args[0]

G, DT = 9.81, 1e-4


def _free(v0, steps):
    v = np.array(v0, float)
    v[2] -= G * steps * DT
    return v


def test_a_fibre_in_free_flight_is_never_counted_as_touched():
    rec = ImpactRecord(1, DT, G)
    ax = np.array([[1.0, 0.0, 1.0]])
    rec.entered([0], 0, np.array([[0.1, 0.0, -0.4]]), ax)
    for k in range(1, 200):  # round-off a thousand times a free fibre's own
        v = _free([0.1, 0.0, -0.4], 100 * k) + 1e-12
        assert rec.observe(100 * k, np.array([True]), v[None], ax) == 0
    assert rec.summary()["impact_fibres"] == 0 and math.isnan(rec.summary()["impact_speed_median_m_s"])


def test_a_run_where_no_fibre_touched_reads_back_empty(tmp_path):
    write_csv(tmp_path / "impacts.csv", ImpactRecord(2, DT, G))
    t = read_csv(tmp_path / "impacts.csv")
    assert all(len(v) == 0 for v in t.values())


def test_the_touch_is_placed_at_the_middle_of_the_check_interval_that_saw_it():
    rec = ImpactRecord(2, DT, G)
    ax = np.array([[0.0, 0.0, 1.0], [3.0, 0.0, 4.0]])  # upright; tilted asin(4/5) from the horizontal
    v0 = np.array([[0.0, 0.0, -0.4], [0.3, 0.0, -1.0]])
    rec.entered([0, 1], 0, v0, ax)
    v = np.array([_free(v0[0], 100), _free(v0[1], 100)])
    assert rec.observe(100, np.array([True, True]), v, ax) == 0
    v2 = np.array([_free(v0[0], 200), _free(v0[1], 200)])
    v2[1] *= 0.5  # fibre 1 hit something between steps 100 and 200
    assert rec.observe(200, np.array([True, True]), v2, ax) == 1
    t = rec.table()
    assert t["fibre"].tolist() == [1]
    assert t["time_s"][0] == pytest.approx(150 * DT)
    vz = -1.0 - G * 150 * DT
    assert t["vz_m_s"][0] == pytest.approx(vz) and t["speed_m_s"][0] == pytest.approx(math.hypot(0.3, vz))
    assert t["tilt_deg"][0] == pytest.approx(math.degrees(math.asin(0.8)))
    # once down, a fibre is never recorded again; a parked one (not active) is not watched
    assert rec.observe(300, np.array([False, True]), np.zeros((2, 3)), ax) == 0
    assert rec.table()["fibre"].tolist() == [1]


def test_the_record_goes_through_a_checkpoint_and_a_csv_unchanged(tmp_path):
    rec = ImpactRecord(3, DT, G)
    ax = np.tile([0.0, 1.0, 0.2], (3, 1))
    rec.entered([0, 1, 2], 0, np.tile([0.0, 0.0, -0.5], (3, 1)), ax)
    rec.observe(50, np.ones(3, bool), np.zeros((3, 3)), ax)  # every one stopped dead
    back = ImpactRecord.from_array(rec.array(), DT, G)
    assert np.array_equal(back.array(), rec.array(), equal_nan=True)
    write_csv(tmp_path / "impacts.csv", back)
    t = read_csv(tmp_path / "impacts.csv")
    assert t["fibre"].tolist() == [0, 1, 2]
    assert t["speed_m_s"] == pytest.approx(rec.table()["speed_m_s"], rel=1e-5)


@pytest.mark.parametrize("engine", ["reference", "lammps"])
def test_upright_fibres_dropped_one_length_meet_the_bed_at_free_fall_speed(tmp_path, engine):
    """Both engines, four upright fibres let go one fibre length (0.1 m) above the bed under
    each at 0.4 m/s down: each touches at sqrt(0.4^2 + 2 g h), within g x half a check (the record's
    bound), standing upright (90 degrees from the horizontal, within the cone's 1 degree)."""
    h, u0, check = 0.1, 0.4, 0.01
    if engine == "lammps" and not NEEDS_LAMMPS_OK:
        pytest.skip("this LAMMPS build lacks the styles fibreflow's decks use")
    raw = {"name": "drop", "scene": "pour", "engine": engine, "seed": 2,
           "fibre": {"model": "rigid", "aspect_ratio": 10.0},
           "vessel": {"diameter": 0.21, "height": 1.0},
           "pour": {"count": 4, "drop_height": h / 0.1, "tilt_deg": 1.0, "horizontal_speed": 0.0,
                    "initial_speed": u0, "arrival_rate": 200.0},
           "run": {"max_time": 3.0, "check_interval": check}}
    s = run_scene(resolve(raw), tmp_path / "r")
    t = read_csv(tmp_path / "r" / "impacts.csv")
    assert s["impact_fibres"] == 4 and len(t["fibre"]) == 4
    v = math.sqrt(u0 ** 2 + 2 * 9.81 * h)
    assert np.all(np.abs(t["speed_m_s"] - v) <= 9.81 * check / 2 + 1e-3), (t["speed_m_s"], v)
    assert np.all(t["tilt_deg"] >= 89.0)
