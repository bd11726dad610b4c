"""The atoms of fibres entering a LAMMPS pour (a stream's or a column's): where each sphere goes,
its velocity, and, for rigid fibres, each new body's exact mass properties for fix rigid/small's
infile. Pure arithmetic on the plan; the worker hands the results to LAMMPS."""
from __future__ import annotations

import numpy as np


def atoms_of(plan: dict, entries: list) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(atom ids, positions (n, 3), velocities (n, 3), LAMMPS id ranges) of the entering fibres:
    each sphere at start + s axis along the chain, all moving with the fibre's velocity."""
    ns, s = plan["spheres"], np.asarray(plan["chain_s"], float)
    ids, x, v, ranges = [], [], [], []
    for f, start, axis, vel in entries:
        first = f * ns + 1
        ids.append(np.arange(first, first + ns))
        x.append(np.asarray(start)[None, :] + s[:, None] * np.asarray(axis)[None, :])
        v.append(np.tile(vel, (ns, 1)))
        ranges.append(f"{first}:{first + ns - 1}")
    return np.concatenate(ids), np.concatenate(x), np.concatenate(v), " ".join(ranges)


def body_lines(plan: dict, entries: list) -> dict[int, str]:
    """fix rigid/small infile lines of rigid fibres entering, keyed by body (molecule) id: the real
    spherocylinder's mass, centre, inertia tensor about the fibre's axis, velocity, no spin."""
    b = plan["body"]
    half = 0.5 * float(np.asarray(plan["chain_s"])[-1])
    out = {}
    for f, start, axis, vel in entries:
        u = np.asarray(axis, float)
        c = np.asarray(start, float) + half * u
        inertia = b["i_transverse"] * np.eye(3) + (b["i_axial"] - b["i_transverse"]) * np.outer(u, u)
        vals = [b["mass"], *c, inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                inertia[1, 2], *vel, 0.0, 0.0, 0.0]
        out[f + 1] = f"{f + 1} " + " ".join(repr(float(x)) for x in vals) + " 0 0 0"
    return out


def id_ranges(fibres: list[int], spheres: int) -> str:
    """LAMMPS atom-id ranges ("1:36 55:72") of the fibres (0-based indices, atoms numbered fibre by
    fibre), contiguous fibres merged into one range."""
    out, run = [], None
    for f in sorted(set(int(x) for x in fibres)):
        if run and f == run[1] + 1:
            run[1] = f
        else:
            if run:
                out.append(run)
            run = [f, f]
    if run:
        out.append(run)
    return " ".join(f"{a * spheres + 1}:{(b + 1) * spheres}" for a, b in out)


# LAMMPS's record of the rigid bodies (written beside a restart file, FILE.rigid, in fix rigid/small's
# infile format) and the infile fibreflow writes anew from it when bodies come and go
RIGID_RECORD = "release.tmp.rigid"
BODIES_FILE = "release_bodies.txt"
# an infile line's columns: id mass xcm ycm zcm ixx iyy izz ixy ixz iyz vxcm vycm vzcm lx ly lz ixcm iycm izcm
_MOTION = slice(11, 17)


def read_bodies(path) -> dict[int, str]:
    """The bodies of a rigid record or infile, each line keyed by its body (molecule) id."""
    from pathlib import Path

    lines = [l for l in Path(path).read_text().splitlines() if l.strip() and l[0] != "#"]
    return {int(l.split()[0]): l for l in lines[1:]}


def write_bodies(path, bodies: dict[int, str], why: str) -> None:
    from pathlib import Path

    Path(path).write_text(f"# fibreflow: rigid bodies {why}\n{len(bodies)}\n"
                          + "\n".join(bodies[i] for i in sorted(bodies)) + "\n")


def at_rest(line: str) -> str:
    """An infile line with the body's velocity and angular momentum zero (a sleeper's, kept for when
    it wakes where it slept)."""
    v = line.split()
    v[_MOTION] = ["0.0"] * 6
    return " ".join(v)
