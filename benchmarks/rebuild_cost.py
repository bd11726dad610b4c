"""Benchmark (usage: `python benchmarks/rebuild_cost.py RUN/restart.a.npz`): what one neighbour-list
build of the reference engine costs on a saved state, on one thread and on two: the whole build
(cells, pairs, history carried over) and its serial part, the history carry-over, against one step;
medians of 50 (builds) and of 5 chunks of 100 steps, the modes alternating."""
import statistics
import sys
import time

import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
import numba
from fibreflow.engines.reference import kernels as kn
from fibreflow.engines.reference.state import State

st = State.load(sys.argv[1])
st.run(2, par=False)
st.run(2, par=True)
n_el = st.n
args = (st.x, st.u, st.active, st.fibre)
cap = max(st.npairs + st.npairs // 2, 8 * n_el)


def med(f, k=50):
    ts = []
    for _ in range(k):
        t = time.perf_counter(); f(); ts.append(time.perf_counter() - t)
    return statistics.median(ts)


newp, newn = kn.build_pairs(*args, st.prm, cap, False)
kn.carry_history(st.pairs, st.npairs, st.phist, newp, newn, n_el)
res = {}
for par in (False, True):
    res[("build", par)] = med(lambda: kn.build_pairs(*args, st.prm, cap, par))
res["carry"] = med(lambda: kn.carry_history(st.pairs, st.npairs, st.phist, newp, newn, n_el))
steps = {False: [], True: []}
for _ in range(5):
    for par in (False, True):
        t = time.perf_counter(); st.run(100, par=par); steps[par].append((time.perf_counter() - t) / 100)
print(f"active elements {int(st.active.sum())}, pairs {st.npairs}, threads {numba.get_num_threads()}")
for par in (False, True):
    s = statistics.median(steps[par])
    print(f"{'two threads' if par else 'one thread'}: step {s * 1e3:.3f} ms, pair search {res[('build', par)] * 1e3:.3f} ms "
          f"(= {res[('build', par)] / s:.1f} steps), history carry-over (serial) {res['carry'] * 1e3:.3f} ms")
