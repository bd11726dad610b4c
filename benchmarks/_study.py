"""What the studies in benchmarks/ share: running a sweep file's runs, a variant of a base scene
(for the probes that time one setting in-process), the statistics of a column over seeds, and
printing the report. Imported by the scripts beside it (run as files, so this directory is on
sys.path)."""
from __future__ import annotations

import statistics
from pathlib import Path

from fibreflow.scene import resolve


def run_sweep(file: str | Path, out: str | Path, seeds: list[int] | None = None, cases: list[str] | None = None,
              jobs: int = 1) -> list[tuple[object, dict]]:
    """The sweep file's runs (some seeds or case labels only, if given) on the sweep's worker pool,
    those already done skipped, interrupted ones resumed: the study is defined once, in its sweep
    file, and its directory under ``out`` is the one ``fibreflow sweep``/``collect`` use. Returns
    (run, summary) in the sweep's order; a run without a summary gives {}."""
    from fibreflow import rundir as rd
    from fibreflow.studies.pool import run_dir, run_pool
    from fibreflow.studies.sweep import load_sweep, subset

    sweep = subset(load_sweep(file), seeds=seeds, cases=cases)
    run_pool(sweep, Path(out), jobs=jobs)
    return [(r, rd.read_summary(run_dir(out, sweep, r)) or {}) for r in sweep.runs]


def settled(summaries: list[dict]) -> list[dict]:
    return [s for s in summaries if s.get("status") == "settled" and "vf_sensor" in s]


def wall_s(s: dict) -> float:
    """A run's wall time over all its sittings (a resumed run's last sitting alone undercounts)."""
    from fibreflow.studies.collect import total_wall_time

    t = total_wall_time(s)
    return float("nan") if t is None else t


def median(xs) -> float:
    """The median of the values that are numbers (nan where none is)."""
    xs = [x for x in xs if x == x]
    return statistics.median(xs) if xs else float("nan")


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


def ci95(xs: list[float], digits: int = 3) -> str:
    """Mean ± the half-width of its 95% confidence interval (t distribution), to ``digits`` places."""
    from scipy import stats

    if len(xs) < 2:
        return f"{xs[0]:.{digits}f}" if xs else "-"
    half = stats.t.ppf(0.975, len(xs) - 1) * statistics.stdev(xs) / len(xs) ** 0.5
    return f"{statistics.mean(xs):.{digits}f} ± {half:.{digits}f}"


def two_cores(flag: str) -> list[int]:
    """The first two cores this process may run on, for a script that pins one arm to each (``flag``
    names the option that asks for it); SystemExit when there are fewer."""
    import os

    cores = sorted(os.sched_getaffinity(0))[:2]
    if len(cores) < 2:
        raise SystemExit(f"{flag} pins one run to each of two cores; this process may use only core {cores[0]}")
    return cores


def emit(text: str, report: str | Path | None) -> None:
    """Print a report, and write it to ``report`` (its folder made) if given."""
    print(text)
    if report:
        Path(report).parent.mkdir(parents=True, exist_ok=True)
        Path(report).write_text(text + "\n")


def write_figures(path: str | Path, figures: dict) -> None:
    """A script's figures as JSON (``--json``), for ``fibreflow bench`` to put in its own report."""
    from fibreflow import rundir as rd

    rd.write_json(Path(path), figures)
