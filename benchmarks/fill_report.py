"""The fill study's report (issue 9): for each case of the sweeps' directories, over its seeds, the
order parameter S, the share of fibres within 30 degrees of the horizontal, the mean angle, the
sensor-cell and whole-bed packing fractions with their 95% confidence intervals beside the paper's
(Tables 4 and 5), the worst overlap, when the last fibre entered, simulated and wall time; and one
figure of the angle histograms in the paper's form (angle of the central element to the
horizontal, with the isotropic curve), one panel per fibre.

    .venv/bin/python benchmarks/fill_report.py runs/out/fill_study runs/out/fill_study_other \
        --report runs/results/fill_study_tables.md --figure runs/results/fill_study_orientation.png

A run that reached run.max_time with every fibre in (status max_time: the bed at rest but for a
rattling pair, or still moving) is counted and marked; a failed run is named with its reason.
"""
from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

import numpy as np

from fibreflow import rundir as rd
from fibreflow.studies.compare import BASE, identity, matches, paper_rows
from fibreflow.studies.pool import SWEEP_FILE, run_in
from fibreflow.studies.sweep import ci95_half, load_sweep

COLUMNS = ("case", "engine", "at rest", "S", "within 30 deg", "mean angle (deg)", "vf sensor", "paper", "vf bed",
           "paper", "worst overlap (d)", "last fibre in (s)", "simulated (s)", "wall (s)")


def hist(d: Path):
    import h5py

    try:
        with h5py.File(d / "results.h5") as h5:
            return h5["orientation/hist_edges_deg"][()], h5["orientation/hist_density"][()]
    except (OSError, KeyError):
        return None


def stat(sums: list[dict], key: str, digits: int = 3) -> str:
    v = [s[key] for s in sums if isinstance(s.get(key), (int, float)) and math.isfinite(s[key])]
    if not v:
        return "-"
    h = ci95_half(v)
    return f"{statistics.mean(v):.{digits}f}" + (f" ± {h:.{digits}f}" if math.isfinite(h) else "")


def median(sums: list[dict], key: str) -> str:
    v = [s[key] for s in sums if isinstance(s.get(key), (int, float))]
    return f"{statistics.median(v):.3g}" if v else "-"


def paper(ident: dict, measure: str, rows: list[dict]) -> str:
    """The paper's value for this fibre; a base case's whole-bed value is in the rows of Tables 5 and
    6 that vary a key around it (initial speed 0.40 m/s, stiffness 4.7e4 N/m)."""
    tries = [ident] + ([{**ident, "varied": k, "value": v} for k, v in (("initial_speed", BASE["initial_speed"]),
                                                                       ("stiffness", 4.7e4))]
                       if ident["varied"] == "none" else [])
    for t in tries:
        v = [r["vf"] for r in matches(t, rows) if r["measure"] == measure]
        if v:
            return v[0]
    return "-"


def group(case: str, sweep: str) -> str:
    """The figure's panel of a case: the fibre its label names ("rigid 20 ..."), else the sweep."""
    w = case.split()
    return " ".join(w[:2]) if w[0] in ("rigid", "flexible") and len(w) > 2 else sweep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--report")
    ap.add_argument("--figure")
    a = ap.parse_args()
    refs = paper_rows()
    lines = ["Each row: one case over its seeds (± the 95% confidence interval of the mean; a single run has "
             "none). Orientation: the central element's angle to the horizontal (S = <P2(cos phi)> about the "
             "vertical: 0 isotropic, -0.5 all horizontal, 1 all vertical; isotropic puts half the fibres "
             "within 30 degrees). 'paper': Table 4 (rigid) or 5 (flexible), the case's lambda and n_elem. "
             "'at rest': settled runs / runs, plus those that reached max_time with every fibre in (+m). "
             "Overlap, arrival and times are medians.", ""]
    panels: dict[str, dict[str, tuple]] = {}
    for sd in map(Path, a.dirs):
        sw = load_sweep(sd / SWEEP_FILE)
        lines += [f"### {sw.name}", "", "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
        for case in sw.cases:
            for engine in sw.engines:
                runs = [r for r in sw.runs if r.case == case and r.engine == engine]
                dirs = [run_in(sd, r) for r in runs]
                sums = [rd.read_summary(d) or {} for d in dirs]
                settled = sum(s.get("status") == "settled" for s in sums)
                timed = sum(s.get("status") == "max_time" for s in sums)
                failed = [s.get("reason", "") for s in sums if s.get("status") in ("failed", "incomplete")]
                ok = [s for s in sums if s.get("status") in ("settled", "max_time") and "s2" in s]
                rest = f"{settled}" + (f"+{timed}m" if timed else "") + f"/{len(sums)}"
                if failed:
                    rest += f" (failed: {failed[0][:70]})"
                ident = identity(runs[0].scene)
                lines.append("| " + " | ".join([
                    case, engine, rest, stat(ok, "s2", 2), stat(ok, "share_within_30_deg", 2),
                    stat(ok, "mean_angle_deg", 1), stat(ok, "vf_sensor"), paper(ident, "sensor_cell", refs),
                    stat(ok, "vf_bed"), paper(ident, "overall_bed", refs), median(sums, "max_overlap_over_d"),
                    median(ok, "last_entry_time"), median(sums, "simulated_time"), median(sums, "wall_time_s")]) + " |")
                hs = [h for h in (hist(d) for d, s in zip(dirs, sums) if s in ok) if h]
                if hs:
                    label = case + (f" ({engine})" if len(sw.engines) > 1 else "")
                    panels.setdefault(group(case, sw.name), {})[label] = (hs[0][0], np.mean([h[1] for h in hs], axis=0))
        lines.append("")
    text = "\n".join(lines)
    print(text)
    if a.report:
        Path(a.report).write_text(text + "\n")
    if a.figure and panels:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = len(panels)
        cols = min(3, n)
        rows = math.ceil(n / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.8 * rows), squeeze=False, sharey=True)
        c = np.linspace(0, 90, 91)
        for ax, (name, curves) in zip(axes.flat, panels.items()):
            for label, (e, h) in curves.items():
                ax.stairs(h, e, label=label, lw=1.4)
            ax.plot(c, np.cos(np.radians(c)) * np.pi / 180, "k--", lw=1.2, label="isotropic")
            ax.set(title=name, xlabel="angle of central element to horizontal (deg)", xlim=(0, 90))
            ax.legend(fontsize=7)
        for ax in axes[:, 0]:
            ax.set_ylabel("probability density (1/deg)")
        for ax in list(axes.flat)[n:]:
            ax.set_visible(False)
        fig.tight_layout()
        fig.savefig(a.figure, dpi=110)


if __name__ == "__main__":
    main()
