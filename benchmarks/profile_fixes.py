"""Profile: where a LAMMPS pour's time goes, counted in instructions (valgrind's callgrind), so that
the answer does not depend on what else the machine is doing. A pour (default: the base case at the
default fidelity, runs/table3_flexible_l20_fast.toml) runs with fibreflow's driver to a checkpoint
at --at seconds simulated; from it, the driven worker (feeding, checks, progress, as `fibreflow run`
does) goes on for --span seconds under callgrind, one rank. The report splits the instructions of
the whole worker into LAMMPS's parts (pair, neighbour lists, bonds, each fix and compute class,
atom-style variables, dynamic groups) and the rest (the Python driver, the feeder, start-up),
each with its share: what limits the run, from a count rather than a guess. On several ranks
(--np), each rank's file apart, and each rank's work without MPI's own calls (where a waiting rank
polls): how evenly the ranks share the work, and the speed-up that allows.

    .venv/bin/python benchmarks/profile_fixes.py [--scene FILE] [--count N] [--at T] [--span S]
        [--np N] [--tag NAME] [--out DIR] [--report FILE]

Needs valgrind (Debian's package; not a dependency of fibreflow). Callgrind runs some 50 times
slower than the machine: a span of 0.02 s (350 automatic steps) of the 1000-fibre base case takes
a few minutes.
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
from pathlib import Path

from _study import emit

from fibreflow import rundir as rd
from fibreflow.engines.lammps import driver, runner
from fibreflow.plan.rules import check_checkpoint
from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve

# the parts of a step, by the functions whose inclusive count is that part (LAMMPS_NS::...); a
# function counted in two parts would be counted twice, so each is a distinct subtree of a step
PARTS = {
    "pair (granular contacts)": [r"PairGranular::compute\("],
    "neighbour lists": [r"Neighbor::build\(", r"Neighbor::decide\("],
    "communication": [r"Comm\w*::(forward_comm|reverse_comm|exchange|borders)\(", r"Irregular::"],
    "bonds (bpm/rotational)": [r"BondBPMRotational::compute\("],
}
STEP = r"Verlet::run\("
# MPI's own functions (mpich): under a busy rank they are messages, under a waiting one polling
MPI_RE = re.compile(r"^P?MPI_[A-Z]\w*$")  # the public entry points: inclusive, so counted once
FIX_RE = re.compile(r"LAMMPS_NS::(Fix\w+)::(initial_integrate|post_integrate|pre_exchange|pre_neighbor|"
                    r"post_neighbor|pre_force|post_force|final_integrate|end_of_step|pre_reverse)\(")


def callgrind_functions(outfile: Path) -> dict[str, int]:
    """Inclusive instruction counts by function name, from callgrind_annotate."""
    txt = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(outfile)],
                         capture_output=True, text=True, check=True).stdout
    counts = {}
    total = re.search(r"([\d,]+)\s+\(100\.0%\)\s+PROGRAM TOTALS", txt)
    counts["PROGRAM TOTALS"] = int(total.group(1).replace(",", ""))
    for line in txt.splitlines():
        m = re.match(r"\s*([\d,]+)\s+(?:\([^)]*\)\s+)?(\S.*)$", line)
        if m and ":" in m.group(2) and "'" not in m.group(2).split(" [", 1)[0]:  # 'N: a recursion's inner calls
            name = m.group(2).split(" [", 1)[0]
            name = name.split(":", 1)[1] if re.match(r"^[^:]*\.(c|cpp|h|py)?:|^\?\?\?:", name) else name
            counts[name] = counts.get(name, 0) + int(m.group(1).replace(",", ""))
    return counts


def split(counts: dict[str, int]) -> tuple[int, int, list[tuple[str, int]]]:
    total = counts["PROGRAM TOTALS"]
    step = sum(v for k, v in counts.items() if re.search(STEP, k))
    rows = []
    for part, pats in PARTS.items():
        rows.append((part, sum(v for k, v in counts.items() if any(re.search(p, k) for p in pats))))
    fixes: dict[str, int] = {}
    for k, v in counts.items():
        m = FIX_RE.search(k)
        if m:
            fixes[m.group(1)] = fixes.get(m.group(1), 0) + v
    for name, v in sorted(fixes.items(), key=lambda kv: -kv[1]):
        rows.append((f"fix {name} (its step hooks)", v))
    # inside the fixes: what their variables, computes and dynamic groups cost
    for label, pat in (("virial tallies of the rigid bodies (Fix::v_tally)", r"Fix::v_tally\("),
                       ("dump frames written during the steps (Output::write)", r"Output::write\("),
                       ("  of fix halt: the closest pair's own neighbour list (Neighbor::build_one)",
                        r"Neighbor::build_one\("),
                       ("  of fix halt: the closest pair (ComputePairLocal, list included)",
                        r"ComputePairLocal::compute_local\("),
                       ("  of fix halt: spheres in the walls (Group::count of a region)", r"Group::count\(int, LAMMPS_NS::Region"),
                       ("  of fix wall/gran/region: distance to the region (Region::surface)", r"Region::surface\("),
                       ("  of fix rigid/small: atoms from their bodies (set_xv, set_v)", r"FixRigidSmall::set_x?v\("),
                       ("  of which atom-style variables (Variable::compute_atom)", r"Variable::compute_atom\("),
                       ("  of which dynamic groups (FixGroup::set_group)", r"FixGroup::set_group\("),
                       ("  of which chunk computes (Compute*Chunk*::compute_*)",
                        r"Compute\w*Chunk\w*::compute_(peratom|array|vector|ichunk)\(")):
        rows.append((label, sum(v for k, v in counts.items() if re.search(pat, k))))
    return total, step, rows


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20_fast.toml"))
    a.add_argument("--count", type=int)
    a.add_argument("--at", type=float, default=4.5, help="simulated time of the checkpoint profiled from (s)")
    a.add_argument("--span", type=float, default=0.02, help="simulated seconds profiled (s)")
    a.add_argument("--out", default="runs/out/profile_fixes")
    a.add_argument("--tag", default="profiled", help="name of the profiled copy (two checkouts side by side)")
    a.add_argument("--np", type=int, default=1, help="MPI ranks of the profiled segment")
    a.add_argument("--report")
    args = a.parse_args()
    if not shutil.which("valgrind"):
        raise SystemExit("valgrind is not installed (apt-get install -y valgrind)")
    raw = load_scene(args.scene).to_dict()
    raw.update(engine="lammps", name="profile_fixes")
    if args.count:
        raw["pour"]["count"] = args.count
    ck = min(raw["run"]["checkpoint_interval"], args.at / 2)
    raw["run"].update(max_time=args.at, allow_partial_fill=True, checkpoint_interval=ck)
    base = Path(args.out)
    first = base / "pour"
    if not (first / rd.CHECKPOINT).exists():
        s = run_scene(resolve(raw), first)
        print(f"pour to {args.at:g} s: {s['status']}, {s['wall_time_s']:.0f} s", flush=True)
    state = check_checkpoint(rd.read_json(first / rd.CHECKPOINT), rd.RESTART_FILES["lammps"])
    plan_dt = rd.read_json(first / rd.PLAN)["timestep"]
    raw["run"]["max_time"] = state["step"] * plan_dt + args.span
    scene = resolve(raw)
    d = base / args.tag
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(first, d)
    (d / rd.SUMMARY).unlink(missing_ok=True)
    out = (d / "callgrind.out").resolve()
    plain = runner.worker_command
    vg = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}.%p", "--dump-instr=no"]

    def under_valgrind(deck, log, ranks=1, plan=None):  # valgrind inside mpiexec: one file per rank
        cmd = plain(deck, log, 1, plan)
        return ([str(runner.bin_dir() / "mpiexec"), "-n", str(ranks)] if ranks > 1 else []) + vg + cmd

    runner.worker_command = under_valgrind
    try:
        r = driver._resume_pour(scene, d, args.np, state)
    finally:
        runner.worker_command = plain
    n = r["steps"] - state["step"]
    files = sorted(d.glob("callgrind.out.*"))
    per_rank = [callgrind_functions(f) for f in files]
    lines = [f"# Where a LAMMPS pour's time goes ({Path(args.scene).name}, {args.np} rank(s))", "",
             f"{raw['pour']['count']} fibres, {args.np} rank(s), from the checkpoint at {state['step'] * plan_dt:.3g} s "
             f"simulated ({len(state['entered'])} fibres in): {n} steps ({args.span:g} s) driven by fibreflow under "
             f"valgrind's callgrind (instructions, not seconds: the same whatever else the machine does). "
             f"`benchmarks/profile_fixes.py --at {args.at:g} --span {args.span:g} --np {args.np}`."]
    work = []  # per rank: LAMMPS's steps less MPI's own calls
    for k, counts in enumerate(per_rank):
        total, step, rows = split(counts)
        mpi = sum(v for f, v in counts.items() if MPI_RE.search(f))
        work.append(step - mpi)
        lines += ["", f"Rank {k}:" if len(per_rank) > 1 else "", "",
                  "| part | instructions (1e9) | share of LAMMPS's steps |", "|---|---|---|",
                  f"| the whole worker (start-up, restart read, Python driver, LAMMPS) | {total / 1e9:.2f} | |",
                  f"| LAMMPS's steps (Verlet::run) | {step / 1e9:.2f} | 100% |"]
        lines += [f"| {p} | {v / 1e9:.2f} | {100 * v / step:.1f}% |" for p, v in rows if v > 0.002 * step]
        lines += [f"| MPI's own (its calls, waiting included: a rank that waits polls) | {mpi / 1e9:.2f} | "
                  f"{100 * mpi / step:.1f}% |"]
        lines += ["", f"Per step: {step / max(n, 1) / 1e6:.1f} million instructions in LAMMPS's steps, "
                  f"{(step - mpi) / max(n, 1) / 1e6:.1f} million of them work (MPI's own left out)."]
    if len(per_rank) > 1:
        lines += ["", f"Work per rank (steps less MPI's own, 1e9): " + ", ".join(f"{w / 1e9:.2f}" for w in work)
                  + f"; imbalance max/mean {max(work) / (sum(work) / len(work)):.3f}. Against one rank's work on the "
                  "same steps (a run with --np 1), the speed-up these counts allow is (one rank's work) / "
                  "(the busiest rank's work)."]
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
