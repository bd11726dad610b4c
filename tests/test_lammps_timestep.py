"""The LAMMPS engine's time step (engines/lammps/timestep.py): the automatic step from every
stiffness on a body, worked out by hand for a rigid fibre; a scene's own step used as given."""
import math

import pytest

from fibreflow.engines.lammps.model import fibre_model
from fibreflow.engines.lammps.timestep import choose_timestep

from .conftest import make_scene


def test_rigid_fibre_with_four_contacts_by_hand():
    s = make_scene(scene="pour", fibre={"model": "rigid"})
    m = fibre_model(s)
    b, k, arm, r = m.body, m.contact_k, 0.19 / 2, 0.005
    # each contact adds k (twice: a contact's two surfaces' worth, the rule's margin) and k arm^2
    expect = {"fibre translation": math.sqrt(b.mass / (4 * 2 * k)),
              "fibre rotation": math.sqrt(b.i_transverse / (4 * 2 * k * arm * arm)),
              "fibre spin rotation": math.sqrt(b.i_axial / (4 * 2 * k * r * r))}
    dt, governs, limits = choose_timestep(s["run"], m, contacts_per_body=4)
    assert limits == pytest.approx(expect)
    assert governs == min(expect, key=expect.get) and dt == pytest.approx(0.5 * min(expect.values()))


def test_a_given_step_is_used_as_it_is():
    s = make_scene(scene="pour", run={"timestep": 3e-5})
    dt, governs, _ = choose_timestep(s["run"], fibre_model(s), contacts_per_body=4)
    assert (dt, governs) == (3e-5, "set in the scene")
