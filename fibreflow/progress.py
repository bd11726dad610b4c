"""The pour's progress, the same for both engines: fibres in and simulated time, with an estimate of
the fill's time left once its rate is known, then the settling's kinetic energy. A bar on a
terminal; outside one (a batch job's log, a pipe) a plain line every few percent of the fill (or of
the simulated time once every fibre is in) or every 30 s of wall time, whichever comes first."""
from __future__ import annotations

import sys
import time

LINE_EVERY_PERCENT = 5.0
LINE_EVERY_SECONDS = 30.0
RATE_AFTER_S = 5.0  # the fill's rate is trusted after this much wall time of this sitting


class _Fill:
    """Fibres in against wall time: the fill's remaining wall time once the rate is known."""

    def __init__(self, n_fibres: int | None):
        self.n_fibres, self.t0, self.n0 = n_fibres, time.monotonic(), None

    def text(self, n_in: int | None) -> str:
        if n_in is None or not self.n_fibres:
            return ""
        if self.n0 is None:
            self.n0 = n_in
        if n_in >= self.n_fibres:
            return f"all {self.n_fibres} fibres in, settling; "
        el = time.monotonic() - self.t0
        rate = (n_in - self.n0) / el if el > 0 else 0.0
        eta = f", fill about {(self.n_fibres - n_in) / rate:.0f} s more" if el >= RATE_AFTER_S and rate > 0 else ""
        return f"{n_in}/{self.n_fibres} fibres in{eta}; "


class _Lines:
    """The bar's stand-in when stderr is not a terminal."""

    def __init__(self, name: str, total: float, initial: float, n_fibres: int | None, stream):
        self.name, self.total, self.n, self.stream = name, total, initial, stream
        self.t0 = self.last_t = time.monotonic()
        self.last_pct = -LINE_EVERY_PERCENT
        self.fill = _Fill(n_fibres)
        self.was_filling = True

    def update(self, t: float, note: str, n_in: int | None = None) -> None:
        self.n = t
        filling = n_in is not None and bool(self.fill.n_fibres) and n_in < self.fill.n_fibres
        if self.was_filling and not filling:
            self.last_pct = -LINE_EVERY_PERCENT  # the fill is over: count the simulated time afresh
        self.was_filling = filling
        share = n_in / self.fill.n_fibres if filling else (t / self.total if self.total else 1.0)
        pct = 100.0 * share
        now = time.monotonic()
        at_end = t >= self.total and self.last_pct < 100.0
        if pct - self.last_pct >= LINE_EVERY_PERCENT or now - self.last_t >= LINE_EVERY_SECONDS or at_end:
            print(f"pour {self.name}: {self.fill.text(n_in)}{t:.3f} s simulated (of at most {self.total:.3f}), "
                  f"{now - self.t0:.0f} s wall; {note}", file=self.stream, flush=True)
            self.last_pct, self.last_t = pct, now

    def close(self) -> None:
        pass


def pour_bar(name: str, timestep: float, max_steps: int, first_step: int = 0, stream=None,
             n_fibres: int | None = None):
    """(bar, callback): call ``callback(step, t, ke_per_fibre, vmax, overlap_over_d, fibres_in=None)``
    at each check; close the bar at the end."""
    stream = sys.stderr if stream is None else stream
    total, initial = max_steps * timestep, first_step * timestep
    if not stream.isatty():
        lines = _Lines(name, total, initial, n_fibres, stream)

        def progress(step, t, ke, vmax, ov, fibres_in=None):
            lines.update(t, f"ke/fibre {ke:.2e} J, vmax {vmax:.2e} m/s, overlap {ov:.3f} d", fibres_in)

        return lines, progress
    from tqdm import tqdm

    # the bar counts fibres in (its rate gives tqdm's own time left); once all are in, it stays full
    # and says the bed is settling
    bar = tqdm(total=n_fibres or total, initial=0 if n_fibres else initial, unit="fibre" if n_fibres else "s(sim)",
               desc=f"pour {name}", leave=False, file=stream,
               bar_format="{desc}: {n_fmt}/{total_fmt} " + ("fibres in" if n_fibres else "s") +
                          " |{bar}| [{elapsed}<{remaining}] {postfix}")

    def progress(step, t, ke, vmax, ov, fibres_in=None):
        now = fibres_in if n_fibres and fibres_in is not None else t
        bar.update(max(0.0, min(now, bar.total) - bar.n))
        settling = "settling, " if n_fibres and fibres_in is not None and fibres_in >= n_fibres else ""
        bar.set_postfix_str(f"{settling}{t:.3f} s simulated, ke/fibre {ke:.2e} J, vmax {vmax:.2e} m/s, "
                            f"overlap {ov:.3f} d")

    return bar, progress
