"""The two engines side by side on one scene (issue 5): sphere chains on LAMMPS and true
spherocylinders on the reference engine, flexible and rigid, over several seeds. Prints, from this
one run, each engine's packing fractions with 95% confidence intervals over the seeds, and the
speed of each, single-threaded, with the ratios. Markdown; --report writes it to a file.

    .venv/bin/python benchmarks/engines.py [--sweep runs/sweeps/engines_l10_100.toml] [--seeds 1 2 3 4 5]
        [--out runs/out] [--jobs 1] [--report FILE]

The study is its sweep file: the runs are the sweep's, in its directory (runs/out/engines_l10_100),
run one at a time by default (timings on a shared machine: medians), those done kept and not rerun;
`fibreflow compare` on that directory puts each LAMMPS case beside the reference one. This script
adds the speed ratios of the engines measured in one run.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from _study import ci95, emit, median, run_sweep, settled, wall_s

ROOT = Path(__file__).parents[1]


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--sweep", default=str(ROOT / "runs" / "sweeps" / "engines_l10_100.toml"))
    a.add_argument("--seeds", type=int, nargs="+", help="some of the sweep's seeds (default all)")
    a.add_argument("--out", default="runs/out")
    a.add_argument("--jobs", type=int, default=1, help="runs at once (1: each timed on its own core)")
    a.add_argument("--report")
    args = a.parse_args()
    res: dict[str, list[dict]] = {}  # "engine model": summaries over seeds
    runs = run_sweep(args.sweep, args.out, seeds=args.seeds, jobs=args.jobs)
    for r, s in runs:
        res.setdefault(f"{r.engine} {r.scene['fibre']['model']}", []).append(s)
    seeds = sorted({r.seed for r, _ in runs})
    speed = {}
    lines = [f"Sweep `{Path(args.sweep).name}`, seeds {' '.join(map(str, seeds))}; ± is the 95% confidence "
             "interval of the mean over seeds (t distribution).", "",
             "| engine, model | settled | vf sensor | vf bed | S | bodies per fibre | time step (s) | "
             "median wall time (s) | fibre-steps/s (median) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c, rs in res.items():
        ok, ran = settled(rs), [s for s in rs if "steps" in s]
        speed[c] = median(s["steps"] * s["n_fibres"] / wall_s(s) for s in ran)
        per_fibre = f"{ran[0]['n_atoms'] / ran[0]['n_fibres']:g}" if ran else "-"
        step = f"{ran[0]['timestep']:.3g}" if ran else "-"
        lines.append(f"| {c} | {len(ok)}/{len(rs)} | {ci95([s['vf_sensor'] for s in ok])} | "
                     f"{ci95([s['vf_bed'] for s in ok])} | {ci95([s['s2'] for s in ok])} | {per_fibre} | {step} | "
                     f"{median(wall_s(s) for s in ran):.1f} | {speed[c]:.3g} |")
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
