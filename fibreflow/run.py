"""``fibreflow run``: a scene into a run directory (docs/files.md, docs/summary.md). Checks the
scene against the plan and the engine, dispatches to the engine (fibreflow.engines), and analyses
a pour once it has run, whichever engine ran it."""
from __future__ import annotations

from pathlib import Path

from . import rundir as rd
from .engines import engine
from .scene import Scene


def check(scene: Scene) -> None:
    """Every rule a scene must meet before it runs, beyond its keys' own: the pour fits the vessel
    (plan.fill), the engine can build its model. Raises SceneError."""
    if scene.kind == "pour":
        from .plan.fill import check_pour

        check_pour(scene)
    engine(scene.data[""]["engine"]).check(scene)


def run_scene(scene: Scene, out: Path, ranks: int = 1, force: bool = False, log=None) -> dict:
    """Run ``scene`` into ``out``. A directory holding another scene's run, or files fibreflow did not
    write, is refused (``rundir.claim``; ``force`` replaces fibreflow's files). A finished run (any
    status but ``failed``) of the same scene is not rerun; a pour that was interrupted resumes from
    its last usable checkpoint; ``force`` starts over."""
    out = Path(out)
    check(scene)
    if scene.data[""]["engine"] == "lammps":  # the launcher and LAMMPS build settings, before anything is written
        from .engines.lammps.launch import check as check_launch

        check_launch(ranks)
    with rd.Held(out):  # one process at a time in a run directory
        return _run_held(scene, out, ranks, force, log)


def _run_held(scene: Scene, out: Path, ranks: int, force: bool, log) -> dict:
    held = rd.claim(out, scene, force)
    done = rd.read_summary(out) if held == "same" else None
    if done and not force and done.get("status") != "failed" and done.get("resolved_scene") == scene.to_dict():
        done["_skipped"] = True
        if scene.kind == "pour" and "vf_sensor" not in done and (out / rd.FINAL_DUMP).exists():
            # finished, but its analysis did not (an error, a kill): the numbers are made now
            from .analysis.analyse import analyse

            done.update(analyse(out, workers=ranks))
            done["_analysed_now"] = True
        return done
    if force:  # a run started over is not finished until it writes its own summary
        for stale in (rd.SUMMARY, "results.h5"):
            (out / stale).unlink(missing_ok=True)
    eng = engine(scene.data[""]["engine"])
    resume = None if force or held != "same" or scene.kind != "pour" else eng.resumable(out, scene, log)
    summary = eng.run(scene, out, ranks=ranks, resume=resume)
    from .memory import peak_rss_mb

    # this process (the reference engine runs in it) and the LAMMPS ranks' own peaks, summed
    summary["peak_memory_mb"] = peak_rss_mb() + summary.get("worker_peak_memory_mb", 0.0)
    rd.write_json(out / rd.SUMMARY, summary)
    if scene.kind == "pour":
        from .analysis.analyse import analyse, final_bed_height

        if (out / rd.FINAL_DUMP).exists():  # a worker that died leaves none
            from .plots import snapshot

            summary["bed_height"] = final_bed_height(out)
            summary["snapshot"] = snapshot(out, summary["status"], summary.get("simulated_time", 0.0)).name
            rd.write_json(out / rd.SUMMARY, summary)
        if summary["status"] != "failed":
            summary.update(analyse(out, workers=ranks))  # the cores the run was given
    return summary


# ``fibreflow.run(scene, out=...)`` is the Python API's call (fibreflow.api.run), and this module is
# ``fibreflow.run`` too: importing a submodule sets the package's attribute of its name, so a
# function of that name would be replaced by the module the first time anything imports it. The
# module is made callable instead, so both names mean what they say.
import sys as _sys  # noqa: E402
import types as _types  # noqa: E402


class _CallableModule(_types.ModuleType):
    def __call__(self, scene, out=None, np: int = 1, force: bool = False, quiet: bool = False) -> dict:
        """fibreflow.api.run: run a scene and return its summary (docs/api.md)."""
        from .api import run

        return run(scene, out=out, np=np, force=force, quiet=quiet)


_sys.modules[__name__].__class__ = _CallableModule
