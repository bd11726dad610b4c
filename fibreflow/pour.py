"""The pour-and-settle scene: what the deck is given and how the run is driven."""
from __future__ import annotations

import math

import numpy as np

from . import mechanics as mech
from .build import fibre_model, place_fibres
from .placement import layout, place
from .scene import Scene
from .single import base_context
from .timestep import choose_timestep


def pour_context(scene: Scene) -> tuple[dict, object, dict]:
    model = fibre_model(scene)
    lay = model.layout
    starts, axes, vel = place(scene, lay.axis_length)
    pl = layout(scene)
    R, d = pl["R"], lay.d
    box = np.array([[-R - d, R + d], [-R - d, R + d], [-2 * d, pl["top"] + lay.length + 2 * d]])
    system = place_fibres(model, starts, axes, box, vel)
    # contacts: a body may touch the floor, the wall and several neighbours; assume 4 at once
    dt, governs, limits = choose_timestep(scene["run"], model, contacts_per_body=4)
    c = scene["contact"]
    ctx = base_context(scene, model, system, dt, "pour.lmp.j2", governs)
    st = scene["settle"]
    ctx.update({
        "integrate_group": "all", "n_fibres": system.n_fibres,
        "k_n": model.contact_k, "k_t": model.contact_k, "restitution": mech.restitution(c["damping"]),
        "friction": c["friction"], "wall_friction": c["wall_friction"],
        "vessel_radius": R, "vessel_height": scene["vessel"]["height"], "gravity": mech.G_ACCEL,
        "dump_every": max(1, round(st["dump_interval"] / dt)),
    })
    plan = {
        "chunk_steps": max(1, round(st["check_interval"] / dt)),
        "max_steps": math.ceil(scene["run"]["max_time"] / dt),
        "hold_steps": math.ceil(st["hold_time"] / dt),
        "ke_per_fibre": st["ke_per_fibre"], "max_speed": st["max_speed"],
        "d": d, "R": R, "max_overlap": scene["run"]["max_overlap"], "warn_overlap": 0.05,
        "timestep": dt,
    }
    meta = {"model": model, "timestep_governs": governs, "timestep_limits": limits, "plan": plan}
    return ctx, system, meta


def read_dump_frame(path) -> tuple[list[str], np.ndarray]:
    """Columns and rows of a single-frame LAMMPS ``dump custom`` file (the final state)."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    head = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    cols = lines[head].split()[2:]
    data = np.loadtxt(lines[head + 1:], ndmin=2)
    return cols, data


def fibre_centres(path) -> np.ndarray:
    """Centre (mean sphere position) of every fibre in a dump frame, ordered by fibre id."""
    cols, data = read_dump_frame(path)
    mol = data[:, cols.index("mol")].astype(int)
    xyz = data[:, [cols.index(c) for c in ("x", "y", "z")]]
    ids = np.unique(mol)
    sums = np.zeros((ids.max() + 1, 3))
    np.add.at(sums, mol, xyz)
    counts = np.bincount(mol, minlength=ids.max() + 1)
    return sums[ids] / counts[ids, None]


def bed_height(path) -> float:
    """Height of the highest fibre centre above the floor (the paper's whole-bed measure)."""
    return float(fibre_centres(path)[:, 2].max())
