"""How high above the bed the layers must be released: the pour's packing fraction and
orientation against the release height (pour.drop_height, in fibre lengths), over several seeds,
with the wall time of each. Prints a markdown table from this one run (--report writes it).

    .venv/bin/python benchmarks/release_height.py [--scene runs/pour_small.toml] [--engine reference]
        [--heights 0.2 1 2 5 10] [--seeds 1 2 3 4 5] [--out runs/out/release_height] [--report FILE]

The release height sets the impact speed, sqrt(u0^2 + 2 g h), and how long each layer falls; the
paper's fibres fell from heights spread over a 10 m vessel. Finished runs are kept and not rerun.
The same study as a sweep: `fibreflow sweep runs/sweeps/release_height.toml` (the layered fill set
there explicitly, as the script's scene had it by default when it was made), then `fibreflow compare`.
"""
from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from _study import ci95, emit, variant

from fibreflow.run import run_scene
from fibreflow.scene import load_scene


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "pour_small.toml"))
    a.add_argument("--engine", default="reference", choices=("lammps", "reference"))
    a.add_argument("--heights", type=float, nargs="+", default=[0.2, 1.0, 2.0, 5.0, 10.0])
    a.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    a.add_argument("--max-time", type=float, default=None, help="override run.max_time, s")
    a.add_argument("--out", default="runs/out/release_height")
    a.add_argument("--report")
    args = a.parse_args()
    base = load_scene(args.scene).to_dict()
    rows = []
    for h in args.heights:
        rs = []
        for seed in args.seeds:
            over = {"pour": {"drop_height": h}, **({"run": {"max_time": args.max_time}} if args.max_time else {})}
            sc = variant(base, over, f"{base['name']}_{args.engine}_h{h:g}_s{seed}", engine=args.engine, seed=seed)
            rs.append(run_scene(sc, Path(args.out) / sc.name))
        ok = [r for r in rs if r.get("status") == "settled" and "vf_sensor" in r]
        u0 = base["pour"]["initial_speed"]
        L = base["fibre"]["aspect_ratio"] * base["fibre"]["diameter"]
        v = (u0 * u0 + 2 * 9.81 * h * L) ** 0.5
        rows.append(f"| {h:g} L | {v:.2f} | {len(ok)}/{len(rs)} | {ci95([r['vf_sensor'] for r in ok])} | "
                    f"{ci95([r['vf_bed'] for r in ok])} | {ci95([r['s2'] for r in ok])} | "
                    f"{ci95([r['mean_angle_deg'] for r in ok])} | "
                    f"{statistics.median(r['wall_time_s'] for r in rs):.1f} | "
                    f"{statistics.median(r.get('max_overlap_over_d', float('nan')) for r in rs):.3f} |")
    text = "\n".join([
        f"Scene `{Path(args.scene).name}` on the {args.engine} engine, seeds {' '.join(map(str, args.seeds))}; "
        "± is the 95% confidence interval of the mean over seeds.", "",
        "| release height | impact speed (m/s) | settled | vf sensor | vf bed | S | mean angle (deg) | "
        "median wall time (s) | median worst overlap (d) |",
        "|---|---|---|---|---|---|---|---|---|", *rows])
    emit(text, args.report)


if __name__ == "__main__":
    main()
