"""The pour's progress in simulated time, the same for both engines: a bar on a terminal, and
outside one (a batch job's log, a pipe) a plain line every few percent or every 30 s of wall time,
whichever comes first."""
from __future__ import annotations

import sys
import time

LINE_EVERY_PERCENT = 5.0
LINE_EVERY_SECONDS = 30.0


class _Lines:
    """The bar's stand-in when stderr is not a terminal."""

    def __init__(self, name: str, total: float, initial: float):
        self.name, self.total, self.n = name, total, initial
        self.t0 = self.last_t = time.monotonic()
        self.last_pct = -LINE_EVERY_PERCENT

    def update(self, t: float, note: str) -> None:
        self.n = t
        pct = 100.0 * t / self.total if self.total else 100.0
        now = time.monotonic()
        if pct - self.last_pct >= LINE_EVERY_PERCENT or now - self.last_t >= LINE_EVERY_SECONDS:
            print(f"pour {self.name}: {pct:5.1f}% {t:.3f}/{self.total:.3f} s simulated, {now - self.t0:.0f} s wall; "
                  f"{note}", file=sys.stderr, flush=True)
            self.last_pct, self.last_t = pct, now

    def close(self) -> None:
        pass


def pour_bar(name: str, timestep: float, max_steps: int, first_step: int = 0, stream=None):
    """(bar, callback): call ``callback(step, t, ke_per_fibre, vmax, overlap_over_d)`` at each check;
    close the bar at the end."""
    stream = sys.stderr if stream is None else stream
    total, initial = max_steps * timestep, first_step * timestep
    if not stream.isatty():
        lines = _Lines(name, total, initial)

        def progress(step, t, ke, vmax, ov):
            lines.update(t, f"ke/fibre {ke:.2e} J, vmax {vmax:.2e} m/s, overlap {ov:.3f} d")

        return lines, progress
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, unit="s(sim)", desc=f"pour {name}", leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}] {postfix}")

    def progress(step, t, ke, vmax, ov):
        bar.update(max(0.0, min(t, bar.total) - bar.n))
        bar.set_postfix_str(f"ke/fibre {ke:.2e} J, vmax {vmax:.2e} m/s, overlap {ov:.3f} d")

    return bar, progress
