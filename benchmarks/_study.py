"""What the studies in benchmarks/ share: a variant of a base scene, the statistics of a column
over seeds, and printing the report. Imported by the scripts beside it (run as files, so this
directory is on sys.path)."""
from __future__ import annotations

import statistics
from pathlib import Path

from fibreflow.scene import resolve


def variant(base: dict, over: dict, name: str, **top):
    """The base scene (a resolved scene's dict) with the sections in ``over`` updated, top-level
    keys ``top`` (seed, engine) set, named ``name``."""
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for sec, vals in over.items():
        raw[sec] = {**raw.get(sec, {}), **vals}
    raw.update(top, name=name)
    return resolve(raw)


def mean_sd(xs: list[float]) -> str:
    if not xs:
        return "-"
    return f"{statistics.mean(xs):.3f} ± {statistics.stdev(xs):.3f}" if len(xs) > 1 else f"{xs[0]:.3f}"


def ci95(xs: list[float]) -> str:
    """Mean ± the half-width of its 95% confidence interval (t distribution)."""
    from scipy import stats

    if len(xs) < 2:
        return f"{xs[0]:.3f}" if xs else "-"
    half = stats.t.ppf(0.975, len(xs) - 1) * statistics.stdev(xs) / len(xs) ** 0.5
    return f"{statistics.mean(xs):.3f} ± {half:.3f}"


def emit(text: str, report: str | None) -> None:
    print(text)
    if report:
        Path(report).write_text(text + "\n")
