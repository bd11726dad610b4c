"""What the pour's simplifications change and save: variants of one scene over several seeds, run
two at a time, with the packing fraction, orientation and wall time of each, and their means and
scatter per variant. Prints a markdown table (and writes it with --report).

    .venv/bin/python benchmarks/simplifications.py [--scene runs/pour_small.toml] [--seeds 1 2 3]
        [--out runs/out/simplifications] [--report FILE]

Finished runs are kept and not rerun, so an interrupted study goes on where it stopped.
The same study as a sweep: `fibreflow sweep runs/sweeps/simplifications.toml` (one [[case]] per
variant below, the layered fill set explicitly), then `fibreflow compare`.
"""
from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from _study import emit, mean_sd, variant

from fibreflow.run import run_scene
from fibreflow.scene import load_scene

# name: (what it changes, scene overrides)
VARIANTS = {
    "shipped": ("layers released 0.2 L above the bed, the paper's 4 pi limit", {}),
    "no_limit": ("no angular-velocity limit", {"run": {"omega_limit_fill": 0.0, "omega_limit_settle": 0.0}}),
    "drop_1L": ("layers released 1 L above the bed (faster impacts)", {"pour": {"drop_height": 1.0}}),
    "tilt_30": ("fibres start tilted up to 30 degrees, not 5", {"pour": {"tilt_deg": 30.0}}),
    # a taller pour against a release near the bed at the same impact speed, sqrt(u0^2 + 2 g h)
    "tall_5L": ("layers released 5 L above the bed (3.2 m/s impacts at lambda 10)", {"pour": {"drop_height": 5.0}}),
    "near_fast": ("released 0.2 L above the bed at 3.13 m/s: tall_5L's impact speed at lambda 10",
                  {"pour": {"initial_speed": 3.13}}),
    "paper_dt": ("the paper's time step 4.1e-5 s instead of the auto step (5.7e-5 s here)", {"run": {"timestep": 4.1e-5}}),
    "release_early": ("the next layer released when the kinetic energy is down to 0.3 of a fibre's impact energy, not 0.1",
                      {"pour": {"release_fraction": 0.3}}),
    "dumps_rare": ("one dump frame per 5 s of simulated time instead of per 0.5 s", {"run": {"dump_interval": 5.0}}),
}


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "pour_small.toml"))
    a.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    a.add_argument("--variants", nargs="+", default=list(VARIANTS))
    a.add_argument("--out", default="runs/out/simplifications")
    a.add_argument("--report")
    a.add_argument("--workers", type=int, default=2, help="runs at once (each one LAMMPS process)")
    args = a.parse_args()
    base = load_scene(args.scene).to_dict()
    jobs = [(v, s) for v in args.variants for s in args.seeds]

    def one(job):
        v, seed = job
        sc = variant(base, VARIANTS[v][1], f"{base['name']}_{v}_s{seed}", seed=seed)
        return v, seed, run_scene(sc, Path(args.out) / sc.name)

    with ThreadPoolExecutor(max_workers=args.workers) as pool:  # each run is its own LAMMPS process
        results = list(pool.map(one, jobs))
    lines = ["| variant | what | seeds settled | vf sensor (mean ± sd over seeds) | vf bed | S | wall time per run (median, s) |",
             "|---|---|---|---|---|---|---|"]
    for v in args.variants:
        rs = [r for (vv, _, r) in results if vv == v]
        ok = [r for r in rs if r.get("status") == "settled" and "vf_sensor" in r]

        def ms(key):
            return mean_sd([r[key] for r in ok])

        wall = statistics.median([r["wall_time_s"] for r in rs]) if rs else float("nan")
        lines.append(f"| {v} | {VARIANTS[v][0]} | {len(ok)}/{len(rs)} | {ms('vf_sensor')} | {ms('vf_bed')} | "
                     f"{ms('s2')} | {wall:.0f} |")
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
