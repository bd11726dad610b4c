"""The fill study's report (issue 9): for each case of the sweeps' directories, over its seeds, the
order parameter S, the share of fibres within 30 degrees of the horizontal, the mean angle, the
sensor-cell and whole-bed packing fractions with their 95% confidence intervals, the worst overlap,
the delivered arrival time, simulated and wall time; and one figure of the angle histograms in the
paper's form (angle of the central element to the horizontal, with the isotropic curve).

    .venv/bin/python benchmarks/fill_report.py runs/out/fill_study runs/out/fill_study_other \
        --report runs/results/fill_study.md --figure runs/results/fill_study_orientation.png
"""
from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

import numpy as np

from fibreflow import rundir as rd
from fibreflow.studies.collect import collect, pm


def hist(d: Path):
    import h5py

    try:
        with h5py.File(d / "results.h5") as h5:
            return h5["orientation/hist_edges_deg"][()], h5["orientation/hist_density"][()]
    except OSError:
        return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--report")
    ap.add_argument("--figure")
    a = ap.parse_args()
    rows, curves = [], {}
    for sd in a.dirs:
        runs, cases = collect(Path(sd))
        for c in cases:
            rs = [r for r in runs if r["case"] == c["case"]]
            sums = [rd.read_summary(Path(sd) / r["dir"]) or {} for r in rs]
            failed = [s.get("reason", "") for s in sums if s.get("status") == "failed"]
            ok = [s for s in sums if s.get("status") in ("settled", "max_time") and "s2" in s]
            last = [s["last_entry_time"] for s in ok if s.get("last_entry_time") is not None]
            status = f"{len(ok)}/{len(sums)}" + (f" (failed: {failed[0][:60]})" if failed else "")
            def stat(k, digits=3):
                v = [s[k] for s in ok if isinstance(s.get(k), (int, float))]
                if not v:
                    return "-"
                from fibreflow.studies.sweep import ci95_half

                h = ci95_half(v)
                return f"{statistics.mean(v):.{digits}f}" + (f" ± {h:.{digits}f}" if math.isfinite(h) else "")
            med = lambda k: f"{statistics.median(s[k] for s in sums if k in s):.3g}" if any(k in s for s in sums) else "-"  # noqa: E731
            rows.append(f"| {c['case']} | {status} | {stat('s2', 2)} | {stat('share_within_30_deg', 2)} | "
                        f"{stat('mean_angle_deg', 1)} | {stat('vf_sensor')} | {stat('vf_bed')} | "
                        f"{med('max_overlap_over_d')} | {statistics.median(last):.3g} | {med('simulated_time')} | "
                        f"{med('wall_time_s')} |" if last else
                        f"| {c['case']} | {status} | {stat('s2', 2)} | {stat('share_within_30_deg', 2)} | "
                        f"{stat('mean_angle_deg', 1)} | {stat('vf_sensor')} | {stat('vf_bed')} | "
                        f"{med('max_overlap_over_d')} | - | {med('simulated_time')} | {med('wall_time_s')} |")
            hs = [h for h in (hist(Path(sd) / r["dir"]) for r in rs if r["status"] in ("settled", "max_time")) if h]
            if hs:
                curves[c["case"]] = (hs[0][0], np.mean([h[1] for h in hs], axis=0))
    text = "\n".join([
        "Each row: one case over its seeds (± the 95% confidence interval of the mean; a single run has "
        "none). Orientation: the central element's angle to the horizontal (S = <P2(cos phi)> about the "
        "vertical: 0 isotropic, -0.5 all horizontal, 1 all vertical; isotropic gives half the fibres "
        "within 30 degrees). Overlap, arrival and times are medians.", "",
        "| case | settled | S | within 30 deg | mean angle (deg) | vf sensor | vf bed | worst overlap (d) | "
        "last fibre in (s) | simulated (s) | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|", *rows])
    print(text)
    if a.report:
        Path(a.report).write_text(text + "\n")
    if a.figure and curves:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 5))
        for name, (e, h) in curves.items():
            ax.stairs(h, e, label=name)
        c = np.linspace(0, 90, 91)
        ax.plot(c, np.cos(np.radians(c)) * np.pi / 180, "k--", lw=1.5, label="isotropic")
        ax.set(xlabel="angle of central element to horizontal (deg)", ylabel="probability density (1/deg)",
               xlim=(0, 90))
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        fig.savefig(a.figure, dpi=120)


if __name__ == "__main__":
    main()
