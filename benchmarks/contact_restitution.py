"""The sphere chain's contact error (issue 11, item 2): restitution and contact duration of four
impacts, for LAMMPS rigid sphere chains (spheres d/2 and d apart) and the reference engine's
spherocylinders, against the paper's single linear contact (Section 2.3).

    .venv/bin/python benchmarks/contact_restitution.py [--aspect-ratio 10] [--report FILE]

Impacts, symmetric so that nothing turns (gravity and friction off, the scene's damping):
  end-on       a vertical fibre onto the floor, end first
  flat-floor   a horizontal fibre onto the floor
  crossing     two horizontal fibres at right angles, middle onto middle
  parallel     two horizontal fibres one above the other, aligned
The restitution is -(relative normal velocity after) / (before), the duration the time any sphere
pair (or spherocylinder pair) of the two touches. The paper's contact: e = exp(-pi z / sqrt(1 - z^2))
and t = pi / (sqrt(k / m*) sqrt(1 - z^2)), m* the reduced mass (a wall: the fibre's mass).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _study import emit  # noqa: E402
from fibreflow import mechanics as mech  # noqa: E402
from fibreflow.scene import resolve  # noqa: E402

IMPACTS = ("end-on", "flat-floor", "crossing", "parallel")
SPEED = 0.5  # m/s, closing speed


def scene(aspect_ratio: float, spacing: float = 0.5):
    return resolve({"name": "restitution", "scene": "pour", "engine": "lammps",
                    "fibre": {"model": "rigid", "aspect_ratio": aspect_ratio, "sphere_spacing": spacing},
                    "vessel": {"diameter": 1.0, "height": 1.0}, "pour": {"count": 2},
                    "contact": {"friction": 0.0, "wall_friction": 0.0}})


def placements(impact: str, L: float, d: float):
    """Per body: (centre, axis, velocity); the floor is z = 0 when one body is given."""
    gap = 0.02 * d
    if impact == "end-on":
        return [((0.0, 0.0, L / 2 + gap), (0.0, 0.0, 1.0), (0.0, 0.0, -SPEED))]
    if impact == "flat-floor":
        return [((0.0, 0.0, d / 2 + gap), (1.0, 0.0, 0.0), (0.0, 0.0, -SPEED))]
    z = d / 2 + gap / 2
    top_axis = (0.0, 1.0, 0.0) if impact == "crossing" else (1.0, 0.0, 0.0)
    return [((0.0, 0.0, 0.5 - z), (1.0, 0.0, 0.0), (0.0, 0.0, SPEED / 2)),
            ((0.0, 0.0, 0.5 + z), top_axis, (0.0, 0.0, -SPEED / 2))]


def paper(m, impact: str, zeta: float) -> tuple[float, float]:
    m_red = m if impact in ("end-on", "flat-floor") else m / 2.0
    return mech.restitution(zeta), math.pi / (math.sqrt(scene_k(m) / m_red) * math.sqrt(1 - zeta * zeta))


def scene_k(m: float) -> float:
    from fibreflow.plan.fibre import contact_stiffness

    return contact_stiffness({"stiffness": "paper", "stiffness_scale": 1.0}, m)


def through_contact(step, limit: int = 200000) -> tuple[int, int]:
    """Step (``step()`` advances one step and returns the contacts touching) until the bodies have
    met and parted: (steps in contact, most contacts at once)."""
    on, most = 0, 0
    for _ in range(limit):
        c = step()
        if c or on:
            if not c:
                return on, most
            on, most = on + 1, max(most, c)
    raise RuntimeError(f"the bodies had not met and parted after {limit} steps")


def lammps_impact(sc, impact: str) -> tuple[float, float, int]:
    """(restitution, duration, most sphere pairs touching at once) on the LAMMPS rigid chain."""
    from fibreflow.engines.lammps.lib import new_lammps
    from fibreflow.engines.lammps.model import fibre_model
    from fibreflow.engines.lammps.timestep import choose_timestep

    fm = fibre_model(sc)
    lay, body = fm.layout, fm.body
    d, n = lay.d, lay.n_spheres
    dt = choose_timestep(sc["run"], fm, contacts_per_body=4)[0]
    bodies = placements(impact, lay.length, d)
    lmp = new_lammps(["-log", "none", "-screen", "none", "-nocite"])
    cmds = ["units si", "dimension 3", "boundary f f f", "atom_style sphere", "atom_modify map array", "newton on off",
            "region box block -1 1 -1 1 -0.1 1.1", "create_box 1 box",
            "fix m all property/atom mol ghost yes"]
    k, e = fm.contact_k, mech.restitution(sc["contact"]["damping"])
    for b, (c, u, _) in enumerate(bodies, start=1):
        for s in lay.s - lay.axis_length / 2.0:
            x = [float(v) for v in np.add(c, np.multiply(u, s))]
            cmds.append(f"create_atoms 1 single {x[0]!r} {x[1]!r} {x[2]!r} units box")
        cmds.append(f"group b{b} id {(b - 1) * n + 1}:{b * n}")
        cmds.append(f"set group b{b} mol {b}")
    cmds += [f"set group all diameter {d!r}", f"set group all mass {float(body.mass) / n!r}",
             "pair_style granular",
             f"pair_coeff * * hooke {k!r} {e!r} tangential linear_history {k!r} 1.0 0.0 damping coeff_restitution",
             "neigh_modify exclude molecule/intra all", f"comm_modify vel yes cutoff {float(lay.length + 2 * d)!r}", f"neighbor {d / 2!r} bin",
             "neigh_modify delay 0 every 1 check yes", f"timestep {dt!r}"]
    if len(bodies) == 1:
        cmds.append(f"fix floor all wall/gran granular hooke {k!r} {e!r} tangential linear_history {k!r} 1.0 0.0 "
                    "damping coeff_restitution zplane 0.0 NULL")
    # sphere pairs touching: contact/atom counts each pair twice; the floor's, spheres below z = r
    cmds += ["fix integrate all rigid/small molecule", "thermo_style custom step", "compute cn all contact/atom",
             f"variable below atom z<{d / 2!r}", "compute ncn all reduce sum c_cn v_below"]
    lmp.commands_list(cmds)
    for b, (_, _, v) in enumerate(bodies, start=1):
        lmp.command(f"velocity b{b} set {v[0]!r} {v[1]!r} {v[2]!r}")
    lmp.command("run 0 post no")

    def vz():
        return [lmp.extract_variable(f"v{b}", None, 0) for b in range(1, len(bodies) + 1)]

    for b in range(1, len(bodies) + 1):
        lmp.command(f"variable v{b} equal vcm(b{b},z)")
    v0 = vz()
    rel0 = v0[0] - (v0[1] if len(v0) > 1 else 0.0)
    def step():
        lmp.command("run 1 pre no post no")
        c = lmp.numpy.extract_compute("ncn", 0, 1)
        return int(round(c[1] if len(bodies) == 1 else c[0] / 2))

    steps, most = through_contact(step)
    v1 = vz()
    rel1 = v1[0] - (v1[1] if len(v1) > 1 else 0.0)
    lmp.close()
    return -rel1 / rel0, steps * dt, most


def reference_impact(sc, impact: str) -> tuple[float, float, int]:
    from fibreflow.engines.reference.model import choose_timestep, params, ref_model
    from fibreflow.engines.reference.state import State, fibre_elements

    raw = sc.to_dict()
    raw["engine"] = "reference"
    raw["fibre"].pop("sphere_spacing", None)
    s = resolve(raw)
    m = ref_model(s)
    dt = choose_timestep(s, m)[0]
    bodies = placements(impact, s["fibre"]["aspect_ratio"] * m.d, m.d)
    starts = np.array([np.subtract(c, np.multiply(u, m.h)) for c, u, _ in bodies])
    axes = np.array([u for _, u, _ in bodies], float)
    v = np.array([vel for _, _, vel in bodies], float)
    el = fibre_elements(m, starts, axes, v)
    st = State(active=np.ones(len(el["x"])), mode=np.zeros(len(el["x"])),
               prm=params(m, s, dt, floor=len(bodies) == 1), **el)
    rel0 = v[0, 2] - (v[1, 2] if len(v) > 1 else 0.0)
    def step():
        st.run(1)
        return int(st.stats[6])

    steps, most = through_contact(step)
    rel1 = st.v[0, 2] - (st.v[1, 2] if len(v) > 1 else 0.0)
    return -rel1 / rel0, steps * dt, most


def main(argv=None) -> int:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--aspect-ratio", type=float, default=10.0)
    a.add_argument("--report")
    args = a.parse_args(argv)
    sc = scene(args.aspect_ratio)
    zeta = sc["contact"]["damping"]
    from fibreflow.plan.fibre import fibre_spec

    mass = fibre_spec(sc).body.mass
    lines = [f"# Contact restitution and duration, rigid fibre lambda = {args.aspect_ratio:g}",
             "",
             f"`benchmarks/contact_restitution.py --aspect-ratio {args.aspect_ratio:g}`; closing speed "
             f"{SPEED} m/s, contact.damping {zeta} of critical, friction off, gravity off; the automatic "
             "step of each engine. Duration in units of the paper's single contact.",
             "",
             "| impact | paper: e | reference: e, duration, contacts | LAMMPS d/2: e, duration, sphere pairs | "
             "LAMMPS d: e, duration, sphere pairs |",
             "|---|---|---|---|---|"]
    for imp in IMPACTS:
        e_p, t_p = paper(mass, imp, zeta)
        row = [imp, f"{e_p:.3f}"]
        e, t, c = reference_impact(sc, imp)
        row.append(f"{e:.3f}, {t / t_p:.2f}, {c}")
        for spacing in (0.5, 1.0):
            e, t, c = lammps_impact(scene(args.aspect_ratio, spacing), imp)
            row.append(f"{e:.3f}, {t / t_p:.2f}, {c}")
        lines.append("| " + " | ".join(row) + " |")
        print(lines[-1], flush=True)
    emit("\n".join(lines), args.report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
