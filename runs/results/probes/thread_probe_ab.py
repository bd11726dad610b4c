"""Benchmark: ThreadChoice's bed-growth probe on and off (growth 1.2 against infinity, the backed-off
wait alone), the base case on 2 threads over its first T simulated seconds (the fill, where the
rule acts), runs alternating off, on, off, on, ...; prints each run's wall time and threaded
share, the medians and their ratio, and whether the final states are the same to the bit.

    .venv/bin/python runs/results/probes/thread_probe_ab.py [--max-time T] [--repeats N] [--out DIR]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import time
from pathlib import Path

import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
from _study import variant
from fibreflow.engines.reference import threads as th
from fibreflow.run import run_scene
from fibreflow.scene import load_scene


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).resolve().parents[3] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--max-time", type=float, default=6.0)
    a.add_argument("--repeats", type=int, default=2)
    a.add_argument("--out", default="runs/out/thread_probe_ab")
    args = a.parse_args()
    d = load_scene(args.scene).to_dict()
    sc = variant(d, {"run": {"max_time": args.max_time, "allow_partial_fill": True}}, d["name"], engine="reference")
    init = th.ThreadChoice.__init__
    times = {"off": [], "on": []}
    digests = set()
    for r in range(args.repeats):
        for label, growth in (("off", float("inf")), ("on", th.GROWTH)):
            th.ThreadChoice.__init__ = lambda self, threads, g=growth, **kw: init(self, threads, growth=g, **kw)
            out = Path(args.out) / f"{label}_{r}"
            t0 = time.perf_counter()
            run_scene(sc, out, ranks=2, force=True)
            wall = time.perf_counter() - t0
            s = json.loads((out / "summary.json").read_text())
            digests.add(hashlib.sha256((out / "final.dump").read_bytes()).hexdigest()[:16])
            times[label].append(wall)
            print(f"probe {label} repeat {r}: {wall:.1f} s, threaded share {s['threaded_share']}, steps {s['steps']}", flush=True)
    th.ThreadChoice.__init__ = init
    off, on = statistics.median(times["off"]), statistics.median(times["on"])
    print(f"median: off {off:.1f} s, on {on:.1f} s, on/off {on / off:.3f}; final states the same: {len(digests) == 1}")


if __name__ == "__main__":
    main()
