"""The LAMMPS engine behind fibreflow's engine interface (fibreflow.engines): render the deck and
its inputs into the run directory, run it in a watched worker process, measure what it recorded,
and leave summary.json. The analysis of a pour is the dispatcher's (fibreflow.run)."""
from __future__ import annotations

import json
import time
from pathlib import Path

from ... import __version__, dumps, rundir as rd
from ...plan import single
from ...plan.fibre import fibre_spec
from ...plan.pour import omega_limit_text
from ...plan.rules import add_wall_time
from ...render import render, render_blocks
from ...scene import Scene, SceneError
from .chain import chain_layout
from .lib import lammps_version
from .entries import id_ranges
from .runner import EngineError, log_sections, log_warnings, run_deck, unused_restart_fixes
from .system import data_file_text, rigid_infile_text


def check(scene: Scene) -> None:
    """What this engine needs of a scene beyond its keys: a sphere chain that can be built, a time
    step that is stable (plan.stability), run commands LAMMPS can count."""
    from ...plan.stability import check_steps

    try:
        chain_layout(fibre_spec(scene), scene["fibre"]["sphere_spacing"])
    except ValueError as e:
        raise SceneError(str(e)) from None
    _, ctx, _, meta = prepare(scene)
    for k, v in ctx.items():
        if k.startswith("steps_"):
            check_steps(v, f"the {scene.kind} test's {k[6:]} phase")
    if scene.kind == "pour":
        check_steps(meta["plan"]["chunk_steps"], "one check interval (run.check_interval)")


def prepare(scene: Scene):
    """(template, context, system, meta) for a scene; raises SceneError before anything is written."""
    from . import decks

    if scene.kind == "bend":
        ctx, system, meta = decks.bend_context(scene)
        return "bend.lmp.j2", ctx, system, meta
    if scene.kind == "torsion":
        ctx, system, meta = decks.torsion_context(scene)
        return "torsion.lmp.j2", ctx, system, meta
    ctx, system, meta = decks.pour_context(scene)
    return "pour.lmp.j2", ctx, system, meta


def write_inputs(scene: Scene, out: Path) -> tuple[str, dict, object, dict]:
    """Render the deck and write deck, data file, rigid-body file and the resolved scene."""
    template, ctx, system, meta = prepare(scene)
    out.mkdir(parents=True, exist_ok=True)
    rd.atomic_write(out / rd.SCENE, scene.to_toml())
    rd.atomic_write(out / rd.DATA, data_file_text(system, f"fibreflow {__version__} scene {scene.name}"))
    if ctx["rigid"] == "fibre":
        rd.atomic_write(out / rd.RIGID, rigid_infile_text(system))
        if scene.kind == "pour":  # every fibre where it is parked, with the velocity it is released with
            rd.atomic_write(out / meta["plan"]["rigid_parked"], rigid_infile_text(system, velocities=system.v_release))
    rd.atomic_write(out / rd.DECK, render(template, ctx))
    if scene.kind == "pour":
        write_steps(out, ctx, meta["plan"])
    return template, ctx, system, meta


def write_steps(out: Path, ctx: dict, plan: dict) -> None:
    """The worker's steps of a pour, one file each (plan["steps"]), rendered from their template."""
    from .decks import STEPS_TEMPLATE

    for name, text in render_blocks(STEPS_TEMPLATE, ctx).items():
        rd.atomic_write(out / plan["steps"][name], text)


def base_summary(scene: Scene, system, ctx: dict, meta: dict, ranks: int) -> dict:
    from ...plan.stability import check_fixed_step

    m = meta["model"]
    warn = check_fixed_step(scene["run"], meta["timestep_limits"])
    from .launch import describe

    return ({"timestep_warning": warn} if warn else {}) | rd.summary_head(scene, "lammps", m.kind, system.n_fibres, system.n_atoms, len(system.bonds), m.contact_k,
                           m.notes, ranks, {"lammps": lammps_version()},
                           timestep=ctx["timestep"], timestep_governs=meta["timestep_governs"],
                           timestep_limits=meta["timestep_limits"]) | {"launcher": describe(ranks)}


def resumable(out: Path, scene: Scene, log=None) -> dict | None:
    """The checkpoint of an interrupted pour of this very scene, or None. A rigid run also needs
    LAMMPS's body file beside its restart file."""
    rigid = scene["fibre"]["model"] == "rigid"
    return rd.resumable_checkpoint(out, scene.to_toml(), "lammps", ("", ".rigid") if rigid else ("",), log)


def run(scene: Scene, out: Path, ranks: int = 1, resume: dict | None = None) -> dict:
    """Run ``scene`` into ``out`` (a pour from the checkpoint ``resume`` if given)."""
    out = Path(out)
    if resume:
        return _resume_pour(scene, out, ranks, resume)
    template, ctx, system, meta = write_inputs(scene, out)
    summary = base_summary(scene, system, ctx, meta, ranks)
    if scene.kind == "pour":
        for stale in rd.POUR_OUTPUTS:
            (out / stale).unlink(missing_ok=True)
        return _run_pour(scene, out, ranks, ctx, system, meta, summary, rd.DECK, rd.LOG)
    steps = sum(v for k, v in ctx.items() if k.startswith("steps_"))
    summary["steps"] = steps
    t0 = time.perf_counter()
    try:
        res = run_deck(out, rd.DECK, rd.LOG, ranks=ranks, timeout=max(600.0, 1e-5 * steps * system.n_atoms))
    except EngineError as e:
        return _failed(out, summary, e, t0)
    summary["wall_time_s"] = res.wall_time_s
    summary["worker_peak_memory_mb"] = res.peak_memory_mb
    summary["lammps_warnings"] = log_warnings(out, [rd.LOG])
    summary["atom_steps_per_s"] = steps * system.n_atoms / res.wall_time_s
    summary["simulated_time"] = steps * ctx["timestep"]
    if scene.kind == "bend":
        summary.update(single.measure_bend(out, meta))
    else:
        summary.update(single.measure_torsion(out, meta, scene))
    rd.write_json(out / rd.SUMMARY, summary)
    return summary


def resume_context(scene: Scene, state: dict):
    """(template, context, system, meta) of a pour's deck that goes on from the checkpoint ``state``
    (also used by benchmarks/driver_overhead.py, which runs the same deck without the driver)."""
    template, ctx, system, meta = prepare(scene)
    ctx["restart_file"] = state["file"]
    if ctx["rigid"] == "fibre":
        # write_restart left, beside the restart, the bodies' exact mass properties where they are
        # now (LAMMPS's FILE.rigid): the original infile would put them back where they started
        ctx["rigid_file"] = state["file"] + ".rigid"
    if ctx["feeding"] and state["entered"]:
        # a stream or column resumed: the fibres already in are integrated again from the start of
        # the deck (the rigid bodies from the restart's own record of them), as before the checkpoint
        ctx.update(integrate_at_start=True, integrate_group=ctx["moving_group"], n_resumed=len(state["entered"]),
                   resumed_ids=id_ranges(state["entered"], meta["plan"]["spheres"]),
                   asleep_ids=id_ranges(state.get("extra", {}).get("asleep", []), meta["plan"]["spheres"]))
    return template, ctx, system, meta


def _resume_pour(scene: Scene, out: Path, ranks: int, state: dict) -> dict:
    template, ctx, system, meta = resume_context(scene, state)
    n = 1 + sum(1 for _ in out.glob("log.resume*.lammps"))
    deck, log = f"resume{n}.lammps", f"log.resume{n}.lammps"
    rd.atomic_write(out / deck, render(template, ctx))
    write_steps(out, ctx, meta["plan"])
    dumps.truncate(out / rd.DUMP, state["step"])  # frames from the checkpoint on are written again
    summary = base_summary(scene, system, ctx, meta, ranks)
    summary["resumed_from_step"] = state["step"]
    gap = dumps.gap_before(out / rd.DUMP, state["step"], meta["plan"]["dump_every"])
    if gap:
        summary["resume_warnings"] = [gap]
    return _run_pour(scene, out, ranks, ctx, system, meta, summary, deck, log, resume=state)


def _failed(out: Path, summary: dict, error: Exception, t0: float) -> dict:
    """A failed run still leaves its summary, with LAMMPS's reason."""
    summary.update({"status": "failed", "reason": str(error), "wall_time_s": time.perf_counter() - t0})
    rd.write_json(out / rd.SUMMARY, summary)
    return summary


def _run_pour(scene, out: Path, ranks: int, ctx: dict, system, meta: dict, summary: dict, deck: str, log: str,
              resume: dict | None = None) -> dict:
    from ...progress import pour_bar

    plan = dict(meta["plan"], resume=resume)
    rd.write_json(out / rd.PLAN, plan)
    (out / rd.RESULT).unlink(missing_ok=True)
    first_step = resume["step"] if resume else 0
    bar, progress = pour_bar(scene.name, plan["timestep"], plan["max_steps"], first_step,
                             n_fibres=scene["pour"]["count"])

    t0 = time.perf_counter()
    try:
        res = run_deck(out, deck, log, ranks=ranks, plan=rd.PLAN, progress=progress,
                       timeout=max(600.0, 2e-5 * (plan["max_steps"] - first_step) * system.n_atoms / ranks))
    except EngineError as e:
        return _failed(out, summary, e, t0)
    finally:
        bar.close()
    result = json.loads((out / rd.RESULT).read_text())
    summary.update(result)
    add_wall_time(summary, res.wall_time_s)
    summary["worker_peak_memory_mb"] = res.peak_memory_mb
    summary["simulated_time"] = result["steps"] * plan["timestep"]
    # steps run by this process (after a resume, those since the checkpoint)
    summary["atom_steps_per_s"] = (result["steps"] - first_step) * system.n_atoms / res.wall_time_s
    summary["warnings"] = res.warnings
    logs = [rd.LOG] + sorted(p.name for p in out.glob("log.resume*.lammps"))
    summary["lammps_warnings"] = log_warnings(out, logs)
    lost = unused_restart_fixes(out, log) if resume else []
    if lost:  # never silent: a resumed run that started a fix's history afresh is not the run it resumed
        summary.setdefault("resume_warnings", []).append(
            f"LAMMPS dropped the restart file's data of {', '.join(lost)} on resuming: that state (contact "
            f"histories) started afresh at step {resume['step']}, so the run departs from the uninterrupted one")
    if plan.get("profile"):
        summary["lammps_sections_s"] = log_sections(out, logs)
    text = omega_limit_text(scene["run"], "on each rigid body's spin")
    summary["omega_limit"] = text if plan["omega_cap"] or text == "off" else \
        "not applied: a beam chain has no rigid elements to limit"
    drag = plan.get("mode_drag") or {"zeta": 0.0, "gamma_per_s": 0.0}
    summary["mode_damping"], summary["mode_drag_per_s"] = drag["zeta"], drag["gamma_per_s"]
    rd.write_json(out / rd.SUMMARY, summary)
    return summary
