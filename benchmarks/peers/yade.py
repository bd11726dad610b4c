"""A peer for the bench (issue 11): the same flexible-fibre pour on Yade (Debian package `yade`,
2023.02), grid elements, its final state measured by fibreflow's own analysis.

    .venv/bin/python benchmarks/peers/yade.py SCENE.toml [--seeds 1 2 3] [--count N] [--out runs/out/peer_yade]
        [--beside SWEEP_DIR] [--report FILE]

Each fibre is a chain of n_elem + 1 grid nodes joined by grid connections (cylinders of the fibre's
diameter between nodes L_e apart): Yade's node bonds are Euler-Bernoulli beams, so with the fibre's
E and G the bending and twisting stiffnesses are Appendix A's E I / L_e and G J / L_e exactly; the
fibre's real mass is spread over the nodes. Connections touch each other along their axes with the
scene's linear contact stiffness k and friction; nodes touch the floor and the vessel's wall.
fibreflow's stream plan (place, axis, velocity and arrival of every fibre) is followed, each fibre let
go drop_height above what rests under it by the stream's own rule (yade_pour.py, ``enter``);
fibreflow's rest rule ends the run. The deck is
`yade_pour.py` beside this file; each run's directory keeps params.json, Yade's output and a
fibreflow run directory (scene.toml, final.dump, summary.json, results.h5).
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/_study.py

from _peer import as_run_dir, main as peer_main  # noqa: E402 (beside this file: on sys.path as a script)
from fibreflow import rundir as rd  # noqa: E402

HERE = Path(__file__).resolve().parent
# the drag on the nodes' spins across the axis that brings a bed to rest (yade_spin_audit.md: 10
# fibres at rest at 2.07 s with it; 0.05 s left them moving at 10 s)
SPIN_DRAG_TIME = 0.01
DIFFERENCES = [
    "dissipation is Yade's local (Cundall) damping on every node, set to give the scene's restitution of one "
    "contact (sqrt((1 - a)/(1 + a)) = e); it also damps the joints and the free fall (a fibre accelerates "
    "at (1 - a) g while it falls): Yade's grid contacts have no viscous damping",
    "the joints' stretch and shear stiffnesses are the beam's (E A / L_e, 12 E I / L_e^3), not the contact "
    "stiffness of Appendix A; their damping is the local damping above",
    "nodes, not connections, touch the floor and the vessel (Yade has no grid connection-wall contact): a fibre "
    "lying on the floor rests on its nodes; the vessel is a 64-sided prism of facets",
    "the place a fibre is let go follows fibreflow's stream rule (height maps of resting and falling axis points "
    "in cells of a diameter, 20 attempts, else it waits), rebuilt in the deck from the grid connections' axes; "
    "the other attempts' places are drawn by the deck's own random numbers, not fibreflow's",
    "no angular-velocity limit (Yade has none)",
    f"a drag (time constant {SPIN_DRAG_TIME:g} s) on each node's spin across its fibre's axis: without it the grid "
    "connections' friction torque drives a spin their contact does not see and the beds gain energy instead "
    "of coming to rest (runs/results/yade_spin_audit.md); it also damps the joints' bending rate",
    "the kinetic energy of the rest rule is the nodes' (their masses and Yade's node inertia)",
]


def params(scene, seed: int, count: int) -> dict:
    from fibreflow.engines.reference.model import choose_timestep, ref_model
    from fibreflow.plan.fibre import fibre_spec
    from fibreflow.plan.pour import feed_plan

    if scene["fibre"]["model"] != "flexible" or scene["pour"]["fill"] != "stream":
        raise SystemExit(f"{scene.name}: the Yade peer models flexible fibres poured as a stream")
    spec = fibre_spec(scene)
    m = ref_model(scene)
    f, c, run, st = scene["fibre"], scene["contact"], scene["run"], scene["settle"]
    d, r, n = spec.d, spec.d / 2.0, spec.n_elem
    k = m.contact_k
    E, G = f["young_modulus"], f["shear_modulus"]
    zeta = c["damping"]
    e = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))  # one linear contact's restitution
    # wall contact: Yade's kn = 2 a b / (a + b) with a = E r (the node), b = E_wall r: set it to k
    a = E * r
    wall_young = k * a / (2.0 * a - k) / r
    # the step: fibreflow's, and under the beam's stretch mode of an end node (half an element's mass)
    kn_bond = E * math.pi * r * r / spec.L_e
    dt = min(choose_timestep(scene, m)[0], 0.2 * math.sqrt(spec.body.mass / (2 * n) / (kn_bond + 4 * k)))
    fp = feed_plan(scene, spec)
    check_steps = max(1, round(run["check_interval"] / dt))
    return {"seed": seed, "count": count, "d": d, "n_elem": n, "L_e": spec.L_e, "axis_length": spec.axis_length,
            "mass": spec.body.mass, "density": f["density"], "young": E, "beam_poisson": E / (2.0 * G) - 1.0,
            "contact_young": k / r, "wall_young": wall_young, "friction": c["friction"],
            "wall_friction": c["wall_friction"], "local_damping": (1.0 - e * e) / (1.0 + e * e), "restitution": e,
            "dt": dt, "skin": 0.2 * d, "R": scene["vessel"]["diameter"] / 2.0, "height": 2.0, "segments": 64,
            "xy": np.asarray(fp["xy"]).tolist(), "axes": np.asarray(fp["axes"]).tolist(),
            "v": np.asarray(fp["v"]).tolist(), "arrival": np.asarray(fp["arrival"]).tolist(), "drop": fp["drop"],
            "fall_speed": fp["fall_speed"],
            "check_steps": check_steps, "hold_checks": max(1, math.ceil(st["hold_time"] / (check_steps * dt))),
            "ke_per_fibre": st["ke_per_fibre"], "max_speed": st["max_speed"], "max_time": run["max_time"],
            "contact_k": k, "spin_drag_time": SPIN_DRAG_TIME}


def to_fibreflow(out: Path, scene, p: dict, res: dict) -> dict:
    """Yade's last state as a fibreflow run directory (its element rows) and fibreflow's analysis of it."""
    a = np.loadtxt(out / "final_nodes.txt", ndmin=2)
    n = p["n_elem"]
    nf = int(a[:, 0].max()) + 1
    if len(a) != nf * (n + 1):
        raise RuntimeError(f"{len(a)} nodes are not whole fibres of {n + 1}")
    a = a[np.lexsort((a[:, 1], a[:, 0]))]
    xyz = a[:, 2:5].reshape(nf, n + 1, 3)
    vel = a[:, 5:8].reshape(nf, n + 1, 3)
    ends_a, ends_b = xyz[:, :-1].reshape(-1, 3), xyz[:, 1:].reshape(-1, 3)
    v = 0.5 * (vel[:, :-1] + vel[:, 1:]).reshape(-1, 3)
    R, d = p["R"], p["d"]
    box = [[-R - d, R + d], [-R - d, R + d], [-2 * d, p["height"]]]
    return as_run_dir(out, scene, "yade", res["steps"], box, np.repeat(np.arange(1, nf + 1), n),
                      np.tile(np.arange(1, n + 1), nf), 0.5 * (ends_a + ends_b), ends_a, ends_b, v, p["dt"], res["simulated_time"],
                      res["wall_time_s"], res["status"], extra=_time_shares(res))


def _time_shares(res: dict) -> dict:
    """Yade's engines' times (yade_result.json's engine_s, from Yade's timingEnabled) and the part of
    them that is the deck's own Python (its PyRunners: the checks, the audit lines, the spin drag)."""
    eng = res.get("engine_s")
    if not eng:  # a run made before the deck timed its engines
        return {}
    return {"peer_engine_s": eng, "deck_python_s": sum(eng.get(k, 0.0) for k in ("checker", "auditor", "drag"))}


def run_deck(out: Path, p: dict) -> int:
    """The deck (yade_pour.py, copied beside its params.json) run by Yade in ``out`` on one thread;
    Yade's output goes to yade.out as it comes (a progress line every 30 s: a long run can be
    watched). Yade's exit code."""
    (out / "params.json").write_text(json.dumps(p))
    shutil.copyfile(HERE / "yade_pour.py", out / "yade_pour.py")
    with open(out / "yade.out", "w") as log:
        return subprocess.run(["yade", "-n", "-x", "yade_pour.py"], cwd=out, stdout=log, stderr=subprocess.STDOUT,
                              env={**os.environ, "FIBREFLOW_YADE_PARAMS": "params.json", "OMP_NUM_THREADS": "1",
                                   "PYTHONUNBUFFERED": "1"}).returncode


def run(scene, out: Path, seed: int, count: int) -> dict:
    if shutil.which("yade") is None:
        raise SystemExit("yade is not installed (apt-get install -y yade)")
    out.mkdir(parents=True, exist_ok=True)
    p = params(scene, seed, count)
    text = json.dumps(p)
    same = (out / "params.json").exists() and (out / "params.json").read_text() == text
    if same and (out / rd.SUMMARY).exists() and "vf_sensor" in rd.read_summary(out):
        return rd.read_summary(out)  # this very run is here: kept
    if not (same and (out / "yade_result.json").exists()):
        (out / "yade_result.json").unlink(missing_ok=True)
        code = run_deck(out, p)
        if code or not (out / "yade_result.json").exists():
            tail = (out / "yade.out").read_text(errors="replace")[-1600:]
            raise RuntimeError(f"yade failed (exit {code}), the end of {out / 'yade.out'}: {tail}")
    return to_fibreflow(out, scene, p, json.loads((out / "yade_result.json").read_text()))


def _notes(scene, seed: int, count: int) -> list[str]:
    p = params(scene, seed, count)
    return [f"Yade step {p['dt']:.3g} s; local damping {p['local_damping']:.3f} (one contact's restitution "
            f"{p['restitution']:.3f}); contact stiffness {p['contact_k']:.4g} N/m."]


def main(argv=None) -> int:
    return peer_main(argv, name="Yade", script="benchmarks/peers/yade.py", doc=__doc__, default_out="runs/out/peer_yade",
                     run=run, differences=DIFFERENCES, notes=_notes,
                     beside_help="a fibreflow sweep directory of the same scene (runs/sweeps/peer_flexible_l20.toml)")


if __name__ == "__main__":
    raise SystemExit(main())
