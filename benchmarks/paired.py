"""Paired comparison of cases of a sweep directory, seed by seed: for each pair of cases (A, B), the
mean of B - A over the seeds both settled, with its 95% interval, for the packing, orientation,
time to rest, wall time and worst overlap; and how many of each case's runs settled.

    .venv/bin/python benchmarks/paired.py SWEEP_DIR "CASE A" "CASE B" ["CASE C" "CASE D" ...] [--report FILE]
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _study import emit  # noqa: E402
from fibreflow import rundir as rd  # noqa: E402
from fibreflow.studies.pool import SWEEP_FILE, run_in  # noqa: E402
from fibreflow.studies.sweep import ci95_half, load_sweep  # noqa: E402

KEYS = (("vf_sensor", 3), ("vf_bed", 3), ("s2", 2), ("share_within_30_deg", 2), ("simulated_time", 1),
        ("wall_time_s", 0), ("max_overlap_over_d", 3))


def summaries(sweep_dir: Path, case: str) -> dict[int, dict]:
    sw = load_sweep(sweep_dir / SWEEP_FILE)
    runs = [r for r in sw.runs if r.case == case]
    if not runs:
        raise SystemExit(f"{sweep_dir}: no case {case!r}; cases: {', '.join(sw.cases)}")
    return {r.seed: rd.read_summary(run_in(sweep_dir, r)) or {} for r in runs}


def table(sweep_dir: Path, pairs: list[tuple[str, str]]) -> list[str]:
    head = "| A | B | settled A, B | " + " | ".join(f"{k}: A, B − A" for k, _ in KEYS) + " |"
    lines = [head, "|" + "---|" * (3 + len(KEYS))]
    for a, b in pairs:
        sa, sb = summaries(sweep_dir, a), summaries(sweep_dir, b)
        ok = sorted(s for s in sa if sa[s].get("status") == "settled" and sb.get(s, {}).get("status") == "settled")
        cells = [a, b, f"{sum(x.get('status') == 'settled' for x in sa.values())}/{len(sa)}, "
                       f"{sum(x.get('status') == 'settled' for x in sb.values())}/{len(sb)}"]
        for k, dg in KEYS:
            va = [sa[s][k] for s in ok]
            dif = [sb[s][k] - sa[s][k] for s in ok]
            if not dif:
                cells.append("-")
                continue
            h = ci95_half(dif)
            cells.append(f"{statistics.mean(va):.{dg}f}, {statistics.mean(dif):+.{dg}f}"
                         + (f" ± {h:.{dg}f}" if math.isfinite(h) else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(argv=None) -> int:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("sweep_dir")
    a.add_argument("cases", nargs="+", help="pairs of case labels: A B [C D ...]")
    a.add_argument("--report")
    args = a.parse_args(argv)
    if len(args.cases) % 2:
        raise SystemExit("cases come in pairs: A B [C D ...]")
    pairs = list(zip(args.cases[::2], args.cases[1::2]))
    emit("\n".join(table(Path(args.sweep_dir), pairs)), args.report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
