"""The programs a user would pick instead of fibreflow, as the bench runs them (docs/bench.md, "Peers"):
which ones the bench knows, whether one is installed here, and how its runs are started and read.
Their decks stay under ``benchmarks/peers/`` of a source checkout (not part of the installed package:
no peer is a dependency), each a script that pours a scene file on the peer and leaves, per seed, a
fibreflow run directory of the peer's final state analysed by fibreflow (``summary.json``) and the
calibration scene's time of its sitting (``calibration.json``)."""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from .. import rundir as rd
from ..errors import shown

#: the peers' directory inside a bench directory: peers/<name>/ holds its scene, its runs and its report
PEERS_DIR = "peers"
#: a peer run's sitting: the calibration scene's time when it ran (written by benchmarks/peers/_peer.py)
CALIBRATION = "calibration.json"


@dataclass(frozen=True)
class Peer:
    name: str         # as a bench file names it ([[peer]] name)
    title: str        # as a report names it
    executable: str   # found on PATH when the peer is installed
    script: str       # its deck's driver, relative to a source checkout's top
    model: str        # the fibre model it can pour ("rigid" or "flexible")
    install: str      # how to install it on Debian
    fill: str = "stream"  # the fill its deck follows (LIGGGHTS inserts at the stream's rate, Yade follows its plan)


KNOWN = {
    "liggghts": Peer("liggghts", "LIGGGHTS", "liggghts", "benchmarks/peers/liggghts.py", "rigid",
                     "apt-get install -y liggghts"),
    "yade": Peer("yade", "Yade", "yade", "benchmarks/peers/yade.py", "flexible", "apt-get install -y yade"),
}


def check(where: str, spec: dict, scenes: dict) -> dict:
    """A ``[[peer]]`` table checked (ValueError names the key and what is allowed): a peer the bench
    knows, given the scene of one of the file's cases (``scenes``: label -> scene), of the fibre model
    and fill the peer's deck follows; returns {name, case}."""
    extra = sorted(set(spec) - {"name", "case"})
    if extra:
        raise ValueError(f"{where} {shown(extra[0])!r} is not a peer key; known: case, name")
    name, case = spec.get("name"), spec.get("case")
    if name not in KNOWN:
        raise ValueError(f"{where} name = {shown(repr(name))}: allowed: " + ", ".join(map(repr, KNOWN)))
    if case not in scenes:
        raise ValueError(f"{where} {name}: case = {shown(repr(case))}: allowed: a case label of the "
                         "file (" + ", ".join(map(repr, scenes)) + ")")
    model, fill = scenes[case]["fibre"]["model"], scenes[case]["pour"]["fill"]
    if model != KNOWN[name].model:
        raise ValueError(f"{where} {name}: case {case!r} has {model} fibres; allowed: a case of "
                         f"{KNOWN[name].model} fibres (the model {name} pours)")
    if fill != KNOWN[name].fill:
        raise ValueError(f"{where} {name}: case {case!r} has pour.fill = {fill!r}; allowed: a case "
                         f"of pour.fill = {KNOWN[name].fill!r} (the fill {name}'s deck follows)")
    return {"name": name, "case": case}


def checkout_file(rel: str) -> Path | None:
    """A file of the source checkout (``benchmarks/...``) under the working directory, else beside the
    package (an editable install); None in a wheel install without a checkout."""
    for top in (Path.cwd(), Path(__file__).resolve().parents[2]):
        if (top / rel).is_file():
            return top / rel
    return None


def script_arg(path: Path, cwd: Path) -> str:
    """``path`` as an argument of a benchmark script run in ``cwd``: relative to ``cwd`` when inside
    it, else absolute. The scripts' reports name their inputs as given, so a report of a run under
    the checkout reads the same on any machine."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(Path(cwd).resolve()))
    except ValueError:
        return str(p)


def missing(peer: Peer) -> str | None:
    """Why the bench cannot run the peer here, or None when it can."""
    if shutil.which(peer.executable) is None:
        return f"not installed (`{peer.install}`)"
    if checkout_file(peer.script) is None:
        return f"its deck {peer.script} is not here (a source checkout has it)"
    return None


def peer_dir(bench_dir: Path, name: str) -> Path:
    return Path(bench_dir) / PEERS_DIR / name


def run_peer(peer: Peer, scene, seeds: list[int], bench_dir: Path, jobs: int = 1, log=print) -> None:
    """Pour ``scene`` (a resolved Scene: the bench point's scene the peer is given) on the peer for each
    seed, ``jobs`` seeds side by side, then write its own report (``report.md``) over all of them. The
    peer's script keeps a finished run, so this resumes; a run cut short starts again."""
    script = checkout_file(peer.script)
    out = peer_dir(bench_dir, peer.name)
    out.mkdir(parents=True, exist_ok=True)
    scene_file = out / rd.SCENE
    rd.atomic_write(scene_file, scene.to_toml())
    cwd = script.parents[2]  # the checkout's top: the scripts import fibreflow and benchmarks/_study from there
    base = [sys.executable, str(script), script_arg(scene_file, cwd), "--count", str(scene["pour"]["count"]),
            "--out", script_arg(out, cwd)]

    def one(seed: int) -> None:
        with open(out / f"seed{seed}.log", "w") as f:
            p = subprocess.run(base + ["--seeds", str(seed), "--report", script_arg(out / f"seed{seed}.md", cwd)],
                               cwd=cwd, stdout=f, stderr=subprocess.STDOUT)
        if p.returncode:
            raise RuntimeError(f"peer {peer.name}, seed {seed}: exit {p.returncode}; see {out / f'seed{seed}.log'}")
        log(f"peer {peer.name}: seed {seed} done")

    log(f"peer {peer.name}: seeds {', '.join(map(str, seeds))} into {out}")
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        for f in [pool.submit(one, s) for s in seeds]:
            f.result()
    # every seed kept now: this call runs nothing anew and writes the peer's report over all of them
    with open(out / "report.log", "w") as f:
        p = subprocess.run(base + ["--seeds", *map(str, seeds), "--report", script_arg(out / "report.md", cwd)],
                           cwd=cwd, stdout=f, stderr=subprocess.STDOUT)
    if p.returncode:
        raise RuntimeError(f"peer {peer.name}, its report: exit {p.returncode}; see {out / 'report.log'}")


def peer_runs(bench_dir: Path) -> dict[str, list[tuple[str, dict, float]]]:
    """Each peer's runs in the bench directory that ended with a bed (settled or at max_time):
    (run name, its summary, the calibration scene's time of its sitting, NaN if none)."""
    found = {}
    root = Path(bench_dir) / PEERS_DIR
    for name in sorted(KNOWN):
        d = root / name
        if not d.is_dir():
            continue
        runs = []
        for r in sorted(p for p in d.iterdir() if p.is_dir()):
            s = rd.read_summary(r)
            if not s or s.get("status") not in ("settled", "max_time"):
                continue
            cal = rd.read_json(r / CALIBRATION).get("calibration_s", math.nan) if (r / CALIBRATION).is_file() \
                else math.nan
            runs.append((r.name, s, float(cal)))
        if runs:
            found[name] = runs
    return found
