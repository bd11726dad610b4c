"""Behaviour unchanged? Runs a fixed set of small scenes on both engines and fingerprints what
they leave: the rendered decks (version line masked), the final state and dump frames (bytes), and
summary.json without its volatile keys (times, speeds, versions). ``record`` writes the
fingerprints to a JSON file; ``check`` reruns and lists every difference (exit code 1 if any).

    .venv/bin/python tools/behaviour_check.py record /tmp/before.json
    .venv/bin/python tools/behaviour_check.py check /tmp/before.json

Use it around a change that must not change results (a refactor): bit for bit where the run is
deterministic (one rank, same seed)."""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
import tempfile
from pathlib import Path

SCENES = {
    "pour_joints": {"scene": "pour", "fibre": {"aspect_ratio": 10.0}},
    "pour_rigid": {"scene": "pour", "fibre": {"aspect_ratio": 10.0, "model": "rigid"},
                   "run": {"omega_limit_fill": 12.566370614359172, "omega_limit_settle": 0.6283185307179586}},
    "pour_beam": {"scene": "pour", "fibre": {"aspect_ratio": 10.0, "flex_mode": "beam"}},
    "pour_joints_limit": {"scene": "pour", "fibre": {"aspect_ratio": 10.0},
                          "run": {"omega_limit_fill": 12.566370614359172, "omega_limit_settle": 0.6283185307179586}},
    "pour_reference": {"scene": "pour", "engine": "reference", "fibre": {"aspect_ratio": 10.0}},
    "pour_reference_rigid": {"scene": "pour", "engine": "reference", "fibre": {"aspect_ratio": 10.0, "model": "rigid"}},
    "bend_joints": {"scene": "bend", "bend": {"gravity_scale": 0.05}},
    "bend_beam": {"scene": "bend", "fibre": {"flex_mode": "beam", "aspect_ratio": 10.0}, "bend": {"gravity_scale": 0.05}},
    "torsion_joints": {"scene": "torsion"},
    "bend_reference": {"scene": "bend", "engine": "reference", "bend": {"gravity_scale": 0.05}},
    "torsion_reference": {"scene": "torsion", "engine": "reference"},
}
POUR = {"vessel": {"diameter": 0.21, "height": 2.0}, "pour": {"count": 30}, "seed": 3,
        "run": {"max_time": 3.0, "dump_interval": 0.2}}
# what the machine and the moment decide: times, speeds, memory (a first numba compile alone adds
# 200 MB), versions
VOLATILE = {"wall_time_s", "atom_steps_per_s", "fibre_steps_per_s", "versions", "_skipped", "wall_parts_s",
            "peak_memory_mb", "worker_peak_memory_mb", "lammps_sections_s", "threaded_share"}
FILES = ("in.lammps", "final.dump", "dump.lammpstrj", "bend_dynamic.txt", "bend_static.txt",
         "torsion_static.txt", "torsion_free.txt", "data.fibres", "rigid_bodies.txt")


def scene_raw(name: str) -> dict:
    raw = {"name": name, **SCENES[name]}
    if raw["scene"] == "pour":
        for k, v in POUR.items():
            raw[k] = {**v, **raw.get(k, {})} if isinstance(v, dict) else raw.get(k, v)
    return raw


def fingerprint(rundir: Path) -> dict:
    out = {}
    for f in FILES:
        p = rundir / f
        if p.exists():
            text = p.read_bytes()
            if f == "in.lammps":
                text = re.sub(rb"^# fibreflow \S+:.*$", b"# <masked>", text, flags=re.M)
            out[f] = hashlib.sha256(text).hexdigest()[:16]
    s = json.loads((rundir / "summary.json").read_text())
    out["summary"] = {k: v for k, v in s.items() if k not in VOLATILE}
    return out


def run_all(work: Path, only: list[str] | None) -> dict:
    from fibreflow.run import run_scene
    from fibreflow.scene import resolve

    prints = {}
    for name in SCENES:
        if only and name not in only:
            continue
        out = work / name
        run_scene(resolve(scene_raw(name)), out)
        prints[name] = fingerprint(out)
        print(f"{name}: done", file=sys.stderr)
    return prints


def diff(a, b, path=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                yield f"{path}{k}: only in {'before' if k in a else 'after'}"
            else:
                yield from diff(a[k], b[k], f"{path}{k}.")
    elif a != b:
        yield f"{path[:-1]}: {a!r} -> {b!r}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("record", "check"))
    ap.add_argument("file")
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        got = run_all(Path(tmp), a.only)
    if a.mode == "record":
        Path(a.file).write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
        return 0
    before = json.loads(Path(a.file).read_text())
    if a.only:
        before = {k: v for k, v in before.items() if k in a.only}
    lines = list(diff(before, got))
    print("\n".join(lines) if lines else "no difference")
    return 1 if lines else 0


if __name__ == "__main__":
    sys.exit(main())
