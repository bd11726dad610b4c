"""Pour and settle on LAMMPS: small pours of each fibre model come to rest in the vessel with a
bed height their fibre volume allows; the same seed gives the same bed; impossible scenes are
refused before LAMMPS starts."""
import math

import numpy as np
import pytest

from fibreflow.build import fibre_model
from fibreflow.chain import fibre_body
from fibreflow.placement import place
from fibreflow.pour import read_dump_frame
from fibreflow.run import run_scene
from fibreflow.scene import SceneError, resolve

R = 0.105


def pour_scene(count=30, **fibre):
    return resolve({
        "name": "small", "scene": "pour", "seed": 3,
        "fibre": {"aspect_ratio": 10.0, **fibre},
        "vessel": {"diameter": 2 * R, "height": 2.0},
        "pour": {"count": count, "layer_gap": 0.2},
        "run": {"max_time": 3.0},
    })


@pytest.mark.parametrize("fibre", [{"model": "rigid"}, {"flex_mode": "joints"}, {"flex_mode": "beam"}],
                         ids=["rigid", "joints", "beam"])
def test_small_pour_settles_in_the_vessel(tmp_path, fibre):
    s = pour_scene(**fibre)
    out = run_scene(s, tmp_path)
    assert out["status"] == "settled", out.get("reason")
    cols, data = read_dump_frame(tmp_path / "final.dump")
    assert len(data) == out["n_atoms"] == 30 * fibre_model(s).n_spheres  # no atom lost
    x, y, z = (data[:, cols.index(c)] for c in "xyz")
    assert np.all(np.hypot(x, y) <= R) and np.all(z >= 0.0)
    # bed height: at least the fibre volume packed solid, at most at a packing fraction of 0.1 plus a length
    vol = 30 * fibre_body(s["fibre"]).volume
    area = math.pi * R * R
    assert vol / area < out["bed_height"] < vol / (0.1 * area) + 0.1
    assert out["max_overlap_over_d"] < s["run"]["max_overlap"]


def test_same_seed_same_bed(tmp_path):
    s = pour_scene(count=20)
    run_scene(s, tmp_path / "a")
    run_scene(s, tmp_path / "b")
    a = read_dump_frame(tmp_path / "a" / "final.dump")[1]
    b = read_dump_frame(tmp_path / "b" / "final.dump")[1]
    assert np.array_equal(a, b)


def test_initial_fibres_do_not_touch_each_other_or_the_wall():
    s = pour_scene(count=200)
    m = fibre_model(s)
    starts, axes, v = place(s, m.layout.axis_length)
    pts = (starts[:, None, :] + m.layout.s[None, :, None] * axes[:, None, :])
    from scipy.spatial import cKDTree

    flat = pts.reshape(-1, 3)
    fib = np.repeat(np.arange(len(starts)), m.n_spheres)
    pairs = cKDTree(flat).query_pairs(0.01 * 1.0001, output_type="ndarray")
    assert not np.any(fib[pairs[:, 0]] != fib[pairs[:, 1]]), "spheres of two fibres overlap"
    assert np.all(np.hypot(flat[:, 0], flat[:, 1]) + 0.005 < R)
    assert np.all(flat[:, 2] > 0.005)
    assert np.allclose(v[:, 2], -0.4)
    # reproducible from the seed, different for another
    again = place(s, m.layout.axis_length)
    assert np.array_equal(again[0], starts)
    other = resolve({**s.to_dict(), "seed": 4})
    assert not np.array_equal(place(other, m.layout.axis_length)[0], starts)


def test_refuses_more_fibres_than_the_fill_region_holds():
    with pytest.raises(SceneError) as e:
        resolve({"name": "x", "scene": "pour", "fibre": {"aspect_ratio": 10.0},
                 "vessel": {"diameter": 0.21, "height": 0.5}, "pour": {"count": 2000}})
    msg = str(e.value)
    assert "pour.count = 2000" in msg and "fibres fit in one layer" in msg and "vessel.height = 0.5" in msg


def test_refuses_a_vessel_narrower_than_a_fibre():
    with pytest.raises(SceneError) as e:
        resolve({"name": "x", "scene": "pour", "vessel": {"diameter": 0.015}})
    assert "vessel.diameter = 0.015" in str(e.value) and "0.02" in str(e.value)


def test_refuses_the_angular_velocity_limit_it_does_not_have():
    with pytest.raises(SceneError) as e:
        resolve({"name": "x", "scene": "pour", "settle": {"omega_limit_fill": 12.566}})
    assert "settle.omega_limit_fill = 12.566" in str(e.value) and "not implemented" in str(e.value)


def test_two_ranks_settle_to_a_bed_in_the_same_bounds(tmp_path):
    s = pour_scene(count=30)
    one = run_scene(s, tmp_path / "one")
    two = run_scene(s, tmp_path / "two", ranks=2)
    assert two["status"] == "settled" and two["ranks"] == 2, two.get("reason")
    import re

    grid = re.search(r"(\d+) by (\d+) by (\d+) MPI processor grid", (tmp_path / "two" / "log.lammps").read_text())
    assert grid and int(grid[3]) == 1 and int(grid[1]) * int(grid[2]) == 2  # never split along the tall axis
    vol = 30 * fibre_body(s["fibre"]).volume
    area = math.pi * R * R
    assert vol / area < two["bed_height"] < vol / (0.1 * area) + 0.1
    assert two["bed_height"] == pytest.approx(one["bed_height"], rel=0.1)
