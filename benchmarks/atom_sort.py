"""Benchmark: what LAMMPS's atom sorting is worth on a whole bed. A stream's deck keeps the released
atoms first (`atom_modify first released`, templates/pour.lmp.j2), which turns LAMMPS's spatial
sorting of atoms off for the rest of the run. From a finished pour's last checkpoint (every fibre
in) the resume deck runs N steps uninterrupted, alternately as rendered (sorting off) and with the
three parked-fibre lines taken out (sorting on, every 1000 steps, LAMMPS's default); prints the
median wall time of each and their ratio, measured in this one run.

    .venv/bin/python benchmarks/atom_sort.py RUN_DIR [--steps 5000] [--repeats 3] [--np 1] [--report FILE]
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
from pathlib import Path

from _study import emit

from fibreflow import rundir as rd
from fibreflow.engines.lammps import driver
from fibreflow.engines.lammps.runner import run_deck
from fibreflow.plan.rules import check_checkpoint
from fibreflow.render import render
from fibreflow.scene import load_scene, resolve

PARKED_LINES = ("atom_modify     first released", "neigh_modify    include released", "comm_modify     group released")


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("run_dir")
    a.add_argument("--steps", type=int, default=5000)
    a.add_argument("--repeats", type=int, default=3)
    a.add_argument("--np", type=int, default=1)
    a.add_argument("--report")
    args = a.parse_args()
    src = Path(args.run_dir)
    state = check_checkpoint(rd.read_json(src / rd.CHECKPOINT), rd.RESTART_FILES["lammps"])
    scene = resolve(load_scene(src / "scene.toml").to_dict())
    template, ctx, system, meta = driver.resume_context(scene, state)
    if len(state["entered"]) < scene["pour"]["count"]:
        raise SystemExit("the checkpoint was written before every fibre was in: not a whole bed")
    deck = render(template, ctx)
    missing = [l for l in PARKED_LINES if l not in deck]
    if missing:
        raise SystemExit(f"the resume deck lacks {missing}: nothing to compare")
    tail = [f"variable        nreleased equal {len(state['entered'])}", f"run             {args.steps}", ""]
    decks = {"sorting off (as run)": deck, "sorting on": "\n".join(l for l in deck.splitlines() if l not in PARKED_LINES)}
    times = {k: [] for k in decks}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for name, text in decks.items():
                d = Path(tmp) / f"{rep}_{len(times[name])}_{name.split()[1]}"
                d.mkdir()
                for f in (state["file"], state["file"] + ".rigid", "data.fibres"):
                    if (src / f).exists():
                        shutil.copy(src / f, d / f)
                rd.atomic_write(d / "deck.lammps", text + "\n" + "\n".join(tail))
                res = run_deck(d, "deck.lammps", "log.lammps", ranks=args.np, timeout=3600.0)
                times[name].append(res.wall_time_s)
                print(f"  {name} r{rep}: {res.wall_time_s:.2f} s", flush=True)
    off, on = (statistics.median(times[k]) for k in decks)
    out = [f"# LAMMPS's atom sorting on a whole bed ({src})", "",
           f"{system.n_atoms} atoms, {args.np} rank(s); from the checkpoint at step {state['step']} (every fibre in), "
           f"{args.steps} steps of the resume deck, {args.repeats} repeats alternating.", "",
           "| | median wall time (s) | all (s) |", "|---|---|---|"]
    out += [f"| {k} | {statistics.median(v):.2f} | " + ", ".join(f"{t:.2f}" for t in v) + " |" for k, v in times.items()]
    out += ["", f"Sorting off costs {100 * (off / on - 1):+.1f}% against sorting on."]
    emit("\n".join(out), args.report)


if __name__ == "__main__":
    main()
