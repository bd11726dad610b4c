"""A scene as the reference engine sees it: every fibre one spherocylinder (rigid) or n_elem equal
spherocylinder sub-elements joined at their end spheres (flexible, Section 2.4), with contact and
joint parameters from mechanics.py. Nothing here is compiled."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ... import mechanics as mech
from ...plan.fibre import fibre_spec
from ...scene import Scene

# indices into the float parameter vector the kernels take
(P_DT, P_R, P_H, P_M, P_IAX, P_ITR, P_K, P_KT, P_GN, P_GW, P_MU, P_MUW, P_VR, P_FLOOR, P_G,
 P_KJ, P_CJ, P_KB, P_CB, P_KTOR, P_CTOR, P_WLIM, P_CV, P_CW, P_SKIN, P_WDRIVE, P_WAKE, P_WAKEV, P_WFIBRE) = range(29)
N_PARAMS = 29
# P_WAKE, P_WAKEV: the change of a contact's force (N, from its last step with both fibres awake) and
# the contact points' relative speed (m/s) from an awake element above which a sleeping one wakes;
# 0, 0: no fibre sleeps. P_WFIBRE 1: the angular-velocity
# limit acts on each fibre's rigid rotation (run.omega_limit_on = "fibre"), 0: on each element


@dataclass
class RefModel:
    kind: str  # "rigid" or "joints"
    n_elem: int
    d: float
    L_e: float  # element axis length
    element: mech.Body  # one (sub-)element: exact spherocylinder mass and inertia
    body: mech.Body  # the whole fibre
    contact_k: float
    gamma_pair: float  # normal (and tangential) dashpot between two elements, N s/m
    gamma_wall: float  # the same against the wall or floor
    joint: dict = field(default_factory=dict)  # k, c, kb, cb, kt, ct
    notes: dict = field(default_factory=dict)

    @property
    def r(self) -> float:
        return self.d / 2.0

    @property
    def h(self) -> float:
        """Half the element's axis length."""
        return self.L_e / 2.0


def ref_model(scene: Scene) -> RefModel:
    f, c, spec = scene["fibre"], scene["contact"], fibre_spec(scene)
    d = spec.d
    rigid = spec.kind == "rigid"  # one element, no joint: the rigid fibre
    n = spec.bodies_per_fibre
    body, elem, k = spec.body, spec.element, spec.contact_k
    L_e = spec.axis_length / n
    zeta = c["damping"]
    # damping ratio of critical on the reduced mass of the two bodies in contact (a wall is infinite)
    g_pair = zeta * mech.critical(k, mech.reduced(elem.mass, elem.mass))
    g_wall = zeta * mech.critical(k, elem.mass)
    joint: dict = {}
    if not rigid:
        zj = f["joint_damping"]
        kb, kt = spec.kb, spec.kt  # (A1), (A2)
        # each mode damped at joint_damping of its critical value on the two elements' reduced
        # mass (translation) or inertia (bending about the joint point, twist about the axis)
        i_bend = elem.i_transverse + elem.mass * (L_e / 2.0) ** 2
        joint = {"k": k, "c": zj * mech.critical(k, elem.mass / 2.0),
                 "kb": kb, "cb": zj * mech.critical(kb, i_bend / 2.0),
                 "kt": kt, "ct": zj * mech.critical(kt, elem.i_axial / 2.0)}
    notes = {"inertia": "exact spherocylinder mass and full inertia per element",
             "elements": "true spherocylinders: no surface bumps"}
    return RefModel("rigid" if rigid else "joints", n, d, L_e, elem, body, k, g_pair, g_wall, joint, notes)


def step_limits(m: RefModel, contacts_per_body: int = 4) -> dict:
    """sqrt(m / sum k) and sqrt(I / sum k_rot) of an element with its joints and contacts."""
    e, k, arm, r = m.element, m.contact_k, m.h, m.r
    n_j = 2 if m.n_elem > 1 else 0
    j = m.joint or {"k": 0.0, "kb": 0.0, "kt": 0.0}
    name = "element" if m.kind == "joints" else "fibre"
    return mech.time_step_limits([
        {"name": name, "mass": e.mass, "inertia": e.i_transverse,
         "k_trans": n_j * j["k"] + contacts_per_body * 2 * k,
         "k_rot": n_j * (j["kb"] + j["k"] * arm * arm) + contacts_per_body * 2 * k * arm * arm},
        {"name": name + " spin", "mass": e.mass, "inertia": e.i_axial, "k_trans": 0.0,
         "k_rot": n_j * j["kt"] + contacts_per_body * 2 * k * r * r},
    ])


def choose_timestep(scene: Scene, m: RefModel, contacts_per_body: int = 4) -> tuple[float, str, dict]:
    from ...plan.stability import auto_step, check_fixed_step

    limits = step_limits(m, contacts_per_body)
    run = scene["run"]
    if run["timestep"] != "auto":
        check_fixed_step(run, limits)
        return float(run["timestep"]), "set in the scene", limits
    dt, name = auto_step(run, limits)
    return dt, name, limits


def params(m: RefModel, scene: Scene, dt: float, *, vessel_radius: float = 0.0, floor: bool = False,
           gravity: float = 0.0, omega_limit: float = 0.0, skin: float | None = None) -> np.ndarray:
    """The kernels' parameter vector. vessel_radius 0: no wall; omega_limit 0: no limit."""
    c = scene["contact"]
    p = np.zeros(N_PARAMS)
    j = m.joint or {"k": 0.0, "c": 0.0, "kb": 0.0, "cb": 0.0, "kt": 0.0, "ct": 0.0}
    p[P_DT], p[P_R], p[P_H] = dt, m.r, m.h
    p[P_M], p[P_IAX], p[P_ITR] = m.element.mass, m.element.i_axial, m.element.i_transverse
    p[P_K] = p[P_KT] = m.contact_k  # tangential spring = normal, as the LAMMPS decks
    p[P_GN], p[P_GW] = m.gamma_pair, m.gamma_wall
    p[P_MU], p[P_MUW] = c["friction"], c["wall_friction"]
    p[P_VR], p[P_FLOOR], p[P_G] = vessel_radius, 1.0 if floor else 0.0, gravity
    p[P_KJ], p[P_CJ], p[P_KB], p[P_CB], p[P_KTOR], p[P_CTOR] = j["k"], j["c"], j["kb"], j["cb"], j["kt"], j["ct"]
    p[P_WLIM] = omega_limit if omega_limit > 0 else math.inf
    p[P_WFIBRE] = 1.0 if scene["run"]["omega_limit_on"] == "fibre" else 0.0
    p[P_SKIN] = 0.5 * m.d if skin is None else skin
    return p
