"""Does letting a column's falling fibres wait outside the simulation change the bed? The paper's
column (pour.fill = "column") poured twice per seed: every fibre integrated from t = 0
(pour.ballistic = false) and each fibre entering on its exact ballistic path just before it could
touch anything (pour.ballistic = true). Prints, from this one run, the beds' packing fraction and
orientation, how far the fibres are apart at the end, the share of fibre-steps not integrated (fibres
in flight outside the simulation) and the wall time of each, and the ratio.

    .venv/bin/python benchmarks/ballistic_entry.py [--engine reference|lammps] [--count 100]
        [--seeds 1 2 3 4 5] [--spacing 0.07] [--out runs/out/ballistic_entry] [--report FILE]

Finished runs are kept and not rerun (delete --out to measure the time again).
"""
from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np
from _study import ci95, emit, variant

from fibreflow.dumps import read_frame
from fibreflow.run import run_scene
from fibreflow.scene import load_scene


def final_centres(d: Path) -> np.ndarray:
    """Each fibre's centre (mean of its rows) in the final state, by fibre id."""
    cols, rows = read_frame(d / "final.dump")
    mol = rows[:, cols.index("mol")].astype(int)
    xyz = rows[:, [cols.index(c) for c in "xyz"]]
    out = np.zeros((mol.max(), 3))
    np.add.at(out, mol - 1, xyz)
    return out / np.bincount(mol - 1)[:, None]


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "pour_small.toml"))
    a.add_argument("--engine", default="reference", choices=("lammps", "reference"))
    a.add_argument("--count", type=int, default=100)
    a.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    a.add_argument("--spacing", type=float, default=0.07, help="pour.column_spacing, fibre lengths")
    a.add_argument("--out", default="runs/out/ballistic_entry")
    a.add_argument("--report")
    args = a.parse_args()
    base = load_scene(args.scene).to_dict()
    runs: dict[bool, list[dict]] = {True: [], False: []}
    dirs: dict[bool, list[Path]] = {True: [], False: []}
    for seed in args.seeds:
        for ballistic in (False, True):
            over = {"pour": {"fill": "column", "ballistic": ballistic, "count": args.count,
                             "column_spacing": args.spacing}, "run": {"max_time": 10.0}}
            name = f"column_{args.engine}_{'ballistic' if ballistic else 'integrated'}_s{seed}"
            sc = variant(base, over, name, engine=args.engine, seed=seed)
            out = Path(args.out) / name
            runs[ballistic].append(run_scene(sc, out))
            dirs[ballistic].append(out)
    lines = [f"Scene `{Path(args.scene).name}` with {args.count} fibres in the paper's column (spacing "
             f"{args.spacing} L), engine {args.engine}, seeds {' '.join(map(str, args.seeds))}; "
             "± the 95% interval over seeds.", "",
             "| fibres in flight | settled | vf sensor | vf bed | S | fibre-steps not integrated | median wall time (s) |",
             "|---|---|---|---|---|---|---|"]
    wall = {}
    for ballistic in (False, True):
        rs = [r for r in runs[ballistic] if r.get("status") == "settled"]
        # the share of fibre-steps not integrated: fibres in flight outside the simulation
        fs = [1.0 - r["fibre_steps"] / (r["steps"] * r["n_fibres"]) for r in rs]
        wall[ballistic] = statistics.median(r["wall_time_s"] for r in runs[ballistic])
        lines.append(f"| {'wait outside, enter on their path' if ballistic else 'integrated from t = 0'} | "
                     f"{len(rs)}/{len(runs[ballistic])} | {ci95([r['vf_sensor'] for r in rs])} | "
                     f"{ci95([r['vf_bed'] for r in rs])} | {ci95([r['s2'] for r in rs])} | "
                     f"{100 * statistics.median(fs) if fs else float('nan'):.1f}% | {wall[ballistic]:.1f} |")
    lines.append("")
    for seed, d0, d1, r0, r1 in zip(args.seeds, dirs[False], dirs[True], runs[False], runs[True]):
        c0, c1 = final_centres(d0), final_centres(d1)
        dist = np.linalg.norm(c0 - c1, axis=1) / base["fibre"]["diameter"]
        lines.append(f"- seed {seed}: fibre centres at the end differ by median {np.median(dist):.3g} d, max "
                     f"{dist.max():.3g} d; settled at {r1['simulated_time']:.3g} s against {r0['simulated_time']:.3g} s")
    lines.append(f"- wall time: ballistic entry {wall[True]:.1f} s against {wall[False]:.1f} s integrated, "
                 f"ratio {wall[True] / wall[False]:.2f}")
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
