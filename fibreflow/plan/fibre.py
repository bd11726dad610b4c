"""One fibre's derived quantities, computed once from the scene: lengths, the real spherocylinder's
mass properties (whole fibre and sub-element), the contact stiffness and Appendix A's joint
stiffnesses. Conventions (docs/model.md): L = aspect_ratio d includes both hemispherical ends, the
axis between the end-sphere centres is L - d, a sub-element's axis L_e = (L - d) / n_elem."""
from __future__ import annotations

from dataclasses import dataclass

from .. import mechanics as mech
from ..scene import Scene


@dataclass(frozen=True)
class FibreSpec:
    kind: str  # "rigid", "joints" or "beam"
    d: float
    length: float  # L
    axis_length: float  # L - d
    n_elem: int  # the scene's sub-elements (labels along the fibre, also of rigid and beam chains)
    L_e: float  # (L - d) / n_elem
    body: mech.Body  # the whole real fibre
    element: mech.Body  # one sub-element (the whole fibre if rigid): the bodies that touch
    contact_k: float  # N/m, after "paper" scaling and stiffness_scale
    kb: float  # joint bending stiffness E I / L_e (A1), N m/rad
    kt: float  # joint torsion stiffness G J / L_e (A2), N m/rad

    @property
    def r(self) -> float:
        return self.d / 2.0

    @property
    def bodies_per_fibre(self) -> int:
        """Rigid bodies a fibre is made of in the paper's model: 1 (rigid) or n_elem (joints)."""
        return 1 if self.kind == "rigid" else self.n_elem


def fibre_body(fibre: dict) -> mech.Body:
    """The real spherocylinder of one whole fibre."""
    d = fibre["diameter"]
    return mech.spherocylinder(d, (fibre["aspect_ratio"] - 1.0) * d, fibre["density"])


def element_body(fibre: dict) -> mech.Body:
    """One sub-element: mass = fibre mass / n_elem (the paper's sub-element mass, as its stiffness
    scaling implies), shape and so inertia of a spherocylinder of axis L_e."""
    d = fibre["diameter"]
    n = fibre["n_elem"]
    whole = fibre_body(fibre)
    shape = mech.spherocylinder(d, (fibre["aspect_ratio"] - 1.0) * d / n, fibre["density"])
    return mech.scaled(shape, whole.mass / n)


def fibre_kind(fibre: dict) -> str:
    """rigid, joints or beam: a joints fibre of one element is the rigid fibre."""
    if fibre["model"] == "rigid" or (fibre["flex_mode"] == "joints" and fibre["n_elem"] == 1):
        return "rigid"
    return fibre["flex_mode"]


def contact_stiffness(contact: dict, element_mass: float) -> float:
    k = mech.paper_contact_stiffness(element_mass) if contact["stiffness"] == "paper" else float(contact["stiffness"])
    return k * contact["stiffness_scale"]


def fibre_spec(scene: Scene) -> FibreSpec:
    f = scene["fibre"]
    d = f["diameter"]
    L = f["aspect_ratio"] * d
    kind = fibre_kind(f)
    body = fibre_body(f)
    elem = body if kind == "rigid" else element_body(f)
    axis = (f["aspect_ratio"] - 1.0) * d  # as the body's: the same bits as fibre_body's axis
    L_e = axis / f["n_elem"]
    return FibreSpec(kind, d, L, axis, f["n_elem"], L_e, body, elem, contact_stiffness(scene["contact"], elem.mass),
                     mech.joint_bending_stiffness(f["young_modulus"], d, L_e),
                     mech.joint_torsion_stiffness(f["shear_modulus"], d, L_e))
