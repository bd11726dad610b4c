"""The sphere chain of one fibre, the LAMMPS engine's model of it: where its spheres sit, which
element each belongs to, and how the real spherocylinder's mass is shared among them. Geometry
only; nothing here runs LAMMPS.

Conventions (docs/model.md): L = aspect_ratio * d is the whole length including both
hemispherical ends; the axis between the two end-sphere centres has length L - d. A
flexible fibre of n_elem sub-elements has element axis length L_e = (L - d) / n_elem.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ... import mechanics as mech
from ...plan.fibre import FibreSpec


@dataclass(frozen=True)
class ChainLayout:
    d: float
    length: float  # L, whole length
    axis_length: float  # L - d
    n_elem: int
    L_e: float  # nominal element axis length (L - d) / n_elem
    n_spheres: int
    spacing: float  # centre spacing (joints mode: the bond length at a joint, = the middle elements' spacing)
    s: np.ndarray  # sphere positions along the axis, 0 .. L - d
    elem: np.ndarray  # element index (1-based) of each sphere
    per_elem: int  # spheres per element (joints mode), else 0
    joint_s: np.ndarray  # joint positions along the axis: k L_e (joints mode: mid-gap between facing spheres)
    bonds: np.ndarray  # (n_bonds, 2) sphere indices (0-based) of bonded pairs


def chain_layout(spec: FibreSpec, sphere_spacing: float) -> ChainLayout:
    """The chain of a fibre (plan.fibre) whose spheres are about ``sphere_spacing`` diameters apart.
    Raises ValueError if it cannot be built."""
    d, n_elem, L = spec.d, spec.n_elem, spec.length
    target = sphere_spacing * d
    a = L - d  # the chain's own axis: its spheres sit from 0 to L - d
    rigid = spec.kind == "rigid"
    joints = spec.kind == "joints"
    if joints:
        # Appendix A's joints sit at the element ends, k L_e. Each element holds m spheres; the two
        # facing spheres of neighbouring elements are a bond length g = L_e / m apart, centred on the
        # joint, so the middle elements' spheres are g apart too. The end elements reach the fibre's
        # ends: their m spheres span L_e - g/2, a little wider spaced.
        L_e = a / n_elem

        def end_spacing(m):
            return (L_e - 0.5 * L_e / m) / (m - 1) if m > 1 else math.inf

        m_float = L_e / target
        cands = {max(1, math.floor(m_float)), max(1, math.ceil(m_float))}
        # spheres further apart than d would leave gaps in the surface: never chosen
        cands = {c for c in cands if c > 1 and end_spacing(c) <= d * (1 + 1e-9)} or {max(1, math.ceil(m_float))}
        m = min(cands, key=lambda m: abs(L_e / m - target))
        while m > 1 and end_spacing(m) > d * (1 + 1e-9):
            m += 1
        if m < 2:
            raise ValueError(
                f"fibre.sphere_spacing = {sphere_spacing!r}: an element of axis length "
                f"{L_e:.4g} m would hold {m} sphere(s); joints mode needs at least 2 per element; "
                f"allowed: sphere_spacing <= {L_e / 2 / d:.3g} for this fibre"
            )
        n = n_elem * m
    else:
        m = 0
        n = max(2, round(a / target) + 1) if a > 0 else 1
        if n > 1 and a / (n - 1) > d * (1 + 1e-9):
            n += 1
    if joints:
        g = L_e / m
        spacing = g  # the bond length at the joints
        s = np.concatenate([np.linspace(0.0 if e == 0 else e * L_e + g / 2,
                                        a if e == n_elem - 1 else (e + 1) * L_e - g / 2, m) for e in range(n_elem)])
        elem = np.repeat(np.arange(1, n_elem + 1), m)
        joint_s = np.arange(1, n_elem) * L_e
        bonds = np.array([[k * m - 1, k * m] for k in range(1, n_elem)], dtype=int)
    else:
        spacing = a / (n - 1) if n > 1 else 0.0
        s = np.linspace(0.0, a, n) if n > 1 else np.zeros(1)
        # beam mode and rigid fibres: the element of a sphere is the 1/n_elem slice of the axis it lies in
        elem = np.minimum((s / (a / n_elem)).astype(int) + 1, n_elem) if a > 0 else np.ones(n, int)
        joint_s = np.array([k * a / n_elem for k in range(1, n_elem)])
        if rigid or joints or n == 1:  # joints with n_elem = 1: one rigid element, no joint
            bonds = np.zeros((0, 2), dtype=int)
        else:
            bonds = np.column_stack([np.arange(n - 1), np.arange(1, n)])
    if n > 1 and np.diff(s).max() > d * 1.0000001:
        raise ValueError(f"fibre.sphere_spacing: spheres would be {np.diff(s).max() / d:.3g} d apart; allowed: <= 1 d")
    return ChainLayout(d, L, a, n_elem, a / n_elem, n, spacing, s, elem, m, joint_s, bonds)


def lumped_masses(spec: FibreSpec, density: float, lay: ChainLayout) -> np.ndarray:
    """Sphere masses that reproduce the real fibre's mass and its distribution along the axis:
    each sphere takes the cylinder over half a spacing on either side; the end spheres also
    take their hemispherical caps. Their sum is the spherocylinder's mass exactly."""
    d, rho = lay.d, density
    if lay.n_spheres == 1:
        return np.array([spec.body.mass])
    w = np.full(lay.n_spheres, lay.spacing)
    w[0] = w[-1] = lay.spacing / 2.0
    m = rho * mech.area(d) * w
    cap = rho * (2.0 / 3.0) * math.pi * (d / 2.0) ** 3
    m[0] += cap
    m[-1] += cap
    return m


def element_sphere_masses(s: np.ndarray, centre: float, body: mech.Body, r: float) -> tuple[np.ndarray, float]:
    """Masses of the spheres of one rigid element (positions s along the fibre axis) such that their
    total is the element's mass, their centre of mass is the element's own centre ``centre`` (the end
    elements' spheres sit off-centre: they reach the fibre's end but stop half a bond short of the
    joint), and their transverse inertia about it, point masses plus the spheres' own 0.4 m r^2 as
    LAMMPS counts them, is the element's exact transverse inertia.

    A profile m_i = alpha + beta x_i + gamma x_i^2 (x_i = s_i - centre) meets the three; if it would
    make a mass negative the masses are uniform. Returns (masses, relative transverse-inertia error
    left). The axial inertia of a sphere chain is 0.4 M r^2 whatever the masses: its deviation is
    reported in the model notes.
    """
    x = np.asarray(s, float) - centre
    n = len(x)
    target = body.i_transverse - 0.4 * body.mass * r * r  # what the point masses must carry
    if n >= 3:
        A = np.array([[n, x.sum(), (x * x).sum()],
                      [x.sum(), (x * x).sum(), (x**3).sum()],
                      [(x * x).sum(), (x**3).sum(), (x**4).sum()]])
        alpha, beta, gamma = np.linalg.solve(A, [body.mass, 0.0, target])
    else:  # two spheres (short elements: n_elem 9 at lambda = 10) fix the inertia: mass and centre only
        alpha, beta = np.linalg.solve(np.array([[n, x.sum()], [x.sum(), (x * x).sum()]]), [body.mass, 0.0])
        gamma = 0.0
    m = alpha + beta * x + gamma * x * x
    if np.any(m <= 0):
        m = np.full(n, body.mass / n)
    xc = float((m * x).sum() / m.sum())
    got = float((m * (x - xc) ** 2).sum() + 0.4 * body.mass * r * r)
    return m, got / body.i_transverse - 1.0
