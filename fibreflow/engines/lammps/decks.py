"""What each LAMMPS deck is given: the contexts the templates (templates/) are rendered with, for
the bend and torsion tests (the paper's Figs 2 and 3) and the pour, with the chain-model theory the
single-fibre tests are compared with."""
from __future__ import annotations

import math

import numpy as np

from ... import dumps, mechanics as mech
from ... import rundir as rd
from ...plan.fill import layout, place
from ...plan.fill import LOOSEST_BED
from ...plan import sleep as sleep_rule
from ...plan.pour import feed_plan, layer_fibres, pour_plan
from ...plan.single import SAMPLES_PER_PERIOD, damping_theory
from ...scene import Scene, SceneError, mode_damping, omega_limits_applied
from .model import FibreModel, bending_dashpot_ratio, bond_coeff_values, fibre_model
from .system import System, place_fibres
from .timestep import choose_timestep

# the worker's steps (templates/pour_steps.lmp.j2), each rendered to pour_<step>.lmp
STEPS_TEMPLATE = "pour_steps.lmp.j2"
STEPS = ("chunk", "release", "release_bodies", "enter", "bodies", "sleep", "wake", "sleep_forces", "checkpoint", "final")
CAP_FRACTION = 0.05
# across the fibre the drag is ten times gentler: at 0.05 per step it pumped energy into a resting
# bed of 30 rigid fibres (they never settled; cause not found), at 0.005 the same bed settles
CAP_FRACTION_ACROSS = 0.005
# steps between the deck's overlap watches (fix halt on run.max_overlap, templates/pour.lmp.j2): the
# checks alone are hundreds of steps apart and saw a 5 m/s impact's 0.28 d as 0.09 d, where a contact
# at the automatic step lasts about ten steps. Floor and wall every 2 steps, pairs every 4: about 2%
# and a few % of the stepping (tests/test_stability_hard.py; measured beside other jobs)
OVERLAP_PAIR_EVERY = 4
OVERLAP_WALL_EVERY = 2
# steps between a beam chain's deformation drags (fibre.mode_damping; pour_context), each then that
# many steps' worth: evaluated at every step (and with its formulas nested) it made an 80-fibre beam
# pour's first 0.9 s take 64 s of wall time against 21 s without it; every 10 steps, 22 s
MODE_DRAG_EVERY = 10
# steps between run.sleep's wake watches (templates/pour.lmp.j2): a contact at the automatic step
# lasts about ten steps, so a sleeper struck is woken within half of one
SLEEP_WATCH_EVERY = 5


def _ids(mask: np.ndarray) -> str:
    """A LAMMPS id range for a contiguous block of atoms (1-based)."""
    idx = np.flatnonzero(mask) + 1
    assert len(idx) and np.all(np.diff(idx) == 1), "clamp and drive groups are contiguous"
    return f"{idx[0]}:{idx[-1]}"


def clamp_mask(model: FibreModel, section: dict) -> np.ndarray:
    clamp = section["clamp"]
    if clamp == "auto":
        clamp = "first_element" if model.kind == "joints" else "first_sphere"
    if clamp == "first_element":
        return model.layout.elem == 1
    mask = np.zeros(model.n_spheres, bool)
    mask[0] = True
    return mask


def single_system(model: FibreModel) -> System:
    """One fibre along +x from the origin, in a closed box with room to bend and twist."""
    L = model.layout.length
    box = np.array([[-L, 2 * L], [-L, L], [-2 * L, L]])
    return place_fibres(model, [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], box)


# ------------------------------------------------------------------ theory
def bend_theory(scene: Scene, model: FibreModel, clamp: np.ndarray) -> dict:
    th = _bend_statics(scene, model, clamp)
    th.update(damping_theory(bending_dashpot_ratio(model), th["period_theory"]))
    return th


def _bend_statics(scene: Scene, model: FibreModel, clamp: np.ndarray) -> dict:
    f = scene["fibre"]
    g = mech.G_ACCEL * scene["bend"]["gravity_scale"]
    lay, d = model.layout, model.layout.d
    EI = f["young_modulus"] * mech.second_moment(d)
    if model.kind == "joints":
        m = lay.per_elem
        com = np.array([np.average(lay.s[e * m:(e + 1) * m], weights=model.mass[e * m:(e + 1) * m])
                        for e in range(lay.n_elem)])
        masses = np.full(lay.n_elem, model.element.mass)
        kb = model.bond_types[0]["kb"]
        ks = model.bond_types[0]["ks"]
        delta = mech.link_chain_tip_deflection(lay.joint_s, com, masses, kb, lay.axis_length, g, k_shear=ks)
        _, M, K = mech.link_chain_matrices(lay.joint_s, com, masses, np.full(lay.n_elem, model.element.i_transverse), kb)
        return {"theory": delta, "theory_name": "rigid links with rotational springs, small deflection (Appendix A)",
                "period_theory": mech.lowest_period(M, K), "period_theory_name": "linearised link chain, lowest mode"}
    x_c = lay.s[np.flatnonzero(clamp)[-1]]
    length = lay.axis_length - x_c
    rho = f["density"]
    q = rho * mech.area(d) * g
    tip = rho * (2.0 / 3.0) * math.pi * (d / 2.0) ** 3 * g  # the free end's hemispherical cap
    kGA = mech.shear_coefficient(mech.poisson_ratio(f["young_modulus"], f["shear_modulus"])) * f["shear_modulus"] * mech.area(d)
    return {
        "theory": mech.cantilever_uniform(q, length, EI, kGA, tip),
        "theory_name": "Timoshenko cantilever, uniform load plus end cap",
        "theory_euler_bernoulli": mech.cantilever_uniform(q, length, EI, None, tip),
        "period_theory": mech.cantilever_period(EI, rho * mech.area(d), length, tip / g),
        "period_theory_name": "Euler-Bernoulli cantilever, first mode, end cap as tip mass (Rayleigh)",
    }


def torsion_inertia_chain(model: FibreModel, clamp: np.ndarray, real: bool) -> tuple[list, list]:
    """Axial inertias of the free bodies from the clamp outwards and the springs between them."""
    lay, r = model.layout, model.layout.d / 2.0
    if model.kind == "joints":
        i_e = model.element.i_axial if real else 0.4 * model.element.mass * r * r
        kt = model.bond_types[0]["kt"]
        n_free = lay.n_elem - 1
        return [i_e] * n_free, [kt] * n_free
    first = np.flatnonzero(clamp)[-1] + 1
    masses = model.mass[first:]
    kt = model.bond_types[0]["kt"]
    if real:  # the spherocylinder's axial inertia shared as its mass is
        body = model.body
        inert = list(masses / model.mass.sum() * body.i_axial)
    else:
        inert = list(0.4 * masses * r * r)
    return inert, [kt] * len(masses)


def torsion_period(model: FibreModel, clamp: np.ndarray, real: bool) -> float:
    inert, springs = torsion_inertia_chain(model, clamp, real)
    M, K = mech.torsion_chain_matrices(inert, springs)
    return mech.lowest_period(M, K)


def torsion_length(model: FibreModel, clamp: np.ndarray) -> float:
    """Length of shaft between the held end and the turned end."""
    lay = model.layout
    if model.kind == "joints":
        return (lay.n_elem - 1) * lay.L_e
    return lay.axis_length - lay.s[np.flatnonzero(clamp)[-1]]


# ------------------------------------------------------------------ deck context
def base_context(scene: Scene, model: FibreModel, system: System, dt: float, template: str,
                 governs: str = "set in the scene") -> dict:
    from ... import __version__

    lay = model.layout
    rigid = {"joints": "element", "rigid": "fibre", "beam": "none"}[model.kind]
    reach = lay.length / 2.0 + 2 * lay.d if rigid == "fibre" else (lay.L_e / 2.0 + 2 * lay.d if rigid == "element" else 0.0)
    return {
        "version": __version__, "name": scene.name, "kind": scene.kind, "model": model.kind,
        "template": template, "data_file": "data.fibres", "rigid_file": "rigid_bodies.txt", "restart_file": "",
        "boundary": "f f f", "n_elem": lay.n_elem,
        "bond_types": [bond_coeff_values(bt) for bt in model.bond_types],
        "rigid": rigid, "body_custom": "v_body", "comm_cutoff": max(reach, 2.0 * lay.spacing + lay.d, 2 * lay.d),
        # skin 0.4 d: half the rebuilds of 0.2 d (docs/model.md), and short of the parked grid's 1.5 d
        "skin": 0.4 * lay.d, "timestep": dt,
        "timestep_note": ("set in the scene" if governs == "set in the scene" else
                          f"auto: {scene['run']['timestep_safety']:g} x the {governs} limit"), "thermo_interval": scene["run"]["thermo_interval"],
        "contacts": scene.kind == "pour", "gravity": 0.0, "integrate_at_start": True, "feeding": False, "thermo_columns": " v_ke_fibre c_vmax v_zmax" if scene.kind == "pour" else "",
    }


def bend_context(scene: Scene) -> tuple[dict, System, dict]:
    model = fibre_model(scene)
    system = single_system(model)
    sec = scene["bend"]
    clamp = clamp_mask(model, sec)
    theory = bend_theory(scene, model, clamp)
    dt, governs, limits = choose_timestep(scene["run"], model)
    T = theory["period_theory"]
    ctx = base_context(scene, model, system, dt, "bend.lmp.j2", governs)
    free = ~clamp
    # viscous force -gamma v on every free sphere: settle_damping of critical on mode 1
    gamma = 2.0 * sec["settle_damping"] * (2 * math.pi / T) * model.mass[free].sum() / free.sum()
    ctx.update({
        "clamp_ids": _ids(clamp), "held_groups": "clamp", "integrate_group": "free", "moving_group": "free",
        "tip_id": model.n_spheres,
        "gravity": mech.G_ACCEL * sec["gravity_scale"],
        "sample_every": max(1, int(T / dt / SAMPLES_PER_PERIOD)),
        "steps_dynamic": math.ceil(sec["periods"] * T / dt),
        "steps_static": math.ceil(sec["settle_periods"] * T / dt),
        "settle_gamma": gamma,
    })
    meta = {"model": model, "theory": theory, "timestep_governs": governs, "timestep_limits": limits}
    return ctx, system, meta


def torsion_context(scene: Scene) -> tuple[dict, System, dict]:
    model = fibre_model(scene)
    system = single_system(model)
    sec = scene["torsion"]
    clamp = clamp_mask(model, sec)
    drive = (model.layout.elem == model.layout.n_elem) if model.kind == "joints" else np.arange(model.n_spheres) == model.n_spheres - 1
    dt, governs, limits = choose_timestep(scene["run"], model)
    # the period while the far end is held (both ends fixed) sets the ramp and the settling
    T_held = torsion_period(model, clamp, real=False)  # fixed-free: the longest torsional period
    inert, _ = torsion_inertia_chain(model, clamp, real=False)
    phi = sec["twist_angle"]
    steps_ramp = math.ceil(sec["ramp_periods"] * T_held / dt)
    free_mask = ~(clamp | drive)
    gamma_rot = 2.0 * sec["settle_damping"] * (2 * math.pi / T_held) * sum(inert[:-1] or inert) / max(1, free_mask.sum())
    ctx = base_context(scene, model, system, dt, "torsion.lmp.j2", governs)
    ctx.update({
        "clamp_ids": _ids(clamp), "drive_ids": _ids(drive), "held_groups": "clamp drive",
        "integrate_group": "free", "moving_group": "free",
        "axis_point": [0.0, 0.0, 0.0], "twist_axis": [1.0 if phi >= 0 else -1.0, 0.0, 0.0],
        "rotate_period": 2 * math.pi * steps_ramp * dt / abs(phi) if phi else 1e30,
        "steps_ramp": steps_ramp,
        "steps_static": math.ceil(sec["settle_periods"] * T_held / dt),
        "steps_free": math.ceil(1.1 * sec["periods"] * T_held / dt),
        "sample_every": max(1, int(T_held / dt / SAMPLES_PER_PERIOD)),
        "settle_gamma_rot": gamma_rot,
    })
    theory = {
        "period_theory": T_held,
        "period_theory_name": "fixed-free torsion chain of the model's bodies, lowest mode",
        "period_theory_real_fibre": torsion_period(model, clamp, real=True),
        "length": torsion_length(model, clamp),
    }
    meta = {"model": model, "kind": model.kind, "theory": theory, "timestep_governs": governs,
            "timestep_limits": limits, "twist_angle": phi}
    return ctx, system, meta


def park(n: int, model: FibreModel, R: float, z0: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(first-sphere centres, axes, top) of n fibres parked upright above ``z0``, on a hexagonal grid
    too far apart for any two to be neighbours (pitch 1.5 d > the list's reach d + skin, 1.4 d), layer upon
    layer: where a stream's or a column's fibres wait before they enter. They are not integrated,
    take no part in contacts and their bonds are off (templates/pour.lmp.j2), so they cost nothing."""
    from ...plan.fill import _grid

    d, L = model.layout.d, model.layout.length
    pts = _grid(R - d, 1.5 * d)
    layer_h = L + 2 * d
    k = np.arange(n)
    z = z0 + (k // len(pts)) * layer_h
    starts = np.column_stack([pts[k % len(pts)], z])
    axes = np.tile([0.0, 0.0, 1.0], (n, 1))
    return starts, axes, float(z0 + (n - 1) // len(pts) * layer_h + L + 2 * d)


def pour_context(scene: Scene) -> tuple[dict, System, dict]:
    """(deck context, system, meta) of a pour; meta["plan"] is the shared pour plan
    (plan.pour.pour_plan) with the layers' atom id ranges and what the worker needs besides."""
    model = fibre_model(scene)
    lay = model.layout
    pl = layout(scene)
    R, d = pl["R"], lay.d
    fill = scene["pour"]["fill"]
    feed = None if fill == "layers" else feed_plan(scene, model.spec)
    whole_column = fill == "column" and not feed["ballistic"]
    if fill == "layers":
        starts, axes, vel, layer_of = place(scene, lay.axis_length)
        top = pl["top"]
    elif whole_column:  # every fibre in the simulation from the start, where the column has it
        starts, axes, vel = feed["starts"], feed["axes"], feed["v"]
        layer_of = np.zeros(len(axes), int)
        top = feed["top"] + lay.d
    else:  # parked above everything the bed can reach, until each enters
        spec = model.spec
        loose = scene["pour"]["count"] * spec.body.volume / (LOOSEST_BED * math.pi * R * R)
        # a stream's fibres enter just above the bed; a column's anywhere below the column's top
        z0 = (min(loose, scene["vessel"]["height"]) + feed["drop"] + 3 * lay.length if fill == "stream"
              else feed["top"]) + 2 * d
        starts, axes, top = park(scene["pour"]["count"], model, R, z0)
        vel = np.zeros_like(starts)
        layer_of = np.ones(len(axes), int)
    box = np.array([[-R - d, R + d], [-R - d, R + d], [-2 * d, top]])
    moving = np.where((layer_of == 0)[:, None], vel, 0.0)  # parked fibres wait at rest
    system = place_fibres(model, starts, axes, box, moving)
    system.v_release = np.repeat(vel, lay.n_spheres, axis=0)
    ns = lay.n_spheres
    if fill == "layers":
        # atoms of a layer are contiguous (fibres are ordered by layer): id ranges, lowest centres
        layers = layer_fibres(layer_of)
        for layer in layers:
            first, last = layer["fibres"][0] * ns, layer["fibres"][1] * ns  # atom index range [first, last)
            layer.update(ids=f"{first + 1}:{last}", zmin=float(system.x[first:last, 2].min()))
        first_ids = layers[0]["ids"]
        n_first = layers[0]["n_fibres"]
    else:
        layers = []
        first_ids = f"1:{system.n_atoms}" if whole_column else ""
        n_first = system.n_fibres if whole_column else 0
    # contacts: a body may touch the floor, the wall and several neighbours; assume 4 at once
    dt, governs, limits = choose_timestep(scene["run"], model, contacts_per_body=4)
    plan = pour_plan(scene, model.spec, dt)
    c = scene["contact"]
    ctx = base_context(scene, model, system, dt, "pour.lmp.j2", governs)
    run = scene["run"]
    feeding = feed is not None and not whole_column
    ctx.update({
        # rigid bodies: every fibre, parked ones at rest; a beam chain: the released spheres only. A
        # stream's or column's waiting fibres are not integrated: the bodies are made as they enter
        "integrate_group": "released" if model.kind == "beam" or whole_column else "all", "moving_group": "released",
        "integrate_at_start": not feeding, "feeding": feeding, "resumed_ids": "", "n_resumed": 0,
        # fix rigid/small custom takes i_body where its group is not all (LAMMPS 22Jul2025, pour.lmp.j2)
        "body_custom": "i_body" if feeding else "v_body",
        "n_fibres": system.n_fibres, "layers": layers, "first_ids": first_ids, "n_first": n_first,
        "k_n": model.contact_k, "k_t": model.contact_k, "restitution": mech.restitution(c["damping"]),
        "friction": c["friction"], "wall_friction": c["wall_friction"],
        "vessel_radius": R, "vessel_height": scene["vessel"]["height"], "gravity": mech.G_ACCEL,
        "dump_every": plan["dump_every"], "dump_file": rd.DUMP, "final_dump": rd.FINAL_DUMP,
        "dump_fields": dumps.LAMMPS_FIELDS, "dump_renames": dumps.LAMMPS_RENAMES,
        "d": d, "max_overlap": run["max_overlap"], "ov_pair_every": OVERLAP_PAIR_EVERY, "ov_wall_every": OVERLAP_WALL_EVERY,
    })
    # run.sleep (docs/model.md, "Sleeping fibres"): only where fibres enter one by one (a stream, a
    # ballistic column), whose bodies the worker already makes anew as the fibres come in
    sleep = bool(run["sleep"])
    if sleep and not feeding:
        raise SceneError(f"run.sleep = true on the LAMMPS engine needs fibres that enter one by one: pour.fill "
                         f"'stream', or 'column' with fibres let in as they fall (here: pour.fill = '{fill}'"
                         f"{', the whole column in from the start' if whole_column else ''}); or use the reference engine")
    wake_push = sleep_rule.wake_push(run, model.body.mass)
    # what moves: the released fibres, or with sleep those of them awake (templates/pour.lmp.j2)
    ctx.update({"sleep": sleep, "moving_group": "awake" if sleep else "released", "asleep_ids": "",
                "wake_push": wake_push, "sleep_every": SLEEP_WATCH_EVERY})
    if sleep:
        plan["sleep"] = {"speed": run["sleep_speed"], "hold_time": run["sleep_hold_time"], "wake_push": wake_push,
                         "every": SLEEP_WATCH_EVERY}
    if feeding:  # the height map the feeder reads (plan.feed.TopMap): cells of feed["cell"] over the cross-section
        n_cells = int(math.ceil(2 * R / feed["cell"])) + 1
        ctx.update({"map_x0": -R, "map_x1": -R + n_cells * feed["cell"], "map_cell": feed["cell"],
                    "fall_speed": min(feed["fall_speed"], 1e6)})
        feed = dict(feed, map_cells=n_cells, R=R, ceiling=float(z0 - d))
    # the angular-velocity limit acts on rigid bodies (fibres or elements); a beam chain has none
    w_fill, w_settle = omega_limits_applied(scene)
    cap = w_fill > 0 or w_settle > 0
    i_axial = model.body.i_axial if model.kind == "rigid" else 0.4 * model.element.mass * (d / 2) ** 2
    per_body = lay.n_spheres if model.kind == "rigid" else max(lay.per_elem, 1)
    ctx.update({
        "omega_cap": cap, "omega_fill": w_fill if w_fill > 0 else 1e30,
        # drags that take CAP_FRACTION of the spin per step: about the axis (torque on the spheres,
        # from the body's axial inertia) and across it (forces against the spheres' rotation)
        "cap_gamma": CAP_FRACTION * i_axial / (per_body * dt),
        "cap_beta": CAP_FRACTION_ACROSS / dt,
    })
    # a beam chain's slow bending modes: the bonds' dashpots damp a free fibre's first mode at about
    # 8e-4 of critical (docs/model.md, "Modal damping"), so a wagging free end holds a bed off rest for
    # many seconds. A drag on each sphere's velocity relative to its fibre's rigid motion damps that mode
    # at scene.mode_damping of critical and leaves the fibre's translation and tumbling alone
    zeta_mode = mode_damping(scene)
    f = scene["fibre"]
    omega_1 = (mech.free_beam_first_bending_omega(f["young_modulus"] * mech.second_moment(d),
                                                  f["density"] * mech.area(d), lay.length)
               if zeta_mode > 0 else 0.0)
    gamma = mech.deformation_drag_rate(zeta_mode, omega_1)
    # every MODE_DRAG_EVERY steps with that many steps' worth, unless that is no longer a small part
    # of the mode's period or takes more than a small part of the relative velocity at once
    every = MODE_DRAG_EVERY
    while every > 1 and (omega_1 * every * dt > 0.05 or gamma * every * dt > 0.05):
        every -= 1
    ctx.update({"mode_drag": zeta_mode > 0, "mode_gamma": gamma, "mode_every": every})
    plan.update({
        "layers": layers, "model_kind": model.kind, "rigid_parked": "rigid_parked.txt",
        # the worker sets v_wlim to this when the fill ends (1e30: no limit)
        "omega_cap": cap, "wlim_settle": w_settle if w_settle > 0 else 1e30,
        "mode_drag": {"zeta": zeta_mode, "gamma_per_s": gamma, "every": every, "omega_1": omega_1},
        "n_fibres": system.n_fibres, "bonds": bool(len(system.bonds)), "bond_length": lay.spacing,
        "steps": {name: f"pour_{name}.lmp" for name in STEPS},
        "feed": feed if feeding else None, "chain_s": lay.s.tolist(), "spheres": ns,
        "body": {"mass": model.body.mass, "i_axial": model.body.i_axial, "i_transverse": model.body.i_transverse},
        # the closest pair watched between checks only while a contact could reach run.max_overlap
        # (plan.rules.pair_watch_needed): the energy of a contact's spring there, 1/2 k (max_overlap d)^2
        "pair_watch": {"mode": run["overlap_watch"], "energy": 0.5 * model.contact_k * (run["max_overlap"] * d) ** 2,
                       "fibre_mass": model.body.mass},
    })
    meta = {"model": model, "timestep_governs": governs, "timestep_limits": limits, "plan": plan}
    return ctx, system, meta
