"""Benchmark: what the overlap watch's closest pair costs on LAMMPS, and what its gate buys
(run.overlap_watch; docs/model.md, "Overlap watch"). One case of a bench file, one seed, cut at
--max-time, run in turn (alternating, --repeats times) with the pair watched at every 4th step
("always"), gated ("auto", the default), and with no pair watch at all ("none": for this measurement
only, the deck's watch interval set beyond the run). Prints each one's median wall time, its ratio to
"always", the share of steps the pair was watched and the final state's sha256: the watch only reads,
so the three must end in the same state.

    .venv/bin/python benchmarks/overlap_watch.py [--bench runs/sweeps/bench.toml]
        [--case "lammps rigid no limit"] [--seed 1] [--max-time 2.0] [--repeats 2] [--out DIR]
        [--report FILE] [--json FILE]
"""
from __future__ import annotations

import argparse
import hashlib
import shutil
import statistics
from pathlib import Path

from _study import emit, write_figures

from fibreflow.engines.lammps import decks
from fibreflow.run import run_scene
from fibreflow.scene import resolve
from fibreflow.studies.sweep import load_sweep

MODES = ("always", "auto", "none")


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--bench", default=str(Path(__file__).parents[1] / "runs" / "sweeps" / "bench.toml"))
    a.add_argument("--case", default="lammps rigid no limit")
    a.add_argument("--seed", type=int, default=1)
    a.add_argument("--max-time", type=float, default=2.0, help="simulated seconds of the pour, from its start")
    a.add_argument("--repeats", type=int, default=2)
    a.add_argument("--out", default="runs/out/bench_overlap_watch")
    a.add_argument("--report")
    a.add_argument("--json")
    args = a.parse_args()
    sw = load_sweep(args.bench)
    run = next((r for r in sw.runs if r.case == args.case and r.seed == args.seed), None)
    if run is None or run.engine != "lammps":
        raise SystemExit(f"--case {args.case!r} --seed {args.seed}: allowed: a LAMMPS case and seed of {args.bench}")
    raw = run.scene.to_dict()
    raw["run"].update(max_time=args.max_time, allow_partial_fill=True)
    every = decks.OVERLAP_PAIR_EVERY
    walls = {m: [] for m in MODES}
    seen = {}
    for rep in range(args.repeats):
        for mode in MODES:
            raw["run"]["overlap_watch"] = "always" if mode == "none" else mode
            # the deck is rendered in this process: "none" watches the pair never within the run
            decks.OVERLAP_PAIR_EVERY = 2**31 - 1 if mode == "none" else every
            out = Path(args.out) / f"{mode}_r{rep}"
            shutil.rmtree(out, ignore_errors=True)
            try:
                s = run_scene(resolve(raw), out)
            finally:
                decks.OVERLAP_PAIR_EVERY = every
            walls[mode].append(s["wall_time_s"])
            sha = hashlib.sha256((out / "final.dump").read_bytes()).hexdigest()
            seen.setdefault(mode, (s["steps"], s.get("pair_watch_fraction"), sha))
            print(f"  {mode} r{rep}: {s['steps']} steps, {s['wall_time_s']:.2f} s, pair watched "
                  f"{s.get('pair_watch_fraction', float('nan')):.3f} of the steps", flush=True)
    base = statistics.median(walls["always"])
    root = Path(__file__).resolve().parents[1]
    shown_bench = Path(args.bench).resolve()
    shown_bench = shown_bench.relative_to(root) if shown_bench.is_relative_to(root) else shown_bench
    lines = [f"# The overlap watch's closest pair ({shown_bench}, {args.case!r}, seed {args.seed})", "",
             f"The first {args.max_time:g} s simulated, {args.repeats} repeat(s) alternating; the pair "
             f"watched every {every} steps (always), gated by the fibres' energies (auto), or not at all (none).", "",
             "| watch | median wall (s) | all (s) | against always | steps | pair watched | final state (sha256) |",
             "|---|---|---|---|---|---|---|"]
    for m in MODES:
        med = statistics.median(walls[m])
        steps, frac, sha = seen[m]
        watched = "-" if m == "none" else f"{frac:.3f}"
        lines.append(f"| {m} | {med:.2f} | " + ", ".join(f"{t:.2f}" for t in walls[m])
                     + f" | {med / base:.3f} | {steps} | {watched} | {sha[:16]} |")
    same = len({v[2] for v in seen.values()}) == 1
    lines += ["", "The same final state all three ways." if same else
              "**The final states differ**: the watch should only read (a halt ended a run early?)."]
    emit("\n".join(lines), args.report)
    if args.json:
        write_figures(args.json, {"case": args.case, "seed": args.seed, "max_time": args.max_time,
                                  "wall_s": walls, "same_final_state": same,
                                  "pair_watch_fraction": {m: seen[m][1] for m in MODES if m != "none"}})


if __name__ == "__main__":
    main()
