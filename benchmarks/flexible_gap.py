"""How much of Table 4's flexible gap each lever explains (issue 33): the base case (1000 fibres,
lambda 20, 3 elements; paper 0.361) and the rigid lambda 20 cell (700 fibres; paper 0.238), each
lever's rows beside the default stream's, from the kept studies under runs/results:

- fill energy: fibres in every direction let go 1, 3, 10 and 30 L above the bed (fill_energy; the
  10 L row with the candidate fill's own seeds, fill_candidate, the same scene);
- initial tilt: the same drops with fibres upright (a 5 degree cone), and the paper's column;
- joint stiffness: E and G of Appendix A times 0.3, 0.1, 0.03 on the default stream
  (joint_stiffness; its own x1 row, on today's code, is the reference there);
- what the paper leaves unstated, on the candidate fill (unstated): joint damping 0.05 and 0.3 of
  critical (the paper's 0.1), no angular-velocity limit (the paper's 4 pi), and the limit on each
  fibre's rigid rotation instead of each element's (run.omega_limit_on = "fibre").

Per row: the seeds at rest, the sensor cell, whole bed and S as mean +- 95% half-width (t), the
change from its reference row with a 95% interval (Welch with 3 seeds a side or more; else the
scatter of the cell's 5 default-stream seeds, marked *), and that change as a share of the gap between the reference
row and the paper. Rows with no run at rest yet say so.

    python benchmarks/flexible_gap.py runs/results --report runs/results/flexible_gap.md
"""
from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np
from scipy import stats

PAPER = {"flex": 0.361, "rigid": 0.238}
DEFAULT = {"flex": ("table4", ["aspect_ratio20_diameter0.41_count1000_n_elem3"]),
           "rigid": ("table1_rigid", ["aspect_ratio20_diameter0.41_count700"])}
CANDIDATE = {"flex": [("fill_energy", "flex every 10 L"), ("fill_candidate", "n3 l20")],
             "rigid": [("fill_energy", "rigid every 10 L"), ("fill_candidate", "rigid l20")]}
# (lever, row label, [(study, case), ...] pooled, reference: "default", "joints x1" or "candidate")
LEVERS = {
    "flex": [
        ("fill energy", "every direction, 1 L (2.1 m/s at impact)", [("fill_energy", "flex every 1 L")], "default"),
        ("fill energy", "every direction, 3 L (3.5 m/s)", [("fill_energy", "flex every 3 L")], "default"),
        ("fill energy", "every direction, 2 m = 10 L (6.3 m/s): the candidate fill", CANDIDATE["flex"], "default"),
        ("fill energy", "every direction, 30 L (10.9 m/s)", [("fill_energy", "flex every 30 L")], "default"),
        ("initial tilt", "upright, 1 L", [("fill_energy", "flex upright 1 L")], "default"),
        ("initial tilt", "upright, 3 L", [("fill_energy", "flex upright 3 L")], "default"),
        ("initial tilt", "upright, 10 L", [("fill_energy", "flex upright 10 L")], "default"),
        ("initial tilt", "the paper's column, literally", [("fill_energy", "flex column")], "default"),
        ("joint stiffness", "E, G x0.3 (default fill)", [("joint_stiffness", "l20_n3_E0.3")], "joints x1"),
        ("joint stiffness", "E, G x0.1", [("joint_stiffness", "l20_n3_E0.1")], "joints x1"),
        ("joint stiffness", "E, G x0.03", [("joint_stiffness", "l20_n3_E0.03")], "joints x1"),
        ("unstated", "joint damping 0.05 of critical (candidate fill)", [("unstated", "joint damping 0.05")],
         "candidate"),
        ("unstated", "joint damping 0.3 of critical", [("unstated", "joint damping 0.3")], "candidate"),
        ("unstated", "no angular-velocity limit", [("unstated", "no omega limit")], "candidate"),
        ("unstated", "the limit on each fibre's rigid rotation, not each element's",
         [("unstated", "omega limit per fibre")], "candidate"),
    ],
    "rigid": [
        ("fill energy", "every direction, 1 L", [("fill_energy", "rigid every 1 L")], "default"),
        ("fill energy", "every direction, 3 L", [("fill_energy", "rigid every 3 L")], "default"),
        ("fill energy", "every direction, 2 m = 10 L: the candidate fill", CANDIDATE["rigid"], "default"),
        ("initial tilt", "upright, 1 L", [("fill_energy", "rigid upright 1 L")], "default"),
        ("initial tilt", "upright, 3 L", [("fill_energy", "rigid upright 3 L")], "default"),
        ("initial tilt", "the paper's column, literally", [("fill_energy", "rigid column")], "default"),
    ],
}
MEASURES = ("vf_sensor", "vf_bed", "s2", "share_within_30_deg")
# the same fill for both models: the paper's orientation finding is flexible S above rigid S
SAME_FILL = [("the default stream", [(DEFAULT["flex"][0], DEFAULT["flex"][1][0])],
              [(DEFAULT["rigid"][0], DEFAULT["rigid"][1][0])]),
             ("every direction, 1 L", [("fill_energy", "flex every 1 L")], [("fill_energy", "rigid every 1 L")]),
             ("every direction, 3 L", [("fill_energy", "flex every 3 L")], [("fill_energy", "rigid every 3 L")]),
             ("the candidate fill", CANDIDATE["flex"], CANDIDATE["rigid"]),
             ("upright, 1 L", [("fill_energy", "flex upright 1 L")], [("fill_energy", "rigid upright 1 L")]),
             ("upright, 3 L", [("fill_energy", "flex upright 3 L")], [("fill_energy", "rigid upright 3 L")]),
             ("the paper's column", [("fill_energy", "flex column")], [("fill_energy", "rigid column")])]


def runs(results: Path, study: str, case: str, engine: str = "reference") -> list[dict]:
    """The kept runs of a case at rest (settled), one dict of MEASURES each."""
    path = results / study / "runs.csv"
    if not path.exists():
        return []
    with open(path) as fh:
        rows = [r for r in csv.DictReader(fh) if r["case"] == case and r["engine"] == engine]
    return [{"seed": int(r["seed"]), **{k: float(r[k]) for k in MEASURES}} for r in rows
            if r.get("status") == "settled" and r.get("vf_sensor")]


def pooled(results: Path, sources) -> list[dict]:
    """The runs of several studies' cases of one scene, each seed once (the first source's: the
    candidate sweep's seed 1 and fill_energy's "every 10 L" seed 1 are the same run)."""
    out, seen = [], set()
    for study, case in sources:
        for r in runs(results, study, case):
            if r["seed"] not in seen:
                seen.add(r["seed"])
                out.append(r)
    return out


def half(values) -> float:
    n = len(values)
    return float(stats.t.ppf(0.975, n - 1) * np.std(values, ddof=1) / math.sqrt(n)) if n > 1 else math.nan


def change(a: list, b: list, scatter: list) -> tuple[float, float, bool]:
    """(mean(a) - mean(b), its 95% half-width, whether the scatter was borrowed): Welch's interval
    when both sides have 3 seeds or more; else the standard deviation of ``scatter`` (the cell's
    default-stream seeds, the best-known run-to-run scatter) for both, t with its n - 1."""
    d = float(np.mean(a) - np.mean(b))
    if len(a) > 2 and len(b) > 2:
        va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
        df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1)) if va + vb > 0 else 1.0
        return d, float(stats.t.ppf(0.975, df) * math.sqrt(va + vb)), False
    if len(scatter) < 2:
        return d, math.nan, True
    sd = float(np.std(scatter, ddof=1))
    return d, float(stats.t.ppf(0.975, len(scatter) - 1) * sd * math.sqrt(1 / len(a) + 1 / len(b))), True


def fmt(values, key, digits=3) -> str:
    v = [r[key] for r in values]
    h = half(v)
    return f"{np.mean(v):.{digits}f}" + ("" if math.isnan(h) else f" ± {h:.{digits}f}")


def table(results: Path, model: str) -> list[str]:
    ref_rows = {"default": runs(results, DEFAULT[model][0], DEFAULT[model][1][0]),
                "joints x1": runs(results, "joint_stiffness", "l20_n3_E1"),
                "candidate": pooled(results, CANDIDATE[model])}
    names = {"default": "the default stream", "joints x1": "joints x1 (today's code)", "candidate": "the candidate fill"}
    lines = ["| lever | row | seeds | sensor cell | whole bed | S | within 30° | change from | change ± 95% | "
             "share of the gap |", "|---|---|---|---|---|---|---|---|---|---|"]
    for key in ("default", "joints x1", "candidate") if model == "flex" else ("default", "candidate"):
        r = ref_rows[key]
        if r:
            lines.append(f"| reference | {names[key]} | {len(r)} | {fmt(r, 'vf_sensor')} | {fmt(r, 'vf_bed')} | "
                         f"{fmt(r, 's2', 2)} | {fmt(r, 'share_within_30_deg', 2)} | | | gap to the paper "
                         f"{PAPER[model] - np.mean([x['vf_sensor'] for x in r]):+.3f} |")
    for lever, label, sources, ref in LEVERS[model]:
        rows, base = pooled(results, sources), ref_rows[ref]
        if not rows:
            lines.append(f"| {lever} | {label} | 0 | not run yet | | | | | | |")
            continue
        line = (f"| {lever} | {label} | {len(rows)} | {fmt(rows, 'vf_sensor')} | {fmt(rows, 'vf_bed')} | "
                f"{fmt(rows, 's2', 2)} | {fmt(rows, 'share_within_30_deg', 2)} | {names[ref]} |")
        if base:
            d, h, borrowed = change([x["vf_sensor"] for x in rows], [x["vf_sensor"] for x in base],
                                    [x["vf_sensor"] for x in ref_rows["default"]])
            gap = PAPER[model] - float(np.mean([x["vf_sensor"] for x in base]))
            hw = "" if math.isnan(h) else f" ± {h:.3f}" + ("*" if borrowed else "")
            line += f" {d:+.3f}{hw} | {d / gap:.0%} |" if abs(gap) > 1e-9 else f" {d:+.3f}{hw} | |"
        else:
            line += " | |"
        lines.append(line)
    return lines


def orientation(results: Path) -> list[str]:
    """Flexible minus rigid at the same fill: S (the paper: above 0) and the sensor cell (the paper:
    +0.123), each with its interval as in ``change``."""
    scatter = {m: np.array([x["s2"] for x in runs(results, DEFAULT[m][0], DEFAULT[m][1][0])]) for m in ("flex", "rigid")}
    # the two cells' scatter pooled: each one's seeds about its own mean
    pooled_s = list(scatter["flex"] - scatter["flex"].mean()) + list(scatter["rigid"] - scatter["rigid"].mean())
    vscatter = [x["vf_sensor"] for x in runs(results, DEFAULT["flex"][0], DEFAULT["flex"][1][0])]
    lines = ["| fill | seeds flexible / rigid | S flexible | S rigid | flexible − rigid S ± 95% | "
             "flexible − rigid sensor cell ± 95% |", "|---|---|---|---|---|---|"]
    for label, flex_src, rigid_src in SAME_FILL:
        f, r = pooled(results, flex_src), pooled(results, rigid_src)
        if not f or not r:
            lines.append(f"| {label} | {len(f)} / {len(r)} | not run yet | | | |")
            continue
        ds, hs, bs = change([x["s2"] for x in f], [x["s2"] for x in r], pooled_s)
        dv, hv, bv = change([x["vf_sensor"] for x in f], [x["vf_sensor"] for x in r], vscatter)
        star = lambda b: "*" if b else ""  # noqa: E731
        lines.append(f"| {label} | {len(f)} / {len(r)} | {fmt(f, 's2', 2)} | {fmt(r, 's2', 2)} | "
                     f"{ds:+.2f} ± {hs:.2f}{star(bs)} | {dv:+.3f} ± {hv:.3f}{star(bv)} |")
    return lines


def report(results: Path) -> str:
    out = ["# How much of the flexible gap each lever explains (issue 33)", "",
           "Generated by `python benchmarks/flexible_gap.py runs/results --report runs/results/flexible_gap.md` "
           "from the kept studies `fill_energy`, `fill_candidate`, `joint_stiffness` and `unstated` beside "
           "Table 1's and Table 4's default-stream rows (reference engine throughout). Mean ± 95% half-width "
           "(t) over the seeds at rest; a change's interval is Welch's where both sides have 3 seeds or more, "
           "else (*) it takes the run-to-run scatter of the cell's 5 default-stream seeds for both sides. The share of the gap: the change over the "
           "reference row's distance from the paper's sensor cell. Table 4's default rows ran on earlier "
           "code than the joint-stiffness study, whose own x1 row is its reference.", "",
           f"## Base case: flexible, λ 20, 3 elements (paper {PAPER['flex']})", ""]
    out += table(results, "flex")
    out += ["", f"## Rigid λ 20 (paper {PAPER['rigid']})", ""]
    out += table(results, "rigid")
    out += ["", "## Orientation: flexible minus rigid at the same fill (the paper: flexible S above rigid S, "
            "packing +0.123)", "", "(*: the scatter of the two cells' default-stream seeds pooled, for a side "
            "with fewer than 3 seeds.)", ""]
    out += orientation(results)
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path, help="the kept studies' folder (runs/results)")
    ap.add_argument("--report", type=Path, help="write the report here (default: print it)")
    a = ap.parse_args(argv)
    text = report(a.results)
    if a.report:
        a.report.write_text(text)
        print(f"wrote {a.report}")
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
