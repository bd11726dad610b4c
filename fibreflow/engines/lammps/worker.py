"""Runs one LAMMPS deck through the lammps Python module, in the current directory.

Started as a subprocess (``python -m fibreflow.engines.lammps.worker in.lammps log [plan.json]``),
alone or under mpiexec, so that a LAMMPS error or abort can never take the caller down with it.
With a plan (the pour scene) the deck only sets the system up and this worker drives the run in
chunks: settling and overlap checks, progress lines (``PROGRESS step time ke_per_fibre vmax
overlap fibres_in``) on stdout, the final dump, and ``result.json``. The worker issues no LAMMPS command of
its own: it sets ``variable``s and ``include``s the step files rendered from
templates/pour_steps.lmp.j2 (plan["steps"]). Exit code 0 on success; on a LAMMPS
error the message goes to stderr and the code is 3.
"""
from __future__ import annotations

import json
import math
import os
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
            bodies = read_bodies(RIGID_RECORD)
            parked = Path(plan["rigid_parked"]).read_text().splitlines()[2:]
            for line in parked[layer["fibres"][0]:layer["fibres"][1]]:
                v = line.split()
                v[4] = repr(float(v[4]) + shift)  # zcm moved with the atoms; velocity as parked file says
                bodies[int(v[0])] = " ".join(v)
            write_bodies(BODIES_FILE, bodies, "at a release")
        lmp.command(f"include {steps['release_bodies']}")
    return n_rel


def feed(lmp, plan: dict, feeder, mon, vmax: float, chunk_time: float, step: int, rank: int) -> bool:
    """Let the stream's or column's due fibres in (plan.feed); returns whether any entered. Their
    atoms are placed with the library's scatter calls (data, like the variables), then the step files
    turn their bonds on, add them to the released group and make the rigid bodies anew."""
    import ctypes

    import numpy as np
    from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR

    from fibreflow.engines.lammps.entries import BODIES_FILE, RIGID_RECORD, atoms_of, body_lines, read_bodies, write_bodies
    from fibreflow.plan.feed import NONE, TopMap

    f = plan["feed"]
    n = f["map_cells"]
    first = not mon.entered  # no rigid body yet

    def cells(name):
        vec = np.array(lmp.numpy.extract_compute(name, LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR), float)
        if vec.size != n * n:
            raise RuntimeError(f"the height map has {vec.size} cells, fibreflow expects {n * n}")
        vec[vec < -1e19] = NONE  # an empty cell
        return vec.reshape(n, n)

    def tops(v_fall, dt):
        if v_fall is None:
            return TopMap(-f["R"], -f["R"], f["cell"], cells("celltop"), cells("cellground"), cells("cellfall"))
        lmp.command(f"variable ff_vw equal {v_fall!r}")
        lmp.command(f"variable ff_dt equal {dt!r}")
        return TopMap(-f["R"], -f["R"], f["cell"], cells("cellreach"), cells("cellground"))

    entries = feeder.due(step * plan["timestep"], chunk_time, tops, max(vmax, 0.0))
    if not entries:
        return False
    ids, x, v, ranges = atoms_of(plan, entries)
    if x[:, 2].max() > f["ceiling"]:
        raise RuntimeError(f"a fibre would enter at {x[:, 2].max():.4g} m, in the parked fibres' space above "
                           f"{f['ceiling']:.4g} m: the bed is higher than the plan allows for")
    k = len(ids)
    c_ids = (ctypes.c_int * k)(*ids.tolist())
    lmp.scatter_atoms_subset("x", 1, 3, k, c_ids, (ctypes.c_double * (3 * k))(*x.ravel().tolist()))
    lmp.scatter_atoms_subset("v", 1, 3, k, c_ids, (ctypes.c_double * (3 * k))(*v.ravel().tolist()))
    lmp.command(f"variable ff_ids string \"{ranges}\"")
    lmp.command(f"include {plan['steps']['enter']}")
    if plan["model_kind"] == "rigid" and rank == 0:
        bodies = {}
        if not first:  # the bodies already in, where they are now (LAMMPS's record at the write_restart)
            bodies = read_bodies(RIGID_RECORD)
        bodies.update(body_lines(plan, entries))
        write_bodies(BODIES_FILE, bodies, "at an entry")
    lmp.command(f"include {plan['steps']['bodies']}")
    lmp.command(f"variable nreleased equal {mon.n_released}")
    mon.entered_now(step)
    return True


def fibre_motion(lmp, plan: dict, mass: "np.ndarray | None" = None):
    """Every fibre's centre velocity (mass-weighted over its spheres) and end-to-end axis, on every
    rank (gather_atoms is collective; atoms come in id order, each fibre's spheres together)."""
    import numpy as np

    ns, nf = plan["spheres"], plan["n_fibres"]
    x = np.array(lmp.gather_atoms("x", 1, 3), float).reshape(nf, ns, 3)
    v = np.array(lmp.gather_atoms("v", 1, 3), float).reshape(nf, ns, 3)
    if mass is None:
        mass = np.array(lmp.gather_atoms("rmass", 1, 1), float).reshape(nf, ns)
    vc = (v * mass[..., None]).sum(axis=1) / mass.sum(axis=1)[:, None]
    return vc, x[:, -1] - x[:, 0], mass


def in_simulation(plan: dict, mon) -> "np.ndarray":
    """Which fibres are in the simulation: the stream's or column's entered ones, or the layers released."""
    import numpy as np

    on = np.zeros(plan["n_fibres"], bool)
    if plan.get("feed"):
        on[list(mon.entered)] = True
    else:
        on[: mon.n_released] = True
    return on


def fibre_energies(lmp):
    """Each fibre's kinetic energy now (the deck's compute wkefibre, one value per fibre, J)."""
    from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR

    return lmp.numpy.extract_compute("wkefibre", LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR)


def drive(lmp, plan: dict, rank: int) -> dict:
    """Run in chunks until settled, failed or max_steps. Every ``checkpoint_chunks`` chunks a
    restart file is written, alternately restart.a and restart.b, and only then checkpoint.json
    (atomically) names it: a kill at any moment leaves one good checkpoint. The chunk after a
    checkpoint starts with a full setup, as a resumed run does, so a resumed run repeats the
    uninterrupted one."""
    from fibreflow.plan.rules import PourMonitor, WallParts, pair_watch_needed
    from fibreflow.rundir import CHECKPOINT, IMPACT_SUFFIX, IMPACTS, file_sha256, rotate_checkpoint, write_json

    d, R = plan["d"], plan["R"]
    mon = PourMonitor.resume(plan, plan.get("resume"))
    parts = WallParts()
    lmp.command(f"variable ff_post string {'yes' if plan.get('profile') else 'no'}")
    lmp.command(f"variable ff_ranks equal {lmp.extract_setting('world_size')}")  # the checkpoint step asks
    shown = len(mon.warnings)
    step = int(lmp.extract_global("ntimestep"))
    lmp.command(f"variable nreleased equal {mon.n_released}")
    if mon.fill_end_step is not None and plan.get("omega_cap"):
        lmp.command(f"variable wlim equal {plan['wlim_settle']!r}")
    status, reason = "max_time", "max_time reached before the bed was at rest"
    bonds = plan.get("bonds", False)
    setup = True
    feeder = None
    if plan.get("feed"):
        from fibreflow.plan.feed import Feeder

        feeder = Feeder(plan["feed"], mon.entered)
        if mon.filling and step == 0:  # the first fibres enter before the first step
            lmp.command("variable ff_steps string 0")
            lmp.command("variable ff_pre string yes")
            lmp.command(f"include {plan['steps']['chunk']}")
            with parts("fill"):
                feed(lmp, plan, feeder, mon, 0.0, 0.0, step, rank)
    from fibreflow.plan.impact import ImpactRecord, write_csv as write_impacts

    import numpy as np

    from fibreflow.mechanics import G_ACCEL

    imp = ImpactRecord(plan["n_fibres"], plan["timestep"], G_ACCEL)
    resume = plan.get("resume")
    if resume and Path(resume["file"] + IMPACT_SUFFIX).is_file():  # the record as at the checkpoint
        imp = ImpactRecord.from_array(np.load(resume["file"] + IMPACT_SUFFIX), plan["timestep"], G_ACCEL)
    vc, axes, mass = fibre_motion(lmp, plan)
    was_in = in_simulation(plan, mon)
    unseen = np.flatnonzero(was_in & np.isnan(imp.a[:, 0]))  # in from the start (layer 1, or the first entries)
    imp.entered(unseen, step, vc[unseen], axes[unseen])
    sleepers = None
    if plan.get("sleep"):
        from fibreflow.engines.lammps.sleepers import Sleepers

        sleepers = Sleepers(plan, mon.extra)
    watching = True  # the deck starts with the closest pair watched (pour.lmp.j2: v_ovpair)
    mon.extra.setdefault("pair_watch_steps", 0)  # steps it was watched, kept in checkpoints
    while step < plan["max_steps"]:
        n = min(plan["chunk_steps"], plan["max_steps"] - step)
        lmp.command(f"variable ff_steps string {n}")
        lmp.command(f"variable ff_pre string {'yes' if setup else 'no'}")
        start = step
        with parts("steps"):  # the dump frames are written inside the chunks: dumps count here
            lmp.command(f"include {plan['steps']['chunk']}")
        setup = False
        # where the chunk ended: the deck's overlap watch may have stopped it early (fix halt,
        # templates/pour.lmp.j2); the checks below then measure the overlap at that step
        step = int(lmp.extract_global("ntimestep"))
        if step == start:  # never a loop that does nothing for ever
            raise RuntimeError(f"LAMMPS made no step of a chunk of {n} from step {step}")
        if sleepers is not None:
            # or the wake watch did: the fibres woken, the chunk goes on to its end
            in_sim = in_simulation(plan, mon)
            sleepers.count(step - start, in_sim)
            while True:
                with parts("sleep"):
                    woken = sleepers.due_wakes(lmp)
                    if len(woken):
                        sleepers.move(lmp, plan["steps"], rank, wake=woken)
                        setup = True  # the bodies are new
                if not len(woken) or step >= start + n:
                    break
                lmp.command(f"variable ff_steps string {start + n - step}")
                lmp.command("variable ff_pre string yes")
                was, setup = step, False
                with parts("steps"):
                    lmp.command(f"include {plan['steps']['chunk']}")
                step = int(lmp.extract_global("ntimestep"))
                if step == was:
                    raise RuntimeError(f"LAMMPS made no step of the rest of a chunk from step {step}")
                sleepers.count(step - was, in_sim)
        if watching:
            mon.extra["pair_watch_steps"] += step - start
        n_rel = mon.n_released
        with parts("impacts"):
            vc, axes, _ = fibre_motion(lmp, plan, mass)
            imp.observe(step, was_in, vc, axes)
        ke = lmp.extract_compute("ke", 0, 0) / n_rel if n_rel else 0.0
        vmax = lmp.extract_compute("vmax", 0, 0)
        # the closest pair only from a list built since the last setup (pour.lmp.j2, pairs_fresh)
        dmin = lmp.extract_compute("dmin", 0, 0) if lmp.extract_variable("pairs_fresh") > 0.5 else 0.0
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
            print(f"PROGRESS {step} {t:.6g} {ke:.6g} {vmax:.6g} {ov:.6g} {mon.n_released}", flush=True)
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
            with parts("fill"):
                release(lmp, plan, mon.layers_released, rank)
            mon.released(step)
            setup = True
        if feeder and mon.filling:
            with parts("fill"):
                if feed(lmp, plan, feeder, mon, vmax, n * plan["timestep"], step, rank):
                    setup = True
        now_in = in_simulation(plan, mon)
        if (now_in & ~was_in).any():  # fibres let in at this check: their free flight starts here
            with parts("impacts"):
                vc, axes, _ = fibre_motion(lmp, plan, mass)
                new = np.flatnonzero(now_in & ~was_in)
                imp.entered(new, step, vc[new], axes[new])
            was_in = now_in
        if mon.fill_over(step, ke, filling) and plan.get("omega_cap"):
            lmp.command(f"variable wlim equal {plan['wlim_settle']!r}")  # from now on the settle limit
        if mon.settled(n, ke, vmax, filling):
            status, reason = "settled", ""
            break
        if sleepers is not None:
            with parts("sleep"):
                fall = sleepers.due_sleep(lmp, in_simulation(plan, mon), n * plan["timestep"])
                if len(fall):
                    sleepers.move(lmp, plan["steps"], rank, fall=fall)
                    setup = True
            sleepers.keep(mon.extra)
        if mon.checkpoint_due(step):
            with parts("checkpoints"):
                ck = mon.checkpoint("restart", "", step)
                if rank == 0:
                    rotate_checkpoint(Path("."))
                lmp.command(f"variable ff_restart string {ck['file']}")
                lmp.command(f"include {plan['steps']['checkpoint']}")
                if rank == 0:  # the restart's digest: a file corrupted later is told from a good one
                    ck["file_sha256"] = file_sha256(Path(ck["file"]))
                    with open(ck["file"] + IMPACT_SUFFIX, "wb") as fh:  # before the checkpoint names it
                        np.save(fh, imp.array())
                    write_json(Path(CHECKPOINT), ck)
            setup = True
        # the closest pair watched until the next check only where a contact could reach
        # run.max_overlap, decided after this check's entries and releases (the same on every rank:
        # the energies are summed over the ranks); with "always" the energies are not read
        if plan["pair_watch"]["mode"] == "auto":
            with parts("watch"):
                need = pair_watch_needed(plan, fibre_energies(lmp), vmax)
            if need != watching:
                lmp.command(f"variable ovpair equal {'v_ovpair_on' if need else '0.0'}")
                watching = need
    res = mon.result(status, reason, step)
    res.update(imp.summary())
    if sleepers is not None:
        res.update(sleepers.summary())
    if rank == 0:
        write_impacts(Path(IMPACTS), imp)
    res.pop("warnings")  # the LAMMPS engine's warnings reach summary.json from its output lines
    res["pair_watch_fraction"] = mon.extra["pair_watch_steps"] / step if step else 1.0
    res["wall_parts_s"] = parts.rounded()
    return res


def main(argv: list[str]) -> int:
    deck = argv[0]
    log = argv[1] if len(argv) > 1 else "log.lammps"
    plan = json.loads(open(argv[2]).read()) if len(argv) > 2 else None
    from fibreflow.engines.lammps.lib import new_lammps
    from fibreflow.engines.lammps.runner import RANKS_ENV, WORKER_FAILED

    lmp = new_lammps(["-log", log, "-screen", "none", "-nocite"])  # nothing left in /dev/shm, however it ends
    rank = lmp.extract_setting("world_rank")
    finished = False
    try:
        started, sees = int(os.environ.get(RANKS_ENV, "1")), lmp.extract_setting("world_size")
        if sees != started:
            # processes mpiexec started that never joined one MPI world would each run the whole
            # deck in this directory, each as rank 0, over each other's files
            raise RuntimeError(f"the worker was started on {started} ranks but LAMMPS sees {sees}: this mpiexec "
                               "and the MPI library the lammps module loaded do not work together")
        lmp.file(deck)
        if plan is not None:
            res = drive(lmp, plan, rank)
            from fibreflow.rundir import RESULT, write_json

            lmp.command(f"include {plan['steps']['final']}")  # the final state
            if rank == 0:
                write_json(Path(RESULT), res)
        finished = True
    except Exception as e:  # the lammps module raises a plain Exception carrying LAMMPS's message
        print(f"{WORKER_FAILED} {e}", file=sys.stderr, flush=True)
        return 3
    finally:
        lmp.close()
        from fibreflow.memory import PEAK_FILE, peak_rss_mb

        # every rank its own file (the ranks' output lines can interleave): the runner sums them
        Path(PEAK_FILE.format(rank=rank)).write_text(f"{peak_rss_mb()!r}\n")
        if finished:
            # the ranks leave MPI together (MPI_Finalize is collective), so none exits while rank 0
            # still writes: a rank that exited without it let mpiexec clean up the others, and once
            # (CI, 2026-12-18) rank 0 died between writing result.json's temporary file and renaming
            # it, with mpiexec's exit code 0. Not after a failure: the other ranks may be stuck in a
            # collective, and mpiexec then stops them when this rank exits
            lmp.lib.lammps_mpi_finalize()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
