"""One fibre as the LAMMPS engine models it (``FibreModel``): its sphere chain, the spheres'
masses, the contact stiffness and the bpm/rotational bond coefficients (Appendix A). Data flows
scene -> FibreSpec (plan.fibre) -> FibreModel -> System (system.py: all fibres placed, the data
file). Nothing here runs LAMMPS."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ... import mechanics as mech
from ...plan.fibre import FibreSpec, fibre_spec
from ...scene import Scene
from .chain import ChainLayout, chain_layout, element_sphere_masses, lumped_masses


@dataclass
class FibreModel:
    """One fibre in its own frame (axis along +x from the first sphere centre)."""

    kind: str  # "rigid", "joints", "beam"
    spec: FibreSpec  # the engine-neutral fibre (plan.fibre)
    layout: ChainLayout
    mass: np.ndarray  # per sphere
    body: mech.Body  # the whole real fibre
    element: mech.Body  # one sub-element (the whole fibre if rigid)
    contact_k: float  # contact stiffness, N/m
    bond_types: list[dict]  # distinct bond coefficient sets (bpm/rotational order below)
    bond_type_of: np.ndarray  # bond type (1-based) of each layout bond
    notes: dict = field(default_factory=dict)  # inertia deviations etc., reported in summary.json

    @property
    def n_spheres(self) -> int:
        return self.layout.n_spheres


def fibre_model(scene: Scene) -> FibreModel:
    f = scene["fibre"]
    spec = fibre_spec(scene)
    lay = chain_layout(spec, f["sphere_spacing"])
    d, r = lay.d, lay.d / 2.0
    kind, body, elem, k = spec.kind, spec.body, spec.element, spec.contact_k
    notes: dict = {}
    zeta = f["joint_damping"]
    E, G = f["young_modulus"], f["shear_modulus"]

    if kind == "rigid":
        mass = np.full(lay.n_spheres, body.mass / lay.n_spheres)  # exact body values come from the infile
        notes["inertia"] = "exact spherocylinder mass and inertia (fix rigid/small infile)"
        bond_types, type_of = [], np.zeros(0, int)
    elif kind == "joints":
        m = lay.per_elem
        mass = np.empty(lay.n_spheres)
        worst = 0.0
        for e in range(f["n_elem"]):
            idx = slice(e * m, (e + 1) * m)
            mass[idx], err = element_sphere_masses(lay.s[idx], (e + 0.5) * lay.L_e, elem, r)
            worst = max(worst, abs(err))
        notes["inertia"] = (
            f"element mass exact; transverse inertia within {worst:.1e}; axial inertia of the sphere chain "
            f"0.4 M r^2 is {0.4 * elem.mass * r * r / elem.i_axial - 1:+.1%} off the spherocylinder's"
        )
        notes["axial_inertia_deviation"] = 0.4 * elem.mass * r * r / elem.i_axial - 1.0
        # Appendix A: stretch and shear = contact stiffness, bending EI/L_e, torsion GJ/L_e (on the
        # chain's own L_e = (L - d) / n_elem)
        stiff = {"kr": k, "ks": k, "kb": mech.joint_bending_stiffness(E, d, lay.L_e),
                 "kt": mech.joint_torsion_stiffness(G, d, lay.L_e)}
        # reduced inertia of the two elements: bending about the joint point, twist about the axis
        arm = lay.L_e / 2.0  # element centre to joint
        i_bend = elem.i_transverse + elem.mass * arm * arm
        i_twist = 0.4 * elem.mass * r * r  # what the engine's element really has
        damp = mech.bond_damping(zeta, stiff, lay.spacing, mech.reduced(elem.mass, elem.mass),
                                 mech.reduced(i_bend, i_bend), mech.reduced(i_twist, i_twist))
        bond_types = [{**stiff, **damp}]
        type_of = np.ones(len(lay.bonds), int)
    else:  # beam
        mass = lumped_masses(spec, f["density"], lay)
        stiff = mech.beam_bond_stiffness(E, G, d, lay.spacing)
        inertia = 0.4 * mass * r * r
        sets: dict[tuple, int] = {}
        bond_types, type_of = [], np.zeros(len(lay.bonds), int)
        for b, (i, j) in enumerate(lay.bonds):
            arm = lay.spacing / 2.0
            ib = (inertia[i] + mass[i] * arm**2, inertia[j] + mass[j] * arm**2)
            damp = mech.bond_damping(zeta, stiff, lay.spacing, mech.reduced(mass[i], mass[j]),
                                     mech.reduced(*ib), mech.reduced(inertia[i], inertia[j]))
            key = tuple(round(v, 12) for v in damp.values())
            if key not in sets:
                sets[key] = len(bond_types) + 1
                bond_types.append({**stiff, **damp})
            type_of[b] = sets[key]
        lin = float(mass.sum() * r * r * 0.4)
        notes["inertia"] = (
            f"fibre mass exact, distributed as the real spherocylinder; sphere rotational inertia 0.4 m r^2: "
            f"axial {lin / body.i_axial - 1:+.1%} off the spherocylinder's"
        )
        notes["axial_inertia_deviation"] = lin / body.i_axial - 1.0
    return FibreModel(kind, spec, lay, mass, body, elem, k, bond_types, type_of, notes)


def bending_dashpot_ratio(model: FibreModel) -> float:
    """c_b / Kb of the bonds' rolling dashpots and springs, averaged over the bonds: each rolling
    dashpot is c_b = gamma_r l / 2 (mechanics.bond_damping), l the bond length."""
    ratio = np.array([bt["gamma_r"] * model.layout.spacing / 2.0 / bt["kb"] for bt in model.bond_types])
    return float(np.mean(ratio[np.asarray(model.bond_type_of) - 1]))


def bond_coeff_values(bt: dict) -> list[float]:
    """bond_coeff order as bond_bpm_rotational.cpp reads it:
    Kr Ks Kt Kb Fcr Fcs Tct Tcb gamma_n gamma_s gamma_r gamma_t (no breaking: huge critical values)."""
    big = 1e30
    return [bt["kr"], bt["ks"], bt["kt"], bt["kb"], big, big, big, big,
            bt["gamma_n"], bt["gamma_s"], bt["gamma_r"], bt["gamma_t"]]
