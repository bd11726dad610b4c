"""A peer for the bench (issue 11): the same rigid-fibre pour on LIGGGHTS-PUBLIC 3.8 (Debian package
`liggghts`), its final state measured by fibreflow's own analysis.

    .venv/bin/python benchmarks/peers/liggghts.py SCENE.toml [--seeds 1 2 3] [--out runs/out/peer_liggghts]
        [--count N] [--report FILE]

Each fibre is a multisphere clump of the spheres of fibreflow's LAMMPS chain (same count and
spacing), with the real spherocylinder's mass and inertia; the scene's linear contact (k, damping
ratio on two fibres' reduced mass, friction), vessel, stream rate, initial speed and random
orientation; fibreflow's LAMMPS chain's automatic step; fibreflow's rest rule checked at the scene's
check interval. What LIGGGHTS cannot express is listed in the report (`DIFFERENCES`). The deck is
`liggghts_pour.in.j2` beside this file; each run's directory keeps the rendered `in.liggghts`, its
log, and a fibreflow run directory (scene.toml, final.dump, summary.json, results.h5) that
`fibreflow analyse` reads like any other.
"""
from __future__ import annotations

import math
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import jinja2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/_study.py

from _peer import as_run_dir, main as peer_main  # noqa: E402 (beside this file: on sys.path as a script)
from fibreflow import rundir as rd  # noqa: E402

HERE = Path(__file__).resolve().parent
DIFFERENCES = [
    "fibres are let go in a fixed slab above the bed's expected top (LIGGGHTS's insert/rate/region cannot "
    "follow the bed as fibreflow's stream does), so they land faster",
    "the contact damping coefficient is set for the scene's damping ratio on two fibres' reduced mass; "
    "at the walls the same coefficient acts on one fibre's mass, a damping ratio sqrt(2) times the scene's "
    "(if LIGGGHTS takes the clumps' masses as the effective mass, as its multisphere documentation says)",
    "one friction coefficient for fibre-fibre and fibre-wall contacts (the scene's fibre-fibre one)",
    "no angular-velocity limit (LIGGGHTS has none)",
    "the kinetic energy of the rest rule is that of the clumps' spheres (LIGGGHTS's compute ke), not of the bodies",
]


def render(scene, seed: int, count: int) -> tuple[str, dict]:
    from fibreflow.engines.lammps.model import fibre_model
    from fibreflow.engines.lammps.timestep import choose_timestep

    if scene["fibre"]["model"] != "rigid":
        raise SystemExit(f"{scene.data['']['name']}: the LIGGGHTS peer models rigid fibres only (fibre.model)")
    fm = fibre_model(scene)
    lay, body, k = fm.layout, fm.body, fm.contact_k
    d, L, R = lay.d, lay.length, scene["vessel"]["diameter"] / 2.0
    c, p, run, st = scene["contact"], scene["pour"], scene["run"], scene["settle"]
    dt = choose_timestep(run | {"timestep": "auto"}, fm, contacts_per_body=4)[0]
    zeta = c["damping"]
    gamma = 2.0 * zeta * math.sqrt(k / (body.mass / 2.0))  # LIGGGHTS multiplies by m_eff
    offsets = lay.s - lay.axis_length / 2.0
    # the bed's expected top: the fibres' volume at a packing fraction of 0.15, from the floor
    v_fibre = math.pi / 4 * d * d * (L - d) + math.pi / 6 * d ** 3
    top_bed = count * v_fibre / 0.15 / (math.pi * R * R)
    check_steps = max(1, round(run["check_interval"] / dt))
    values = dict(
        name=scene.data[""]["name"], n=lay.n_spheres, max_speed=st["max_speed"], ke=st["ke_per_fibre"],
        hold=max(1, math.ceil(st["hold_time"] / (check_steps * dt))), box=R + d, top=top_bed + 2 * L + 0.5,
        skin=d / 2, k=k, gamma=gamma, friction=c["friction"], dt=dt, R=R, density=scene["fibre"]["density"],
        spheres=" ".join(f"{float(s)!r} 0 0 {float(d) / 2!r}" for s in offsets), mass=body.mass, i_axial=body.i_axial,
        i_transverse=body.i_transverse, r_ins=R - L / 2 - d, z_lo=top_bed + L / 2, z_hi=top_bed + 1.5 * L,
        seed=[86028157, 49979693, 67867967, 32452867, 15485867][(seed - 1) % 5], count=count,
        rate=p["arrival_rate"] * math.pi * R * R, insert_every=max(1, round(0.01 / dt)), u0=p["initial_speed"],
        check_steps=check_steps, max_steps=math.ceil(run["max_time"] / dt))
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(HERE)), undefined=jinja2.StrictUndefined)
    return env.get_template("liggghts_pour.in.j2").render(**values), values


def to_fibreflow(out: Path, scene, values: dict, steps: int, wall: float, status: str) -> dict:
    """The LIGGGHTS final state as a fibreflow run directory (one element row per fibre) and its analysis."""
    cols = None
    rows = []
    for line in (out / "final.liggghts").read_text().splitlines():
        if line.startswith("ITEM: ATOMS"):
            cols = line.split()[2:]
        elif cols and line.strip():
            rows.append([float(x) for x in line.split()])
    a = np.array(rows)
    a = a[np.argsort(a[:, cols.index("id")])]
    n = values["n"]
    if len(a) % n:
        raise RuntimeError(f"{len(a)} spheres are not whole fibres of {n}")
    xyz = a[:, [cols.index(c) for c in ("x", "y", "z")]].reshape(-1, n, 3)
    vel = a[:, [cols.index(c) for c in ("vx", "vy", "vz")]].reshape(-1, n, 3)
    # each clump's spheres were inserted in order: its ends are its first and last (checked)
    ends_a, ends_b = xyz[:, 0], xyz[:, -1]
    length = np.linalg.norm(ends_b - ends_a, axis=1)
    axis_len = scene["fibre"]["aspect_ratio"] * scene["fibre"]["diameter"] - scene["fibre"]["diameter"]
    if not np.allclose(length, axis_len, rtol=1e-4):
        raise RuntimeError("a clump's first and last spheres are not its ends: cannot rebuild the fibres")
    nf = len(xyz)
    R, d = values["R"], scene["fibre"]["diameter"]
    box = [[-R - d, R + d], [-R - d, R + d], [-2 * d, values["top"]]]
    # LIGGGHTS integrates the clumps' spheres: its atom-steps, as fibreflow's LAMMPS chain counts them
    extra = {"atom_steps_per_s": nf * n * steps / wall}
    if (out / "peak_memory_mb").exists():  # measured when the run was made (not for runs made before)
        extra["peak_memory_mb"] = float((out / "peak_memory_mb").read_text())
    return as_run_dir(out, scene, "liggghts", steps, box, np.arange(1, nf + 1), np.ones(nf), xyz.mean(axis=1),
                      ends_a, ends_b, vel.mean(axis=1), values["dt"], steps * values["dt"], wall, status, extra)


def run(scene, out: Path, seed: int, count: int) -> dict:
    if shutil.which("liggghts") is None:
        raise SystemExit("liggghts is not installed (apt-get install -y liggghts)")
    out.mkdir(parents=True, exist_ok=True)
    deck, values = render(scene, seed, count)
    done = rd.read_summary(out) if (out / rd.SUMMARY).exists() else None
    if done and "vf_sensor" in done and (out / "in.liggghts").exists() and (out / "in.liggghts").read_text() == deck:
        return done  # this deck has run here: kept
    m = re.search(r"FIBREFLOW_END step (\d+) .* quiet (\d+)", (out / "log.liggghts").read_text()) \
        if (out / "log.liggghts").exists() and (out / "final.liggghts").exists() and \
        (out / "in.liggghts").exists() and (out / "in.liggghts").read_text() == deck else None
    if m:  # ran to its end, not yet analysed: the wall time is in its own record
        wall = float((out / "wall_time_s").read_text())
        status = "settled" if int(m.group(2)) >= values["hold"] else "max_time"
        return to_fibreflow(out, scene, values, int(m.group(1)), wall, status)
    (out / "in.liggghts").write_text(deck)
    t0 = time.perf_counter()
    p = subprocess.run(["liggghts", "-in", "in.liggghts", "-log", "log.liggghts", "-echo", "none"], cwd=out,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    (out / "wall_time_s").write_text(f"{wall!r}\n")
    # LIGGGHTS's peak resident memory (Linux reports KiB): this process's only child when it runs one
    # seed, as the bench runs it (with several seeds, the largest of them so far)
    (out / "peak_memory_mb").write_text(f"{resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0!r}\n")
    m = re.search(r"FIBREFLOW_END step (\d+) atoms (\d+) vmax (\S+) ke_per_fibre (\S+) quiet (\d+)", p.stdout)
    if p.returncode or not m:
        raise RuntimeError(f"liggghts failed (exit {p.returncode}): {p.stdout[-800:]}{p.stderr[-400:]}")
    steps, quiet = int(m.group(1)), int(m.group(5))
    status = "settled" if quiet >= values["hold"] else "max_time"
    return to_fibreflow(out, scene, values, steps, wall, status)


def main(argv=None) -> int:
    return peer_main(argv, name="LIGGGHTS", script="benchmarks/peers/liggghts.py", doc=__doc__,
                     default_out="runs/out/peer_liggghts", run=run, differences=DIFFERENCES,
                     beside_help="a fibreflow sweep directory of the same scene (runs/sweeps/peer_rigid_l10.toml): "
                                 "its engines' rows and the wall-time ratios beside LIGGGHTS's")


if __name__ == "__main__":
    raise SystemExit(main())
