"""Mechanics of the fibre model: Appendix A of Langston et al. (2015) and friends.

Every formula the engines and the theory checks use lives here, with the paper's
equation numbers beside it. SI units throughout. Nothing here needs LAMMPS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G_ACCEL = 9.81  # m s^-2
#: Tables 1 and 3 share one contact stiffness per unit mass of what touches:
#: 1.4e5 N/m / 0.0417 kg (rigid lambda=20) and 4.7e4 N/m / 0.0139 kg (one of three elements).
PAPER_K_PER_MASS = 3.37e6  # s^-2


# ---------------------------------------------------------------- sections
def area(d: float) -> float:
    return math.pi * d * d / 4.0


def second_moment(d: float) -> float:
    """I = pi d^4 / 64 (A3)."""
    return math.pi * d**4 / 64.0


def polar_moment(d: float) -> float:
    """J = pi d^4 / 32 (A4)."""
    return math.pi * d**4 / 32.0


def poisson_ratio(E: float, G: float) -> float:
    return E / (2.0 * G) - 1.0


def shear_coefficient(nu: float) -> float:
    """Timoshenko shear coefficient of a solid circular section (Cowper 1966)."""
    return 6.0 * (1.0 + nu) / (7.0 + 6.0 * nu)


# ---------------------------------------------------------------- bodies
@dataclass(frozen=True)
class Body:
    """Mass properties of a solid about its centre of mass."""

    volume: float
    mass: float
    i_axial: float
    i_transverse: float


def spherocylinder(d: float, axis_length: float, density: float) -> Body:
    """Solid cylinder of length ``axis_length`` capped by two hemispheres of diameter d."""
    r = d / 2.0
    a = axis_length
    v_cyl = math.pi * r * r * a
    v_sph = 4.0 / 3.0 * math.pi * r**3
    m_c, m_s = density * v_cyl, density * v_sph
    m_h = m_s / 2.0
    i_ax = 0.5 * m_c * r * r + 0.4 * m_s * r * r
    # hemisphere: own transverse inertia 83/320 m r^2 about its centroid, 3r/8 from the flat face
    i_tr = m_c * (r * r / 4.0 + a * a / 12.0) + 2.0 * m_h * (83.0 / 320.0 * r * r + (a / 2.0 + 3.0 * r / 8.0) ** 2)
    return Body(v_cyl + v_sph, m_c + m_s, i_ax, i_tr)


def scaled(body: Body, mass: float) -> Body:
    """The same shape with its mass (and inertia) scaled to ``mass``."""
    f = mass / body.mass
    return Body(body.volume, mass, body.i_axial * f, body.i_transverse * f)


def inertia_tensor(body: Body, axis: np.ndarray) -> np.ndarray:
    """Inertia tensor (3x3, global frame) of an axisymmetric body whose axis is ``axis``."""
    u = np.asarray(axis, float)
    u = u / np.linalg.norm(u)
    uu = np.outer(u, u)
    return body.i_transverse * (np.eye(3) - uu) + body.i_axial * uu


# ---------------------------------------------------------------- stiffness
def joint_bending_stiffness(E: float, d: float, L_e: float) -> float:
    """M = E I / L_e * theta_b (A1): rotational stiffness of one joint, N m / rad."""
    return E * second_moment(d) / L_e


def joint_torsion_stiffness(G: float, d: float, L_e: float) -> float:
    """T = G J / L_e * theta_t (A2): torsional stiffness of one joint, N m / rad."""
    return G * polar_moment(d) / L_e


def beam_bond_stiffness(E: float, G: float, d: float, length: float) -> dict:
    """A bond of length ``length`` cut from a Timoshenko beam: EA/l, kappa GA/l, EI/l, GJ/l."""
    kappa = shear_coefficient(poisson_ratio(E, G))
    return {
        "kr": E * area(d) / length,
        "ks": kappa * G * area(d) / length,
        "kb": E * second_moment(d) / length,
        "kt": G * polar_moment(d) / length,
    }


def paper_contact_stiffness(mass: float) -> float:
    """Contact stiffness scaled with the mass of what touches (Section 3.1, Appendix A.1)."""
    return PAPER_K_PER_MASS * mass


# ---------------------------------------------------------------- damping
def restitution(zeta: float) -> float:
    """Coefficient of restitution of a linear spring-dashpot at damping ratio zeta."""
    if zeta >= 1.0:
        return 0.0
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def reduced(a: float, b: float) -> float:
    """Reduced mass or inertia; an infinite partner (a clamp) gives the other one."""
    if math.isinf(a):
        return b
    if math.isinf(b):
        return a
    return a * b / (a + b)


def critical(k: float, m: float) -> float:
    return 2.0 * math.sqrt(k * m)


def bond_damping(zeta: float, stiff: dict, length: float, m_red: float, i_bend_red: float, i_twist_red: float) -> dict:
    """Damping coefficients for ``bond_style bpm/rotational`` at ``zeta`` of critical.

    Each mode of the joint is damped at ``zeta`` of its own critical value, defined on the
    joint's stiffness of that mode and the reduced mass (stretch, shear) or reduced inertia
    (bending about the joint point, twist about the axis) of the two bodies it joins.
    LAMMPS's conventions (bond_bpm_rotational.cpp, damping_forces):
      normal force  = gamma_n * dv_n            -> gamma_n = c_n
      sliding force = gamma_s * dv_t            -> gamma_s = c_s
      rolling torque = 0.5 * gamma_r * l * dw_perp -> gamma_r = 2 c_b / l
      twist torque  = 0.5 * gamma_t * dw_axial  -> gamma_t = 2 c_t
    """
    c_n = zeta * critical(stiff["kr"], m_red)
    c_s = zeta * critical(stiff["ks"], m_red)
    c_b = zeta * critical(stiff["kb"], i_bend_red)
    c_t = zeta * critical(stiff["kt"], i_twist_red)
    return {"gamma_n": c_n, "gamma_s": c_s, "gamma_r": 2.0 * c_b / length, "gamma_t": 2.0 * c_t}


def stiffness_proportional_damping(c_over_k: float, period: float) -> float:
    """Damping ratio of a mode of period ``period`` when every spring of that mode has a dashpot
    c = (c/k) k beside it: zeta = (c/k) omega / 2. Per-bond damping set at a fraction of each bond's
    own critical value is of this kind, so a fibre's slow bending modes get less of it than the
    bond's own fast one (docs/model.md, "Modal damping")."""
    return math.pi * c_over_k / period


# ---------------------------------------------------------------- time step
def time_step_limits(bodies: list[dict]) -> dict:
    """Stable-step scale sqrt(m / sum k) and sqrt(I / sum k_rot) of each kind of body.

    ``bodies``: dicts with ``name``, ``mass``, ``inertia`` (smallest principal), ``k_trans``
    (all translational stiffnesses acting on it together) and ``k_rot`` (all rotational ones).
    Returns {limit name: seconds}; the caller multiplies by its safety factor.
    """
    out = {}
    for b in bodies:
        if b["k_trans"] > 0:
            out[f"{b['name']} translation"] = math.sqrt(b["mass"] / b["k_trans"])
        if b["k_rot"] > 0 and b["inertia"] > 0:
            out[f"{b['name']} rotation"] = math.sqrt(b["inertia"] / b["k_rot"])
    return out


# ---------------------------------------------------------------- theory: bending
def cantilever_uniform(q: float, length: float, EI: float, kGA: float | None, tip_load: float = 0.0) -> float:
    """Tip deflection under a uniform load q (N/m) and a tip load: q L^4/8EI + P L^3/3EI (+ shear)."""
    d = q * length**4 / (8.0 * EI) + tip_load * length**3 / (3.0 * EI)
    if kGA:
        d += q * length**2 / (2.0 * kGA) + tip_load * length / kGA
    return d


def cantilever_period(EI: float, mass_per_length: float, length: float, tip_mass: float = 0.0) -> float:
    """First bending period of a uniform Euler-Bernoulli cantilever, (1.8751)^2 sqrt(EI / mu L^4),
    with a tip mass M_t by Rayleigh's correction: T * sqrt(1 + M_t / (0.2357 mu L))."""
    beta = 1.8751040687119611
    omega = beta**2 * math.sqrt(EI / (mass_per_length * length**4))
    return 2.0 * math.pi / omega * math.sqrt(1.0 + tip_mass / (0.2357 * mass_per_length * length))


def link_chain_matrices(joint_x, com_x, masses, inertias, K) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearised rigid links with rotational springs, first link clamped.

    Generalised coordinates: the small absolute rotations phi_2..phi_n of the free links.
    joint_x[j] is the position of joint j (between link j and j+1, j = 0..n-2), com_x[e] the
    centre of mass of link e; masses/inertias (about the centre of mass) per link; K per joint.
    Returns (B, M, Kmat): B maps phi to the vertical displacement of each free link's centre.
    """
    joint_x = np.asarray(joint_x, float)
    n_free = len(joint_x)
    B = np.zeros((n_free, n_free))
    for e in range(n_free):  # free link e+1 (0-based link index e+1)
        xc = com_x[e + 1]
        for i in range(e + 1):
            x_end = joint_x[i + 1] if i < e else xc
            B[e, i] = x_end - joint_x[i]
    M = B.T @ np.diag(np.asarray(masses[1:], float)) @ B + np.diag(np.asarray(inertias[1:], float))
    Kmat = np.zeros((n_free, n_free))
    for j in range(n_free):  # joint j couples phi_j (link j, phi_0 = clamp = 0) and phi_{j+1}
        kj = K[j] if np.ndim(K) else K
        Kmat[j, j] += kj
        if j > 0:
            Kmat[j - 1, j - 1] += kj
            Kmat[j - 1, j] -= kj
            Kmat[j, j - 1] -= kj
    return B, M, Kmat


def free_link_chain_bending_omegas(n: int, L_e: float, mass: float, inertia: float, K: float) -> np.ndarray:
    """Angular frequencies of the bending modes of a free chain of n equal rigid links (length L_e,
    mass, inertia about the centre across the axis) pinned end to end by rotational springs K:
    a poured joints fibre between contacts. Coordinates: the first link's centre height and every
    link's small rotation; each next centre follows through the pins. The two rigid-body modes
    (translation, rotation) are left out, so n - 1 values, lowest first."""
    Y = np.zeros((n, n + 1))
    Y[:, 0] = 1.0
    for e in range(1, n):
        Y[e] = Y[e - 1]
        Y[e, e] += L_e / 2.0  # the previous link's half to the pin
        Y[e, e + 1] += L_e / 2.0  # this link's half from the pin
    Th = np.eye(n + 1)[1:]
    M = mass * Y.T @ Y + inertia * Th.T @ Th
    D = np.zeros((n - 1, n + 1))
    for j in range(n - 1):
        D[j, j + 1], D[j, j + 2] = -1.0, 1.0
    from scipy.linalg import eigh

    w2 = eigh(K * D.T @ D, M, eigvals_only=True)  # ascending; the two rigid-body modes at zero
    return np.sqrt(np.clip(w2[2:], 0.0, None))


def free_beam_first_bending_omega(EI: float, rho_a: float, length: float) -> float:
    """Euler-Bernoulli free-free beam, first bending mode: (4.730 / L)^2 sqrt(EI / (rho A))."""
    return (4.730040745 / length) ** 2 * math.sqrt(EI / rho_a)


def deformation_drag_rate(zeta: float, omega: float) -> float:
    """gamma (1/s) of a drag -gamma m (v - v_rigid) on every mass point of a body, v_rigid its rigid
    motion: each deformation mode of frequency omega, orthogonal to the rigid motion, then obeys
    x'' + gamma x' + omega^2 x = 0, so the mode at omega is damped at zeta = gamma / (2 omega)."""
    return 2.0 * zeta * omega


def link_chain_tip_deflection(joint_x, com_x, masses, K, tip_x, g: float, k_shear: float | None = None) -> float:
    """Small-deflection static tip deflection of the clamped link chain under gravity g.

    Joint j turns by M_j / K_j, M_j the moment about joint j of the weight outboard of it;
    with ``k_shear`` each joint also slides by its outboard weight over k_shear.
    """
    joint_x = np.asarray(joint_x, float)
    masses = np.asarray(masses, float)
    com_x = np.asarray(com_x, float)
    n = len(masses)
    delta = 0.0
    for j, xj in enumerate(joint_x):
        out = slice(j + 1, n)
        moment = g * np.sum(masses[out] * (com_x[out] - xj))
        kj = K[j] if np.ndim(K) else K
        delta += moment / kj * (tip_x - xj)
        if k_shear:
            delta += g * np.sum(masses[out]) / k_shear
    return float(delta)


def lowest_period(M: np.ndarray, K: np.ndarray) -> float:
    from scipy.linalg import eigh

    w2 = eigh(K, M, eigvals_only=True)
    return float(2.0 * math.pi / math.sqrt(w2[0]))


# ---------------------------------------------------------------- theory: torsion
def shaft_twist(torque: float, length: float, G: float, d: float) -> float:
    """Static twist of a length of shaft under a torque: T length / (G J); length = L - d for a beam
    chain, (n_elem - 1) L_e across the joints of a joints chain (A2)."""
    return torque * length / (G * polar_moment(d))


def torsion_chain_matrices(inertias, springs) -> tuple[np.ndarray, np.ndarray]:
    """Free bodies 1..n on a line of torsion springs, spring 0 tying body 1 to a clamp."""
    n = len(inertias)
    M = np.diag(np.asarray(inertias, float))
    K = np.zeros((n, n))
    for j, k in enumerate(springs):  # spring j joins body j-1 (or the clamp) and body j
        K[j, j] += k
        if j > 0:
            K[j - 1, j - 1] += k
            K[j - 1, j] -= k
            K[j, j - 1] -= k
    return M, K


def shaft_torsion_period(G: float, density: float, length: float) -> float:
    """Fixed-free uniform shaft: omega = (pi / 2L) sqrt(G / rho)."""
    return 2.0 * math.pi / (math.pi / (2.0 * length) * math.sqrt(G / density))
