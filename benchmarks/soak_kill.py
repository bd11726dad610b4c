"""Nothing lost under kills (issue 36): many small pours, each killed outright (SIGKILL to the run
and its LAMMPS worker) at a random moment of its run, resumed with the same `fibreflow run` command, and compared
with the same pour run once without a kill. Where docs/files.md promises the same bits (reference
engine; LAMMPS joints and beam) the final state, the dump and the impact record must be identical;
a LAMMPS rigid run resumes from a rounded body file and must only come to rest with every fibre.

    python benchmarks/soak_kill.py --runs 40 --out runs/out/soak_kill --report runs/results/soak_kill.md

Each run's scene is drawn from the seed (engine, fibre model, fill, pour seed) and so is its kill
moment (once its checkpoint passes a share, 0.15-0.95, of the uninterrupted run's steps, then 0-0.3 s
later): the same command draws the same runs (the moment within a chunk is the machine's). The report lists every run, and the command exits 1 if any broke a promise.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

MODELS = [("reference", "joints"), ("reference", "rigid"), ("lammps", "joints"), ("lammps", "beam"),
          ("lammps", "rigid")]
FILLS = ["stream", "layers"]


def scene_toml(name: str, engine: str, model: str, fill: str, seed: int) -> str:
    from fibreflow.scene import dumps_toml, resolve

    fibre = {"aspect_ratio": 10.0}
    fibre.update({"model": "rigid"} if model == "rigid" else {"model": "flexible", "flex_mode": model, "n_elem": 3})
    raw = {"name": name, "scene": "pour", "engine": engine, "seed": seed, "fibre": fibre,
           "vessel": {"diameter": 0.21, "height": 2.0}, "pour": {"count": 40, "fill": fill},
           "run": {"max_time": 3.0, "checkpoint_interval": 0.05, "dump_interval": 0.05}}
    resolve(raw)  # refused here, not in the run, if a draw were ever invalid
    return dumps_toml(raw)


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fibreflow", *cmd], capture_output=True, text=True, **kw)


def one(out: Path, k: int, rng: np.random.Generator) -> dict:
    engine, model = MODELS[rng.integers(len(MODELS))]
    fill = FILLS[rng.integers(len(FILLS))]
    seed = int(rng.integers(1, 1000))
    share = float(rng.uniform(0.15, 0.95))
    name = f"soak{k:03d}_{engine}_{model}_{fill}"
    d = out / name
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    (d / "s.toml").write_text(scene_toml(name, engine, model, fill, seed))
    t0 = time.perf_counter()
    r = run(["run", str(d / "s.toml"), "--out", str(d / "whole")])
    wall = time.perf_counter() - t0
    row = {"run": name, "engine": engine, "model": model, "fill": fill, "seed": seed, "kill_at": share}
    if r.returncode:
        return {**row, "verdict": "uninterrupted run failed", "ok": False, "detail": r.stderr.strip()[-200:]}
    p = subprocess.Popen([sys.executable, "-m", "fibreflow", "run", str(d / "s.toml"), "--out", str(d / "killed")],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    # killed once its checkpoint has passed that share of the uninterrupted run's steps, then a
    # random moment later (anywhere in a chunk, a checkpoint's rotation or a dump frame)
    target = share * json.loads((d / "whole" / "summary.json").read_text())["steps"]
    ck = d / "killed" / "checkpoint.json"
    deadline = time.perf_counter() + 10 * wall + 60
    while p.poll() is None and time.perf_counter() < deadline:
        try:
            if json.loads(ck.read_text())["step"] >= target:
                break
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.01)
    time.sleep(float(rng.uniform(0.0, 0.3)))
    try:
        os.killpg(p.pid, signal.SIGKILL)  # the run and its LAMMPS worker alike
    except ProcessLookupError:
        pass
    p.wait()
    if (d / "killed" / "summary.json").exists():
        return {**row, "verdict": "finished before the kill", "ok": True, "detail": ""}
    # the same command again (docs/files.md, "Resume"): it goes on from the checkpoint, or starts
    # if the kill came before the run had written anything
    r = run(["run", str(d / "s.toml"), "--out", str(d / "killed")])
    if r.returncode:
        return {**row, "verdict": "resume failed", "ok": False, "detail": r.stderr.strip()[-200:]}
    s = json.loads((d / "killed" / "summary.json").read_text())
    w = json.loads((d / "whole" / "summary.json").read_text())
    resumed = s.get("resumed_from_step")
    exact = not (engine == "lammps" and model == "rigid")
    same = {f: (d / "killed" / f).read_bytes() == (d / "whole" / f).read_bytes()
            for f in ("final.dump", "dump.lammpstrj", "impacts.csv")}
    if exact:
        ok = all(same.values()) and not s.get("resume_warnings")
        detail = ", ".join(f for f, v in same.items() if not v) or ""
    else:
        ok = s["status"] == w["status"] == "settled" and s.get("fibres_released") == w.get("fibres_released")
        detail = f"status {s['status']}, S {s.get('s2', float('nan')):.3f} against {w.get('s2', float('nan')):.3f}"
    verdict = ("resumed from the start" if resumed is None else f"resumed from step {resumed}") + \
        (", the same bits" if exact and ok else "" if exact else ", at rest")
    return {**row, "verdict": verdict if ok else "broke its promise: " + verdict, "ok": ok, "detail": detail,
            "resume_warnings": s.get("resume_warnings") or []}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=36)
    ap.add_argument("--out", type=Path, default=Path("runs/out/soak_kill"))
    ap.add_argument("--report", type=Path)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    rows = []
    for k in range(a.runs):
        row = one(a.out, k, rng)
        rows.append(row)
        print(f"[{k + 1}/{a.runs}] {row['run']}: {row['verdict']} {row['detail']}", flush=True)
    bad = [r for r in rows if not r["ok"]]
    lines = ["# Kill and resume soak (issue 36)", "",
             f"Generated by `python benchmarks/soak_kill.py --runs {a.runs} --seed {a.seed}`: each run a 40-fibre "
             "pour (λ 10, 0.21 m vessel) drawn from the seed, killed with SIGKILL (run and LAMMPS worker) once its "
             "checkpoint passed the share of the uninterrupted run's steps given (then 0-0.3 s later), resumed with the same `fibreflow run` command, and compared with the "
             "uninterrupted run: the same bits of `final.dump`, `dump.lammpstrj` and `impacts.csv` where docs/files.md "
             "promises them, at rest with every fibre for LAMMPS rigid.", "",
             f"**{len(rows) - len(bad)} of {len(rows)} kept their promise.**", "",
             "| run | engine | model | fill | seed | killed at | result | detail |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['run']} | {r['engine']} | {r['model']} | {r['fill']} | {r['seed']} | {r['kill_at']:.2f} | "
              f"{r['verdict']} | {r['detail']} |" for r in rows]
    text = "\n".join(lines) + "\n"
    if a.report:
        a.report.write_text(text)
    print(f"{len(rows) - len(bad)} of {len(rows)} kept their promise")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
