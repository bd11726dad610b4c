"""The bench's Yade peer (benchmarks/peers/yade.py): its mapping of a fibreflow scene onto Yade's
parameters, checked against the relations it claims (no Yade needed: the deck is not run), and how
it reads the time Yade's engines took."""
import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PEER = ROOT / "benchmarks" / "peers" / "yade.py"
if not PEER.exists():  # the wheel's test pass copies tests/, runs/ and docs/, not benchmarks/
    pytest.skip("benchmarks/peers is not in this tree (the installed-wheel pass)", allow_module_level=True)


@pytest.fixture(scope="module")
def yade_peer():
    spec = importlib.util.spec_from_file_location("fibreflow_peer_yade", PEER)
    mod = importlib.util.module_from_spec(spec)
    old = list(sys.path)
    sys.path.insert(0, str(PEER.parent))  # as a script has it: _peer.py beside it
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.path[:] = old
    return mod


@pytest.fixture(scope="module")
def mapped(yade_peer):
    from fibreflow.scene import load_scene, resolve

    raw = load_scene(ROOT / "runs" / "bench_flexible.toml").to_dict()
    raw["pour"]["count"] = 12
    scene = resolve(raw)
    return scene, yade_peer.params(scene, 1, 12)


def test_contacts_get_the_scenes_stiffness_and_restitution(mapped):
    """Connection contacts at k (Yade's kn = E r for poisson 1), the floor's harmonic mean of the
    node's E r and the wall's at k, and the local damping a that gives one contact's restitution:
    sqrt((1 - a)/(1 + a)) = e = exp(-pi zeta / sqrt(1 - zeta^2))."""
    scene, p = mapped
    r = p["d"] / 2.0
    k = p["contact_k"]
    assert p["contact_young"] * r == pytest.approx(k, rel=1e-12)
    a, b = p["young"] * r, p["wall_young"] * r
    assert 2.0 * a * b / (a + b) == pytest.approx(k, rel=1e-12)
    zeta = scene["contact"]["damping"]
    e = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))
    assert p["restitution"] == pytest.approx(e, rel=1e-12)
    la = p["local_damping"]
    assert 0.0 < la < 1.0 and math.sqrt((1.0 - la) / (1.0 + la)) == pytest.approx(e, rel=1e-12)


def test_joints_are_appendix_a_beams_and_the_fibres_are_whole(mapped):
    """Yade's beam bonds take G = E / (2 (1 + poisson)): the poisson given must give back the fibre's
    G; the nodes carry the fibre's real mass; the step is under fibreflow's and under the end node's
    stretch mode (E A / L_e + 4 k on half an element's mass); the stream plan is the scene's, one place, axis and arrival per fibre."""
    scene, p = mapped
    f = scene["fibre"]
    assert p["young"] / (2.0 * (1.0 + p["beam_poisson"])) == pytest.approx(f["shear_modulus"], rel=1e-12)
    L = f["aspect_ratio"] * f["diameter"]
    assert p["axis_length"] == pytest.approx(L - p["d"], rel=1e-12)  # between the end nodes' centres
    assert p["L_e"] * p["n_elem"] == pytest.approx(p["axis_length"], rel=1e-12)
    r = p["d"] / 2.0
    kn_bond = p["young"] * math.pi * r * r / p["L_e"]
    assert p["dt"] <= 0.2 * math.sqrt(p["mass"] / (2 * p["n_elem"]) / (kn_bond + 4 * p["contact_k"])) * (1 + 1e-12)
    assert len(p["xy"]) == len(p["axes"]) == len(p["arrival"]) == 12
    assert np.allclose(np.linalg.norm(np.asarray(p["axes"]), axis=1), 1.0)
    assert list(p["arrival"]) == sorted(p["arrival"])
    assert p["check_steps"] * p["dt"] == pytest.approx(scene["run"]["check_interval"], rel=0.01)


def test_engine_times_split_into_yades_and_the_decks(yade_peer):
    """The deck's own Python is its three PyRunners (checks, audit lines, spin drag); a run made
    before the deck timed its engines reports nothing rather than zero."""
    eng = {"ForceResetter": 0.1, "InteractionLoop": 4.0, "newton": 2.0, "checker": 1.0, "auditor": 0.25,
           "drag": 3.0}
    got = yade_peer._time_shares({"engine_s": eng})
    assert got["deck_python_s"] == pytest.approx(4.25)
    assert got["peer_engine_s"] == eng
    assert yade_peer._time_shares({"status": "settled"}) == {}
