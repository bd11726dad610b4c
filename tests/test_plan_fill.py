"""Where a pour's fibres start (fibreflow.plan.fill): none touching another or the wall,
reproducible from the seed, and a scene that cannot be placed refused with the numbers."""
import numpy as np
import pytest

from fibreflow.engines.lammps.model import fibre_model
from fibreflow.plan.fill import place
from fibreflow.run import check
from fibreflow.scene import SceneError, resolve

from .conftest import R, pour_scene


def test_initial_fibres_do_not_touch_each_other_or_the_wall():
    s = pour_scene(count=200)
    m = fibre_model(s)
    starts, axes, v, layer = place(s, m.layout.axis_length)
    pts = (starts[:, None, :] + m.layout.s[None, :, None] * axes[:, None, :])
    # layer 1 starts drop_height above the floor; the others wait parked above the vessel
    low = pts[:, :, 2].min(axis=1)
    L, d = 0.1, 0.01
    assert np.allclose(low[layer == 0], s["pour"]["drop_height"] * L + d)
    assert np.all(low[layer > 0] > s["vessel"]["height"])
    assert layer.max() >= 1 and np.all(np.diff(layer) >= 0)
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
        check(resolve({"name": "x", "scene": "pour", "fibre": {"aspect_ratio": 10.0},
                       "vessel": {"diameter": 0.21, "height": 0.5}, "pour": {"count": 2000}}))
    msg = str(e.value)
    assert "pour.count = 2000" in msg and "makes a bed up to" in msg and "vessel.height = 0.5" in msg
    assert "allowed: count <=" in msg


def test_refuses_a_vessel_narrower_than_a_fibre():
    with pytest.raises(SceneError) as e:
        check(resolve({"name": "x", "scene": "pour", "vessel": {"diameter": 0.015}}))
    assert "vessel.diameter = 0.015" in str(e.value) and "0.02" in str(e.value)
