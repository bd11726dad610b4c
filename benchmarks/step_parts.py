"""Benchmark: the parts of one reference-engine step on one thread and on two, each called alone
from Python on a saved state (`python benchmarks/step_parts.py RUN/restart.a.npz [CALLS]`): the
contact loop, the wall loop, the joint loop, the force evaluation as a whole (the loops and the
serial sums onto elements), and the two kicks (with a zero step, so the state stays put); medians
of 3 rounds of CALLS calls (default 300), the modes alternating by round. The force evaluation less
its three loops is its serial part.

`--one-thread-steps` times whole steps on one thread only (median of 8 chunks of 200): run two of
these at once (`... & ...`) against one alone to see whether the machine gives two independent
processes a core each."""
from __future__ import annotations

import argparse
import statistics
import time

import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
import numba
import numpy as np

from fibreflow.engines.reference import kernels as kn
from fibreflow.engines.reference.state import State


def one_thread_steps(st: State, label: str) -> None:
    st.run(5, par=False)
    r = []
    for _ in range(8):
        t = time.perf_counter()
        st.run(200, par=False)
        r.append((time.perf_counter() - t) / 200)
    print(f"{label}one thread {statistics.median(r) * 1e3:.3f} ms/step (fastest chunk {min(r) * 1e3:.3f})")


def parts(st: State, calls: int) -> None:
    st.run(5, par=False)
    st.run(5, par=True)
    x, u, p, v, L, w, prm = st.x, st.u, st.p, st.v, st.L, st.w, st.prm
    act, jact = kn.active_lists(st.active, st.joints, True)  # the awake: what the steps integrate
    wake = np.zeros(st.n, np.uint8)
    npairs, pairs, n_el, nj = st.npairs, st.pairs, st.n, st.joints.shape[0]
    phist, whist, stats = st.phist.copy(), st.whist.copy(), st.stats.copy()
    Fb, Tb, eb, ob = np.empty((2 * npairs, 3)), np.empty((2 * npairs, 3)), np.empty(npairs), np.empty(npairs)
    ew, ow = np.empty((n_el, 4)), np.zeros(n_el)
    Fj, Tj, ej, jw = np.empty((2 * nj, 3)), np.empty((2 * nj, 3)), np.empty((nj, 3)), np.empty((nj, 3))
    F, T, xb, ub = st.F.copy(), st.T.copy(), st.xb.copy(), st.ub.copy()

    def calls_of(par: bool) -> dict:
        g = {name: getattr(kn, f"_{name}_{'par' if par else 'ser'}")
             for name in ("pair_loop", "wall_loop", "joint_loop", "kick_drift", "kick_limit")}
        return {
            "contact loop": lambda: g["pair_loop"](x, u, v, w, st.active, pairs, npairs, phist, prm, Fb, Tb, eb, ob,
                                                       wake),
            "wall loop": lambda: g["wall_loop"](x, u, v, w, act, whist, prm, F, T, ew, ow),
            "joint loop": lambda: g["joint_loop"](x, u, p, v, w, jact, st.joints, prm, Fj, Tj, ej, jw),
            "force evaluation": lambda: kn._forces(x, u, p, v, L, w, st.active, act, jact, st.mode, pairs, npairs,
                                                   phist, whist, st.joints, prm, F, T, stats, par, wake),
            "first kick, drift": lambda: g["kick_drift"](x, u, p, v, L, w, F, T, xb, ub, act, st.mode, prm, 0.0),
            "second kick": lambda: g["kick_limit"](v, L, u, F, T, act, st.mode, prm, 0.0),
        }

    res: dict = {}
    for _ in range(3):
        for par in (False, True):
            for name, f in calls_of(par).items():
                f()
                t = time.perf_counter()
                for _ in range(calls):
                    f()
                res.setdefault((name, par), []).append((time.perf_counter() - t) / calls * 1e6)
    print(f"active elements {len(act)}, pairs {npairs}, joints {len(jact)}, threads {numba.get_num_threads()}")
    med = {k: statistics.median(v) for k, v in res.items()}
    for name in calls_of(False):
        a, b = med[(name, False)], med[(name, True)]
        print(f"  {name:18s} one thread {a:8.1f} us, two {b:8.1f} us, {a / b:5.2f}x")
    for par in (False, True):
        rest = med[("force evaluation", par)] - sum(med[(n, par)] for n in ("contact loop", "wall loop", "joint loop"))
        print(f"  serial part of the force evaluation on {'two threads' if par else 'one thread'}: {rest:.1f} us")


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("state")
    a.add_argument("calls", nargs="?", type=int, default=300)
    a.add_argument("--one-thread-steps", action="store_true")
    a.add_argument("--label", default="")
    args = a.parse_args()
    st = State.load(args.state)
    if args.one_thread_steps:
        one_thread_steps(st, args.label)
    else:
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        parts(st, args.calls)


if __name__ == "__main__":
    main()
