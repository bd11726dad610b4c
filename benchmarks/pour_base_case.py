"""Benchmark: the paper's base case (Table 3: 1000 flexible fibres, lambda = 20, 3 elements, 0.41 m
vessel) from pour to rest, on N MPI ranks. Prints wall time, simulated time and atom-steps per
second, measured in this one run; the aim is at most 10 minutes on 2 cores.

    .venv/bin/python benchmarks/pour_base_case.py [--np 2] [--out DIR] [--scene runs/table3_flexible_l20.toml]
        [--engine lammps|reference] [--profile] [--set KEY=VALUE ...]

--profile sets run.profile (LAMMPS prints its timing breakdown per chunk) and prints where the wall
time went: fibreflow's parts (stepping, fill, checkpoints, dumps) and LAMMPS's sections.
--set overrides a scene key (e.g. --set pour.fill=layers to time the old fill).

On the reference engine --np is its thread count (docs/reference.md, "Threads").

A killed benchmark resumes from its checkpoint when run again with the same --out.
"""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

from fibreflow.run import run_scene
from fibreflow.scene import load_scene, resolve


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--np", type=int, default=2)
    a.add_argument("--out", default="runs/out/bench_pour_base_case")
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--engine", choices=("lammps", "reference"), help="override the scene's engine")
    a.add_argument("--profile", action="store_true", help="where the wall time goes")
    a.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scene key")
    args = a.parse_args()
    raw = load_scene(args.scene).to_dict()
    if args.engine:
        raw["engine"] = args.engine
    if args.profile:
        raw.setdefault("run", {})["profile"] = True
    for item in args.set:
        key, _, value = item.partition("=")
        section, _, name = key.rpartition(".")
        try:  # a TOML value (number, true, "text"); a bare word is taken as text
            value = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            pass
        raw.setdefault(section, {})[name] = value
    scene = resolve(raw)
    s = run_scene(scene, Path(args.out), ranks=args.np)
    print(f"scene {args.scene}: {s['n_fibres']} fibres, {s['n_atoms']} atoms, {s['n_bonds']} bonds, {args.np} rank(s)")
    print(f"status {s['status']} {s.get('reason', '')}")
    print(f"simulated {s.get('simulated_time', float('nan')):.3f} s in {s['steps'] if 'steps' in s else '?'} steps "
          f"of {s['timestep']:.3g} s")
    print(f"wall time {s['wall_time_s']:.1f} s ({s['wall_time_s'] / 60:.1f} min)"
          + (f", resumed from step {s['resumed_from_step']}" if "resumed_from_step" in s else ""))
    if "atom_steps_per_s" in s:
        print(f"atom-steps per second {s['atom_steps_per_s']:.3g}; aim: 600 s on 2 cores, "
              f"ratio to aim {s['wall_time_s'] / 600:.2f}")
    print(f"fill {scene['pour']['fill']}; vf sensor {s.get('vf_sensor')}, vf bed {s.get('vf_bed')}, S {s.get('s2')}, "
          f"worst overlap {s.get('max_overlap_over_d')} d")
    wall = s["wall_time_s"]
    for k, v in sorted(s.get("wall_parts_s", {}).items(), key=lambda kv: -kv[1]):
        print(f"  part {k:12s} {v:9.1f} s  {100 * v / wall:5.1f}% of the wall time")
    for k, v in sorted(s.get("lammps_sections_s", {}).items(), key=lambda kv: -kv[1]):
        print(f"  LAMMPS {k:10s} {v:9.1f} s  {100 * v / wall:5.1f}%")


if __name__ == "__main__":
    main()
