"""Rebuild runs/out/bench/sittings.json (docs/bench.md) for the full bench's sittings of 2026-12-18, which ran before sittings.json
existed. Usage: `python runs/results/probes/rebuild_bench_sittings.py runs/out/bench`. The windows and calibration times
(before; each sitting was stopped, so none after) are those of runs/results/bench/README.md, and each
run belongs to the window its summary.json was written in (the original run directories keep those times)."""
import json, math, sys
from datetime import datetime, timezone
from pathlib import Path

bench = Path(sys.argv[1])
windows = [("13:15", "14:06", 0.84), ("14:07", "14:34", 0.79), ("15:35", "16:03", 0.74),
           ("16:04", "16:21:59", 1.00), ("16:22", "16:48:30", 0.76), ("16:48:30", "17:13", 0.78)]
day = "2026-12-18"
def t(hm):
    fmt = "%Y-%m-%d %H:%M:%S" if hm.count(":") == 2 else "%Y-%m-%d %H:%M"
    return datetime.strptime(f"{day} {hm}", fmt).replace(tzinfo=timezone.utc)
rows = []
for a, b, cal in windows:
    ta, tb = t(a), t(b)
    runs = sorted(d.name for d in bench.iterdir() if (d / "summary.json").is_file()
                  and ta <= datetime.fromtimestamp((d / "summary.json").stat().st_mtime, timezone.utc) < tb)
    rows.append({"started_utc": ta.strftime("%Y-%m-%dT%H:%M:%SZ"), "ended_utc": tb.strftime("%Y-%m-%dT%H:%M:%SZ"),
                 "calibration_s": {"before": cal, "after": math.nan}, "runs": runs,
                 "note": "rebuilt from runs/results/bench/README.md and the summaries' times"})
    print(a, b, cal, len(runs))
(bench / "sittings.json").write_text(json.dumps({"sittings": rows}, indent=1) + "\n")
