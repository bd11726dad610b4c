"""How much of the flexible packing gap to the paper's Table 4 the joints' stiffness explains
(issue 33, item 2): the report of `runs/sweeps/joint_stiffness.toml` (E and G x0.3, 0.1, 0.03)
beside Table 4's own reference-engine runs (factor 1, `runs/results/table4`).

For each of the six flexible cells (lambda 10, 20, 30; 3 and 5 elements) and each factor: the
sensor cell, the whole bed, S, the share within 30 degrees of horizontal, the joints' mean bend, the
worst overlap and the wall time (mean ± 95% half-width over the seeds at rest, t distribution).
Then the factor that meets the paper's value in each cell (linear in log10 of the factor between
the measured ones), one factor for all six cells (least squares over the cells), each with a
bootstrap interval over the seeds, and the readings of Appendix A that would give a factor:

    python benchmarks/joint_stiffness.py runs/out/joint_stiffness runs/results/table4 \
        --report runs/results/joint_stiffness.md

(the sweep directory may be the kept runs/results/joint_stiffness). Seeded: the same files give
the same report.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

CELLS = [(10, 3), (10, 5), (20, 3), (20, 5), (30, 3), (30, 5)]
FACTORS = [1.0, 0.3, 0.1, 0.03]
PAPER = {(10, 3): 0.525, (20, 3): 0.361, (30, 3): 0.310, (10, 5): 0.496, (20, 5): 0.398, (30, 5): 0.261}
RIGID_S = {}  # filled from Table 1's kept runs when given
MEASURES = ["vf_sensor", "vf_bed", "s2", "share_within_30_deg", "joint_bend_mean_deg", "max_overlap_over_d",
            "wall_time_total_s"]
TOLERANCE = 0.03
#: readings of Appendix A that scale M = E I / L_e theta, with what each factor would be
READINGS = {
    "E and G as stated, 1% of Perspex (fibreflow's default)": lambda n: 1.0,
    "L_e read as the whole fibre's length L (per joint n_elem times softer)": lambda n: 1.0 / n,
    "E and G 0.1% of Perspex (a factor of ten)": lambda n: 0.1,
    "I and J with the radius for the diameter (d^4 -> d^4/16)": lambda n: 1.0 / 16.0,
}


NOT_AT_REST: list = []  # (run name, summary) of runs that reached max_time still moving


STATIC_WINDOW_S, STATIC_CHANGE = 5.0, 0.005  # a bed whose sensor cell moved less than this over the last 5 s


def last_change(rundir: Path) -> float:
    """How much the sensor cell changed over the last STATIC_WINDOW_S of the run's dump series
    (results.h5), or nan without it."""
    try:
        import h5py

        with h5py.File(rundir / "results.h5", "r") as h5:
            t, vf = h5["series/time"][()], h5["series/vf_sensor"][()]
    except (OSError, KeyError):
        return math.nan
    late = vf[t >= t[-1] - STATIC_WINDOW_S]
    return float(late.max() - late.min()) if len(late) > 1 else math.nan


def _summaries(d: Path) -> list[dict]:
    """The runs at rest; and those that reached max_time still moving but whose sensor cell had
    stopped changing (less than STATIC_CHANGE over the last STATIC_WINDOW_S): a few fibres ringing
    over a bed whose packing is set. Those are counted too, and listed (NOT_AT_REST)."""
    out = []
    for s in sorted(d.glob("*/summary.json")):
        j = json.loads(s.read_text())
        if j.get("status") == "settled" and "vf_sensor" in j:
            out.append(j)
        elif j.get("status") == "max_time" and "vf_sensor" in j:
            change = last_change(s.parent)
            NOT_AT_REST.append((s.parent.name, j, change))
            if change < STATIC_CHANGE:
                out.append({**j, "_not_at_rest": True})
    return out


TABLE4 = "table4"  # factor 1 as Table 4's own runs made it, on the code of their day


def runs(sweep: Path, table4: Path) -> dict:
    """{(lambda, n, factor): [summary, ...]} of the runs at rest; Table 4's own reference-engine runs
    under the factor TABLE4. Factor 1 is this sweep's own runs at Appendix A's E and G when it has
    them (the code it ran on), else Table 4's."""
    got: dict = {}
    for src, found in (("sweep", _summaries(sweep)), (TABLE4, [s for s in _summaries(table4) if s.get("engine") == "reference"])):
        for j in found:
            f = j["resolved_scene"]["fibre"]
            if f["model"] != "flexible" or f["n_elem"] == 1:
                continue
            factor = TABLE4 if src == TABLE4 else round(f["young_modulus"] / 2.8e7, 4)
            got.setdefault((int(f["aspect_ratio"]), f["n_elem"], factor), []).append(j)
    for c in CELLS:
        if not got.get((*c, 1.0)) and got.get((*c, TABLE4)):
            got[(*c, 1.0)] = got[(*c, TABLE4)]
            got.setdefault("factor1_from_table4", []).append(c)
    return got


def mean_ci(v) -> tuple[float, float]:
    v = np.asarray([x for x in v if x is not None and math.isfinite(x)], float)
    if len(v) == 0:
        return math.nan, math.nan
    if len(v) == 1:
        return float(v[0]), math.nan
    return float(v.mean()), float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))


def fmt(m, h, digits=3) -> str:
    if not math.isfinite(m):
        return "-"
    return f"{m:.{digits}f}" + (f" ± {h:.{digits}f}" if math.isfinite(h) else "")


def interpolate(means: dict, target: float) -> float:
    """The factor (measured ones: keys) at which the mean meets ``target``, linear in log10 of the
    factor between neighbouring factors; nan when no two neighbours bracket it."""
    fs = sorted(means, reverse=True)
    for a, b in zip(fs, fs[1:]):
        ma, mb = means[a], means[b]
        if math.isfinite(ma) and math.isfinite(mb) and (ma - target) * (mb - target) <= 0 and ma != mb:
            t = (target - ma) / (mb - ma)
            return 10 ** (math.log10(a) + t * (math.log10(b) - math.log10(a)))
    return math.nan


def curve(means: dict, f: float) -> float:
    """The cell's mean at factor f, linear in log10 f between the measured factors; nan outside
    them (no extrapolation)."""
    fs = sorted(means)
    x = np.log10(fs)
    y = np.array([means[k] for k in fs])
    ok = np.isfinite(y)
    if ok.sum() < 2 or not x[ok].min() - 1e-12 <= math.log10(f) <= x[ok].max() + 1e-12:
        return math.nan
    return float(np.interp(math.log10(f), x[ok], y[ok]))


GRID = np.logspace(math.log10(0.03), 0.0, 301)


def common_factor(means_by_cell: dict) -> tuple[float, float]:
    """One factor for every cell: the least-squares fit of the cells' means to the paper's."""
    # the cells measured over the whole range of factors (no cell's curve is extrapolated)
    cells = [c for c, m in means_by_cell.items() if all(math.isfinite(m.get(f, math.nan)) for f in FACTORS)]
    if not cells:
        return math.nan, math.nan
    sse = [sum((curve(means_by_cell[c], f) - PAPER[c]) ** 2 for c in cells) for f in GRID]
    i = int(np.argmin(sse))
    return float(GRID[i]), float(sse[i])


def scatter(got: dict) -> dict:
    """Each cell's run-to-run standard deviation of the sensor cell: Table 4's own seeds at factor 1
    (5 of them), the best estimate of the scatter of one run of that cell."""
    return {c: float(np.std([s["vf_sensor"] for s in got.get((*c, TABLE4), [])], ddof=1))
            if len(got.get((*c, TABLE4), [])) > 1 else math.nan for c in CELLS}


def bootstrap(got: dict, draws: int = 2000, seed: int = 33) -> dict:
    """The per-cell and common factors when each (cell, factor)'s mean of n seeds is drawn from a
    normal distribution about it of the cell's run-to-run scatter over the root of n (``scatter``):
    a parametric bootstrap, as most factors have a single seed so far; their 2.5 and 97.5
    percentiles."""
    rng = np.random.default_rng(seed)
    sd = scatter(got)
    per = {c: [] for c in CELLS}
    common = []
    for _ in range(draws):
        mb = {}
        for c in CELLS:
            m = {}
            for f in FACTORS:
                v = [s["vf_sensor"] for s in got.get((*c, f), [])]
                m[f] = float(rng.normal(np.mean(v), sd[c] / math.sqrt(len(v)))) if v else math.nan
            mb[c] = m
            per[c].append(interpolate(m, PAPER[c]))
        common.append(common_factor(mb)[0])

    def ci(x):
        x = np.asarray(x, float)
        share = float(np.mean(np.isfinite(x)))
        x = x[np.isfinite(x)]
        return (float(np.percentile(x, 2.5)), float(np.percentile(x, 97.5)), share) if len(x) else (math.nan, math.nan, 0.0)

    return {"per": {c: ci(v) for c, v in per.items()}, "common": ci(common)}


def report(got: dict) -> str:
    lines = ["# The flexible packing gap against the joints' stiffness (issue 33)", "",
             "Generated by `python benchmarks/joint_stiffness.py runs/out/joint_stiffness runs/results/table4 "
             "--report runs/results/joint_stiffness.md` from the runs of `runs/sweeps/joint_stiffness.toml` "
             "(reference engine; Table 4's fibres, vessels and counts; the default fill; the paper's step and "
             "4π limit) with E and G of Appendix A scaled together by the factor, and Table 4's own "
             "reference-engine runs for factor 1 (`runs/results/table4`, 5 seeds). Each value: the mean over the "
             "seeds at rest ± the 95% half-width (t distribution), (n) the seeds.", ""]
    means = {c: {f: mean_ci([s["vf_sensor"] for s in got.get((*c, f), [])])[0] for f in FACTORS} for c in CELLS}
    head = ("| cell | paper | Table 4's runs (x1, earlier code) | " + " | ".join(f"E, G x{f:g}" for f in FACTORS)
            + " |")
    lines += ["## Sensor cell", "", head, "|---|---|---|" + "---|" * len(FACTORS)]
    for c in CELLS:
        row = [f"λ {c[0]}, n_elem {c[1]}", f"{PAPER[c]:.3f}"]
        for f in [TABLE4] + FACTORS:
            v = [s["vf_sensor"] for s in got.get((*c, f), [])]
            star = "*" if f == 1.0 and c in got.get("factor1_from_table4", []) else ""
            star += "†" if any(s.get("_not_at_rest") for s in got.get((*c, f), [])) else ""
            row.append(f"{fmt(*mean_ci(v))} ({len(v)}){star}" if v else "-")
        lines.append("| " + " | ".join(row) + " |")
    if got.get("factor1_from_table4"):
        lines += ["", "\\* not run on this code yet: Table 4's own runs stand in for factor 1."]
    if NOT_AT_REST:
        lines += ["", f"† counts a run that reached max_time with a few fibres still moving but its sensor cell "
                  f"changing by less than {STATIC_CHANGE} over its last {STATIC_WINDOW_S:g} s (listed below)."]
    for name, key, digits in (("Whole bed", "vf_bed", 3), ("Order parameter S (−0.5 all horizontal)", "s2", 2),
                              ("Share of fibres within 30° of horizontal", "share_within_30_deg", 2),
                              ("Mean joint bend at rest (degrees)", "joint_bend_mean_deg", 1),
                              ("Worst overlap (d)", "max_overlap_over_d", 3),
                              ("Wall time to rest, one core (s)", "wall_time_total_s", 0)):
        lines += ["", f"## {name}", "", "| cell | " + " | ".join(f"x{f:g}" for f in FACTORS) + " |",
                  "|---|" + "---|" * len(FACTORS)]
        for c in CELLS:
            row = [f"λ {c[0]}, n_elem {c[1]}"]
            for f in FACTORS:
                v = [s.get(key) for s in got.get((*c, f), [])]
                v = [x for x in v if isinstance(x, (int, float))]
                row.append(fmt(*mean_ci(v), digits) if v else "-")
            lines.append("| " + " | ".join(row) + " |")
    boot = bootstrap(got)
    lines += ["", "## The factor that meets the paper", "",
              "Per cell: where the sensor cell's mean meets the paper's value, linear in log10 of the factor "
              "between the measured factors (none: the paper's value lies outside what they give). Its interval: "
              "2000 draws of every (cell, factor) mean about its value with the cell's run-to-run standard deviation "
              "(Table 4's 5 seeds) over the root of its seeds, the 2.5 and 97.5 percentiles of the draws that meet "
              "the paper, and the share of draws that do.", "", "| cell | paper | factor | 95% (bootstrap) | draws that meet it |", "|---|---|---|---|---|"]
    for c in CELLS:
        f = interpolate(means[c], PAPER[c])
        lo, hi, share = boot["per"][c]
        lines.append(f"| λ {c[0]}, n_elem {c[1]} | {PAPER[c]:.3f} | {f:.3g} | {lo:.3g} - {hi:.3g} | {share:.0%} |"
                     if math.isfinite(f) else f"| λ {c[0]}, n_elem {c[1]} | {PAPER[c]:.3f} | none | - | {share:.0%} |")
    fc, sse = common_factor(means)
    lo, hi, _ = boot["common"]
    fitted = [c for c in CELLS if all(math.isfinite(means[c].get(f, math.nan)) for f in FACTORS)]
    lines += ["", f"One factor for the {len(fitted)} cells measured at every factor (least squares over them): "
              f"**{fc:.3g}** (95%: {lo:.3g} - {hi:.3g}), root-mean-square residual "
              f"{math.sqrt(sse / max(1, len(fitted))):.3f}.", "",
              "| cell | paper | at the common factor | residual | within ±0.03 |", "|---|---|---|---|---|"]
    for c in CELLS:
        m = curve(means[c], fc)
        lines.append(f"| λ {c[0]}, n_elem {c[1]} | {PAPER[c]:.3f} | {m:.3f} | {m - PAPER[c]:+.3f} | "
                     f"{'yes' if abs(m - PAPER[c]) <= TOLERANCE else 'no'} |")
    if NOT_AT_REST:
        lines += ["", "## Runs that reached max_time still moving", "",
                  f"Counted (†) when their sensor cell changed by less than {STATIC_CHANGE} over the last "
                  f"{STATIC_WINDOW_S:g} s of their dump series; else left out.", "",
                  "| run | simulated (s) | sensor cell | its change over the last 5 s | whole bed | S | mean joint bend (deg) | counted |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, j, change in sorted(NOT_AT_REST, key=lambda x: x[0]):
            lines.append(f"| {name} | {j['simulated_time']:.1f} | {j['vf_sensor']:.3f} | {change:.4f} | {j['vf_bed']:.3f} | "
                         f"{j['s2']:+.2f} | {j.get('joint_bend_mean_deg') or float('nan'):.1f} | "
                         f"{'yes' if change < STATIC_CHANGE else 'no'} |")
    lines += ["", "## Readings of Appendix A", "",
              "The factor each reading of M = E·I/L_e·θ and T = G·J/L_e·θ gives, and the cells it brings within "
              "±0.03 of the paper (interpolated as above):", "", "| reading | factor (n_elem 3 / 5) | cells within ±0.03 | "
              "root-mean-square residual |", "|---|---|---|---|"]
    for name, rule in READINGS.items():
        res = [curve(means[c], rule(c[1])) - PAPER[c] for c in CELLS]
        ok = sum(abs(r) <= TOLERANCE for r in res if math.isfinite(r))
        rms = math.sqrt(np.nanmean(np.square(res)))
        lines.append(f"| {name} | {rule(3):.3g} / {rule(5):.3g} | {ok} of 6 | {rms:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sweep", type=Path, help="the joint_stiffness sweep directory (runs/out/joint_stiffness)")
    p.add_argument("table4", type=Path, help="Table 4's kept study, factor 1 (runs/results/table4)")
    p.add_argument("--report", type=Path, help="write the report here (default: print it)")
    a = p.parse_args(argv)
    text = report(runs(a.sweep, a.table4))
    if a.report:
        a.report.write_text(text)
        print(f"wrote {a.report}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
