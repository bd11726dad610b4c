"""Sleeping fibres against the same scene awake, seed by seed, over a sweep directory whose cases
come in twins that differ only in the run.sleep keys (runs/sweeps/sleep_bench.toml; issue 37): the
bench's own pairing and rule (fibreflow.studies.bench.sleep_against_awake: each difference within
the awake case's run-to-run standard deviation), with each twin's medians beside it and the time of
the steps alone (summary.json wall_parts_s.steps), seed by seed.

    python benchmarks/sleep_report.py runs/out/sleep_bench --report runs/results/sleep_bench.md
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _study import emit  # noqa: E402
from fibreflow import rundir as rd  # noqa: E402
from fibreflow.studies.bench import _sleep_lines, points, sleep_against_awake  # noqa: E402
from fibreflow.studies.pool import SWEEP_FILE, run_dir  # noqa: E402
from fibreflow.studies.sweep import load_sweep  # noqa: E402


def steps_ratio(sweep_dir: Path, a: str, b: str) -> tuple[float, float, float]:
    """(median steps time of a, of b, median over seeds of b's over a's), the seeds both settled."""
    sw = load_sweep(sweep_dir / SWEEP_FILE)
    t = {}
    for r in sw.runs:
        s = rd.read_summary(run_dir(sweep_dir.parent, sw, r)) or {}
        if s.get("status") == "settled":
            t[(r.case, r.seed)] = s["wall_parts_s"]["steps"]
    seeds = [s for s in sw.seeds if (a, s) in t and (b, s) in t]
    if not seeds:
        return float("nan"), float("nan"), float("nan")
    return (statistics.median(t[(a, s)] for s in seeds), statistics.median(t[(b, s)] for s in seeds),
            statistics.median(t[(b, s)] / t[(a, s)] for s in seeds))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep_dir", type=Path)
    ap.add_argument("--report")
    a = ap.parse_args(argv)
    rows = points(a.sweep_dir, units={})
    by = {r["point"]: r for r in rows}
    twins = sleep_against_awake(rows)
    lines = [*_sleep_lines(twins)[2:], "",
             "Each twin's means over its seeds (± 95%), the awake case's run-to-run standard deviation (the rule's "
             "bound), the median time to rest and the median time of the steps alone, and the median over seeds of "
             "the sleeping run's steps time over the awake run's.", "",
             "| case | seeds | steps | vf sensor | vf bed | S | sd: vf sensor, vf bed, S | time to rest (s) | "
             "steps time (s) | steps time / awake, by seed |", "|---|---|---|---|---|---|---|---|---|---|"]
    for v in twins:
        ta, tb, ratio = steps_ratio(a.sweep_dir, v["awake"], v["point"])
        for name, t, rat in ((v["awake"], ta, ""), (v["point"], tb, f"{ratio:.2f}")):
            r = by[name]
            sd = ", ".join(f"{r[k + '_sd']:.3f}" for k in ("vf_sensor", "vf_bed", "s2")) if name == v["awake"] else ""
            lines.append(f"| {name} | {len(r['seeds'])} | {r['steps']:.0f} | {r['vf_sensor']:.3f} ± {r['vf_sensor_ci95']:.3f} | "
                         f"{r['vf_bed']:.3f} ± {r['vf_bed_ci95']:.3f} | {r['s2']:.3f} ± {r['s2_ci95']:.3f} | {sd} | "
                         f"{r['wall_time_s']:.1f} | {t:.1f} | {rat} |")
    emit("\n".join(lines), a.report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
