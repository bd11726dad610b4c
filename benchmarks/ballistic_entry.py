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
from fibreflow.plan.fibre import fibre_spec
from fibreflow.plan.fill import column_plan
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


def frames(path: Path) -> dict[int, tuple[list[str], np.ndarray]]:
    """Every frame of a dump: step -> (columns, rows)."""
    out = {}
    for block in path.read_text().split("ITEM: TIMESTEP\n")[1:]:
        lines = block.splitlines()
        out[int(lines[0])] = (lines[7].split()[2:], np.array([r.split() for r in lines[8:]], float))
    return out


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
    column = {"fill": "column", "count": args.count, "column_spacing": args.spacing}
    # the same column both ways: the sites as far apart as ballistic entry needs (two fibres waiting
    # outside the simulation must not drift into each other), so both runs place every fibre alike
    probe = variant(base, {"pour": {**column, "ballistic": True}}, "probe", engine=args.engine)
    column["pitch"] = column_plan(probe)["pitch"] / fibre_spec(probe).length * (1 + 1e-9)

    def scene(ballistic: bool, seed: int, name: str, **run):
        return variant(base, {"pour": {**column, "ballistic": ballistic}, "run": {"max_time": 10.0, **run}}, name,
                       engine=args.engine, seed=seed)

    runs: dict[bool, list[dict]] = {True: [], False: []}
    dirs: dict[bool, list[Path]] = {True: [], False: []}
    for seed in args.seeds:
        for ballistic in (False, True):
            name = f"column_{args.engine}_{'ballistic' if ballistic else 'integrated'}_s{seed}"
            out = Path(args.out) / name
            runs[ballistic].append(run_scene(scene(ballistic, seed, name), out))
            dirs[ballistic].append(out)
    # the first 0.3 s of the first seed with a frame every 0.01 s: where the two first differ
    trace = {}
    for ballistic in (False, True):
        name = f"trace_{args.engine}_{'ballistic' if ballistic else 'integrated'}_s{args.seeds[0]}"
        run_scene(scene(ballistic, args.seeds[0], name, max_time=0.3, dump_interval=0.01, allow_partial_fill=True),
                  Path(args.out) / name)
        trace[ballistic] = frames(Path(args.out) / name / "dump.lammpstrj")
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
    d = base["fibre"]["diameter"]
    t_step = runs[True][0]["timestep"]
    sc0 = scene(True, args.seeds[0], "probe")
    u0, h0 = sc0["pour"]["initial_speed"], sc0["pour"]["drop_height"] * fibre_spec(sc0).length
    t_touch = (-u0 + (u0 * u0 + 2 * 9.81 * h0) ** 0.5) / 9.81  # the lowest fibre's fall to the floor
    first, agree = {}, 0.0
    for step in sorted(set(trace[False]) & set(trace[True])):
        (cols, x0), (_, x1) = trace[False][step], trace[True][step]
        rel = x1[:, cols.index("released")] == 1
        if rel.any():
            dx = np.abs(x0[rel][:, 4:7] - x1[rel][:, 4:7]).max()
            for tol in (1e-6, 1e-3 * d, 0.1 * d):
                if dx > tol and tol not in first:
                    first[tol] = (step, len(np.unique(x1[rel][:, cols.index("mol")])), dx)
            if step * t_step <= t_touch:
                agree = max(agree, dx)
    lines.append(f"- the first fibre reaches the floor at {t_touch:.3g} s; until then (nothing touches anything) the "
                 f"largest difference is {agree:.3g} m (a LAMMPS dump keeps 6 digits, about 1e-7 m here)")
    for tol, what in ((1e-6, "1e-6 m"), (1e-3 * d, "0.001 d"), (0.1 * d, "0.1 d")):
        if tol in first:
            step, n, dx = first[tol]
            lines.append(f"- seed {args.seeds[0]}, traced: the fibres in the simulation first differ by more than {what} "
                         f"at {step * t_step:.3g} s ({n} of {args.count} fibres in, {dx:.3g} m)")
        else:
            lines.append(f"- seed {args.seeds[0]}, traced: within {what} for the first 0.3 s")
    lines.append(f"- wall time: ballistic entry {wall[True]:.1f} s against {wall[False]:.1f} s integrated, "
                 f"ratio {wall[True] / wall[False]:.2f}")
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
