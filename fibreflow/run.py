"""``fibreflow run``: a scene into a run directory (docs/files.md, docs/summary.md)."""
from __future__ import annotations

import json
import platform
import time
from pathlib import Path

from . import __version__, rundir as rd
from .build import data_file_text, rigid_infile_text
from .engines.lammps import EngineError, run_deck
from .engines.lammps_lib import lammps_version
from .render import render
from .scene import Scene, SceneError


def prepare(scene: Scene):
    """(template, context, system, meta) for a scene; raises SceneError before anything is written."""
    from . import single

    if scene.kind == "bend":
        ctx, system, meta = single.bend_context(scene)
        return "bend.lmp.j2", ctx, system, meta
    if scene.kind == "torsion":
        ctx, system, meta = single.torsion_context(scene)
        return "torsion.lmp.j2", ctx, system, meta
    from .pour import pour_context

    ctx, system, meta = pour_context(scene)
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
    return template, ctx, system, meta


def base_summary(scene: Scene, system, ctx: dict, meta: dict, ranks: int) -> dict:
    return {
        "name": scene.name, "scene": scene.kind, "engine": "lammps",
        "fibre_model": meta["model"].kind,
        "n_fibres": system.n_fibres, "n_atoms": system.n_atoms, "n_bonds": len(system.bonds),
        "timestep": ctx["timestep"], "timestep_governs": meta["timestep_governs"],
        "timestep_limits": meta["timestep_limits"],
        "contact_stiffness": meta["model"].contact_k,
        "model_notes": meta["model"].notes,
        "ranks": ranks,
        "versions": {"fibreflow": __version__, "lammps": lammps_version(), "python": platform.python_version()},
        "resolved_scene": scene.to_dict(),
    }


def run_scene(scene: Scene, out: Path, ranks: int = 1, force: bool = False) -> dict:
    """Run ``scene`` into ``out``. A finished run (any status but ``failed``) of the same scene is
    not rerun; a pour that was interrupted resumes from its last checkpoint; ``force`` starts over."""
    out = Path(out)
    done = rd.read_summary(out)
    if done and not force and done.get("status") != "failed" and done.get("resolved_scene") == scene.to_dict():
        done["_skipped"] = True
        return done
    if scene.data[""]["engine"] == "reference":
        from .engines.reference.run import run_reference

        return run_reference(scene, out, force)
    if scene.kind == "pour" and not force:  # interrupted, or failed: go on from the last checkpoint
        state = resumable(out, scene)
        if state:
            return _resume_pour(scene, out, ranks, state)
    template, ctx, system, meta = write_inputs(scene, out)
    summary = base_summary(scene, system, ctx, meta, ranks)
    if scene.kind == "pour":
        for stale in (rd.CHECKPOINT, rd.DUMP, rd.FINAL_DUMP, rd.RESULT, "restart.a", "restart.b",
                      "restart.a.rigid", "restart.b.rigid"):
            (out / stale).unlink(missing_ok=True)
        return _run_pour(scene, out, ranks, ctx, system, meta, summary, rd.DECK, rd.LOG)
    from . import single

    steps = sum(v for k, v in ctx.items() if k.startswith("steps_"))
    summary["steps"] = steps
    t0 = time.perf_counter()
    try:
        res = run_deck(out, rd.DECK, rd.LOG, ranks=ranks, timeout=max(600.0, 1e-5 * steps * system.n_atoms))
    except EngineError as e:
        return _failed(out, summary, e, t0)
    summary["wall_time_s"] = res.wall_time_s
    summary["atom_steps_per_s"] = steps * system.n_atoms / res.wall_time_s
    summary["simulated_time"] = steps * ctx["timestep"]
    if scene.kind == "bend":
        summary.update(single.measure_bend(out, meta))
    else:
        summary.update(single.measure_torsion(out, meta, scene))
    rd.write_json(out / rd.SUMMARY, summary)
    return summary


def resumable(out: Path, scene: Scene) -> dict | None:
    """The checkpoint of an interrupted pour of this very scene, or None. A rigid run also needs
    LAMMPS's body file beside its restart file."""
    rigid = scene["fibre"]["model"] == "rigid"
    return rd.resumable_checkpoint(out, scene.to_toml(), "lammps", ("", ".rigid") if rigid else ("",))


def _resume_pour(scene: Scene, out: Path, ranks: int, state: dict) -> dict:
    from .pour import truncate_dump

    template, ctx, system, meta = prepare(scene)
    ctx["restart_file"] = state["file"]
    if ctx["rigid"] == "fibre":
        # write_restart left, beside the restart, the bodies' exact mass properties where they are
        # now (LAMMPS's FILE.rigid): the original infile would put them back where they started
        ctx["rigid_file"] = state["file"] + ".rigid"
    n = 1 + sum(1 for _ in out.glob("log.resume*.lammps"))
    deck, log = f"resume{n}.lammps", f"log.resume{n}.lammps"
    rd.atomic_write(out / deck, render(template, ctx))
    truncate_dump(out / rd.DUMP, state["step"])  # frames from the checkpoint on are written again
    summary = base_summary(scene, system, ctx, meta, ranks)
    summary["resumed_from_step"] = state["step"]
    return _run_pour(scene, out, ranks, ctx, system, meta, summary, deck, log, resume=state)


def _png(jpg: Path, png: Path) -> str | None:
    """LAMMPS writes JPEG only: the snapshot becomes a PNG beside it (Pillow, via matplotlib)."""
    if not jpg.exists():
        return None
    from PIL import Image

    tmp = png.with_suffix(".tmp.png")
    Image.open(jpg).save(tmp)
    tmp.replace(png)
    jpg.unlink()
    return png.name


def _failed(out: Path, summary: dict, error: Exception, t0: float) -> dict:
    """A failed run still leaves its summary, with LAMMPS's reason."""
    summary.update({"status": "failed", "reason": str(error), "wall_time_s": time.perf_counter() - t0})
    rd.write_json(out / rd.SUMMARY, summary)
    return summary


def _run_pour(scene, out: Path, ranks: int, ctx: dict, system, meta: dict, summary: dict, deck: str, log: str,
              resume: dict | None = None) -> dict:
    from .pour import final_bed_height
    from .progress import pour_bar

    plan = dict(meta["plan"], n_fibres=system.n_fibres, bonds=bool(len(system.bonds)),
                bond_length=meta["model"].layout.spacing, max_bond_strain=scene["run"]["max_bond_strain"],
                resume=resume)
    rd.write_json(out / rd.PLAN, plan)
    (out / rd.RESULT).unlink(missing_ok=True)
    first_step = resume["step"] if resume else 0
    bar, progress = pour_bar(scene.name, plan["timestep"], plan["max_steps"], first_step)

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
    summary["wall_time_s"] = res.wall_time_s
    summary["simulated_time"] = result["steps"] * plan["timestep"]
    # steps run by this process (after a resume, those since the checkpoint)
    summary["atom_steps_per_s"] = (result["steps"] - first_step) * system.n_atoms / res.wall_time_s
    summary["warnings"] = res.warnings
    r = scene["run"]
    if r["omega_limit_fill"] == 0 and r["omega_limit_settle"] == 0:
        summary["omega_limit"] = "off"
    elif plan["omega_cap"]:
        summary["omega_limit"] = (f"{r['omega_limit_fill']:g} rad/s while filling, {r['omega_limit_settle']:g} rad/s "
                                  "after (0 = off), on each rigid body's spin")
    else:
        summary["omega_limit"] = "not applied: a beam chain has no rigid elements to limit"
    summary["bed_height"] = final_bed_height(out / rd.FINAL_DUMP)
    summary["snapshot"] = _png(out / rd.SNAPSHOT_JPG, out / rd.SNAPSHOT)
    rd.write_json(out / rd.SUMMARY, summary)
    if summary["status"] != "failed":
        from .analysis.analyse import analyse

        summary.update(analyse(out))
    return summary
