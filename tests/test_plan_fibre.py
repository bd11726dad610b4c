"""A fibre's derived quantities (fibreflow.plan.fibre) against the paper's tables and by hand."""
import math

import pytest

from fibreflow.plan.fibre import fibre_spec

from .conftest import make_scene


def test_base_case_fibre_and_table_3_stiffness():
    s = fibre_spec(make_scene())
    assert s.kind == "joints" and s.length == pytest.approx(0.2) and s.axis_length == pytest.approx(0.19)
    assert s.L_e == pytest.approx(0.19 / 3)
    mass = 2700 * (math.pi * 0.005**2 * 0.19 + 4 / 3 * math.pi * 0.005**3)
    assert s.body.mass == pytest.approx(mass, rel=1e-12) and s.element.mass == pytest.approx(mass / 3, rel=1e-12)
    assert s.contact_k == pytest.approx(4.7e4, rel=0.01)  # Table 3, one of three sub-elements
    assert s.kb == pytest.approx(2.8e7 * math.pi * 0.01**4 / 64 / (0.19 / 3))  # (A1), (A3)
    assert s.kt == pytest.approx(1.0e7 * math.pi * 0.01**4 / 32 / (0.19 / 3))  # (A2), (A4)


def test_rigid_fibre_touches_with_the_whole_body_table_1():
    s = fibre_spec(make_scene(scene="pour", fibre={"model": "rigid"}))
    assert s.kind == "rigid" and s.element == s.body and s.bodies_per_fibre == 1
    assert s.contact_k == pytest.approx(1.4e5, rel=0.01)  # Table 1, lambda = 20


def test_one_element_joints_fibre_is_rigid_and_scale_multiplies():
    assert fibre_spec(make_scene(scene="pour", fibre={"n_elem": 1})).kind == "rigid"
    k = fibre_spec(make_scene(contact={"stiffness": 1000.0, "stiffness_scale": 2.0})).contact_k
    assert k == 2000.0
