"""Benchmark: one core against two on one pour, per engine: LAMMPS on 1 and 2 MPI ranks, the
reference engine on 1 and 2 threads (`fibreflow run --np N` for both). Runs alternate (1, 2, 1,
2, ...) so that a change in the machine's speed falls on both; prints the median wall time of each,
the speed-up (median on 1 over median on 2), the steps, and whether the bed is the same. The
reference engine's two runs must give the same final state to the bit (docs/reference.md,
"Threads"); LAMMPS's differ with the rank count (its sums run in another order).

    .venv/bin/python benchmarks/cores.py [--engine reference|lammps ...] [--scene FILE] [--count N]
        [--max-time T] [--repeats N] [--out DIR] [--report FILE] [--json FILE]

--max-time cuts each run at T simulated seconds (the fill may be partial): a speed-up over the
first T seconds of the pour, stated as such. Without it every run goes to rest.
"""
from __future__ import annotations

import argparse
import hashlib
import statistics
from pathlib import Path

from _study import emit, write_figures

from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.exists() else "-"


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--engine", action="append", choices=("reference", "lammps"))
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--count", type=int, help="fibres (default: the scene's)")
    a.add_argument("--max-time", type=float, help="simulated seconds per run (default: to rest)")
    a.add_argument("--repeats", type=int, default=1)
    a.add_argument("--out", default="runs/out/bench_cores")
    a.add_argument("--report")
    a.add_argument("--json", help="also write the figures here (fibreflow bench reads them: docs/bench.md)")
    args = a.parse_args()
    engines = args.engine or ["reference"]
    base = load_scene(args.scene).to_dict()
    if args.count:
        base["pour"]["count"] = args.count
    if args.max_time:
        base["run"].update(max_time=args.max_time, allow_partial_fill=True)
    rows, lines = {}, []
    for eng in engines:
        for rep in range(args.repeats):
            for np_ in (1, 2):
                raw = {**base, "engine": eng, "name": f"cores_{eng}"}  # one name: the same final state
                out = Path(args.out) / f"{eng}_np{np_}_r{rep}"
                s = run_scene(resolve(raw), out, ranks=np_, force=True)
                rows.setdefault((eng, np_), []).append(s)
                lines.append(f"  {eng} np {np_} repeat {rep}: {s['wall_time_s']:.1f} s, {s['steps']} steps, "
                             f"status {s['status']}, sensor {s.get('vf_sensor', float('nan')):.4f}, "
                             f"bed {s.get('vf_bed', float('nan')):.4f}"
                             + (f", threaded share {s['threaded_share']:.2f}" if "threaded_share" in s else "")
                             + f", final state {_digest(out / 'final.dump')}")
                print(lines[-1], flush=True)
    sc = resolve({**base, "engine": engines[0]})
    what = (f"{sc['pour']['count']} {sc['fibre']['model']} fibres of aspect ratio {sc['fibre']['aspect_ratio']:g}, "
            f"{sc['fibre']['n_elem']} elements, {sc['vessel']['diameter']:g} m vessel, fill {sc['pour']['fill']}, "
            + (f"the first {args.max_time:g} s simulated" if args.max_time else "to rest"))
    out = [f"# One core against two ({args.scene})", "", f"Scene: {what}; {args.repeats} repeat(s), "
           "alternating 1 and 2; wall time of `fibreflow run` (the pour, its fill and the analysis).", "",
           "| engine | cores as | median wall time on 1 (s) | on 2 (s) | speed-up | steps (1 / 2) | same final state |",
           "|---|---|---|---|---|---|---|"]
    figures = {"scene": what, "repeats": args.repeats, "engines": {}}
    for eng in engines:
        one, two = rows[(eng, 1)], rows[(eng, 2)]
        m1 = statistics.median(s["wall_time_s"] for s in one)
        m2 = statistics.median(s["wall_time_s"] for s in two)
        same = {_digest(Path(args.out) / f"{eng}_np{n}_r{r}" / "final.dump") for n in (1, 2)
                for r in range(args.repeats)}
        out.append(f"| {eng} | {'MPI ranks' if eng == 'lammps' else 'threads'} | {m1:.1f} | {m2:.1f} | "
                   f"{m1 / m2:.2f}x | {one[0]['steps']} / {two[0]['steps']} | {'yes' if len(same) == 1 else 'no'} |")
        figures["engines"][eng] = {"cores_as": "MPI ranks" if eng == "lammps" else "threads",
                                   "wall_1_s": [s["wall_time_s"] for s in one], "wall_2_s": [s["wall_time_s"] for s in two],
                                   "median_1_s": m1, "median_2_s": m2, "speedup": m1 / m2,
                                   "steps": [one[0]["steps"], two[0]["steps"]], "same_final_state": len(same) == 1}
    out += ["", "Runs:", "", *lines]
    emit("\n".join(out), args.report)
    if args.json:
        write_figures(args.json, figures)


if __name__ == "__main__":
    main()
