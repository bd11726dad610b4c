"""How much of a reference-engine pour could sleep at all (issue 37): the scene run awake, with the
fall-asleep rule (fibreflow/plan/sleep.py) applied at every check without putting anyone to sleep,
which counts the fibre-steps the rule finds at rest in the awake bed; then the same scene with
run.sleep on, which counts the fibre-steps it slept and what each check's steps cost. Both by
phase of the pour: the fill (up to the last fibre's entry), the end of the fill (to
summary.json's fill_end_time) and the settle. Then the last sleeping state stepped as it is and
with every fibre woken, which gives what a sleeping fibre still costs a step. Writes a markdown
report (--report) and prints it.

    python benchmarks/sleep_ceiling.py runs/results/sleep_wake_rule/base_scene.toml --seeds 1,2,3,4,5 \
        --np 2 --out runs/out/sleep_ceiling --report runs/results/sleep_ceiling.md
"""
from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from _study import emit  # run as a file: benchmarks/ is on sys.path

import numpy as np

PHASES = ("fill", "end of the fill", "settle")


def run_logged(scene_path: Path, out: Path, sleep: bool, threads: int, seed: int | None = None) -> tuple[dict, list[dict]]:
    """The pour, with one record per call of State.run: the steps made, their wall time, the fibres
    live and asleep, and (awake) the fibres the fall-asleep rule would put to sleep."""
    from fibreflow.engines.reference.model import P_DT
    from fibreflow.engines.reference.pour import rest_view
    from fibreflow.engines.reference.state import State
    from fibreflow.plan import sleep as rule
    from fibreflow.run import run_scene
    from fibreflow.scene import load_scene, resolve

    raw = load_scene(scene_path).to_dict()
    raw["engine"] = "reference"
    raw["run"]["sleep"] = sleep
    if seed is not None:
        raw["seed"] = seed
    scene = resolve(raw)
    ne, speed, hold = scene["fibre"]["n_elem"], scene["run"]["sleep_speed"], scene["run"]["sleep_hold_time"]
    log: list[dict] = []
    held: dict = {}
    step_orig = State.run

    def run(self, nsteps, par=False):
        t0 = time.perf_counter()
        step_orig(self, nsteps, par)
        rec = {"step": self.step, "n": int(nsteps), "wall": time.perf_counter() - t0}
        nf = self.n // ne
        act = self.active.reshape(nf, ne)
        rec["live"], rec["asleep"] = int((act > 0).all(axis=1).sum()), int((act == 2).all(axis=1).sum())
        if not sleep and nsteps > 0:
            awake, fast, pairs = rest_view(self, ne)
            h, _ = rule.fall_asleep(awake, fast, pairs, held.get("h", np.zeros(nf)), nsteps * self.prm[P_DT],
                                    speed, hold)
            held["h"] = h
            rec["would"] = int((h >= hold - 1e-12).sum())
            rec["quiet"] = int((awake & (fast < speed)).sum())
        log.append(rec)

    State.run = run
    try:
        summary = run_scene(scene, out, ranks=threads, force=True)
    finally:
        State.run = step_orig
    return summary, log


def by_phase(log: list[dict], summary: dict) -> dict:
    dt = summary["timestep"]
    bounds = (summary["last_entry_time"] / dt, summary["fill_end_time"] / dt, np.inf)
    out = {}
    lo = 0.0
    for name, hi in zip(PHASES, bounds):
        rs = [r for r in log if lo < r["step"] <= hi and r["n"] > 0]
        steps = sum(r["n"] for r in rs)
        live = sum(r["live"] * r["n"] for r in rs)
        out[name] = {
            "steps": steps, "wall": sum(r["wall"] for r in rs), "live": live,
            "asleep": sum(r["asleep"] * r["n"] for r in rs),
            "would": sum(r.get("would", 0) * r["n"] for r in rs),
            "quiet": sum(r.get("quiet", 0) * r["n"] for r in rs),
        }
        lo = hi
    return out


def step_cost(checkpoint: Path, threads: int, steps: int = 200) -> dict:
    """ms a step of a saved state as it is, and with every sleeper woken (median of 3)."""
    import numba

    from fibreflow.engines.reference.state import State

    numba.set_num_threads(threads)
    res = {}
    for label in ("as saved", "all awake"):
        s = State.load(checkpoint)
        res[f"{label} asleep"] = float(np.mean(s.active[s.active > 0] == 2))
        if label == "all awake":
            s.active[s.active == 2] = 1
        s.stale = 2
        s.run(0, threads > 1)
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            s.run(steps, threads > 1)
            ts.append((time.perf_counter() - t0) / steps)
        res[label] = float(np.median(ts)) * 1e3
    return res


def pct(a: float, b: float) -> str:
    return f"{100 * a / b:.1f}%" if b else "-"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", type=Path, help="a pour scene (run on the reference engine)")
    ap.add_argument("--seeds", default=None, help="seeds, e.g. 1,2,3 (default: the scene's)")
    ap.add_argument("--np", type=int, default=1, help="threads per run")
    ap.add_argument("--out", type=Path, default=Path("runs/out/sleep_ceiling"), help="run directories go here")
    ap.add_argument("--report", type=Path, help="write the markdown report here")
    a = ap.parse_args(argv)
    seeds = [int(x) for x in a.seeds.split(",")] if a.seeds else [None]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parent).stdout.strip() or "unknown"
    started = datetime.now(timezone.utc)
    rows, ceilings, ratios = [], [], []
    for seed in seeds:
        tag = "" if seed is None else f"_s{seed}"
        s_awake, log_awake = run_logged(a.scene, a.out / f"awake{tag}", False, a.np, seed)
        s_sleep, log_sleep = run_logged(a.scene, a.out / f"sleep{tag}", True, a.np, seed)
        pa, ps = by_phase(log_awake, s_awake), by_phase(log_sleep, s_sleep)
        tot = {k: sum(p[k] for p in pa.values()) for k in ("live", "would", "quiet", "steps", "wall")}
        tots = {k: sum(p[k] for p in ps.values()) for k in ("live", "asleep", "steps", "wall")}
        ceiling = tot["live"] / (tot["live"] - tot["would"]) if tot["live"] > tot["would"] else float("inf")
        ceilings.append(ceiling)
        ratios.append(tots["wall"] / tot["wall"])
        rows.append(f"| {s_awake['resolved_scene']['seed']} | {pct(pa['fill']['live'], tot['live'])} | "
                    + " | ".join(pct(pa[n]["would"], pa[n]["live"]) for n in PHASES)
                    + f" | {pct(tot['would'], tot['live'])} | "
                    + " | ".join(pct(ps[n]["asleep"], ps[n]["live"]) for n in PHASES)
                    + f" | {pct(tots['asleep'], tots['live'])} | {ceiling:.2f}x | {tots['wall'] / tot['wall']:.2f} "
                    f"({tots['steps']:,} / {tot['steps']:,}) | {s_sleep.get('wakes')} |")
    ckpts = sorted(a.out.glob("sleep*/restart.*.npz"), key=lambda p: p.stat().st_mtime)
    cost = step_cost(ckpts[-1], a.np) if ckpts else {}
    cmd = f"python benchmarks/sleep_ceiling.py {a.scene}" + (f" --seeds {a.seeds}" if a.seeds else "") + f" --np {a.np}"
    lines = [f"# How much of a pour could sleep: `{a.scene}` on the reference engine (issue 37)", "",
             f"Generated by `{cmd}` from {started:%Y-%m-%d %H:%M} UTC, {platform.node()}, commit {commit}, {a.np} "
             "thread(s); for each seed the awake run, then the sleeping one. Shares of the fibre-steps of each phase "
             "of the pour: the fill (to the last fibre's entry), the end of the fill (to summary.json's "
             "fill_end_time), the settle. \"Would sleep\": fibres the fall-asleep rule (fastest point below "
             "run.sleep_speed, quiet for run.sleep_hold_time, touching no awake fibre that is not) finds at rest "
             "in the awake bed at a check, times the steps to the next check. \"Slept\": the sleeping run's "
             "fibres asleep. Ceiling: the awake run's speed-up if every fibre-step that would sleep cost nothing. "
             "Steps time: the sleeping run's over the awake run's (wall time of the steps; the steps made in brackets).",
             "", "| seed | fill's share of the fibre-steps | would sleep: fill | end of fill | settle | whole | "
             "slept: fill | end of fill | settle | whole | ceiling | steps time asleep / awake | wakes |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|", *rows, "",
             f"- Median ceiling {statistics.median(ceilings):.2f}x (seeds: "
             f"{', '.join(f'{c:.2f}' for c in ceilings)}); median steps time asleep / awake "
             f"{statistics.median(ratios):.2f}."]
    if cost:
        f = cost["as saved asleep"]  # a sleeper's share of an awake element's step, from the two timings
        per = (cost["as saved"] - (1.0 - f) * cost["all awake"]) / (f * cost["all awake"]) if f > 0 else float("nan")
        lines.append(f"- The last sleeping run's last checkpoint ({f:.1%} of the elements asleep) steps in "
                     f"{cost['as saved']:.3f} ms as saved and {cost['all awake']:.3f} ms with every fibre woken: a "
                     f"sleeping element costs {per:.2f} of an awake one's step (median of 3 x 200 steps).")
    emit("\n".join(lines), a.report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
