"""Benchmark: the reference engine's stepping at another commit against this checkout's, in one
process, on copies of the same saved state, alternating chunk by chunk (so the machine's drift
falls on both): ms per step on one thread and on two, the paired ratio old / new, and whether the
two end in the same state to the bit (a change that must not change results).

    PYTHONPATH=. .venv/bin/python runs/results/probes/kernels_ab.py --rev COMMIT RUN/restart.a.npz [...]
        [--steps 100] [--repeats 15]

The other commit's package is taken with `git archive` into runs/out/kernels_ab/COMMIT/ under the
name fibreflow_rev (its kernels import their helpers relatively, so both load side by side; kept,
so that numba's cache of it serves the next run)."""
from __future__ import annotations

import argparse
import copy
import statistics
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
import numba
import numpy as np

from fibreflow.engines.reference import kernels as new
from fibreflow.engines.reference.state import State

REPO = Path(__file__).resolve().parents[3]  # runs/results/probes/ -> the checkout
ARRAYS = ("x", "u", "p", "v", "L", "w", "F", "T", "phist", "whist")


def other_kernels(rev: str):
    """The reference kernels of commit rev, importable beside this checkout's."""
    sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", rev], capture_output=True, text=True,
                         check=True).stdout.strip()
    into = REPO / "runs" / "out" / "kernels_ab" / sha
    if not (into / "fibreflow_rev").is_dir():
        into.mkdir(parents=True, exist_ok=True)
        tar = into / "rev.tar"
        with tar.open("wb") as f:
            subprocess.run(["git", "-C", str(REPO), "archive", sha, "fibreflow"], stdout=f, check=True)
        with tarfile.open(tar) as t:
            t.extractall(into, filter="data")
        tar.unlink()
        (into / "fibreflow").rename(into / "fibreflow_rev")
    sys.path.insert(0, str(into))
    from fibreflow_rev.engines.reference import kernels
    return kernels


def advance(kn, st: State, nsteps: int, par: bool) -> None:
    st.pairs, st.npairs, st.phist = kn.advance(
        nsteps, st.x, st.u, st.p, st.v, st.L, st.w, st.F, st.T, st.active, st.mode, st.fibre, st.joints, st.pairs,
        st.npairs, st.phist, st.whist, st.xb, st.ub, st.prm, st.stats, st.stale, par)
    st.stale = False


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("states", nargs="+")
    a.add_argument("--rev", required=True, help="the commit to compare with (git rev)")
    a.add_argument("--steps", type=int, default=100, help="steps per chunk")
    a.add_argument("--repeats", type=int, default=15, help="chunk pairs per mode")
    args = a.parse_args()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    old = other_kernels(args.rev)
    print(f"old: {args.rev}; new: this checkout; {args.repeats} chunks of {args.steps} steps per mode, alternating")
    for path in args.states:
        st0 = State.load(path)
        sts = {"old": copy.deepcopy(st0), "new": copy.deepcopy(st0)}
        kns = {"old": old, "new": new}
        for k in sts:  # compile / warm both modes
            advance(kns[k], sts[k], 5, False)
            advance(kns[k], sts[k], 5, True)
        res = {}
        for _ in range(args.repeats):
            for par in (False, True):
                for k in ("old", "new"):
                    t = time.perf_counter()
                    advance(kns[k], sts[k], args.steps, par)
                    res.setdefault((k, par), []).append((time.perf_counter() - t) / args.steps * 1e3)
        same = all(np.array_equal(getattr(sts["old"], n), getattr(sts["new"], n)) for n in ARRAYS)
        same = same and sts["old"].npairs == sts["new"].npairs
        print(f"{path}: {int(st0.active.sum())} active elements; same state to the bit after "
              f"{args.repeats * 2 * args.steps} steps: {'yes' if same else 'NO'}")
        for par in (False, True):
            o, n = res[("old", par)], res[("new", par)]
            ratio = statistics.median([x / y for x, y in zip(o, n)])
            print(f"  {'two threads' if par else 'one thread '}: old {statistics.median(o):.3f} ms/step, "
                  f"new {statistics.median(n):.3f}, old / new (paired median) {ratio:.3f}")


if __name__ == "__main__":
    main()
