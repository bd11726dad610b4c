"""Runs one LAMMPS deck through the lammps Python module, in the current directory.

Started as a subprocess (``python -m fibreflow.engines.lammps.worker in.lammps log [plan.json]``),
alone or under mpiexec, so that a LAMMPS error or abort can never take the caller down with it.
With a plan (the pour scene) the deck only sets the system up and this worker drives the run in
chunks: settling and overlap checks, progress lines (``PROGRESS step time ke_per_fibre vmax
overlap``) on stdout, the final dump, and ``result.json``. The worker issues no LAMMPS command of
its own: it sets ``variable``s and ``include``s the step files rendered from
templates/pour_steps.lmp.j2 (plan["steps"]). Exit code 0 on success; on a LAMMPS
error the message goes to stderr and the code is 3.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path


def release(lmp, plan: dict, k: int, rank: int) -> int:
    """Move parked layer k (0-based) down to just above the bed and let it go; returns the number
    of fibres released so far (also set as the deck's v_nreleased). Parked fibres are bodies at rest like any other (no gravity, no
    contact), so only their place and velocity change. Joints-mode elements are re-derived from
    their atoms at the next setup; rigid fibres are made anew from LAMMPS's own record of every
    body (FILE.rigid beside a restart file) with the released layer's lines moved and set going."""
    layer = plan["layers"][k]
    steps = plan["steps"]
    shift = lmp.extract_variable("zmax") + plan["d"] + plan["drop"] - layer["zmin"]
    lmp.command(f"variable ff_ids string {layer['ids']}")
    lmp.command(f"variable ff_shift equal {shift!r}")
    lmp.command(f"include {steps['release']}")
    n_rel = sum(l["n_fibres"] for l in plan["layers"][: k + 1])
    lmp.command(f"variable nreleased equal {n_rel}")
    if plan["model_kind"] == "rigid":
        if rank == 0:
            lines = [l for l in Path("release.tmp.rigid").read_text().splitlines() if l.strip() and l[0] != "#"]
            bodies = {int(l.split()[0]): l for l in lines[1:]}
            parked = Path(plan["rigid_parked"]).read_text().splitlines()[2:]
            for line in parked[layer["fibres"][0]:layer["fibres"][1]]:
                v = line.split()
                v[4] = repr(float(v[4]) + shift)  # zcm moved with the atoms; velocity as parked file says
                bodies[int(v[0])] = " ".join(v)
            Path("release_bodies.txt").write_text("# fibreflow: rigid bodies at a release\n"
                                                  f"{len(bodies)}\n" + "\n".join(bodies[i] for i in sorted(bodies)) + "\n")
        lmp.command(f"include {steps['release_bodies']}")
    return n_rel


def drive(lmp, plan: dict, rank: int) -> dict:
    """Run in chunks until settled, failed or max_steps. Every ``checkpoint_chunks`` chunks a
    restart file is written, alternately restart.a and restart.b, and only then checkpoint.json
    (atomically) names it: a kill at any moment leaves one good checkpoint. The chunk after a
    checkpoint starts with a full setup, as a resumed run does, so a resumed run repeats the
    uninterrupted one."""
    from fibreflow.plan.rules import PourMonitor
    from fibreflow.rundir import CHECKPOINT, write_json

    d, R = plan["d"], plan["R"]
    mon = PourMonitor.resume(plan, plan.get("resume"))
    shown = len(mon.warnings)
    step = int(lmp.extract_global("ntimestep"))
    lmp.command(f"variable nreleased equal {mon.n_released}")
    if mon.fill_end_step is not None and plan.get("omega_cap"):
        lmp.command(f"variable wlim equal {plan['wlim_settle']!r}")
    status, reason = "max_time", "max_time reached before the bed was at rest"
    bonds = plan.get("bonds", False)
    setup = True
    while step < plan["max_steps"]:
        n = min(plan["chunk_steps"], plan["max_steps"] - step)
        lmp.command(f"variable ff_steps string {n}")
        lmp.command(f"variable ff_pre string {'yes' if setup else 'no'}")
        lmp.command(f"include {plan['steps']['chunk']}")
        setup = False
        step += n
        n_rel = mon.n_released
        ke = lmp.extract_compute("ke", 0, 0) / n_rel
        vmax = lmp.extract_compute("vmax", 0, 0)
        dmin = lmp.extract_compute("dmin", 0, 0)
        zmin = lmp.extract_variable("zmin")
        rmax = lmp.extract_compute("rmax", 0, 0)
        ov = max((d - dmin) / d if dmin > 0 else 0.0, (d / 2 - zmin) / d, (rmax + d / 2 - R) / d, 0.0)
        strain = 0.0
        if bonds:
            r0 = plan["bond_length"]
            bmax = lmp.extract_compute("bmax", 0, 0)
            bmin = lmp.extract_compute("bmin", 0, 0)
            strain = max(abs(bmax - r0) / r0, abs(r0 - bmin) / r0)
        t = step * plan["timestep"]
        if rank == 0:
            print(f"PROGRESS {step} {t:.6g} {ke:.6g} {vmax:.6g} {ov:.6g}", flush=True)
        failed = mon.observe(step, ke, vmax, ov, strain)
        for w in mon.warnings[shown:]:
            if rank == 0:
                print(f"WARNING {w}", flush=True)
        shown = len(mon.warnings)
        if failed:
            status, reason = "failed", failed
            break
        filling = mon.filling
        if mon.release_due(step, ke):
            release(lmp, plan, mon.layers_released, rank)
            mon.released(step)
            setup = True
        if mon.fill_over(step, ke, filling) and plan.get("omega_cap"):
            lmp.command(f"variable wlim equal {plan['wlim_settle']!r}")  # from now on the settle limit
        if mon.settled(n, ke, vmax, filling):
            status, reason = "settled", ""
            break
        if mon.checkpoint_due(step):
            ck = mon.checkpoint("restart", "", step)
            lmp.command(f"variable ff_restart string {ck['file']}")
            lmp.command(f"include {plan['steps']['checkpoint']}")
            if rank == 0:
                write_json(Path(CHECKPOINT), ck)
            setup = True
    res = mon.result(status, reason, step)
    res.pop("warnings")  # the LAMMPS engine's warnings reach summary.json from its output lines
    return res


def main(argv: list[str]) -> int:
    deck = argv[0]
    log = argv[1] if len(argv) > 1 else "log.lammps"
    plan = json.loads(open(argv[2]).read()) if len(argv) > 2 else None
    from fibreflow.engines.lammps.lib import new_lammps

    lmp = new_lammps(["-log", log, "-screen", "none", "-nocite"])
    rank = 0
    try:
        lmp.file(deck)
        if plan is not None:
            rank = lmp.extract_setting("world_rank")
            res = drive(lmp, plan, rank)
            from fibreflow.rundir import RESULT, write_json

            # the final state and a picture of the bed, centred on it and zoomed to it: the box
            # also holds the (empty) parking space above
            lo, hi = lmp.extract_box()[:2]
            top = max(lmp.extract_variable("zmax"), 2 * plan["R"])
            lmp.command(f"variable ff_zc string {(0.5 * top - lo[2]) / (hi[2] - lo[2])!r}")
            lmp.command(f"variable ff_zoom string {0.8 * (hi[2] - lo[2]) / (1.3 * top)!r}")
            lmp.command(f"include {plan['steps']['final']}")
            if rank == 0:
                write_json(Path(RESULT), res)
    except Exception as e:  # the lammps module raises a plain Exception carrying LAMMPS's message
        print(f"LAMMPS error: {e}", file=sys.stderr, flush=True)
        return 3
    finally:
        lmp.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
