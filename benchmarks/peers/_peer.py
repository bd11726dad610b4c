"""What the peers of the bench share: fibreflow's engines on the same scene beside a peer's runs."""
from __future__ import annotations

import statistics
from pathlib import Path

from fibreflow import rundir as rd


def beside(sweep_dir: Path, peer: list[dict], peer_wall: float, name: str) -> list[str]:
    """fibreflow's engines on the same scene (a sweep directory) beside the peer: medians, means, ratios."""
    from fibreflow.studies.compare import fmt, gather

    out = [f"| engine | settled | median wall (s) | {name} wall / this | median steps | vf sensor | vf bed | S |",
           "|---|---|---|---|---|---|---|---|"]
    vals = {k: [s[k] for s in peer if s["status"] == "settled"] for k in ("vf_sensor", "vf_bed", "s2")}
    out.append(f"| {name} | {len(vals['vf_sensor'])}/{len(peer)} | {peer_wall:.1f} | 1 | "
               f"{statistics.median(s['steps'] for s in peer):.0f} | {fmt(vals['vf_sensor'])} | {fmt(vals['vf_bed'])} | "
               f"{fmt(vals['s2'], 2)} |")
    for c in gather(sweep_dir):
        sums = [rd.read_summary(d) for d in c["dirs"]]
        done = [x for x in sums if x and x.get("status") in ("settled", "max_time")]
        if not done:
            continue
        wall = statistics.median(x["wall_time_s"] for x in done)
        out.append(f"| fibreflow {c['engine']} | {c['settled']}/{c['runs']} | {wall:.1f} | {peer_wall / wall:.2f} | "
                   f"{statistics.median(x['steps'] for x in done):.0f} | {fmt(c['values']['vf_sensor'])} | "
                   f"{fmt(c['values']['vf_bed'])} | {fmt(c['values']['s2'], 2)} |")
    return out
