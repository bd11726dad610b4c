"""Benchmark (usage: `python runs/results/probes/step_chunksize.py RUN/restart.a.npz N`). Two-thread stepping of the reference engine from a state (restart file) with numba's static
schedule (chunk size 0) and dynamic chunks of several sizes: median s/step of 5 chunks of N steps
each, one thread beside it, alternating; and whether the states stay equal to the bit."""
import statistics, sys, time
import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
import numba, numpy as np
from fibreflow.engines.reference.state import State

path, n = sys.argv[1], int(sys.argv[2])
sizes = [0, 16, 64, 256]
res = {("ser", 0): []} | {("par", c): [] for c in sizes}
states = {}
for rep in range(5):
    for mode, c in res:
        st = states.get((mode, c)) or State.load(path)
        if (mode, c) not in states:
            st.run(2, par=mode == "par")  # compile, rebuild
            states[(mode, c)] = st
        numba.set_parallel_chunksize(c)
        t = time.perf_counter(); st.run(n, par=mode == "par"); res[(mode, c)].append((time.perf_counter() - t) / n)
        numba.set_parallel_chunksize(0)
ref = states[("ser", 0)]
print(f"active elements {int(ref.active.sum())}, pairs {ref.npairs}")
s1 = statistics.median(res[("ser", 0)])
for (mode, c), ts in res.items():
    same = all(np.array_equal(getattr(states[(mode, c)], k), getattr(ref, k)) for k in ("x", "v", "L"))
    print(f"{mode} chunk {c:4d}: {statistics.median(ts) * 1e3:.3f} ms/step, speed-up {s1 / statistics.median(ts):.2f}x, same state {same}")
