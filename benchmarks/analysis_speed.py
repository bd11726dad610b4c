"""Benchmark: `fibreflow analyse` of one pour's run directory (the issue's aim: a 1000-fibre bed in
under 10 s), three ways, alternated in one run so that the machine's load falls on all alike:
(a) MDAnalysis's own LAMMPSDUMP reader (rows split in a Python loop), one process; (b) fibreflow's
reader (rows parsed in C through fibreflow.dumps.index), one process; (c) fibreflow's reader with
the series split over two processes. Each repeat analyses a fresh copy of the run's files in a
process of its own (imports included: that is what a user waits for) and every results.h5 is
compared, dataset by dataset, with the first (a).

    .venv/bin/python benchmarks/analysis_speed.py RUNDIR [--repeats 3] [--jobs 2] [--report FILE]
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
from _study import emit

# (a) swaps in MDAnalysis's own reader; everything else is fibreflow's analysis as it stands
MDA_READER = """
import sys, warnings
import MDAnalysis as mda
from fibreflow import dumps
from fibreflow.analysis import analyse as A
def universe(path, dt):
    extra = ["elem", "released"] + [c for c in dumps.ENDS if c in dumps.columns(path)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mda.Universe(str(path), format="LAMMPSDUMP", additional_columns=extra, dt=dt)
A.universe = universe
A.analyse(sys.argv[1], workers=1)
"""
FIBREFLOW = "import sys; from fibreflow.analysis.analyse import analyse; analyse(sys.argv[1], workers=int(sys.argv[2]))"


def datasets(path: Path) -> dict:
    out = {}
    with h5py.File(path) as h5:
        h5.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(a[k], b[k], equal_nan=np.asarray(a[k]).dtype.kind == "f") for k in a)


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("rundir")
    a.add_argument("--repeats", type=int, default=3)
    a.add_argument("--jobs", type=int, default=2)
    a.add_argument("--report")
    args = a.parse_args()
    src = Path(args.rundir)
    files = ["scene.toml", "summary.json", "final.dump", "dump.lammpstrj"]
    missing = [f for f in files if not (src / f).exists()]
    if missing:
        sys.exit(f"{src}: lacks {', '.join(missing)}: a pour's run directory with its dumps is needed")
    ways = {"a: MDAnalysis reader, 1 process": [sys.executable, "-c", MDA_READER, "__DIR__"],
            "b: fibreflow reader, 1 process": [sys.executable, "-c", FIBREFLOW, "__DIR__", "1"],
            f"c: fibreflow reader, {args.jobs} processes": [sys.executable, "-c", FIBREFLOW, "__DIR__", str(args.jobs)]}
    times = {k: [] for k in ways}
    first, agree = None, {k: True for k in ways}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for k, cmd in ways.items():
                d = Path(tmp) / f"{r}_{k[0]}"
                d.mkdir()
                for f in files:
                    shutil.copy(src / f, d / f)
                cmd = [str(d) if c == "__DIR__" else c for c in cmd]
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True, capture_output=True)
                times[k].append(time.perf_counter() - t0)
                res = datasets(d / "results.h5")
                first = first or res
                agree[k] &= same(first, res)
                shutil.rmtree(d)
    dump = src / "dump.lammpstrj"
    from fibreflow import dumps

    fr = dumps.index(dump)
    base = statistics.median(times[next(iter(ways))])
    lines = [f"# Analysis speed: {src}", "",
             f"`benchmarks/analysis_speed.py {src} --repeats {args.repeats} --jobs {args.jobs}`; "
             f"{fr[0].n} rows a frame, {len(fr)} frames in the dump ({dump.stat().st_size / 1e6:.0f} MB), "
             f"plus the final state; {time.strftime('%Y-%m-%d')}, alternated, each in a fresh process.", "",
             "| way | median wall s | all repeats, s | speed-up against (a) | results.h5 the same as (a) |",
             "|---|---|---|---|---|"]
    for k in ways:
        m = statistics.median(times[k])
        lines.append(f"| {k} | {m:.1f} | {', '.join(f'{t:.1f}' for t in times[k])} | {base / m:.2f}x | "
                     f"{'yes, every dataset' if agree[k] else 'NO'} |")
    emit("\n".join(lines), args.report)


if __name__ == "__main__":
    main()
