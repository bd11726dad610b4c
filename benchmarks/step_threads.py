"""Benchmark (usage: `python benchmarks/step_threads.py RUN/restart.a.npz [N] [CHUNKS]`, any reference-engine pour's checkpoint). The reference engine's stepping on one thread and on two, from a settled 1000-fibre base-case
state (restart file given): median seconds per step of 5 chunks of N steps in each mode, the
modes alternating (CHUNKS per mode, default 5, each printed); and numba's fork-join cost (an
empty-ish prange of 8000 in a loop)."""
import statistics, sys, time
import fibreflow.engines.reference  # noqa: F401  (first: it sets numba's threading layer before numba starts)
import numba, numpy as np
from numba import njit, prange
from fibreflow.engines.reference.state import State

@njit(parallel=True)
def _touch(a, n):
    for k in range(n):
        for i in prange(a.shape[0]):
            a[i] += 1.0

@njit
def _touch_ser(a, n):
    for k in range(n):
        for i in range(a.shape[0]):
            a[i] += 1.0

numba.set_num_threads(2)
a = np.zeros(8000)
_touch(a, 1); _touch_ser(a, 1)
for f, name in ((_touch_ser, "serial"), (_touch, "prange, 2 threads")):
    t = time.perf_counter(); f(a, 20000); print(f"{name}: {(time.perf_counter() - t) / 20000 * 1e6:.2f} us per loop of 8000")

st = State.load(sys.argv[1])
n = int(sys.argv[2]) if len(sys.argv) > 2 else 200
st.run(5, par=False); st.run(5, par=True)  # compile/warm, rebuild lists
res = {False: [], True: []}
chunks = int(sys.argv[3]) if len(sys.argv) > 3 else 5
for rep in range(chunks):
    for par in (False, True):
        t = time.perf_counter(); st.run(n, par=par); res[par].append((time.perf_counter() - t) / n)
print("each chunk, ms/step on two threads / one:", " ".join(f"{b * 1e3:.2f}/{a * 1e3:.2f}" for a, b in zip(res[False], res[True])))
s1, s2 = statistics.median(res[False]), statistics.median(res[True])
print(f"active elements {int(st.active.sum())}, pairs {st.npairs}")
print(f"one thread {s1 * 1e3:.3f} ms/step, two {s2 * 1e3:.3f} ms/step, speed-up {s1 / s2:.2f}x")
