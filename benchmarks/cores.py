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

--together adds to every repeat one copy of the one-core run alone, then two copies at the same time,
each pinned to a core of its own (`fibreflow run` processes): what this machine's two cores give
when both work. Two copies do twice the one-core work in their time t_together, so no code on two cores can
beat the ceiling 2 t_1 / t_together; the speed-up over that ceiling is what the code itself gets.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import subprocess
import sys
from pathlib import Path

from _study import emit, two_cores, write_figures

from fibreflow import rundir as rd
from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.exists() else "-"


def _copies(scene, outs: list[Path], cores: list[int]) -> list[dict]:
    """Copies of the one-core run, all at once, each a `fibreflow run` process pinned to its core
    (one copy alone, or two together); their summaries."""
    procs = []
    for out, core in zip(outs, cores):
        out.parent.mkdir(parents=True, exist_ok=True)
        toml = out.parent / f"{out.name}.toml"
        toml.write_text(scene.to_toml())
        log = open(out.parent / f"{out.name}.log", "w")
        procs.append((subprocess.Popen([sys.executable, "-m", "fibreflow.cli", "run", str(toml), "--out", str(out),
                                        "--force"], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                       preexec_fn=lambda c=core: os.sched_setaffinity(0, {c})), log))
    for p, log in procs:
        rc = p.wait()
        log.close()
        if rc:
            raise SystemExit(f"a copy run together failed (exit {rc}): see {log.name}")
    return [rd.read_summary(o) for o in outs]


def _ceiling(args, eng: str, rows: dict, names: list[str]) -> dict:
    """The copies' figures: each one's time alone and together, the median of one copy alone and of
    one copy when two run at once (the pair's mean), the ceiling 2 t_1 / t_together, and whether
    every copy (and the runs named) ended in one state."""
    alone = [s["wall_time_s"] for s in rows[(eng, "alone")]]
    together = [[s["wall_time_s"] for s in both] for both in rows[(eng, "together")]]
    ma, mt = statistics.median(alone), statistics.median(statistics.mean(t) for t in together)
    copies = {_digest(Path(args.out) / n / "final.dump") for r in range(args.repeats)
              for n in (*(f"{x}_r{r}" for x in names), f"{eng}_alone_r{r}", f"{eng}_together0_r{r}",
                        f"{eng}_together1_r{r}")}
    if len(copies) != 1:
        print(f"  {eng}: the copies' final states differ", flush=True)
    return {"alone_s": alone, "median_alone_s": ma, "together_s": together, "median_together_s": mt,
            "ceiling": 2.0 * ma / mt, "copies_same": len(copies) == 1}


CEILING_NOTE = ("The ceiling: two copies of the one-core run at once do twice its work in t_together (the median "
                "over repeats of the two copies' mean), so a perfectly parallel code on two cores of this machine "
                "would take t_together / 2, against t_1 for one copy alone (each copy a `fibreflow run` process of "
                "its own, pinned to a core).")


def _ceiling_report(args, what: str, engines: list[str], rows: dict) -> tuple[list[str], dict]:
    out = [f"# This machine's two cores ({args.scene})", "", f"Scene: {what}; {args.repeats} repeat(s), each one "
           "one-core copy alone, then two at once, one pinned to each core; wall time of `fibreflow run`.", "",
           "| engine | one copy alone, t_1 (s) | two copies at once, t_together (s) | the ceiling 2 t_1 / t_together "
           "| copies' final states the same |", "|---|---|---|---|---|"]
    figures = {"scene": what, "repeats": args.repeats, "engines": {}}
    for eng in engines:
        c = figures["engines"][eng] = _ceiling(args, eng, rows, [])
        out.append(f"| {eng} | {c['median_alone_s']:.1f} | {c['median_together_s']:.1f} | {c['ceiling']:.2f}x | "
                   f"{'yes' if c['copies_same'] else 'no'} |")
    return out + ["", CEILING_NOTE], figures


def _speedup_report(args, what: str, engines: list[str], rows: dict) -> tuple[list[str], dict]:
    out = [f"# One core against two ({args.scene})", "", f"Scene: {what}; {args.repeats} repeat(s), "
           "alternating 1 and 2" + (" and two one-core copies at once, one pinned to each core" if args.together else "")
           + "; wall time of `fibreflow run` (the pour, its fill and the analysis).", "",
           "| engine | cores as | median wall time on 1 (s) | on 2 (s) | speed-up | steps (1 / 2) | same final state |"
           + (" one copy alone, t_1 (s) | two copies at once, t_together (s) | the machine's ceiling 2 t_1 / t_together |"
              " speed-up / ceiling |" if args.together else ""),
           "|---|---|---|---|---|---|---|" + ("---|---|---|---|" if args.together else "")]
    figures = {"scene": what, "repeats": args.repeats, "engines": {}}
    for eng in engines:
        one, two = rows[(eng, 1)], rows[(eng, 2)]
        m1 = statistics.median(s["wall_time_s"] for s in one)
        m2 = statistics.median(s["wall_time_s"] for s in two)
        same = {_digest(Path(args.out) / f"{eng}_np{n}_r{r}" / "final.dump") for n in (1, 2)
                for r in range(args.repeats)}
        row = (f"| {eng} | {'MPI ranks' if eng == 'lammps' else 'threads'} | {m1:.1f} | {m2:.1f} | "
               f"{m1 / m2:.2f}x | {one[0]['steps']} / {two[0]['steps']} | {'yes' if len(same) == 1 else 'no'} |")
        fig = {"cores_as": "MPI ranks" if eng == "lammps" else "threads",
               "wall_1_s": [s["wall_time_s"] for s in one], "wall_2_s": [s["wall_time_s"] for s in two],
               "median_1_s": m1, "median_2_s": m2, "speedup": m1 / m2,
               "steps": [one[0]["steps"], two[0]["steps"]], "same_final_state": len(same) == 1}
        if args.together:
            c = _ceiling(args, eng, rows, [f"{eng}_np1"])  # the copies did the one-core run's very work
            fig.update(c, speedup_over_ceiling=m1 / m2 / c["ceiling"])
            row += (f" {c['median_alone_s']:.1f} | {c['median_together_s']:.1f} | {c['ceiling']:.2f}x | "
                    f"{fig['speedup_over_ceiling']:.2f} |")
        out.append(row)
        figures["engines"][eng] = fig
    if args.together:
        out += ["", CEILING_NOTE + " The speed-up's own runs are in this process. The copies' final states "
                "against the one-core run's: "
                + ", ".join(f"{e} {'the same' if figures['engines'][e]['copies_same'] else 'not the same'}"
                            for e in engines) + "."]
    return out, figures


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--engine", action="append", choices=("reference", "lammps"))
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--count", type=int, help="fibres (default: the scene's)")
    a.add_argument("--max-time", type=float, help="simulated seconds per run (default: to rest)")
    a.add_argument("--repeats", type=int, default=1)
    a.add_argument("--together", action="store_true",
                   help="also two one-core copies at once, one per core: the machine's own ceiling on two cores")
    a.add_argument("--ceiling-only", action="store_true",
                   help="only the copies (alone, then two at once): the ceiling without the speed-up's runs")
    a.add_argument("--out", default="runs/out/bench_cores")
    a.add_argument("--report")
    a.add_argument("--json", help="also write the figures here (fibreflow bench reads them: docs/bench.md)")
    args = a.parse_args()
    engines = args.engine or ["reference"]
    args.together = args.together or args.ceiling_only
    cores = two_cores("--together" if not args.ceiling_only else "--ceiling-only") if args.together else []
    base = load_scene(args.scene).to_dict()
    if args.count:
        base["pour"]["count"] = args.count
    if args.max_time:
        base["run"].update(max_time=args.max_time, allow_partial_fill=True)
    rows, lines = {}, []
    for eng in engines:
        for rep in range(args.repeats):
            for np_ in () if args.ceiling_only else (1, 2):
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
            if args.together:
                raw = {**base, "engine": eng, "name": f"cores_{eng}"}
                # the copy alone first, in a process of its own as the two together are (the
                # reference engine's first run in a process loads its compiled kernels)
                alone = _copies(resolve(raw), [Path(args.out) / f"{eng}_alone_r{rep}"], cores[:1])[0]
                rows.setdefault((eng, "alone"), []).append(alone)
                outs = [Path(args.out) / f"{eng}_together{k}_r{rep}" for k in (0, 1)]
                both = _copies(resolve(raw), outs, cores)
                rows.setdefault((eng, "together"), []).append(both)
                lines.append(f"  {eng} one one-core copy alone, repeat {rep}: {alone['wall_time_s']:.1f} s (core {cores[0]})")
                print(lines[-1], flush=True)
                lines.append(f"  {eng} two one-core copies at once, repeat {rep}: "
                             + ", ".join(f"{s['wall_time_s']:.1f} s (core {c}, final state {_digest(o / 'final.dump')})"
                                         for s, c, o in zip(both, cores, outs)))
                print(lines[-1], flush=True)
    sc = resolve({**base, "engine": engines[0]})
    what = (f"{sc['pour']['count']} {sc['fibre']['model']} fibres of aspect ratio {sc['fibre']['aspect_ratio']:g}, "
            f"{sc['fibre']['n_elem']} elements, {sc['vessel']['diameter']:g} m vessel, fill {sc['pour']['fill']}, "
            + (f"the first {args.max_time:g} s simulated" if args.max_time else "to rest"))
    if args.ceiling_only:
        out, figures = _ceiling_report(args, what, engines, rows)
    else:
        out, figures = _speedup_report(args, what, engines, rows)
    out += ["", "Runs:", "", *lines]
    emit("\n".join(out), args.report)
    if args.json:
        write_figures(args.json, figures)


if __name__ == "__main__":
    main()
