"""How high above the bed the layers must be released: the pour's packing fraction and
orientation against the release height (pour.drop_height, in fibre lengths), over several seeds,
with the wall time of each. Prints a markdown table from this one run (--report writes it).

    .venv/bin/python benchmarks/release_height.py [--sweep runs/sweeps/release_height.toml]
        [--seeds 1 2 3 4 5] [--out runs/out] [--jobs 1] [--report FILE]

The release height sets the impact speed, sqrt(u0^2 + 2 g h L), and how long each layer falls; the
paper's fibres fell from heights spread over a 10 m vessel. The study is its sweep file (the layered
fill, whose choice the release height is, and the heights as a grid): the runs are the sweep's, in
its directory (runs/out/release_height), those done kept and not rerun.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from _study import ci95, emit, median, run_sweep, settled, wall_s

ROOT = Path(__file__).parents[1]
G = 9.81


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--sweep", default=str(ROOT / "runs" / "sweeps" / "release_height.toml"))
    a.add_argument("--seeds", type=int, nargs="+", help="some of the sweep's seeds (default all)")
    a.add_argument("--out", default="runs/out")
    a.add_argument("--jobs", type=int, default=1, help="runs at once")
    a.add_argument("--report")
    args = a.parse_args()
    runs = run_sweep(args.sweep, args.out, seeds=args.seeds, jobs=args.jobs)
    by_case: dict[str, tuple[object, list[dict]]] = {}  # label: (a run's scene, summaries over seeds)
    for r, s in runs:
        by_case.setdefault(r.case, (r.scene, []))[1].append(s)
    rows = []
    for sc, rs in by_case.values():
        ok = settled(rs)
        h, u0 = sc["pour"]["drop_height"], sc["pour"]["initial_speed"]
        v = (u0 * u0 + 2 * G * h * sc["fibre"]["aspect_ratio"] * sc["fibre"]["diameter"]) ** 0.5
        rows.append(f"| {h:g} L | {v:.2f} | {len(ok)}/{len(rs)} | {ci95([s['vf_sensor'] for s in ok])} | "
                    f"{ci95([s['vf_bed'] for s in ok])} | {ci95([s['s2'] for s in ok])} | "
                    f"{ci95([s['mean_angle_deg'] for s in ok])} | {median(wall_s(s) for s in rs if s):.1f} | "
                    f"{median(s.get('max_overlap_over_d', float('nan')) for s in rs if s):.3f} |")
    engines = sorted({r.engine for r, _ in runs})
    text = "\n".join([
        f"Sweep `{Path(args.sweep).name}` on the {', '.join(engines)} engine, seeds "
        f"{' '.join(map(str, sorted({r.seed for r, _ in runs})))}; ± is the 95% confidence interval of the mean "
        "over seeds.", "",
        "| release height | impact speed (m/s) | settled | vf sensor | vf bed | S | mean angle (deg) | "
        "median wall time (s) | median worst overlap (d) |",
        "|---|---|---|---|---|---|---|---|---|", *rows])
    emit(text, args.report)


if __name__ == "__main__":
    main()
