"""What the peers of the bench share: fibreflow's engines on the same scene beside a peer's runs."""
from __future__ import annotations

import statistics
from pathlib import Path

from fibreflow import rundir as rd


def beside(sweep_dir: Path, peer: list[dict], peer_wall: float, name: str, model: str | None = None) -> list[str]:
    """fibreflow's engines on the same scene (a sweep or bench directory) beside the peer: medians,
    means, ratios; only the cases of the peer's fibre model, each named when there are several."""
    from fibreflow.studies.compare import fmt, gather

    out = [f"| engine | settled | median wall (s) | {name} wall / this | median steps | vf sensor | vf bed | S |",
           "|---|---|---|---|---|---|---|---|"]
    vals = {k: [s[k] for s in peer if s["status"] == "settled"] for k in ("vf_sensor", "vf_bed", "s2")}
    out.append(f"| {name} | {len(vals['vf_sensor'])}/{len(peer)} | {peer_wall:.1f} | 1 | "
               f"{statistics.median(s['steps'] for s in peer):.0f} | {fmt(vals['vf_sensor'])} | {fmt(vals['vf_bed'])} | "
               f"{fmt(vals['s2'], 2)} |")
    cases = [c for c in gather(sweep_dir) if model is None or c["ident"]["model"] == model]
    several = len({c["case"] for c in cases}) > 1
    for c in cases:
        sums = [rd.read_summary(d) for d in c["dirs"]]
        done = [x for x in sums if x and x.get("status") in ("settled", "max_time")]
        if not done:
            continue
        wall = statistics.median(x["wall_time_s"] for x in done)
        out.append(f"| fibreflow {c['engine']}{': ' + c['case'] if several else ''} | {c['settled']}/{c['runs']} | {wall:.1f} | {peer_wall / wall:.2f} | "
                   f"{statistics.median(x['steps'] for x in done):.0f} | {fmt(c['values']['vf_sensor'])} | "
                   f"{fmt(c['values']['vf_bed'])} | {fmt(c['values']['s2'], 2)} |")
    return out


def as_run_dir(out: Path, scene, engine: str, step: int, box, fibre, elem, x, ends_a, ends_b, v, dt: float,
               simulated_time: float, wall: float, status: str) -> dict:
    """A peer's final state (one row per element: its fibre, its index in it, its centre, axis ends
    and velocity) as a fibreflow run directory, and fibreflow's own analysis of it."""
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
               "fibre_steps_per_s": nf * step / wall}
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
    res = []
    for seed in args.seeds:
        raw = base.to_dict()
        raw["seed"] = seed
        raw["pour"]["count"] = count
        sc = resolve(raw)
        s = run(sc, Path(args.out) / f"{Path(args.scene).stem}_n{count}_s{seed}", seed, count)
        res.append(s)
        print(f"seed {seed}: {s['status']}, {s['steps']} steps in {s['wall_time_s']:.1f} s; vf sensor "
              f"{s['vf_sensor']:.3f}, bed {s['vf_bed']:.3f}, S {s['s2']:+.3f}", flush=True)
    med = statistics.median(s["wall_time_s"] for s in res)
    seeds = " ".join(map(str, args.seeds))
    lines = [f"# {name} peer: {Path(args.scene).name}, {count} {base['fibre']['model']} fibres, seeds {seeds}", "",
             f"`{script} {args.scene} --count {count} --seeds {seeds}`"
             + (f" `--beside {args.beside}`" if args.beside else ""), ""]
    if notes:
        lines += [*notes(sc, args.seeds[0], count), ""]
    lines += ["| seed | status | steps | wall (s) | vf sensor | vf bed | S |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {sd} | {s['status']} | {s['steps']} | {s['wall_time_s']:.1f} | {s['vf_sensor']:.3f} | "
              f"{s['vf_bed']:.3f} | {s['s2']:+.3f} |" for sd, s in zip(args.seeds, res)]
    lines += ["", f"Median wall time {med:.1f} s."]
    if args.beside:
        lines += ["", *beside(Path(args.beside), res, med, name, base["fibre"]["model"])]
    lines += ["", "Differences from fibreflow's scene:", *[f"- {x}" for x in differences]]
    emit("\n".join(lines), args.report)
    return 0
