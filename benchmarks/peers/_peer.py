"""What the peers of the bench share: fibreflow's engines on the same scene beside a peer's runs."""
from __future__ import annotations

import math
import statistics
from pathlib import Path

from fibreflow import rundir as rd
from fibreflow.studies.peers import CALIBRATION  # a peer run's sitting: the calibration scene's time when it ran


def _mtime(p: Path) -> float | None:
    return p.stat().st_mtime_ns if p.exists() else None


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}" if math.isfinite(a) and math.isfinite(b) and b > 0 else "-"


def beside(sweep_dir: Path, peer: list[dict], peer_wall: float, name: str, model: str | None = None,
           peer_calibrated: float = math.nan) -> list[str]:
    """fibreflow's engines on the same scene (a sweep or bench directory) beside the peer: medians,
    means, ratios; only the cases of the peer's fibre model, each named when there are several.
    Where both sides know the calibration scene's time of the sitting each run ran in (a bench
    directory's sittings.json; the peer's calibration.json), the ratio of times in calibrations
    too: the one to read across sittings (docs/bench.md)."""
    from fibreflow.studies.bench import read_sittings, sitting_units
    from fibreflow.studies.compare import fmt, gather

    units = sitting_units(read_sittings(sweep_dir)) if (Path(sweep_dir) / "sittings.json").exists() else {}
    out = [f"| engine | settled | median wall (s) | {name} wall / this | in calibrations | median steps | vf sensor | "
           "vf bed | S |", "|---|---|---|---|---|---|---|---|---|"]
    vals = {k: [s[k] for s in peer if s["status"] == "settled"] for k in ("vf_sensor", "vf_bed", "s2")}
    out.append(f"| {name} | {len(vals['vf_sensor'])}/{len(peer)} | {peer_wall:.1f} | 1 | "
               f"{_ratio(peer_calibrated, peer_calibrated)} | "
               f"{statistics.median(s['steps'] for s in peer):.0f} | {fmt(vals['vf_sensor'])} | {fmt(vals['vf_bed'])} | "
               f"{fmt(vals['s2'], 2)} |")
    cases = [c for c in gather(sweep_dir) if model is None or c["ident"]["model"] == model]
    several = len({c["case"] for c in cases}) > 1
    for c in cases:
        runs = [(Path(d).name, rd.read_summary(d)) for d in c["dirs"]]
        done = [(n, x) for n, x in runs if x and x.get("status") in ("settled", "max_time")]
        if not done:
            continue
        wall = statistics.median(x["wall_time_s"] for _, x in done)
        cal = [x["wall_time_s"] / units[n] for n, x in done if n in units]
        wall_cal = statistics.median(cal) if len(cal) == len(done) else math.nan
        out.append(f"| fibreflow {c['engine']}{': ' + c['case'] if several else ''} | {c['settled']}/{c['runs']} | {wall:.1f} | {peer_wall / wall:.2f} | "
                   f"{_ratio(peer_calibrated, wall_cal)} | "
                   f"{statistics.median(x['steps'] for _, x in done):.0f} | {fmt(c['values']['vf_sensor'])} | "
                   f"{fmt(c['values']['vf_bed'])} | {fmt(c['values']['s2'], 2)} |")
    return out


def as_run_dir(out: Path, scene, engine: str, step: int, box, fibre, elem, x, ends_a, ends_b, v, dt: float,
               simulated_time: float, wall: float, status: str, extra: dict | None = None) -> dict:
    """A peer's final state (one row per element: its fibre, its index in it, its centre, axis ends
    and velocity) as a fibreflow run directory, and fibreflow's own analysis of it; ``extra``: the
    peer's own figures for its summary (where its time went)."""
    import numpy as np

    from fibreflow import dumps
    from fibreflow.analysis.analyse import analyse

    n = len(fibre)
    d = scene["fibre"]["diameter"]
    text = dumps.frame_text(step, np.asarray(box), np.arange(1, n + 1), fibre, elem, x, ends_a, ends_b, v, d / 2,
                            np.ones(n))
    rd.atomic_write(out / rd.FINAL_DUMP, text)
    rd.atomic_write(out / rd.SCENE, scene.to_toml())
    nf = int(np.max(fibre))
    summary = {"name": scene.name, "engine": engine, "status": status, "steps": step, "timestep": dt,
               "simulated_time": simulated_time, "wall_time_s": wall, "n_atoms": n, "n_fibres": nf,
               "fibre_steps_per_s": nf * step / wall, **(extra or {})}
    rd.write_json(out / rd.SUMMARY, summary)
    summary.update(analyse(out, every_frame=False))
    return summary


def main(argv, *, name: str, script: str, doc: str, default_out: str, beside_help: str, run, differences: list[str],
         notes=None) -> int:
    """A peer's command line: the scene poured on the peer for each seed (``run(scene, out, seed,
    count)`` returns the run directory's summary), then the report: each seed, the median wall
    time, fibreflow's engines beside it (--beside) and what the peer cannot express;
    ``notes(scene, seed, count)`` adds lines of the peer's own settings."""
    import argparse

    from _study import emit

    from fibreflow.scene import load_scene, resolve

    a = argparse.ArgumentParser(description=doc.splitlines()[0])
    a.add_argument("scene")
    a.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    a.add_argument("--count", type=int, help="fibres (default: the scene's)")
    a.add_argument("--out", default=default_out)
    a.add_argument("--report")
    a.add_argument("--beside", help=beside_help)
    args = a.parse_args(argv)
    base = load_scene(args.scene)
    count = args.count or base["pour"]["count"]
    # this sitting's calibration scene (fibreflow bench's), kept beside each run made now so that
    # its time compares with runs of other sittings
    from fibreflow.studies.bench import calibrate

    unit = calibrate()
    print(f"calibration scene: {unit:.2f} s", flush=True)
    res, cals = [], []
    for seed in args.seeds:
        raw = base.to_dict()
        raw["seed"] = seed
        raw["pour"]["count"] = count
        sc = resolve(raw)
        out = Path(args.out) / f"{Path(args.scene).stem}_n{count}_s{seed}"
        before = _mtime(out / rd.SUMMARY)
        s = run(sc, out, seed, count)
        if _mtime(out / rd.SUMMARY) != before:  # made now (a kept run keeps its own sitting's)
            rd.write_json(out / CALIBRATION, {"calibration_s": unit})
        c = rd.read_json(out / CALIBRATION)["calibration_s"] if (out / CALIBRATION).exists() else math.nan
        res.append(s)
        cals.append(c)
        print(f"seed {seed}: {s['status']}, {s['steps']} steps in {s['wall_time_s']:.1f} s; vf sensor "
              f"{s['vf_sensor']:.3f}, bed {s['vf_bed']:.3f}, S {s['s2']:+.3f}", flush=True)
    med = statistics.median(s["wall_time_s"] for s in res)
    med_cal = statistics.median(s["wall_time_s"] / c for s, c in zip(res, cals)) \
        if all(math.isfinite(c) for c in cals) else math.nan
    seeds = " ".join(map(str, args.seeds))
    lines = [f"# {name} peer: {Path(args.scene).name}, {count} {base['fibre']['model']} fibres, seeds {seeds}", "",
             f"`{script} {args.scene} --count {count} --seeds {seeds}`"
             + (f" `--beside {args.beside}`" if args.beside else ""), ""]
    if notes:
        lines += [*notes(sc, args.seeds[0], count), ""]
    lines += ["| seed | status | steps | wall (s) | calibration (s) | vf sensor | vf bed | S |",
              "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {sd} | {s['status']} | {s['steps']} | {s['wall_time_s']:.1f} | "
              f"{c:.2f} | {s['vf_sensor']:.3f} | {s['vf_bed']:.3f} | {s['s2']:+.3f} |"
              for sd, s, c in zip(args.seeds, res, cals)]
    lines += ["", f"Median wall time {med:.1f} s" + (f", {med_cal:.1f} calibrations" if math.isfinite(med_cal) else "")
              + f" (this sitting's calibration scene: {unit:.2f} s)."]
    deck = [s["deck_python_s"] / s["wall_time_s"] for s in res if "deck_python_s" in s]
    if deck:  # the deck's own Python (checks, audit, drag) is in the peer's time: how much of it
        lines += ["", f"Of each run's wall time, the deck's Python engines took {min(deck):.0%} to {max(deck):.0%} "
                  f"(median {statistics.median(deck):.0%}): {name}'s own engines ran the rest."]
    if args.beside:
        lines += ["", *beside(Path(args.beside), res, med, name, base["fibre"]["model"], med_cal)]
    lines += ["", "Differences from fibreflow's scene:", *[f"- {x}" for x in differences]]
    emit("\n".join(lines), args.report)
    return 0
