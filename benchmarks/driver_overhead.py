"""Benchmark: fibreflow's Python driver of a LAMMPS pour against one uninterrupted LAMMPS `run` of
the same steps on the same deck. A pour (default: 300 fibres of the base case) runs with the driver
until its fill is over and it has written a checkpoint; from that checkpoint the same resume deck
then goes on for the same steps twice over, alternately: (a) driven, in chunks of
run.check_interval with the driver's checks, progress lines and checkpoints, as `fibreflow run`
does; (b) one `run N` of LAMMPS after the deck, nothing else. Both run in the worker process under
the same ranks, so start-up and the restart read are in both. The overhead is (a)/(b) - 1; the
driver's parts (its steps, checkpoints) are printed beside it.

With --side-by-side the two arms of each repeat run at the same time instead, each pinned to a core
of its own and the cores swapped at every repeat (one rank only): on a shared machine whose speed
drifts within minutes, both arms then meet the same machine, and each repeat's ratio is paired.

    .venv/bin/python benchmarks/driver_overhead.py [--count 300] [--settle 1.0] [--repeats 3] [--np 1]
        [--side-by-side] [--out DIR] [--report FILE] [--json FILE]
"""
from __future__ import annotations

import argparse
import resource
import os
import shutil
import statistics
import threading
from pathlib import Path

from _study import ci95, emit, two_cores, write_figures

from fibreflow import rundir as rd
from fibreflow.engines.lammps import driver
from fibreflow.engines.lammps.runner import run_deck
from fibreflow.plan.rules import check_checkpoint
from fibreflow.render import render
from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve


def _usage() -> dict:
    """The finished children's CPU use so far: seconds in user and kernel mode, context switches
    (voluntary: waited; involuntary: preempted) and page faults."""
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"user_s": u.ru_utime, "sys_s": u.ru_stime, "voluntary_switches": u.ru_nvcsw,
            "involuntary_switches": u.ru_nivcsw, "minor_faults": u.ru_minflt}


def _since(before: dict) -> dict:
    now = _usage()
    return {k: now[k] - before[k] for k in now}


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--count", type=int, default=300)
    a.add_argument("--settle", type=float, default=1.0, help="simulated seconds compared, after the fill")
    a.add_argument("--repeats", type=int, default=3)
    a.add_argument("--np", type=int, default=1)
    a.add_argument("--side-by-side", action="store_true",
                   help="run each repeat's two arms at once, one core each, swapped every repeat")
    a.add_argument("--out", default="runs/out/bench_driver_overhead")
    a.add_argument("--report")
    a.add_argument("--json", help="also write the figures here (fibreflow bench reads them: docs/bench.md)")
    args = a.parse_args()
    if args.side_by_side and args.np != 1:
        raise SystemExit(f"--side-by-side runs each arm on one core of its own: it needs --np 1, not {args.np}")
    cores = two_cores("--side-by-side") if args.side_by_side else []
    raw = load_scene(args.scene).to_dict()
    raw.update(engine="lammps", name="driver_overhead")
    raw["pour"]["count"] = args.count
    # the closest pair watched at every 4th step in both: one uninterrupted run cannot switch the
    # watch at checks as the driver does (run.overlap_watch = "auto"), and the watch is not the driver
    raw["run"]["overlap_watch"] = "always"
    # the first pour: past the last fibre's arrival and two checkpoints more (run.max_time cut)
    from fibreflow.engines.lammps.decks import pour_context

    plan = pour_context(resolve(raw))[2]["plan"]
    fill_end = float(max(plan["feed"]["arrival"])) if plan.get("feed") else 0.0
    ck = raw["run"]["checkpoint_interval"]
    t_first = fill_end + 2.0 * ck + 0.3
    raw["run"].update(max_time=t_first, allow_partial_fill=False)
    base = Path(args.out)
    first = base / "pour"
    s = run_scene(resolve(raw), first, ranks=args.np)
    state = check_checkpoint(rd.read_json(first / rd.CHECKPOINT), rd.RESTART_FILES["lammps"])
    print(f"pour of {args.count} fibres to {t_first:.3g} s ({s['status']}, {s['wall_time_s']:.1f} s); "
          f"checkpoint at step {state['step']}, {len(state['entered'])} fibres in", flush=True)
    if len(state["entered"]) < args.count:
        raise SystemExit("the checkpoint was written before every fibre was in: no fill-free segment to compare")
    # the continuation: the same scene going on to settle more seconds
    raw["run"]["max_time"] = state["step"] * plan["timestep"] + args.settle
    scene = resolve(raw)
    times = {"driven": [], "uninterrupted": []}
    # wall time alone does not say where an extra second went: each run's CPU use beside it
    # (alternating only: side by side the two arms' children cannot be told apart by getrusage)
    usage = {"driven": [], "uninterrupted": []}
    parts, steps = [], None

    def driven(rep: int) -> float:
        nonlocal steps
        # (a) driven from the checkpoint, in a copy of the first pour's directory
        d = base / (f"driven_r{rep}" if rep >= 0 else "driven_count")
        shutil.rmtree(d, ignore_errors=True)
        shutil.copytree(first, d)
        (d / rd.SUMMARY).unlink(missing_ok=True)
        r = driver._resume_pour(scene, d, args.np, state)
        n = r["steps"] - state["step"]
        if steps is not None and n != steps:
            raise SystemExit(f"the driven runs made {steps} and {n} steps: not comparable")
        steps = n
        parts.append(r.get("wall_parts_s", {}))
        print(f"  driven r{rep}: {n} steps, {r['wall_time_s']:.2f} s ({r['status']}), parts {parts[-1]}", flush=True)
        return r["wall_time_s"]

    def uninterrupted(rep: int, n: int) -> float:
        # (b) the same deck, one run of the same steps
        u = base / f"uninterrupted_r{rep}"
        shutil.rmtree(u, ignore_errors=True)
        shutil.copytree(first, u)
        template, ctx, system, meta = driver.resume_context(scene, state)
        pl = meta["plan"]
        lines = [render(template, ctx),
                 f"variable        nreleased equal {len(state['entered'])}",
                 f"variable        wlim equal {pl['wlim_settle']!r}" if pl.get("omega_cap") else "",
                 f"run             {n}", ""]
        rd.atomic_write(u / "uninterrupted.lammps", "\n".join(lines))
        res = run_deck(u, "uninterrupted.lammps", "log.uninterrupted.lammps", ranks=args.np, timeout=3600.0)
        print(f"  uninterrupted r{rep}: {n} steps, {res.wall_time_s:.2f} s", flush=True)
        return res.wall_time_s

    if args.side_by_side:
        # the steps an uninterrupted run must make are the driven run's, known only once one has
        # run: one driven run alone first, not counted
        print("  a driven run alone first, to count its steps (not counted):", flush=True)
        driven(-1)
        parts.clear()
    for rep in range(args.repeats):
        if not args.side_by_side:
            before = _usage()
            times["driven"].append(driven(rep))
            usage["driven"].append(_since(before))
            before = _usage()
            times["uninterrupted"].append(uninterrupted(rep, steps))
            usage["uninterrupted"].append(_since(before))
            continue
        # both arms at once, each pinned to a core of its own (children inherit the calling thread's
        # mask), the cores swapped at every repeat: whatever else loads the machine, or changes its
        # speed, meets both arms alike
        got = {}

        def arm(name, core, fn):
            os.sched_setaffinity(0, {core})
            got[name] = fn()

        a, b = (cores[0], cores[1]) if rep % 2 else (cores[1], cores[0])
        threads = [threading.Thread(target=arm, args=("driven", a, lambda: driven(rep))),
                   threading.Thread(target=arm, args=("uninterrupted", b, lambda: uninterrupted(rep, steps)))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if set(got) != {"driven", "uninterrupted"}:
            raise SystemExit(f"repeat {rep}: an arm failed (see above)")
        times["driven"].append(got["driven"])
        times["uninterrupted"].append(got["uninterrupted"])
        print(f"  r{rep} side by side (driven on core {a}): driven / uninterrupted = "
              f"{got['driven'] / got['uninterrupted']:.4f}", flush=True)
    md, mu = statistics.median(times["driven"]), statistics.median(times["uninterrupted"])
    paired = [x / y for x, y in zip(times["driven"], times["uninterrupted"])]
    how = ("side by side, each arm on a core of its own, the cores swapped every repeat" if args.side_by_side
           else "alternating")
    out = [f"# The Python driver's overhead ({args.scene})", "",
           f"{args.count} fibres of the scene, LAMMPS on {args.np} rank(s); from the checkpoint at step "
           f"{state['step']} ({state['step'] * plan['timestep']:.3g} s, the fill over), {steps} steps "
           f"({args.settle:g} s simulated) of the same deck, {args.repeats} repeats {how}.", "",
           "| | median wall time (s) | all (s) |", "|---|---|---|",
           f"| driven (fibreflow's chunks, checks, checkpoints) | {md:.2f} | "
           + ", ".join(f"{t:.2f}" for t in times["driven"]) + " |",
           f"| one uninterrupted `run` | {mu:.2f} | " + ", ".join(f"{t:.2f}" for t in times["uninterrupted"]) + " |",
           "", f"Overhead of the driver: {100 * (md / mu - 1):+.1f}% (target: at most 3%); paired by repeat "
           + ", ".join(f"{100 * (r - 1):+.1f}%" for r in paired)
           + f" (median {100 * (statistics.median(paired) - 1):+.1f}%; mean and its 95% interval "
           + (ci95([100 * (r - 1) for r in paired]) + "%)." if len(paired) > 1 else "one repeat: none)."), ""]
    if not args.side_by_side:
        out += ["CPU use of the worker processes (medians; the ranks' sum): ", "",
                "| | user (s) | kernel (s) | voluntary switches | involuntary switches | minor page faults |",
                "|---|---|---|---|---|---|",
                *(f"| {k} | " + " | ".join(f"{statistics.median(u[f] for u in usage[k]):.{2 if f.endswith('_s') else 0}f}"
                                            for f in ("user_s", "sys_s", "voluntary_switches", "involuntary_switches",
                                                      "minor_faults")) + " |" for k in ("driven", "uninterrupted")),
                ""]
    out.append("Driver's parts (s, median): " + ", ".join(
        f"{k} {statistics.median(p.get(k, 0.0) for p in parts):.2f}" for k in sorted({k for p in parts for k in p})))
    emit("\n".join(out), args.report)
    if args.json:
        write_figures(args.json, {"count": args.count, "ranks": args.np, "from_step": state["step"], "steps": steps,
                                  "settle_s": args.settle, "driven_s": times["driven"],
                                  "uninterrupted_s": times["uninterrupted"], "median_driven_s": md,
                                  "median_uninterrupted_s": mu, "overhead": md / mu - 1.0,
                                  "paired_overhead": [r - 1.0 for r in paired],
                                  "side_by_side": args.side_by_side, "usage": usage})


if __name__ == "__main__":
    main()
