"""Single-fibre bending and torsion on LAMMPS against beam theory (the paper's Figs 2 and 3).

Tolerances: statics 1% (the issue's bound); periods 2% in joints mode and beam torsion (the
model's own linearised modes), 1% for the beam cantilever against Euler-Bernoulli with the end
cap as a tip mass.
"""
import shutil
import subprocess

import numpy as np
import pytest

from fibreflow import rundir as rd
from fibreflow.engines.lammps.lib import bin_dir
from fibreflow.run import run_scene

from .conftest import NEEDS_LAMMPS, make_scene

pytestmark = NEEDS_LAMMPS


def run(tmp_path, **over):
    s = make_scene(**over)
    out = run_scene(s, tmp_path / "run")
    assert out["status"] == "settled", out.get("reason")
    return out


@pytest.mark.parametrize("lam", [10, 20])
def test_beam_cantilever_matches_timoshenko(tmp_path, lam):
    out = run(tmp_path, scene="bend", fibre={"flex_mode": "beam", "aspect_ratio": lam}, bend={"gravity_scale": 0.05})
    assert abs(out["relative_error"]) < 0.01, out
    # the shear term is real: Euler-Bernoulli alone is further off for the stubbier fibre
    assert abs(out["relative_error_euler_bernoulli"]) > abs(out["relative_error"])
    assert abs(out["period_relative_error"]) < 0.01, out


@pytest.mark.parametrize("n_elem", [3, 5])
def test_joint_chain_matches_link_statics(tmp_path, n_elem):
    out = run(tmp_path, scene="bend", fibre={"n_elem": n_elem}, bend={"gravity_scale": 0.05})
    assert abs(out["relative_error"]) < 0.01, out
    assert abs(out["period_relative_error"]) < 0.02, out


@pytest.mark.parametrize("mode, over, tol", [
    # measured: joints -0.5%, beam 0.0% (the bonds at their most damped and a short fibre, so that
    # 20 periods show a clear decay; at the base case's own damping the amplitude falls by only 1.6%
    # over 20 periods and the measure reads 12% high)
    ("joints", {}, 0.03),
    ("beam", {"aspect_ratio": 10, "joint_damping": 1.0}, 0.03),
])
def test_first_bending_mode_is_damped_as_the_bond_dashpots_say(tmp_path, mode, over, tol):
    """A fibre's slow modes ring: per-bond damping at a fraction of each bond's own critical value
    damps a mode of period T at pi (c_b / Kb) / T, far below the bond's own fraction for a beam."""
    s = make_scene(scene="bend", fibre={"flex_mode": mode, **over}, bend={"periods": 20, "settle_periods": 2})
    out = run_scene(s, tmp_path / "run")
    assert out["damping_cycles"] >= 18
    assert out["damping_ratio_measured"] == pytest.approx(out["damping_ratio_theory"], rel=tol), out
    assert out["damping_ratio_se"] < 0.1 * out["damping_ratio_measured"]
    assert out["damping_ratio_measured"] < 0.5 * s["fibre"]["joint_damping"]


def test_damping_from_decay_recovers_a_damped_oscillator():
    from fibreflow.plan.single import damping_from_decay

    zeta, w_n = 0.03, 2 * np.pi * 5.0
    w_d = w_n * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 3.0, 30001)
    # an offset rest value and a phase do not bias the measure
    y = 0.7 + np.exp(-zeta * w_n * t) * np.cos(w_d * t + 0.4)
    v = np.gradient(y, t)
    got, cycles, se = damping_from_decay(t, y, v)
    assert cycles == 14
    assert got == pytest.approx(zeta, rel=0.01) and se < 0.01 * zeta
    assert np.isnan(damping_from_decay(t[:3000], y[:3000], v[:3000])[0])


def test_an_unresolved_decay_is_null_with_the_reason():
    """No damping and a second mode beating with the first: the amplitude does not fall; the fit's
    value is noise, and summary.json says so instead of giving a number."""
    from fibreflow.plan.single import _damping_fields

    t = np.linspace(0.0, 2.0, 40001)
    y = np.cos(2 * np.pi * 5.0 * t) + 0.05 * np.cos(2 * np.pi * 31.3 * t)
    out = _damping_fields({}, {"damping_ratio_theory": 1e-4, "damping_ratio_theory_name": "x"}, t, y, np.gradient(y, t))
    assert out["damping_ratio_measured"] is None and out["damping_ratio_relative_error"] is None
    assert "no decay resolved" in out["damping_ratio_note"] and out["damping_cycles"] >= 9


@pytest.mark.parametrize("mode", ["joints", "beam"])
def test_static_twist_matches_formula(tmp_path, mode):
    out = run(tmp_path, scene="torsion", fibre={"flex_mode": mode})
    assert abs(out["relative_error"]) < 0.01, out
    assert out["torque_clamp"] == pytest.approx(-out["torque_drive"], rel=0.01)
    assert abs(out["period_relative_error"]) < 0.02, out


def test_beam_torsion_period_shows_sphere_inertia_deviation(tmp_path):
    """Bonded spheres spin with 0.4 m r^2, a cylinder with 0.5 m r^2: the chain's free torsional
    period is shorter than the real fibre's by about sqrt(0.4/0.5) - 1 (-11%), as stated."""
    out = run(tmp_path, scene="torsion", fibre={"flex_mode": "beam"})
    assert out["period_relative_error_real_fibre"] == pytest.approx(np.sqrt(0.4 / 0.5) - 1, abs=0.02)


def test_summary_has_the_contract_keys(tmp_path):
    out = run(tmp_path, scene="bend", bend={"gravity_scale": 0.05})
    for k in ("measured", "theory", "relative_error", "theory_name", "period_measured", "period_theory",
              "damping_ratio_measured", "damping_ratio_theory", "damping_cycles", "wall_time_s", "steps", "status", "n_atoms", "timestep", "timestep_governs", "versions"):
        assert k in out
    again = run_scene(make_scene(scene="bend", bend={"gravity_scale": 0.05}), tmp_path / "run")
    assert again.get("_skipped"), "a finished run is not rerun"


def test_rendered_deck_runs_with_bare_lmp_and_same_physics(tmp_path):
    out = run(tmp_path, scene="bend", bend={"gravity_scale": 0.05})
    bare = tmp_path / "bare"
    bare.mkdir()
    for f in (rd.DECK, rd.DATA):
        shutil.copy(tmp_path / "run" / f, bare / f)
    lmp = bin_dir() / "lmp"
    p = subprocess.run([str(lmp), "-in", rd.DECK, "-log", "log.bare"], cwd=bare, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    a = np.loadtxt(tmp_path / "run" / "bend_static.txt")
    b = np.loadtxt(bare / "bend_static.txt")
    assert np.allclose(a, b, rtol=1e-9, atol=1e-12)
