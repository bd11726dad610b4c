"""The time step: the scene's own, or "auto" from every stiffness acting on a body together."""
from __future__ import annotations

import numpy as np

from ... import mechanics as mech
from ...plan.stability import FLAT, auto_step
from .model import FibreModel


def step_limits(model: FibreModel, contacts_per_body: int = 0) -> dict:
    """sqrt(m / sum k) and sqrt(I / sum k_rot) for the bodies the engine integrates.

    A sphere of a beam chain carries two bonds (stretch + shear translational; bending, twist and
    the shear's lever 0.5 ks l^2 rotational); a rigid element carries two joints (stretch and shear
    at the joint's arm, bending, twist); each contact adds k (and k times its arm squared).
    """
    lay = model.layout
    r = lay.d / 2.0
    k = model.contact_k
    bodies = []
    if model.kind == "beam":
        bt = model.bond_types[0]
        m = float(model.mass[1:-1].min()) if lay.n_spheres > 2 else float(model.mass.min())
        i = 0.4 * m * r * r
        bodies.append({
            "name": "sphere",
            "mass": m, "inertia": i,
            "k_trans": 2 * (bt["kr"] + bt["ks"]) + contacts_per_body * 2 * k,
            "k_rot": 2 * (max(bt["kb"], bt["kt"]) + 0.5 * bt["ks"] * lay.spacing**2) + contacts_per_body * 2 * k * r * r,
        })
    else:
        e = model.element
        arm = lay.axis_length / lay.n_elem / 2.0 if model.kind == "joints" else lay.axis_length / 2.0
        n_j = 2 if model.kind == "joints" and lay.n_elem > 1 else 0
        bt = model.bond_types[0] if model.bond_types else {"kr": 0, "ks": 0, "kb": 0, "kt": 0}
        i_ax = 0.4 * e.mass * r * r if model.kind == "joints" else e.i_axial
        bodies.append({
            "name": "element" if model.kind == "joints" else "fibre",
            "mass": e.mass, "inertia": e.i_transverse,
            "k_trans": n_j * (bt["kr"] + bt["ks"]) + max(contacts_per_body, 0) * 2 * k,
            "k_rot": n_j * (bt["kb"] + bt["ks"] * arm * arm) + max(contacts_per_body, 0) * 2 * k * arm * arm,
        })
        bodies.append({
            "name": ("element" if model.kind == "joints" else "fibre") + " spin",
            "mass": e.mass, "inertia": i_ax,
            "k_trans": 0.0,
            "k_rot": n_j * bt["kt"] + max(contacts_per_body, 0) * 2 * k * r * r,
        })
        if contacts_per_body > 0:
            bodies.append(flat_stack(model))
    return mech.time_step_limits(bodies)


def flat_stack(model: FibreModel) -> dict:
    """A rigid body (fibre or element) in a stack of parallel ones: every sphere touches its
    counterpart above and below (or the floor), so its n spheres add 2 n contacts with a neighbour
    of the same mass. The stack's highest mode has omega^2 = 3 n k / m, translation and tumbling
    alike (docs/model.md, "Time step"); one contact per sphere pair, as the linear model counts."""
    lay, e, k = model.layout, model.element, model.contact_k
    name = "element" if model.kind == "joints" else "fibre"
    if model.kind == "joints":
        elems = [lay.s[lay.elem == j] - (j - 0.5) * lay.L_e for j in range(1, lay.n_elem + 1)]
    else:
        elems = [lay.s - lay.axis_length / 2.0]
    arm2 = max(float(np.sum(a * a)) for a in elems)
    n = max(len(a) for a in elems)
    return {"name": f"{name} {FLAT}", "mass": e.mass, "inertia": e.i_transverse,
            "k_trans": 3 * n * k, "k_rot": 3 * k * arm2}


def choose_timestep(run: dict, model: FibreModel, contacts_per_body: int = 0) -> tuple[float, str, dict]:
    """(dt, what governs it, all limits). A given step is used as it is."""
    from ...plan.stability import check_fixed_step

    limits = step_limits(model, contacts_per_body)
    if run["timestep"] != "auto":
        check_fixed_step(run, limits)
        return float(run["timestep"]), "set in the scene", limits
    dt, name = auto_step(run, limits)
    return dt, name, limits
