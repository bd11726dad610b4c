"""Benchmark: how often the reference engine rebuilds its neighbour list at each size of the bed,
over one pour on one thread (counts, not times: the machine's load does not change them).

    .venv/bin/python benchmarks/rebuilds_by_size.py [--scene FILE] [--max-time T] [--out DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
from _study import variant
from fibreflow.engines.reference import threads as th
from fibreflow.run import run_scene
from fibreflow.scene import load_scene


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--max-time", type=float, default=10.0)
    a.add_argument("--out", default="runs/out/rebuilds_by_size")
    a.add_argument("--band", type=int, default=300)
    args = a.parse_args()
    log = []
    orig = th.ThreadChoice.run

    def run(self, state, n):  # stats[5] counts the neighbour builds (kernels.py)
        before = float(state.stats[5])
        orig(self, state, n)
        log.append((int(state.active.sum()), n, float(state.stats[5]) - before, int(state.npairs)))

    th.ThreadChoice.run = run
    d = load_scene(args.scene).to_dict()
    sc = variant(d, {"run": {"max_time": args.max_time, "allow_partial_fill": True}}, d["name"], engine="reference")
    run_scene(sc, Path(args.out), ranks=1, force=True)
    bands: dict[int, list] = {}
    for act, n, r, p in log:
        b = bands.setdefault((act // args.band) * args.band, [0, 0.0, 0])
        b[0], b[1], b[2] = b[0] + n, b[1] + r, max(b[2], p)
    print("| active elements | steps | neighbour builds | steps per build | pairs (most) |\n|---|---|---|---|---|")
    for k in sorted(bands):
        n, r, p = bands[k]
        print(f"| {k}-{k + args.band - 1} | {n} | {r:.0f} | {n / max(r, 1.0):.1f} | {p} |")


if __name__ == "__main__":
    main()
