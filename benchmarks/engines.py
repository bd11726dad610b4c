"""The two engines side by side on one scene (issue 5): sphere chains on LAMMPS and true
spherocylinders on the reference engine, flexible and rigid, over several seeds. Prints, from this
one run, each engine's packing fractions with 95% confidence intervals over the seeds, and the
speed of each, single-threaded, with the ratios. Markdown; --report writes it to a file.

    .venv/bin/python benchmarks/engines.py [--scene runs/engines_l10_100.toml] [--seeds 1 2 3 4 5]
        [--out runs/out/engines] [--report FILE]

Runs one at a time (timings on a shared machine: medians); finished runs are kept and not rerun.
The same study as a sweep, run on the pool and compared case by case between the engines:
`fibreflow sweep runs/sweeps/engines_l10_100.toml && fibreflow compare runs/out/engines_l10_100`;
this script adds the speed ratios of the engines measured in one run.
"""
from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from _study import ci95, emit, variant

from fibreflow.run import run_scene
from fibreflow.scene import load_scene

CASES = {  # name: (engine, fibre overrides)
    "lammps flexible": ("lammps", {"model": "flexible"}),
    "reference flexible": ("reference", {"model": "flexible"}),
    "lammps rigid": ("lammps", {"model": "rigid"}),
    "reference rigid": ("reference", {"model": "rigid"}),
}


def case_scene(base: dict, case: str, seed: int):
    engine, fibre = CASES[case]
    return variant(base, {"fibre": fibre}, f"{base['name']}_{case.replace(' ', '_')}_s{seed}", engine=engine, seed=seed)


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "engines_l10_100.toml"))
    a.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    a.add_argument("--cases", nargs="+", default=list(CASES))
    a.add_argument("--out", default="runs/out/engines")
    a.add_argument("--report")
    args = a.parse_args()
    base = load_scene(args.scene).to_dict()
    res: dict[str, list[dict]] = {c: [] for c in args.cases}
    for seed in args.seeds:
        for c in args.cases:
            sc = case_scene(base, c, seed)
            res[c].append(run_scene(sc, Path(args.out) / sc.name))
    speed = {}
    lines = [f"Scene `{Path(args.scene).name}`, seeds {' '.join(map(str, args.seeds))}; ± is the 95% confidence "
             "interval of the mean over seeds (t distribution).", "",
             "| engine, model | settled | vf sensor | vf bed | S | bodies per fibre | time step (s) | "
             "median wall time (s) | fibre-steps/s (median) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in args.cases:
        rs = res[c]
        ok = [r for r in rs if r.get("status") == "settled" and "vf_sensor" in r]
        fs = [r["steps"] * r["n_fibres"] / r["wall_time_s"] for r in rs]
        speed[c] = statistics.median(fs)
        lines.append(f"| {c} | {len(ok)}/{len(rs)} | {ci95([r['vf_sensor'] for r in ok])} | "
                     f"{ci95([r['vf_bed'] for r in ok])} | {ci95([r['s2'] for r in ok])} | "
                     f"{rs[0]['n_atoms'] / rs[0]['n_fibres']:g} | {rs[0]['timestep']:.3g} | "
                     f"{statistics.median(r['wall_time_s'] for r in rs):.1f} | {speed[c]:.3g} |")
    lines.append("")
    for model in ("flexible", "rigid"):
        ref, lmp = f"reference {model}", f"lammps {model}"
        if ref in speed and lmp in speed:
            lines.append(f"- {model}: the reference engine does {speed[ref] / speed[lmp]:.1f}x the LAMMPS sphere "
                         "chain's fibre-steps per second (one core each)")
    if "reference flexible" in speed and "lammps rigid" in speed:
        lines.append(f"- reference flexible against the LAMMPS rigid chain: "
                     f"{speed['reference flexible'] / speed['lammps rigid']:.1f}x")
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
