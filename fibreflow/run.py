"""``fibreflow run``: a scene into a run directory (docs/files.md, docs/summary.md)."""
from __future__ import annotations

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
    raise SceneError(f"scene = {scene.kind!r}: not available in this version; allowed: 'bend', 'torsion'")


def write_inputs(scene: Scene, out: Path) -> tuple[str, dict, object, dict]:
    """Render the deck and write deck, data file, rigid-body file and the resolved scene."""
    template, ctx, system, meta = prepare(scene)
    out.mkdir(parents=True, exist_ok=True)
    rd.atomic_write(out / rd.SCENE, scene.to_toml())
    rd.atomic_write(out / rd.DATA, data_file_text(system, f"fibreflow {__version__} scene {scene.name}"))
    if ctx["rigid"] == "fibre":
        rd.atomic_write(out / rd.RIGID, rigid_infile_text(system))
    rd.atomic_write(out / rd.DECK, render(template, ctx))
    return template, ctx, system, meta


def base_summary(scene: Scene, system, ctx: dict, meta: dict) -> dict:
    return {
        "name": scene.name, "scene": scene.kind, "engine": "lammps",
        "fibre_model": meta["model"].kind,
        "n_fibres": system.n_fibres, "n_atoms": system.n_atoms, "n_bonds": len(system.bonds),
        "timestep": ctx["timestep"], "timestep_governs": meta["timestep_governs"],
        "timestep_limits": meta["timestep_limits"],
        "contact_stiffness": meta["model"].contact_k,
        "model_notes": meta["model"].notes,
        "ranks": 1,
        "versions": {"fibreflow": __version__, "lammps": lammps_version(), "python": platform.python_version()},
        "resolved_scene": scene.to_dict(),
    }


def run_scene(scene: Scene, out: Path, ranks: int = 1, force: bool = False) -> dict:
    from . import single

    out = Path(out)
    done = rd.read_summary(out)
    if done and not force and done.get("status") != "failed" and done.get("resolved_scene") == scene.to_dict():
        done["_skipped"] = True
        return done
    template, ctx, system, meta = write_inputs(scene, out)
    summary = base_summary(scene, system, ctx, meta)
    steps = sum(v for k, v in ctx.items() if k.startswith("steps_"))
    summary["steps"] = steps
    t0 = time.perf_counter()
    try:
        res = run_deck(out, rd.DECK, rd.LOG, ranks=ranks, timeout=max(600.0, 1e-5 * steps * system.n_atoms))
    except EngineError as e:
        summary.update({"status": "failed", "reason": str(e), "wall_time_s": time.perf_counter() - t0})
        rd.write_json(out / rd.SUMMARY, summary)
        return summary
    summary["wall_time_s"] = res.wall_time_s
    summary["atom_steps_per_s"] = steps * system.n_atoms / res.wall_time_s
    summary["simulated_time"] = steps * ctx["timestep"]
    if scene.kind == "bend":
        summary.update(single.measure_bend(out, meta))
    else:
        summary.update(single.measure_torsion(out, meta, scene))
    rd.write_json(out / rd.SUMMARY, summary)
    return summary
