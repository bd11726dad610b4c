"""What the pour's simplifications change and save: the cases of one sweep (variants of a scene)
over several seeds, with the packing fraction, orientation and wall time of each, and their means
and scatter per case. Prints a markdown table (and writes it with --report).

    .venv/bin/python benchmarks/simplifications.py [--sweep runs/sweeps/simplifications.toml]
        [--seeds 1 2 3] [--cases shipped no_limit ...] [--out runs/out] [--jobs 2] [--report FILE]

The study is its sweep file (one [[case]] per variant, what each changes said beside it): the runs
are the sweep's, in its directory (runs/out/simplifications); finished runs are kept and not rerun,
so an interrupted study goes on where it stopped. `fibreflow compare` on that directory adds the
paired differences between neighbouring cases.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from _study import emit, mean_sd, median, run_sweep, settled, wall_s

ROOT = Path(__file__).parents[1]


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--sweep", default=str(ROOT / "runs" / "sweeps" / "simplifications.toml"))
    a.add_argument("--seeds", type=int, nargs="+", help="some of the sweep's seeds (default all)")
    a.add_argument("--cases", nargs="+", help="some of the sweep's case labels (default all)")
    a.add_argument("--out", default="runs/out")
    a.add_argument("--jobs", type=int, default=2, help="runs at once (each one LAMMPS process)")
    a.add_argument("--report")
    args = a.parse_args()
    by_case: dict[str, tuple[dict, list[dict]]] = {}  # label: (what it sets, summaries over seeds)
    for r, s in run_sweep(args.sweep, args.out, seeds=args.seeds, cases=args.cases, jobs=args.jobs):
        by_case.setdefault(r.case, (r.varied, []))[1].append(s)
    lines = ["| case | what it sets | seeds settled | vf sensor (mean ± sd over seeds) | vf bed | S | "
             "wall time per run (median, s) |", "|---|---|---|---|---|---|---|"]
    for case, (varied, rs) in by_case.items():
        ok = settled(rs)
        what = ", ".join(f"{k} = {v}" for k, v in varied.items()) or "the sweep's base"
        lines.append(f"| {case} | {what} | {len(ok)}/{len(rs)} | {mean_sd([s['vf_sensor'] for s in ok])} | "
                     f"{mean_sd([s['vf_bed'] for s in ok])} | {mean_sd([s['s2'] for s in ok])} | "
                     f"{median(wall_s(s) for s in rs if s):.0f} |")
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
