"""Probe (issue 37, item 2): what sleeping fibres could save on LAMMPS, by its own means. A pour on
the LAMMPS chain (default: the bench's 300 fibres of the base case, the LAMMPS default fidelity:
joints, spheres d/2 apart, the automatic step, no angular-velocity limit) runs with the driver to a
checkpoint some time after its fill; from it the same resume deck goes on for the same steps, one
uninterrupted `run` each, alternately: (a) as it is; (b) with every fibre whose fastest sphere is
slower than --quiet put to sleep first: its atoms out of the integrator (fix rigid/small made anew
on the awake ones), out of the wall contact (the wall fix made anew on them), at rest, and its
pairs with other sleepers out of the neighbour lists (neigh_modify exclude group). No wake rule:
this measures the cost of a step with sleepers, not a sleeping pour. Prints each arm's times, the
share of atoms asleep and each arm's time over the awake one's, repeat by repeat.

    .venv/bin/python benchmarks/sleep_lammps_probe.py [--count 300] [--after 0.8] [--steps 0.3]
        [--quiet 0.005 [0.05 ...]] [--repeats 3] [--np 1] [--out DIR] [--report FILE]
"""
from __future__ import annotations

import argparse
import re
import shutil
import statistics
from pathlib import Path

from _study import emit

from fibreflow import rundir as rd
from fibreflow.engines.lammps import driver
from fibreflow.engines.lammps.runner import run_deck
from fibreflow.plan.rules import check_checkpoint
from fibreflow.render import render
from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve


def sleep_commands(deck: str, quiet: float) -> list[str]:
    """LAMMPS commands that put the fibres slower than ``quiet`` to sleep (see the module's text)."""
    walls = next(line for line in deck.splitlines() if line.startswith("fix") and "wall/gran/region" in line)
    integrate = next(line for line in reversed(deck.splitlines())
                     if line.startswith("fix") and line.split()[1] == "integrate")
    return [
        # each fibre's fastest sphere, spread back to its atoms (wfibre: the deck's chunk of every fibre)
        "compute         sfast released reduce/chunk wfibre max v_speed",
        "compute         sfasta released chunk/spread/atom wfibre c_sfast",
        "run             0 post no",
        f"variable        isquiet atom gmask(released)*(c_sfasta<{quiet!r})",
        "group           asleep variable isquiet",
        "group           awake subtract released asleep",
        "unfix           integrate",
        "unfix           walls",
        "velocity        asleep set 0.0 0.0 0.0",
        re.sub(r"^fix(\s+)walls(\s+)\S+", r"fix\1walls\2awake", walls),
        re.sub(r"^fix(\s+)integrate(\s+)\S+", r"fix\1integrate\2awake", integrate),
        "neigh_modify    exclude group asleep asleep",
    ]


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--count", type=int, default=300)
    a.add_argument("--after", type=float, default=0.8, help="simulated seconds after the last arrival to start from")
    a.add_argument("--steps", type=float, default=0.3, help="simulated seconds compared")
    a.add_argument("--quiet", type=float, nargs="+", default=[0.005],
                   help="a fibre whose fastest sphere is slower sleeps, m/s (one arm per value)")
    a.add_argument("--repeats", type=int, default=3)
    a.add_argument("--np", type=int, default=1)
    a.add_argument("--out", default="runs/out/sleep_lammps_probe")
    a.add_argument("--report")
    args = a.parse_args()
    raw = load_scene(args.scene).to_dict()
    raw.update(engine="lammps", name="sleep_lammps_probe")
    raw["pour"]["count"] = args.count
    raw["run"].update(timestep="auto", omega_limit_fill=0.0, omega_limit_settle=0.0, overlap_watch="always")
    from fibreflow.engines.lammps.decks import pour_context

    plan = pour_context(resolve(raw))[2]["plan"]
    fill_end = float(max(plan["feed"]["arrival"])) if plan.get("feed") else 0.0
    raw["run"].update(max_time=fill_end + args.after, allow_partial_fill=False)
    base = Path(args.out)
    first = base / "pour"
    s = run_scene(resolve(raw), first, ranks=args.np)
    state = check_checkpoint(rd.read_json(first / rd.CHECKPOINT), rd.RESTART_FILES["lammps"])
    t0 = state["step"] * plan["timestep"]
    print(f"pour of {args.count} fibres to {fill_end + args.after:.3g} s ({s['status']}); checkpoint at step "
          f"{state['step']} ({t0:.3g} s), {len(state['entered'])} fibres in", flush=True)
    raw["run"]["max_time"] = t0 + args.steps + 1.0
    scene = resolve(raw)
    n = int(round(args.steps / plan["timestep"]))
    template, ctx, system, meta = driver.resume_context(scene, state)
    deck = render(template, ctx)
    arms = {"awake": None, **{f"asleep below {q:g} m/s": q for q in args.quiet}}
    times = {k: [] for k in arms}
    asleep_atoms = {}

    def arm(name: str, rep: int) -> float:
        d = base / f"{'awake' if arms[name] is None else f'asleep_{arms[name]:g}'}_r{rep}"
        shutil.rmtree(d, ignore_errors=True)
        shutil.copytree(first, d)
        extra = [] if arms[name] is None else sleep_commands(deck, arms[name])
        lines = [deck, f"variable        nreleased equal {len(state['entered'])}", *extra, f"run             {n}", ""]
        rd.atomic_write(d / "probe.lammps", "\n".join(lines))
        res = run_deck(d, "probe.lammps", "log.probe.lammps", ranks=args.np, timeout=7200.0)
        log = (d / "log.probe.lammps").read_text()
        loop = re.findall(r"Loop time of ([0-9.eE+-]+) on", log)[-1]
        if arms[name] is not None:
            asleep_atoms[name] = int(re.search(r"(\d+) atoms in group asleep", log).group(1))
        print(f"  {name} r{rep}: {n} steps, loop {float(loop):.2f} s, worker {res.wall_time_s:.2f} s", flush=True)
        return float(loop)

    for rep in range(args.repeats):
        for name in arms:
            times[name].append(arm(name, rep))
    atoms = plan["spheres"] * args.count
    import platform
    import sys
    from datetime import datetime, timezone

    out = [f"# Sleeping fibres on LAMMPS, by its own means: a probe ({args.scene})", "",
           f"Generated by `python benchmarks/sleep_lammps_probe.py {' '.join(sys.argv[1:])}` on "
           f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.node()}.", "",
           f"{args.count} fibres, LAMMPS default fidelity, {args.np} rank(s); from the checkpoint at step {state['step']} "
           f"({t0:.3g} s, {args.after:g} s after the last arrival), {n} steps ({args.steps:g} s simulated) of the "
           f"same deck, {args.repeats} repeats, the arms alternating. Asleep: the fibres whose fastest sphere was "
           "slower than the speed named at the checkpoint, out of the integrator and the wall fix, their pairs with "
           "each other excluded from the neighbour lists, never woken; LAMMPS's loop time.", "",
           "| arm | atoms asleep | median loop time (s) | all (s) | over awake, by repeat |", "|---|---|---|---|---|"]
    for name in arms:
        share = "" if arms[name] is None else f"{asleep_atoms[name]} of {atoms} ({asleep_atoms[name] / atoms:.0%})"
        ratio = "" if arms[name] is None else ", ".join(f"{x / y:.2f}" for x, y in zip(times[name], times["awake"]))
        out.append(f"| {name} | {share} | {statistics.median(times[name]):.2f} | "
                   + ", ".join(f"{t:.2f}" for t in times[name]) + f" | {ratio} |")
    emit("\n".join(out), args.report)


if __name__ == "__main__":
    main()
