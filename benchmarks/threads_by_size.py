"""Benchmark: the reference engine's two-thread speed-up at each size of the bed, over one pour.
The pour's chunks alternate one thread and two (the result is the same to the bit either way,
docs/reference.md "Threads"), each chunk's active elements and seconds per step logged; printed:
per band of active elements, the median seconds per step on one thread and on two over the pairs of
neighbouring chunks, and their ratio, all from the one run.

    .venv/bin/python benchmarks/threads_by_size.py [--scene FILE] [--max-time T] [--out DIR]
        [--log FILE.json] [--from-log FILE.json] [--band N]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
from _study import variant
from fibreflow.engines.reference import threads as th
from fibreflow.run import run_scene
from fibreflow.scene import load_scene


def alternate_and_log(scene: Path, out: Path, max_time: float) -> list[tuple[int, bool, float]]:
    log = []

    def run(self, state, nsteps):  # in place of ThreadChoice.run: odd chunks on the threads
        par = self.chunks % 2 == 1
        t = time.perf_counter()
        state.run(nsteps, par=par)
        log.append((int(state.active.sum()), par, (time.perf_counter() - t) / nsteps))
        self.steps[par] += nsteps
        self.chunks += 1

    th.ThreadChoice.run = run
    d = load_scene(scene).to_dict()
    sc = variant(d, {"run": {"max_time": max_time, "allow_partial_fill": True}}, d["name"], engine="reference")
    run_scene(sc, out, ranks=2)
    return log


def table(log: list, band: int) -> list[str]:
    pairs: dict[int, list[tuple[float, float]]] = {}
    for (s1, p1, d1), (s2, p2, d2) in zip(log[1::2], log[2::2]):  # the first chunk compiles
        if p1 != p2:
            ser, par = (d2, d1) if p1 else (d1, d2)
            pairs.setdefault((s1 // band) * band, []).append((ser, par))
    lines = ["| active elements | chunk pairs | one thread (ms/step) | two (ms/step) | speed-up |", "|---|---|---|---|---|"]
    for b in sorted(pairs):
        ser = statistics.median(x for x, _ in pairs[b])
        par = statistics.median(y for _, y in pairs[b])
        lines.append(f"| {b}-{b + band - 1} | {len(pairs[b])} | {ser * 1e3:.3f} | {par * 1e3:.3f} | {ser / par:.2f}x |")
    ser = [d for _, p, d in log[1:] if not p]
    par = [d for _, p, d in log[1:] if p]
    lines += ["", f"Over the run: {statistics.mean(ser) * 1e3:.3f} ms/step on one thread, {statistics.mean(par) * 1e3:.3f} "
              f"on two (means over the chunks), {statistics.mean(ser) / statistics.mean(par):.2f}x."]
    return lines


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--scene", default=str(Path(__file__).parents[1] / "runs" / "table3_flexible_l20.toml"))
    a.add_argument("--max-time", type=float, default=10.0)
    a.add_argument("--out", default="runs/out/threads_by_size")
    a.add_argument("--log", help="write the chunks' log here (JSON)")
    a.add_argument("--from-log", help="no run: the table of a log written before")
    a.add_argument("--band", type=int, default=300)
    args = a.parse_args()
    if args.from_log:
        log = json.loads(Path(args.from_log).read_text())
    else:
        log = alternate_and_log(Path(args.scene), Path(args.out), args.max_time)
        if args.log:
            Path(args.log).write_text(json.dumps(log))
    print("\n".join(table(log, args.band)))


if __name__ == "__main__":
    main()
