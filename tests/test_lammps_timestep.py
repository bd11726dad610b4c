"""The LAMMPS engine's time step (engines/lammps/timestep.py): the automatic step from every
stiffness on a body, worked out by hand for a rigid fibre; a scene's own step used as given."""
import math

import numpy as np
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
    # a body in a stack of parallel ones: its 39 spheres (d/2 apart over L - d) each touch one above
    # and one below, a neighbour of the same mass: omega^2 = 3 n k / m, and 3 k sum(a^2) / I tumbling
    a = np.linspace(-arm, arm, 39)
    flat = {"fibre flat stack translation": math.sqrt(b.mass / (3 * 39 * k)),
            "fibre flat stack rotation": math.sqrt(b.i_transverse / (3 * k * (a * a).sum()))}
    dt, governs, limits = choose_timestep(s["run"], m, contacts_per_body=4)
    assert limits == pytest.approx(expect | flat)
    # safety x the four-contact limit, but not above the flat stack's sqrt(m / sum k): here the stack's
    assert 0.5 * min(expect.values()) > min(flat.values())
    assert governs == min(flat, key=flat.get) and dt == pytest.approx(min(flat.values()))


def test_the_flat_stack_limits_only_long_rigid_bodies():
    """The flat stack sets the step only where a body has many spheres: rigid lambda = 20 and 30,
    not lambda = 10 nor the flexible presets' elements (docs/model.md)."""
    from fibreflow.scene import load_scene
    from pathlib import Path

    runs = Path(__file__).parents[1] / "runs"
    got = {}
    for name in ("table1_rigid_l10", "table1_rigid_l20", "table1_rigid_l30", "table3_flexible_l10",
                 "table3_flexible_l20", "table3_flexible_l30"):
        s = load_scene(runs / f"{name}.toml")
        got[name] = choose_timestep(s["run"] | {"timestep": "auto"}, fibre_model(s), contacts_per_body=4)[1]
    assert {n for n, g in got.items() if "flat stack" in g} == {"table1_rigid_l20", "table1_rigid_l30"}, got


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
    from fibreflow.plan.stability import stable_step

    assert "run.timestep = " in str(e.value) and f"{stable_step(limits)[0]:.3g}" in str(e.value)
    from fibreflow.plan.stability import check_fixed_step

    assert "above the automatic step" in check_fixed_step(base["run"] | {"timestep": 1.9 * dt}, limits)
    check(resolve({**base, "run": {**base["run"], "timestep": 5 * dt, "timestep_unchecked": True}}))


def test_a_step_so_small_that_lammps_cannot_count_the_run_is_refused():
    from fibreflow.run import check
    from fibreflow.scene import SceneError

    with pytest.raises(SceneError) as e:
        check(make_scene(scene="bend", run={"timestep": 1e-10}))
    assert "run.timestep" in str(e.value) and "more than LAMMPS counts" in str(e.value)
