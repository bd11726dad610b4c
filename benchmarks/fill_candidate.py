"""Table 4's twelve cells on the fill closest to the paper (issue 33): the report of
`runs/sweeps/fill_candidate.toml` (fibres in every direction let go 2 m above the bed) beside the
default stream's own runs (Table 1's and Table 4's reference-engine rows) and the paper.

Per cell: the paper's sensor cell, the default stream's (5 seeds), the candidate's, its distance
from the paper and whether it is within ±0.03 or twice its 95% half-width (the issue's rule), S and
the share within 30 degrees of horizontal; then the counts the issue asks for (cells within, flexible
S above rigid S per aspect ratio, rigid beds flat). A run of `fill_energy.toml` whose scene is the
candidate's own (the base case and the rigid lambda 20 cell at "every 10 L") stands in for it when
given with --extra (its resolved scene is checked equal, name and label aside):

    python benchmarks/fill_candidate.py runs/out/fill_candidate --extra runs/results/fill_energy \
        --tables runs/results --report runs/results/fill_candidate.md
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import re
from pathlib import Path

import numpy as np
from scipy import stats

CELLS = [(m, lam) for lam in (10, 20, 30) for m in ("rigid", "n1", "n3", "n5")]
TOLERANCE = 0.03
# the default stream's rows (reference engine, 5 seeds): Table 1 for rigid, Table 4 for flexible
DEFAULT_ROWS = {("rigid", 10): ("table1_rigid", "aspect_ratio10_diameter0.21_count500"),
                ("rigid", 20): ("table1_rigid", "aspect_ratio20_diameter0.41_count700"),
                ("rigid", 30): ("table1_rigid", "aspect_ratio30_diameter0.61_count700")}
for _lam, (_d, _n) in {10: (0.21, 400), 20: (0.41, 1000), 30: (0.61, 1200)}.items():
    for _e in (1, 3, 5):
        DEFAULT_ROWS[(f"n{_e}", _lam)] = ("table4", f"aspect_ratio{_lam}_diameter{_d}_count{_n}_n_elem{_e}")


def paper() -> dict:
    from fibreflow.studies.compare import paper_rows

    out = {}
    for r in paper_rows():
        if r["table"] == "table4" and r["measure"] == "sensor_cell":
            key = ("rigid" if r["model"] == "rigid" else f"n{r['n_elem']}", int(float(r["aspect_ratio"])))
            out[key] = float(r["vf"])
    return out


def defaults(tables: Path) -> dict:
    out = {}
    for cell, (table, case) in DEFAULT_ROWS.items():
        with open(tables / table / "cases.csv") as fh:
            row = next(r for r in csv.DictReader(fh) if r["case"] == case and r["engine"] == "reference")
        out[cell] = {k: float(row[k]) for k in ("vf_sensor", "vf_sensor_ci95", "s2", "share_within_30_deg")}
    return out


def default_runs(tables: Path) -> dict:
    """{cell: [summary, ...]} of the default stream's reference-engine runs at rest."""
    out = {}
    for cell, (table, case) in DEFAULT_ROWS.items():
        got = [json.loads(p.read_text()) for p in sorted((tables / table).glob(f"{case}_reference_s*/summary.json"))]
        out[cell] = [g for g in got if g.get("status") == "settled"]
    return out


def cost_lines(rs: dict, dr: dict) -> list[str]:
    """What the tall drop costs: steps to rest and the worst overlap, per cell, against the default
    stream's runs (steps, not seconds: the runs shared this machine with others, in different sittings)."""
    lines = ["", "## What it costs", "",
             "Steps to rest (median over the seeds at rest) and the worst overlap over any run of the cell; "
             "steps, not seconds, since the runs timed here shared the machine in different sittings. The "
             "candidate's step is the automatic one at x20 the stiffness (about 1.2-1.5e-5 s against the "
             "paper's 4.1e-5 s).", "",
             "| cell | steps, default stream | steps, candidate | ratio | worst overlap / d, default | candidate |",
             "|---|---|---|---|---|---|"]
    ratios = []
    for cell in CELLS:
        a, b = dr.get(cell, []), rs.get(cell, [])
        if not (a and b):
            continue
        sa, sb = float(np.median([g["steps"] for g in a])), float(np.median([g["steps"] for g in b]))
        ratios.append(sb / sa)
        m, lam = cell
        name = f"{'rigid' if m == 'rigid' else m[1] + (' element' if m == 'n1' else ' elements')} λ {lam}"
        lines.append(f"| {name} | {sa:,.0f} | {sb:,.0f} | {sb / sa:.1f}x | "
                     f"{max(g['max_overlap_over_d'] for g in a):.3f} | {max(g['max_overlap_over_d'] for g in b):.3f} |")
    if ratios:
        lines += ["", f"Median ratio over the cells: **{np.median(ratios):.1f}x the steps** "
                  f"({min(ratios):.1f}-{max(ratios):.1f}x)."]
    return lines


def lammps_lines(rs: dict, lammps: Path) -> list[str]:
    """The same cells on the LAMMPS chain (fill_candidate_lammps.toml), beside the reference
    engine's runs of the same seeds: the paired difference per seed, its mean and 95% half-width."""
    got: dict = {}
    for p in sorted(lammps.glob("*/summary.json")):
        m = re.fullmatch(r"(rigid|n\d)-l(\d+)_s(\d+)", p.parent.name)
        j = json.loads(p.read_text())
        if m and j.get("status") == "settled" and "vf_sensor" in j:
            got.setdefault((m.group(1), int(m.group(2))), {})[int(m.group(3))] = j
    lines = ["", "## The same fill on the LAMMPS chain", "",
             f"`runs/sweeps/fill_candidate_lammps.toml` (`{lammps}`): the λ 10 cells on the sphere chain, the same "
             "scenes but the engine. Paired: LAMMPS minus the reference engine on the same seed; mean ± 95% "
             "half-width over the pairs (none with one pair).", "",
             "| cell | seeds | LAMMPS sensor cell | reference, same seeds | LAMMPS − reference | S LAMMPS | S reference | "
             "worst overlap / d | steps LAMMPS / reference |", "|---|---|---|---|---|---|---|---|---|"]
    for cell in CELLS:
        if cell not in got:
            continue
        ref = {g["resolved_scene"]["seed"]: g for g in rs.get(cell, [])}
        seeds = sorted(set(got[cell]) & set(ref))
        if not seeds:
            continue
        lv = [got[cell][k]["vf_sensor"] for k in seeds]
        rv = [ref[k]["vf_sensor"] for k in seeds]
        dm, dh = mean_ci([a - b for a, b in zip(lv, rv)])
        (lm, lh), (rm, rh) = mean_ci(lv), mean_ci(rv)

        def pm(x, h):
            return f"{x:.3f}" + (f" ± {h:.3f}" if math.isfinite(h) else "")
        m, lam = cell
        name = f"{'rigid' if m == 'rigid' else m[1] + (' element' if m == 'n1' else ' elements')} λ {lam}"
        steps = np.median([got[cell][k]["steps"] / ref[k]["steps"] for k in seeds])
        lines.append(f"| {name} | {len(seeds)} | {pm(lm, lh)} | {pm(rm, rh)} | {dm:+.3f}"
                     + (f" ± {dh:.3f}" if math.isfinite(dh) else "") + f" | "
                     f"{np.mean([got[cell][k]['s2'] for k in seeds]):.2f} | {np.mean([ref[k]['s2'] for k in seeds]):.2f} | "
                     f"{max(got[cell][k]['max_overlap_over_d'] for k in seeds):.3f} | {steps:.2f} |")
    return lines


def _scene(s: dict) -> dict:
    sc = json.loads(json.dumps(s.get("resolved_scene", {})))
    sc.pop("name", None)
    return sc


def runs(d: Path, extra: Path | None) -> dict:
    """{cell: [summary, ...]} of the runs at rest; with ``extra``, fill_energy's "every 10 L" runs
    whose scene equals the candidate's for that cell and seed."""
    out: dict = {}
    mine = {}
    for s in sorted(d.glob("*/summary.json")):
        m = re.fullmatch(r"(rigid|n\d)-l(\d+)_s(\d+)", s.parent.name)
        if not m:
            continue
        j = json.loads(s.read_text())
        mine[(m.group(1), int(m.group(2)), int(m.group(3)))] = j
    if extra:
        plan = _planned(d)
        for model, cell in (("flex", ("n3", 20)), ("rigid", ("rigid", 20))):
            for s in sorted(extra.glob(f"{model}-every-10-L_s*/summary.json")):
                seed = int(s.parent.name.rsplit("_s", 1)[1])
                j = json.loads(s.read_text())
                key = (*cell, seed)
                if key not in mine and key in plan and _scene(j) == plan[key]:
                    mine[key] = {**j, "_from": str(s.parent)}
    for (m, lam, seed), j in mine.items():
        if j.get("status") == "settled" and "vf_sensor" in j:
            out.setdefault((m, lam), []).append(j)
    return out


def _planned(d: Path) -> dict:
    """{(cell, seed): resolved scene without its name} of the candidate sweep's runs."""
    from fibreflow.studies.sweep import load_sweep

    sw = load_sweep(d / "sweep.toml")
    out = {}
    for r in sw.runs:
        m = re.fullmatch(r"(rigid|n\d) l(\d+)", r.case)
        if m:
            out[(m.group(1), int(m.group(2)), r.scene.data[""]["seed"])] = _scene({"resolved_scene": r.scene.to_dict()})
    return out


def mean_ci(x: list[float]) -> tuple[float, float]:
    x = np.asarray(x, float)
    if len(x) < 2:
        return (float(x[0]) if len(x) else math.nan), math.nan
    return float(x.mean()), float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


def report(d: Path, tables: Path, extra: Path | None, lammps: Path | None = None) -> str:
    pp, df, rs = paper(), defaults(tables), runs(d, extra)
    lines = ["# Table 4's twelve cells on the fill closest to the paper (issue 33)", "",
             f"Generated by `python benchmarks/fill_candidate.py {d}" + (f" --extra {extra}" if extra else "") +
             f" --tables {tables}" + (f" --lammps {lammps}" if lammps else "") + " --report ...` from `runs/sweeps/fill_candidate.toml` (reference engine: fibres in "
             "every direction let go 2 m above the bed under them, about 6.3 m/s at impact, contact stiffness x20, "
             "the automatic step) beside the default stream (the same cells' reference rows of Table 1 and Table 4, "
             "5 seeds) and the paper. Mean ± 95% half-width over the seeds at rest (none with one seed). Within: "
             f"|candidate − paper| ≤ {TOLERANCE} or twice its half-width.", "",
             "| cell | paper | default stream | candidate | seeds | − paper | within | S default | S candidate | within 30° |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    within = within_band = 0
    measured = 0
    s_of: dict = {}
    flat_rigid = []
    by_interval: list[int] = []
    for cell in CELLS:
        m, lam = cell
        name = f"{'rigid' if m == 'rigid' else m[1] + (' element' if m == 'n1' else ' elements')} λ {lam}"
        base = df[cell]
        got = rs.get(cell, [])
        if not got:
            lines.append(f"| {name} | {pp[cell]:.3f} | {base['vf_sensor']:.3f} ± {base['vf_sensor_ci95']:.3f} | "
                         f"not run yet | 0 | | | {base['s2']:.2f} | | |")
            continue
        measured += 1
        vf, h = mean_ci([g["vf_sensor"] for g in got])
        s2, _ = mean_ci([g["s2"] for g in got])
        share, _ = mean_ci([g["share_within_30_deg"] for g in got])
        dev = vf - pp[cell]
        close = abs(dev) <= TOLERANCE
        ok = close or (math.isfinite(h) and abs(dev) <= 2 * h)
        if ok and not close:
            by_interval.append(len(got))
        within += ok
        within_band += close
        s_of[cell] = s2
        if m == "rigid":
            flat_rigid.append((lam, s2, share))
        hs = f" ± {h:.3f}" if math.isfinite(h) else ""
        lines.append(f"| {name} | {pp[cell]:.3f} | {base['vf_sensor']:.3f} ± {base['vf_sensor_ci95']:.3f} | "
                     f"{vf:.3f}{hs} | {len(got)} | {dev:+.3f} | {'yes' if close else ('by its interval' if ok else 'no')} | {base['s2']:.2f} | "
                     f"{s2:.2f} | {share:.2f} |")
    # the cells within only by their interval, and how wide an interval of so few seeds is
    rest = ""
    if by_interval:
        ts = ", ".join(f"{n} seeds t = {stats.t.ppf(0.975, n - 1):.1f}" for n in sorted(set(by_interval)))
        rest = f", {len(by_interval)} more only by their interval, which with few seeds is wide ({ts})"
    lines += ["", f"**{within} of the {measured} cells measured are within** (the issue asks for at least 10 of 12; "
              f"{12 - measured} not run yet): **{within_band} within {TOLERANCE}** of the paper{rest}. The default "
              f"stream's own: {sum(abs(df[c]['vf_sensor'] - pp[c]) <= TOLERANCE for c in CELLS)} of 12 within "
              f"{TOLERANCE}.", ""]
    for lam in (10, 20, 30):
        if ("rigid", lam) in s_of:
            flex = [f"{m} {s_of[(m, lam)] - s_of[('rigid', lam)]:+.2f}" for m in ("n3", "n5") if (m, lam) in s_of]
            if flex:
                lines.append(f"- λ {lam}: flexible minus rigid S: " + ", ".join(flex) + " (the paper: above 0)")
    for lam, s2, share in flat_rigid:
        lines.append(f"- rigid λ {lam}: S {s2:+.2f}, {share:.0%} within 30° of horizontal (the issue: S < 0, more than half)")
    lines += cost_lines(rs, default_runs(tables))
    if lammps:
        lines += lammps_lines(rs, lammps)
    stood_in = [g["_from"] for v in rs.values() for g in v if "_from" in g]
    if stood_in:
        lines += ["", "Runs of fill_energy.toml standing in for the candidate's own (the same resolved scene): "
                  + ", ".join(f"`{Path(p).name}`" for p in stood_in) + "."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep_dir", type=Path)
    ap.add_argument("--extra", type=Path, help="fill_energy's runs (its sweep or kept directory)")
    ap.add_argument("--tables", type=Path, default=Path("runs/results"))
    ap.add_argument("--lammps", type=Path, help="fill_candidate_lammps.toml's runs (its sweep or kept directory)")
    ap.add_argument("--report", type=Path)
    a = ap.parse_args(argv)
    text = report(a.sweep_dir, a.tables, a.extra, a.lammps)
    if a.report:
        a.report.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
