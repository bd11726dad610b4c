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


def test_a_fixed_step_far_above_the_stable_one_is_refused_before_the_run():
    """Five times the automatic step is refused naming run.timestep and the stable step; twice it is
    the stable step itself: run, with a warning; timestep_unchecked runs it anyway."""
    from fibreflow.run import check
    from fibreflow.scene import SceneError, resolve

    base = make_scene(scene="pour").to_dict()
    dt, _, limits = choose_timestep(base["run"] | {"timestep": "auto"}, fibre_model(resolve(base)), contacts_per_body=4)
    with pytest.raises(SceneError) as e:
        check(resolve({**base, "run": {**base["run"], "timestep": 5 * dt}}))
    assert "run.timestep = " in str(e.value) and f"{min(limits.values()):.3g}" in str(e.value)
    from fibreflow.plan.stability import check_fixed_step

    assert "above the automatic step" in check_fixed_step(base["run"] | {"timestep": 1.9 * dt}, limits)
    check(resolve({**base, "run": {**base["run"], "timestep": 5 * dt, "timestep_unchecked": True}}))


def test_a_step_so_small_that_lammps_cannot_count_the_run_is_refused():
    from fibreflow.run import check
    from fibreflow.scene import SceneError

    with pytest.raises(SceneError) as e:
        check(make_scene(scene="bend", run={"timestep": 1e-10}))
    assert "run.timestep" in str(e.value) and "more than LAMMPS counts" in str(e.value)
