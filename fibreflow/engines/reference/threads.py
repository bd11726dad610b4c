"""Serial or threaded stepping, whichever is faster now. The kernels give the same result to the
bit either way (kernels.py sums every contribution in one fixed order), so the choice is only
about speed, and it can change at any chunk: threads win on a large bed and an idle machine, and
lose badly when another process holds a core (every parallel loop waits for its slowest thread)."""
from __future__ import annotations

import time

#: a bed grown by this factor since the last probe is probed again at once. During a pour's fill one
#: thread wins while few fibres are in and threads win on the full bed (2.0x, 1000 fibres): with the
#: wait alone, backed off to 400 chunks by the early losses, a base case ran 26% of its steps on one
#: thread after threads had become faster (runs/results/cores_base_case.md, 2026-12-18)
GROWTH = 1.2


class ThreadChoice:
    """Runs chunks of steps on one thread or on ``threads`` numba threads. After a first chunk in
    each mode (the very first also compiles, so it is not timed) it keeps the faster, and runs one
    chunk of the other every ``probe`` chunks to see whether that has changed; a probe that loses
    doubles the wait for the next one (up to ``probe_max``). On one thread, the threads are also
    probed as soon as the state's active elements have grown by ``growth`` since the last probe."""

    def __init__(self, threads: int, probe: int = 25, probe_max: int = 400, growth: float = GROWTH):
        import numba

        self.threads = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
        if self.threads > 1:
            numba.set_num_threads(self.threads)
        self.probe, self.probe_max, self.growth = probe, probe_max, growth
        self.size_at_probe = 0  # active elements at the last probe
        self.wait = probe
        self.per_step = {False: None, True: None}  # seconds per step of the last chunk in each mode
        self.current = False
        self.chunks = 0
        self.since_probe = 0
        self.steps = {False: 0, True: 0}

    def _mode(self, size: int) -> bool:
        if self.threads == 1:
            return False
        if self.chunks == 0:
            return False  # compiles both modes: not timed
        if self.per_step[False] is None:
            return False
        if self.per_step[True] is None:
            return True
        if self.since_probe >= self.wait:
            return not self.current
        if not self.current and size > self.growth * max(self.size_at_probe, 1):
            return True  # a larger bed only favours threads (more work per parallel loop)
        return self.current

    def run(self, state, nsteps: int) -> None:
        size = int(state.active.astype(bool).sum())
        par = self._mode(size)
        t0 = time.perf_counter()
        state.run(nsteps, par=par)
        dt = (time.perf_counter() - t0) / max(nsteps, 1)
        self.steps[par] += nsteps
        first = self.chunks == 0
        self.chunks += 1
        if first or self.threads == 1:
            return
        self.per_step[par] = dt
        if par != self.current:  # a probe (or the first chunk of the other mode)
            self.size_at_probe = size
            other = self.per_step[self.current]
            if other is None or dt < other:
                self.current, self.wait = par, self.probe
            else:
                self.wait = min(2 * self.wait, self.probe_max)
            self.since_probe = 0
        else:
            self.since_probe += 1

    def summary(self) -> dict:
        total = self.steps[False] + self.steps[True]
        return {"threads": self.threads,
                "threaded_share": round(self.steps[True] / total, 4) if total else 0.0}
