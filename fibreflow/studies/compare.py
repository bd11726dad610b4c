"""Comparing a sweep with the paper (``fibreflow compare SWEEP_DIR``): each case beside the row of
the paper's table it reproduces (fibreflow/data/langston2015_results.csv) with the difference in
units of our 95% interval, Parkhouse-Kelly's 2 ln(lambda)/lambda, the LAMMPS chain against the
reference engine where both ran, the paper's stated trends checked as held or not, and plots in
the form of the paper's Fig. 9 (packing against aspect ratio) and Figs 10 and 16 (orientation)."""
from __future__ import annotations

import csv
import math
import statistics
from importlib.resources import files
from pathlib import Path

import numpy as np

from .. import rundir as rd
from .collect import read_histogram
from .pool import SWEEP_FILE, run_in
from .sweep import ci95_half, load_sweep

BASE = {"friction": 0.2, "initial_speed": 0.40, "stiffness_scale": 1.0}  # Tables 1 and 3
MEASURE = {"sensor_cell": "vf_sensor", "larger_cell": "vf_larger", "overall_bed": "vf_bed"}


def paper_rows() -> list[dict]:
    text = (files("fibreflow") / "data" / "langston2015_results.csv").read_text()
    return list(csv.DictReader(l for l in text.splitlines() if not l.startswith("#")))


def parkhouse_kelly(lam: float) -> float:
    """Vf = 2 ln(lambda) / lambda (Parkhouse and Kelly 1995), the paper's theory column."""
    return 2.0 * math.log(lam) / lam


def identity(scene) -> dict:
    """What of the paper's a scene reproduces: model, aspect ratio, elements and the varied key."""
    f, c, p = scene["fibre"], scene["contact"], scene["pour"]
    rigid = f["model"] == "rigid"
    varied, value = "none", None
    if c["friction"] != BASE["friction"]:
        varied, value = "friction", c["friction"]
    elif p["initial_speed"] != BASE["initial_speed"]:
        varied, value = "initial_speed", p["initial_speed"]
    elif c["stiffness_scale"] != BASE["stiffness_scale"]:
        varied, value = "stiffness", 4.7e4 * c["stiffness_scale"]
    return {"model": "rigid" if rigid else "flexible", "aspect_ratio": f["aspect_ratio"],
            "n_elem": 1 if rigid else f["n_elem"], "varied": varied, "value": value,
            "dl": scene["vessel"]["diameter"] / (f["aspect_ratio"] * f["diameter"])}


def _same(a: float | None, b: str) -> bool:
    return (a is None and not b) or (a is not None and b != "" and math.isclose(a, float(b), rel_tol=1e-3))


def matches(ident: dict, rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        if r["model"] != ident["model"] or float(r["aspect_ratio"]) != ident["aspect_ratio"]:
            continue
        if int(r["n_elem"] or 1) != ident["n_elem"] or r["varied"] != ident["varied"]:
            continue
        if ident["varied"] != "none" and not _same(ident["value"], r["value"]):
            continue
        out.append(r)
    return out


def gather(sweep_dir: Path) -> list[dict]:
    """Per case and engine: identity, the settled runs' values of each measure, orientation."""
    sweep_dir = Path(sweep_dir)
    sw = load_sweep(sweep_dir / SWEEP_FILE)
    out = []
    for case, engine in sw.case_engines:
        runs = [r for r in sw.runs if r.case == case and r.engine == engine]
        sums = [rd.read_summary(run_in(sweep_dir, r)) for r in runs]
        ok = [s for s in sums if s and s.get("status") == "settled" and "vf_sensor" in s]
        vals = {k: [s[k] for s in ok if isinstance(s.get(k), (int, float))]
                for k in ("vf_sensor", "vf_larger", "vf_bed", "s2", "share_within_30_deg", "wall_time_s")}
        out.append({"case": case, "engine": engine, "ident": identity(runs[0].scene), "runs": len(runs),
                    "ran": sum(s is not None for s in sums), "settled": len(ok), "seeds": [s["resolved_scene"]["seed"] for s in ok], "values": vals,
                    "dirs": [run_in(sweep_dir, r) for r in runs]})
    return out


def mean_ci(v: list[float]) -> tuple[float, float]:
    return (statistics.mean(v) if v else math.nan, ci95_half(v))


def fmt(v: list[float], digits: int = 3) -> str:
    m, h = mean_ci(v)
    if not math.isfinite(m):
        return "-"
    return f"{m:.{digits}f}" + (f" ± {h:.{digits}f}" if math.isfinite(h) else "")


def trends(cases: list[dict]) -> list[str]:
    """The paper's stated trends, each held, not held or not tested here, with the evidence."""
    out = []
    by = {(c["ident"]["model"], c["ident"]["n_elem"], c["ident"]["aspect_ratio"], c["ident"]["varied"],
           c["ident"]["value"], c["engine"]): c for c in cases if c["values"]["vf_sensor"]}

    def m(c, k="vf_sensor"):
        return mean_ci(c["values"][k])

    def verdict(name, ok, evidence):
        out.append(f"- {name}: **{'held' if ok else 'not held'}** ({evidence})")

    def paired(name, c_lo, c_hi, key, digits, label=""):
        """Whether c_hi's mean of ``key`` is above c_lo's beyond their 95% intervals (combined in
        quadrature): held, not held, or within the scatter (not resolved by these seeds)."""
        (a, ha), (b, hb) = m(c_lo, key), m(c_hi, key)
        h = math.hypot(ha, hb)
        if math.isfinite(h):
            word = "held" if b - a > h else "not held" if b - a < -h else "within the scatter"
            diff = f"difference {b - a:+.{digits}f} ± {h:.{digits}f}"
        else:  # a case with a single seed has no interval: nothing to judge the difference against
            word = "not judged"
            diff = (f"difference {b - a:+.{digits}f}; {len(c_hi['values'][key])} and {len(c_lo['values'][key])} "
                    "seed(s), in that order: no interval")
        out.append(f"- {name}: **{word}** ({label}{b:.{digits}f} against {label}{a:.{digits}f}; {diff})")

    def falls(name, pts, what):
        """Whether the sensor cell falls at every step of pts [(x, case)] beyond the two cases' 95%
        intervals combined: held; not held when a step rises beyond them; within the scatter when a
        step is not resolved; not judged when a case has a single seed (no interval)."""
        ms = [m(c) for _, c in pts]
        steps = [(b - a, math.hypot(ha, hb)) for (a, ha), (b, hb) in zip(ms, ms[1:])]
        if any(math.isfinite(h) and d > h for d, h in steps):
            word = "not held"
        elif not all(math.isfinite(h) for _, h in steps):
            word = "not judged"
        else:
            word = "held" if all(d < -h for d, h in steps) else "within the scatter"
        vals = ", ".join(f"{what} {x:g}: {a:.3f}" + (f" ± {h:.3f}" if math.isfinite(h) else f" ({len(c['values']['vf_sensor'])} seed)")
                         for (x, c), (a, h) in zip(pts, ms))
        diffs = ", ".join(f"{d:+.3f}" + (f" ± {h:.3f}" if math.isfinite(h) else "") for d, h in steps)
        out.append(f"- {name}: **{word}** ({vals}; steps {diffs})")

    for eng in sorted({c["engine"] for c in cases}):
        for model, n in sorted({(k[0], k[1]) for k in by if k[3] == "none" and k[5] == eng}):
            lams = sorted(k[2] for k in by if k[:2] == (model, n) and k[3] == "none" and k[5] == eng)
            if len(lams) > 1:
                falls(f"packing falls with aspect ratio ({model}, n_elem {n}, {eng})",
                      [(l, by[(model, n, l, "none", None, eng)]) for l in lams], "lambda")
        for lam in sorted({k[2] for k in by if k[5] == eng}):
            one = by.get(("flexible", 1, lam, "none", None, eng)) or by.get(("rigid", 1, lam, "none", None, eng))
            three = by.get(("flexible", 3, lam, "none", None, eng))
            if one and three:
                paired(f"n_elem 3 packs denser than one element (lambda {lam:g}, {eng})", one, three, "vf_sensor", 3)
                paired(f"flexible central elements less aligned to the horizontal than rigid fibres (lambda {lam:g}, "
                       f"{eng}; S higher)", one, three, "s2", 2, "S ")
            five = by.get(("flexible", 5, lam, "none", None, eng))
            if three and five:  # the paper: no clear trend from 3 to 5 elements
                (a3, h3), (a5, h5) = m(three), m(five)
                h = math.hypot(h3, h5)
                name = f"n_elem 5 shows no clear trend against 3 (lambda {lam:g}, {eng})"
                if math.isfinite(h):
                    verdict(name, abs(a5 - a3) <= h, f"{a5:.3f} against {a3:.3f}; difference {a5 - a3:+.3f} ± {h:.3f}")
                else:
                    out.append(f"- {name}: **not judged** ({a5:.3f} against {a3:.3f}; difference {a5 - a3:+.3f}; "
                               f"{len(five['values']['vf_sensor'])} and {len(three['values']['vf_sensor'])} seed(s), in that order: "
                               "no interval)")
        for (model, n, lam, varied), name, want in (
                (("flexible", 3, 20.0, "friction"), "lower friction packs denser", "falls"),
                (("rigid", 1, 30.0, "friction"), "lower friction packs denser (rigid lambda 30)", "falls"),
                (("flexible", 3, 20.0, "initial_speed"), "the initial speed changes nothing beyond the scatter", "flat"),
                (("flexible", 3, 20.0, "stiffness"), "the contact stiffness x0.5 to x2 changes little", "flat")):
            pts = sorted((k[4], by[k]) for k in by if k[:4] == (model, n, lam, varied) and k[5] == eng)
            base = by.get((model, n, lam, "none", None, eng))
            if base is not None:
                pts = sorted(pts + [({"friction": 0.2, "initial_speed": 0.4, "stiffness": 4.7e4}[varied], base)],
                             key=lambda t: t[0])
            if len(pts) < 2:
                continue
            vals = [m(c)[0] for _, c in pts]
            halves = [m(c)[1] for _, c in pts]
            if want == "falls":
                falls(f"{name} ({eng})", pts, varied)
            else:
                spread = max(vals) - min(vals)
                scatter = max(h for h in halves if math.isfinite(h)) if any(math.isfinite(h) for h in halves) else math.nan
                verdict(f"{name} ({eng})", math.isfinite(scatter) and spread <= 2 * scatter,
                        f"range {spread:.3f} against a 95% half-width of {scatter:.3f}")
        bedl = [c for c in cases if c["engine"] == eng and c["values"]["vf_bed"] and c["values"]["vf_sensor"]]
        if bedl:
            looser = [m(c, "vf_bed")[0] < m(c)[0] for c in bedl]
            verdict(f"the whole bed packs looser than the sensor cell ({eng})", all(looser),
                    f"{sum(looser)} of {len(bedl)} cases")
        # Fig. 11: one fibre in vessels of several D/L (the base case's keys otherwise); the paper: some
        # dependence on D/L, the packing at the bed's boundaries being lower than at its centre
        wide = {}
        for c in cases:
            i = c["ident"]
            if c["engine"] == eng and i["varied"] == "none" and i.get("dl") and c["values"]["vf_sensor"] \
                    and c["values"]["vf_bed"]:
                wide.setdefault((i["model"], i["n_elem"], i["aspect_ratio"]), []).append(c)
        for (model, n, lam), cs in sorted(wide.items()):
            cs = sorted(cs, key=lambda c: c["ident"]["dl"])
            lo, hi = cs[0], cs[-1]
            if hi["ident"]["dl"] < 1.05 * lo["ident"]["dl"]:
                continue
            label = f"{model} lambda {lam:g}, D/L {lo['ident']['dl']:.2f} to {hi['ident']['dl']:.2f}, {eng}"
            paired(f"the whole bed packs denser in a wider vessel ({label})", lo, hi, "vf_bed", 3)
            paired(f"the sensor cell packs denser in a wider vessel ({label})", lo, hi, "vf_sensor", 3)
            d_bed, d_cell = m(hi, "vf_bed")[0] - m(lo, "vf_bed")[0], m(hi)[0] - m(lo)[0]
            verdict(f"the whole bed depends on D/L more than the sensor cell ({label})", abs(d_bed) > abs(d_cell),
                    f"from the narrowest to the widest vessel: whole bed {d_bed:+.3f}, sensor cell {d_cell:+.3f}; by D/L "
                    + ", ".join(f"{c['ident']['dl']:.2f}: {m(c, 'vf_bed')[0]:.3f} / {m(c)[0]:.3f}" for c in cs))
        # Table 5: the larger cell averages over more of the bed, so its seeds scatter less
        both = [c for c in cases if c["engine"] == eng and len(c["values"].get("vf_larger", [])) > 1
                and len(c["values"]["vf_sensor"]) > 1]
        if both:
            sd_l = [statistics.stdev(c["values"]["vf_larger"]) for c in both]
            sd_s = [statistics.stdev(c["values"]["vf_sensor"]) for c in both]
            less = sum(a < b for a, b in zip(sd_l, sd_s))
            verdict(f"the larger cell scatters less than the sensor cell ({eng})", 2 * less > len(both),
                    f"{less} of {len(both)} cases; standard deviation over seeds {statistics.mean(sd_l):.3f} against "
                    f"{statistics.mean(sd_s):.3f} on average")
        rig = [c for c in cases if c["engine"] == eng and c["ident"]["model"] == "rigid" and c["ident"]["aspect_ratio"] >= 20
               and c["values"]["share_within_30_deg"]]
        for c in rig:
            share = m(c, "share_within_30_deg")[0]
            verdict(f"rigid beds lie mostly near horizontal ({c['case']}, {eng})", share > 0.5,
                    f"{share:.0%} of fibres within 30 degrees, S {m(c, 's2')[0]:+.2f}")
    return out


def compare(sweep_dir: Path) -> Path:
    """Write SWEEP_DIR/report.md and its plots; returns the report's path."""
    sweep_dir = Path(sweep_dir)
    rows = paper_rows()
    cases = gather(sweep_dir)
    lines = [f"# {sweep_dir.name}: against Langston et al. (2015)", "",
             "Each case's mean over its settled seeds ± the 95% confidence interval of the mean; z: the "
             "paper's value minus ours in units of that half-width (|z| < 1: within it).", "",
             "Seeds: at rest / run (a seed the sweep plans but has not run yet is not counted; planned in brackets "
             "when more are).", "",
             "| case | engine | seeds | measure | fibreflow | paper | table | z | Parkhouse-Kelly |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in cases:
        ms = matches(c["ident"], rows)
        pk = f"{parkhouse_kelly(c['ident']['aspect_ratio']):.3f}"
        if not ms:
            lines.append(f"| {c['case']} | {c['engine']} | {_seeds(c)} | sensor_cell | "
                         f"{fmt(c['values']['vf_sensor'])} | - | - | - | {pk} |")
        for r in ms:
            if r["measure"] not in MEASURE:
                continue
            v = c["values"][MEASURE[r["measure"]]]
            mean, half = mean_ci(v)
            z = (float(r["vf"]) - mean) / half if math.isfinite(half) and half > 0 else math.nan
            lines.append(f"| {c['case']} | {c['engine']} | {_seeds(c)} | {r['measure']} | {fmt(v)} | "
                         f"{float(r['vf']):.3f} | {r['table']} | {z:+.1f} | {pk} |" if math.isfinite(z) else
                         f"| {c['case']} | {c['engine']} | {_seeds(c)} | {r['measure']} | {fmt(v)} | "
                         f"{float(r['vf']):.3f} | {r['table']} | - | {pk} |")
    engines = sorted({c["engine"] for c in cases})
    if len(engines) > 1:
        lines += ["", "## The LAMMPS sphere chain against the reference spherocylinders (paired seeds)", "",
                  "| case | LAMMPS | reference | difference (paired, ± 95%) |", "|---|---|---|---|"]
        for case in dict.fromkeys(c["case"] for c in cases):
            pair = {c["engine"]: c for c in cases if c["case"] == case}
            if len(pair) < 2:
                continue
            a, b = pair["lammps"], pair["reference"]
            common = sorted(set(a["seeds"]) & set(b["seeds"]))
            dif = [a["values"]["vf_sensor"][a["seeds"].index(s)] - b["values"]["vf_sensor"][b["seeds"].index(s)]
                   for s in common]
            lines.append(f"| {case} | {fmt(a['values']['vf_sensor'])} | {fmt(b['values']['vf_sensor'])} | {fmt(dif)} |")
    lines += neighbours_table(sweep_dir)
    lines += ["", "## The paper's stated trends", ""] + (trends(cases) or ["- none of them can be tested with these cases"])
    plots = _plots(sweep_dir, cases, rows)
    lines += ["", *[f"![{p.stem}]({p.name})" for p in plots]]
    path = sweep_dir / "report.md"
    rd.atomic_write(path, "\n".join(lines) + "\n")
    return path


def _seeds(c: dict) -> str:
    """Seeds at rest over seeds run, with the planned count when more are planned."""
    return f"{c['settled']}/{c['ran']}" + (f" ({c['runs']} planned)" if c["runs"] > c["ran"] else "")


def _label(c: dict) -> str:
    """A case in the paper's terms."""
    i = c["ident"]
    what = "rigid" if i["model"] == "rigid" else f"n_elem {i['n_elem']}"
    varied = "" if i["varied"] == "none" else f", {i['varied'].replace('_', ' ')} {i['value']:g}"
    return f"λ {i['aspect_ratio']:g}, {what}{varied}"


def neighbours_table(sweep_dir: Path) -> list[str]:
    """The report's section of neighbouring cases (collect's pairs.csv): what changes from one to
    the next, and the difference seed by seed."""
    from .collect import collect

    pair_rows = collect(sweep_dir)[2]
    if not pair_rows:
        return []

    def d(p, m, digits):
        mean, half = p[f"diff_{m}"], p[f"diff_{m}_ci95"]
        if not math.isfinite(mean):
            return "-"
        return f"{mean:+.{digits}f}" + (f" ± {half:.{digits}f}" if math.isfinite(half) else "")

    lines = ["", "## Neighbouring cases, paired seed by seed", "",
             "Each case against the next on one axis of the sweep, on the same engine: the later minus the "
             "earlier, seed by seed over the seeds both settled (mean ± 95%; `pairs.csv`).", "",
             "| engine | from | what changes | seeds | sensor cell | whole bed | S |", "|---|---|---|---|---|---|---|"]
    for p in pair_rows:
        lines.append(f"| {p['engine']} | {p['case_a']} | {p['changes']} | {p['seeds']} | {d(p, 'vf_sensor', 3)} | "
                     f"{d(p, 'vf_bed', 3)} | {d(p, 's2', 2)} |")
    return lines


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _plots(sweep_dir: Path, cases: list[dict], rows: list[dict]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    fig, ax = plt.subplots(figsize=(8.2, 4.6))
    lam = np.linspace(8, 32, 100)
    ax.plot(lam, 2 * np.log(lam) / lam, "k-", lw=1, label="Parkhouse-Kelly 2 ln λ / λ")
    colour = {1: "C0", 3: "C1", 5: "C2"}  # n_elem; rigid fibres as one element
    def key(model, n):
        return "rigid" if model == "rigid" else f"n_elem {n}"
    for r in rows:  # the paper's values: reference marks, one colour per n_elem, no fill
        if r["table"] == "table4" and r["measure"] == "sensor_cell" and r["model"] in ("rigid", "flexible"):
            n = int(r["n_elem"] or 1)
            ax.plot(float(r["aspect_ratio"]), float(r["vf"]), "_" if r["model"] == "flexible" else "x", ms=16, mew=2,
                    color="k" if r["model"] == "rigid" else colour.get(n, "C3"))
    ax.plot([], [], "_", color="0.4", ms=16, mew=2, label="paper, flexible (Table 4)")
    ax.plot([], [], "x", color="k", ms=10, mew=2, label="paper, rigid (Table 1)")
    shift = {"reference": -0.25, "lammps": 0.25}
    shown = set()
    for c in cases:
        if c["ident"]["varied"] != "none" or not c["values"]["vf_sensor"]:
            continue
        i = c["ident"]
        mean, half = mean_ci(c["values"]["vf_sensor"])
        col = "k" if i["model"] == "rigid" else colour.get(i["n_elem"], "C3")
        mk = "o" if c["engine"] == "reference" else "s"
        lab = f"{key(i['model'], i['n_elem'])}, {'spherocylinders' if c['engine'] == 'reference' else 'LAMMPS chain'}"
        ax.errorbar(i["aspect_ratio"] + shift.get(c["engine"], 0.0), mean, yerr=half if math.isfinite(half) else None,
                    fmt=mk, color=col, mfc="none" if c["engine"] == "lammps" else col, capsize=3,
                    label=None if lab in shown else lab)
        shown.add(lab)
        ax.annotate(_seeds(c).split(" ")[0], (i["aspect_ratio"] + shift.get(c["engine"], 0.0), mean), fontsize=6,
                    xytext=(4, -9), textcoords="offset points", color="0.3")
    ax.set(xlabel="aspect ratio λ", ylabel="packing fraction (sensor cell)",
           title=f"{sweep_dir.name}: against the paper's Fig. 9 / Table 4 (seeds at rest/run beside each point)")
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    out.append(_save(fig, sweep_dir / "packing_vs_aspect_ratio.png"))
    fig, ax = plt.subplots(figsize=(8.2, 4.2))
    for c in cases:
        hs = [h for h in map(read_histogram, c["dirs"]) if h is not None]  # results.h5, or a kept run's csv
        if hs:
            ax.stairs(np.mean([h for _, h in hs], axis=0), hs[0][0],
                      label=f"{_label(c)} ({'spherocylinders' if c['engine'] == 'reference' else 'LAMMPS'})")
    x = np.linspace(0, 90, 91)
    ax.plot(x, np.cos(np.radians(x)) * np.pi / 180, "k--", label="isotropic")
    ax.set(xlabel="angle of central element to horizontal (deg)", ylabel="probability density (1/deg)", xlim=(0, 90),
           title=f"{sweep_dir.name}: orientation, as the paper's Figs 10 and 16")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    out.append(_save(fig, sweep_dir / "orientation.png"))
    return out
