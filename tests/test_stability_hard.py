"""Hard cases for numerical stability (issue 12; marker stability). Each small pour either runs
with every fibre in, nothing non-finite, the overlap below run.max_overlap and the joints within
run.max_bond_strain, or is stopped within a bounded number of steps with a reason that names what went wrong and the scene keys to change: never a hang, never
silent garbage. What each case needs (the angular-velocity limit, a stiffer contact, a shorter step)
is what its test shows; docs/model.md ("Hard cases") sums it up. All run in the default suite."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

from fibreflow import dumps
from fibreflow.run import check, run_scene
from fibreflow.scene import SceneError, resolve

from .conftest import NEEDS_LAMMPS

pytestmark = pytest.mark.stability
ENGINES = ["reference", pytest.param("lammps", marks=NEEDS_LAMMPS)]
FOUR_PI = 4 * math.pi


def scene(engine: str, *, fibre=None, pour=None, run=None, contact=None, diameter=0.21, count=12):
    return resolve({
        "name": "hard", "scene": "pour", "engine": engine, "seed": 2,
        "fibre": {"aspect_ratio": 10.0, **(fibre or {})},
        "vessel": {"diameter": diameter, "height": 2.0},
        "pour": {"count": count, "arrival_rate": 20000.0, **(pour or {})},
        "contact": contact or {},
        "run": {"max_time": 0.4, "allow_partial_fill": True, "check_interval": 0.005, **(run or {})},
    })


def sound(s, out, tmp_path) -> dict:
    """The contract of a hard case's outcome; returns the summary."""
    if out["status"] == "failed":
        reason = out["reason"]
        assert re.search(r"(run|pour|contact)\.[a-z_]+", reason.split(":", 1)[-1]), \
            f"a failure must name what to change: {reason!r}"
        assert out["steps"] < 0.5 * math.ceil(s["run"]["max_time"] / out["timestep"]) + 1, \
            "a failure is caught early, not after the run has gone on as garbage"
        return out
    assert out["status"] in ("settled", "max_time")
    assert out["fibres_released"] == s["pour"]["count"]
    assert out["max_overlap_over_d"] < s["run"]["max_overlap"]
    assert out["max_bond_strain"] < s["run"]["max_bond_strain"]
    cols, rows = dumps.read_frame(tmp_path / "final.dump")
    assert np.isfinite(rows).all(), "a non-finite coordinate or velocity in the final state"
    assert len(np.unique(rows[:, cols.index("mol")])) == s["pour"]["count"], "a fibre lost"
    return out


@pytest.mark.parametrize("limit", [FOUR_PI, 0.0], ids=["4pi limit", "no limit"])
@pytest.mark.parametrize("engine", ENGINES)
def test_rigid_lambda_30_at_the_papers_step(tmp_path, engine, limit):
    """Table 1's longest fibres (rigid, lambda = 30) at the paper's 4.1e-5 s, with and without the
    paper's angular-velocity limit: the long lever the paper found vulnerable."""
    s = scene(engine, fibre={"model": "rigid", "aspect_ratio": 30.0}, diameter=0.45, count=16,
              run={"timestep": 4.1e-5, "max_time": 2.0, "omega_limit_fill": limit, "omega_limit_settle": limit})
    out = sound(s, run_scene(s, tmp_path), tmp_path)
    assert out["status"] != "failed", out["reason"]


@pytest.mark.parametrize("engine", ENGINES)
def test_an_impact_at_5_m_per_s_is_stopped_naming_the_contact_or_the_speed(tmp_path, engine):
    """Two layers of near-upright fibres let go at 5 m/s, the second when the first has landed: at the
    paper's stiffness an end lands about 0.28 d deep (v sqrt(m / k) with the fibre behind its end
    element), past run.max_overlap: stopped at the first impact, naming the keys. With the contact
    25 times stiffer (overlap / 5, the automatic step / 5) both layers land, the second on the first."""
    fast = {"initial_speed": 5.0, "fill": "layers", "pitch": 0.6}  # 7 fibres a layer in the 0.21 m vessel
    s = scene(engine, pour=fast, count=14, run={"max_time": 0.6})
    out = sound(s, run_scene(s, tmp_path / "soft"), tmp_path / "soft")
    assert out["status"] == "failed" and "run.max_overlap" in out["reason"]
    assert "contact.stiffness_scale" in out["reason"] and "pour.initial_speed" in out["reason"]
    stiff = scene(engine, pour=fast, count=14, contact={"stiffness_scale": 25.0}, run={"max_time": 0.6})
    out = sound(stiff, run_scene(stiff, tmp_path / "stiff"), tmp_path / "stiff")
    assert out["status"] != "failed", out["reason"]
    assert out["layers_released"] == 2 and out["max_overlap_over_d"] < 0.1


@pytest.mark.parametrize("moduli", [(2.8e9, 1.0e9), (230e9, 15e9)], ids=["perspex", "carbon"])
@pytest.mark.parametrize("engine", ENGINES)
def test_stiff_fibres_refuse_the_papers_step_and_run_at_the_automatic_one(tmp_path, engine, moduli):
    """Perspex's moduli (100 x the paper's) and a carbon-like fibre (E = 230 GPa, G = 15 GPa): the
    joints' bending and torsion springs grow with E and G and the stable step shrinks with them, so
    the paper's 4.1e-5 s is refused before anything runs, naming run.timestep; the automatic step
    lands them."""
    E, G = moduli
    fibre = {"young_modulus": E, "shear_modulus": G}
    with pytest.raises(SceneError, match=r"run\.timestep = 4\.1e-05: above the stable step"):
        check(scene(engine, fibre=fibre, run={"timestep": 4.1e-5}))
    s = scene(engine, fibre=fibre, count=4, run={"max_time": 0.12})
    out = sound(s, run_scene(s, tmp_path), tmp_path)
    assert out["status"] != "failed", out["reason"]
    assert out["timestep"] < 4.1e-5


@pytest.mark.parametrize("engine,fibre", [
    ("reference", {"n_elem": 9}),
    pytest.param("lammps", {"n_elem": 9}, marks=NEEDS_LAMMPS),
    pytest.param("lammps", {"sphere_spacing": 0.25}, marks=NEEDS_LAMMPS),
], ids=["reference n_elem 9", "lammps n_elem 9", "lammps spacing d/4"])
def test_many_elements_and_fine_spheres_land_soundly(tmp_path, engine, fibre):
    """n_elem 9 (short elements: stiffer joints, smaller masses) and spheres d/4 apart (four times the
    sphere pairs of a contact): the automatic step covers both."""
    s = scene(engine, fibre=fibre, count=8, run={"max_time": 0.25})
    out = sound(s, run_scene(s, tmp_path), tmp_path)
    assert out["status"] != "failed", out["reason"]


def test_a_bed_with_near_parallel_pairs_comes_to_rest(tmp_path):
    """The reference engine's rocking pair, in the bed where it was found: runs/pour_small.toml
    (400 flexible fibres of lambda = 10), layered, released 1 L above the bed, seed 2. With the
    paper's closest-point contact one near-parallel pair kept rocking and the run ended at max_time
    (10 s); the line contact (docs/reference.md) lets it settle at 2.4 s by the strict rule alone
    (settle.quiet_ke_per_fibre = 0, which exists to pass such a pair)."""
    from fibreflow.scene import load_scene

    raw = load_scene(Path(__file__).parents[1] / "runs" / "pour_small.toml").to_dict()
    raw.update(engine="reference", seed=2)
    raw["pour"].update(fill="layers", drop_height=1.0)
    raw["settle"] = {**raw.get("settle", {}), "quiet_ke_per_fibre": 0.0}
    raw["run"]["max_time"] = 6.0
    s = resolve(raw)
    out = sound(s, run_scene(s, tmp_path), tmp_path)
    assert out["status"] == "settled", out["status"]
    assert out["simulated_time"] < 4.0
