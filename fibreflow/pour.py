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


FILL_END_FRACTION = 0.02
CAP_FRACTION = 0.05
# across the fibre the drag is ten times gentler: at 0.05 per step it pumped energy into a resting
# bed of 30 rigid fibres (they never settled; cause not found), at 0.005 the same bed settles
CAP_FRACTION_ACROSS = 0.005


def pour_context(scene: Scene) -> tuple[dict, object, dict]:
    model = fibre_model(scene)
    lay = model.layout
    starts, axes, vel, layer_of = place(scene, lay.axis_length)
    pl = layout(scene)
    R, d = pl["R"], lay.d
    box = np.array([[-R - d, R + d], [-R - d, R + d], [-2 * d, pl["top"]]])
    moving = np.where((layer_of == 0)[:, None], vel, 0.0)  # parked fibres wait at rest
    system = place_fibres(model, starts, axes, box, moving)
    system.v_release = np.repeat(vel, lay.n_spheres, axis=0)
    # atoms of a layer are contiguous (fibres are ordered by layer): id ranges, lowest centres
    ns = lay.n_spheres
    layers = []
    for k in range(pl["layers"]):
        fib = np.flatnonzero(layer_of == k)
        first, last = fib[0] * ns, (fib[-1] + 1) * ns  # atom index range [first, last)
        layers.append({"ids": f"{first + 1}:{last}", "fibres": [int(fib[0]), int(fib[-1]) + 1],
                       "n_fibres": int(len(fib)), "zmin": float(system.x[first:last, 2].min())})
    # contacts: a body may touch the floor, the wall and several neighbours; assume 4 at once
    dt, governs, limits = choose_timestep(scene["run"], model, contacts_per_body=4)
    c = scene["contact"]
    ctx = base_context(scene, model, system, dt, "pour.lmp.j2", governs)
    st, run = scene["settle"], scene["run"]
    ctx.update({
        # rigid bodies: every fibre, parked ones at rest; a beam chain: the released spheres only
        "integrate_group": "released" if model.kind == "beam" else "all", "moving_group": "released",
        "n_fibres": system.n_fibres, "layers": layers,
        "k_n": model.contact_k, "k_t": model.contact_k, "restitution": mech.restitution(c["damping"]),
        "friction": c["friction"], "wall_friction": c["wall_friction"],
        "vessel_radius": R, "vessel_height": scene["vessel"]["height"], "gravity": mech.G_ACCEL,
        "dump_every": max(1, round(run["dump_interval"] / dt)),
    })
    # the angular-velocity limit acts on rigid bodies (fibres or elements); a beam chain has none
    w_fill, w_settle = run["omega_limit_fill"], run["omega_limit_settle"]
    cap = ctx["rigid"] != "none" and (w_fill > 0 or w_settle > 0)
    i_axial = model.body.i_axial if model.kind == "rigid" else 0.4 * model.element.mass * (d / 2) ** 2
    per_body = lay.n_spheres if model.kind == "rigid" else max(lay.per_elem, 1)
    ctx.update({
        "omega_cap": cap, "omega_fill": w_fill if w_fill > 0 else 1e30,
        # drags that take CAP_FRACTION of the spin per step: about the axis (torque on the spheres,
        # from the body's axial inertia) and across it (forces against the spheres' rotation)
        "cap_gamma": CAP_FRACTION * i_axial / (per_body * dt),
        "cap_beta": CAP_FRACTION_ACROSS / dt,
    })
    u0 = scene["pour"]["initial_speed"]
    ke_impact = 0.5 * model.body.mass * (u0 * u0 + 2 * mech.G_ACCEL * pl["drop"])
    plan = {
        "layers": layers, "drop": pl["drop"],
        "release_ke": scene["pour"]["release_fraction"] * ke_impact,
        # and not before the last layer can have fallen its drop height: at the start of a tall fall
        # the kinetic energy is below release_ke too
        "release_min_steps": fall_steps(scene, pl["drop"], dt),
        "model_kind": model.kind, "rigid_parked": "rigid_parked.txt",
        # the fill ends when the kinetic energy per fibre has fallen to FILL_END_FRACTION of its peak:
        # the last layer has landed
        "omega_cap": cap, "omega_settle": w_settle if w_settle > 0 else 1e30, "fill_end_fraction": FILL_END_FRACTION,
        "chunk_steps": (chunk := max(1, round(run["check_interval"] / dt))),
        # restart files at whole chunks, so that a resumed run checks where the first one did
        "checkpoint_chunks": max(1, round(run["checkpoint_interval"] / dt / chunk)),
        "max_steps": math.ceil(scene["run"]["max_time"] / dt),
        "hold_steps": math.ceil(st["hold_time"] / dt),
        "ke_per_fibre": st["ke_per_fibre"], "max_speed": st["max_speed"],
        "d": d, "R": R, "max_overlap": scene["run"]["max_overlap"], "warn_overlap": 0.05,
        "timestep": dt,
    }
    meta = {"model": model, "timestep_governs": governs, "timestep_limits": limits, "plan": plan}
    return ctx, system, meta


def fall_steps(scene: Scene, drop: float, dt: float) -> int:
    """Steps a layer released at pour.initial_speed takes to fall ``drop`` under gravity."""
    u0 = scene["pour"]["initial_speed"]
    return math.ceil((-u0 + math.sqrt(u0 * u0 + 2 * mech.G_ACCEL * drop)) / mech.G_ACCEL / dt)


def read_dump_frame(path) -> tuple[list[str], np.ndarray]:
    """Columns and rows of a single-frame LAMMPS ``dump custom`` file (the final state)."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    head = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    cols = lines[head].split()[2:]
    data = np.loadtxt(lines[head + 1:], ndmin=2)
    return cols, data


def final_bed_height(path) -> float:
    """Bed height of a dump frame, with the analysis's definition (highest released fibre centre)."""
    from .analysis.fibres import FibreFrame
    from .analysis.packing import bed_height

    cols, data = read_dump_frame(path)
    col = {c: data[:, i] for i, c in enumerate(cols)}
    if "ax" in col:  # reference engine: element end points
        ff = FibreFrame.from_elements(col["id"], col["mol"], col["elem"], data[:, [cols.index(c) for c in ("ax", "ay", "az")]],
                                      data[:, [cols.index(c) for c in ("bx", "by", "bz")]],
                                      col.get("released", np.ones(len(data))), 2 * float(col["radius"][0]), 1)
        return bed_height(ff)
    ff = FibreFrame.from_arrays(col["id"], col["mol"], col["elem"], data[:, [cols.index(c) for c in "xyz"]],
                                col.get("released", np.ones(len(data))), 2 * float(col["radius"][0]), 1)
    return bed_height(ff)


def truncate_dump(path, before_step: int) -> int:
    """Keep only the complete frames of a dump file with timestep < ``before_step`` (a resumed run
    writes the rest again). Rewrites the file atomically; returns the number of frames kept."""
    from pathlib import Path

    from .rundir import atomic_write

    path = Path(path)
    if not path.exists():
        return 0
    lines = path.read_text().splitlines(keepends=True)
    keep, i, frames = 0, 0, 0
    while i < len(lines) and lines[i].startswith("ITEM: TIMESTEP"):
        try:
            step = int(lines[i + 1])
            n = int(lines[i + 3])
        except (IndexError, ValueError):
            break
        end = i + 9 + n
        if step >= before_step or end > len(lines) or not lines[end - 1].endswith("\n"):
            break
        i = keep = end
        frames += 1
    atomic_write(path, "".join(lines[:keep]))
    return frames
