"""Joint bends against exact geometry: straight fibres, fibres bent by known angles at known
joints, both dump layouts (sphere rows and reference-engine element rows)."""
import math

import numpy as np
import pytest

from fibreflow.analysis.fibres import FibreFrame
from fibreflow.analysis.flexure import element_axes, flexure, joint_bends

D = 0.01


def bent_chain(bends_deg, le=0.05, per_elem=4, start=(0.0, 0.0, 0.1), plane_deg=0.0):
    """Sphere centres of one fibre of len(bends_deg) + 1 elements of axis length ``le``, each
    element turned by the next angle about an axis in the horizontal plane at ``plane_deg``: element
    by element, the spheres of each element evenly along it (its first sphere at the joint)."""
    axis = np.array([-math.sin(math.radians(plane_deg)), math.cos(math.radians(plane_deg)), 0.0])
    u = np.array([math.cos(math.radians(plane_deg)), math.sin(math.radians(plane_deg)), 0.0])
    x, elem, p = [], [], np.asarray(start, float)
    for e, turn in enumerate([0.0] + list(bends_deg)):
        t = math.radians(turn)  # Rodrigues: u turned about ``axis`` (perpendicular to u) by t
        u = u * math.cos(t) + np.cross(axis, u) * math.sin(t)
        for s in np.linspace(0.0, le, per_elem):
            x.append(p + s * u)
            elem.append(e + 1)
        p = p + le * u
    return np.array(x), np.array(elem)


def sphere_frame(fibres):
    x = np.vstack([f[0] for f in fibres])
    elem = np.concatenate([f[1] for f in fibres])
    mol = np.concatenate([np.full(len(f[0]), i + 1) for i, f in enumerate(fibres)])
    n_elem = int(fibres[0][1].max())
    return FibreFrame.from_arrays(np.arange(len(x)) + 1, mol, elem, x, np.ones(len(x)), D, n_elem)


def test_a_straight_fibre_has_no_bend():
    out = flexure(sphere_frame([bent_chain([0.0, 0.0])]))
    assert out["bend_deg"].shape == (1, 2)
    assert np.allclose(out["bend_deg"], 0.0, atol=1e-6)
    assert out["mean_bend_deg"] == pytest.approx(0.0, abs=1e-6) and out["share_bent"] == 0.0


def test_known_bends_are_read_at_their_joints_in_any_plane():
    fibres = [bent_chain([10.0, 0.0, 30.0, 4.0], plane_deg=37.0), bent_chain([2.0, 60.0, 0.0, 6.0])]
    ff = sphere_frame(fibres)
    bends = joint_bends(ff)
    assert bends == pytest.approx(np.array([[10.0, 0.0, 30.0, 4.0], [2.0, 60.0, 0.0, 6.0]]), abs=1e-6)
    out = flexure(ff)
    assert out["mean_bend_deg"] == pytest.approx(112.0 / 8)
    assert out["share_bent"] == pytest.approx(4 / 8)  # 10, 30, 60, 6 degrees exceed 5
    assert out["n_joints"] == 8
    # a density over 1-degree bins: it sums to 1, and 0-degree joints fall in the first bin
    assert out["hist_density"].sum() * 1.0 == pytest.approx(1.0)
    assert out["hist_density"][0] == pytest.approx(2 / 8)  # the two straight joints
    assert out["hist_density"][59:61].sum() == pytest.approx(1 / 8)  # 60 degrees, either side of its edge


def test_element_rows_of_the_reference_engine_give_the_same_bends():
    x, elem = bent_chain([12.0, 25.0], per_elem=2)  # per element: its axis's two end points
    a, b = x[0::2], x[1::2]
    ff = FibreFrame.from_elements(np.arange(3) + 1, np.ones(3), np.arange(3) + 1, a, b, np.ones(3), D, 3)
    assert joint_bends(ff) == pytest.approx(np.array([[12.0, 25.0]]), abs=1e-6)
    assert element_axes(ff)[0, 0] == pytest.approx([1.0, 0.0, 0.0])


def test_rigid_or_one_element_fibres_have_no_joints():
    x, _ = bent_chain([], per_elem=9)
    ff = sphere_frame([(x, np.ones(len(x), int))])
    out = flexure(ff)
    assert out["bend_deg"].shape == (1, 0) and out["n_joints"] == 0
    assert math.isnan(out["mean_bend_deg"]) and math.isnan(out["share_bent"])


def test_a_fibre_missing_an_element_is_an_error_not_a_shifted_reading():
    x, elem = bent_chain([10.0, 10.0])
    keep = elem != 2
    ff = FibreFrame.from_arrays(np.arange(keep.sum()) + 1, np.ones(keep.sum()), elem[keep], x[keep],
                                np.ones(keep.sum()), D, 3)
    with pytest.raises(ValueError, match="elements"):
        joint_bends(ff)
