"""The reference engine behind fibreflow's engine interface (fibreflow.engines): the same run
directory as the LAMMPS engine's (docs/files.md), with elements where LAMMPS has atoms."""
from __future__ import annotations

from pathlib import Path

from ... import rundir as rd
from ...scene import Scene
from . import pour, single
from .model import ref_model


def check(scene: Scene) -> None:
    """A time step that is stable (plan.stability): the scene's own rules refuse a beam chain."""
    from .model import choose_timestep

    choose_timestep(scene, ref_model(scene), contacts_per_body=4 if scene.kind == "pour" else 0)


def resumable(out: Path, scene: Scene, log=None) -> dict | None:
    return rd.resumable_checkpoint(out, scene.to_toml(), "reference", log=log)


def base_summary(scene: Scene, threads: int = 1) -> dict:
    import numba

    m = ref_model(scene)
    n_f = scene["pour"]["count"] if scene.kind == "pour" else 1
    # key names kept from the LAMMPS engine: atoms are elements here, bonds are joints
    return rd.summary_head(scene, "reference", m.kind, n_f, n_f * m.n_elem, n_f * (m.n_elem - 1), m.contact_k,
                           m.notes, threads, {"lammps": None, "numba": numba.__version__}, counts_are="elements and joints")


def run(scene: Scene, out: Path, ranks: int = 1, resume: dict | None = None) -> dict:
    """Run ``scene`` into ``out``; a pour on up to ``ranks`` threads (the cores the LAMMPS engine
    would give MPI ranks; at most numba's thread count, the CPUs this process may use)."""
    import numba

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rd.atomic_write(out / rd.SCENE, scene.to_toml())
    threads = max(1, min(int(ranks), numba.config.NUMBA_NUM_THREADS)) if scene.kind == "pour" else 1
    summary = base_summary(scene, threads)
    if scene.kind == "bend":
        summary = single.run_bend(scene, out, summary)
    elif scene.kind == "torsion":
        summary = single.run_torsion(scene, out, summary)
    else:
        return pour.run_pour(scene, out, summary, resume, threads)
    rd.write_json(out / rd.SUMMARY, summary)
    return summary
