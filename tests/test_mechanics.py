"""Appendix A numbers and friends against values computed by hand."""
import math

import numpy as np
import pytest

from fibreflow import mechanics as mech

D = 0.01


def test_section_properties_A3_A4():
    assert mech.second_moment(D) == pytest.approx(4.908738521e-10, rel=1e-9)  # pi d^4 / 64
    assert mech.polar_moment(D) == pytest.approx(9.817477042e-10, rel=1e-9)  # pi d^4 / 32


def test_joint_stiffness_base_case_A1_A2():
    L_e = (0.2 - 0.01) / 3  # lambda = 20, n_elem = 3
    assert mech.joint_bending_stiffness(2.8e7, D, L_e) == pytest.approx(0.2170179, rel=1e-6)
    assert mech.joint_torsion_stiffness(1.0e7, D, L_e) == pytest.approx(0.1550128, rel=1e-6)


def test_paper_contact_stiffness_reproduces_tables_1_and_3():
    whole = mech.spherocylinder(D, 0.19, 2700.0)
    assert whole.mass == pytest.approx(0.041705, rel=1e-4)  # 2700 (pi r^2 0.19 + 4/3 pi r^3)
    assert mech.paper_contact_stiffness(whole.mass) == pytest.approx(1.4e5, rel=0.01)  # Table 1
    assert mech.paper_contact_stiffness(whole.mass / 3) == pytest.approx(4.7e4, rel=0.01)  # Table 3


def test_restitution_of_ten_percent_critical():
    assert mech.restitution(0.1) == pytest.approx(0.7292, abs=1e-4)
    assert mech.restitution(0.0) == 1.0


def test_spherocylinder_limits():
    s = mech.spherocylinder(D, 0.0, 1000.0)  # a sphere
    assert s.i_axial == pytest.approx(0.4 * s.mass * 0.005**2)
    assert s.i_transverse == pytest.approx(s.i_axial)
    rod = mech.spherocylinder(1e-4, 1.0, 1000.0)  # a thin rod: m L^2 / 12
    assert rod.i_transverse == pytest.approx(rod.mass / 12.0, rel=1e-3)


def test_shear_coefficient_circle():
    assert mech.shear_coefficient(0.4) == pytest.approx(6 * 1.4 / 9.4)
    assert mech.poisson_ratio(2.8e7, 1.0e7) == pytest.approx(0.4)


def test_inertia_tensor_of_tilted_axis():
    b = mech.Body(1.0, 1.0, 2.0, 5.0)
    I = mech.inertia_tensor(b, [0, 0, 1])
    assert np.allclose(I, np.diag([5.0, 5.0, 2.0]))
    u = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    I = mech.inertia_tensor(b, u)
    assert I @ u == pytest.approx(2.0 * u)


def test_bond_damping_conventions():
    stiff = {"kr": 100.0, "ks": 50.0, "kb": 2.0, "kt": 1.0}
    g = mech.bond_damping(0.1, stiff, 0.5, 2.0, 3.0, 4.0)
    assert g["gamma_n"] == pytest.approx(0.1 * 2 * math.sqrt(200.0))
    assert g["gamma_s"] == pytest.approx(0.1 * 2 * math.sqrt(100.0))
    assert g["gamma_r"] == pytest.approx(2 * 0.1 * 2 * math.sqrt(6.0) / 0.5)
    assert g["gamma_t"] == pytest.approx(2 * 0.1 * 2 * math.sqrt(4.0))


def test_reduced_with_clamp():
    assert mech.reduced(2.0, 2.0) == 1.0
    assert mech.reduced(math.inf, 3.0) == 3.0


def test_cantilever_formulas():
    # q L^4 / 8 EI + q L^2 / (2 kGA), and a tip load's P L^3 / 3 EI
    L, EI, q = 1.0, 1.0, 1.0
    assert mech.cantilever_uniform(q, L, EI, 2.0) == pytest.approx(1 / 8 + 1 / 4)
    assert mech.cantilever_uniform(0.0, L, EI, None, tip_load=3.0) == pytest.approx(1.0)


def test_link_chain_single_link_is_a_pendulum_spring():
    # one free link of mass m, centre at distance c from the joint: delta_tip = m g c / K * (tip - joint)
    d = mech.link_chain_tip_deflection([1.0], [0.5, 1.5], [1.0, 2.0], 4.0, 2.0, 9.81)
    assert d == pytest.approx(2.0 * 9.81 * 0.5 / 4.0 * 1.0)
    _, M, K = mech.link_chain_matrices([1.0], [0.5, 1.5], [1.0, 2.0], [0.1, 0.2], 4.0)
    assert M[0, 0] == pytest.approx(0.2 + 2.0 * 0.25)
    assert mech.lowest_period(M, K) == pytest.approx(2 * math.pi / math.sqrt(4.0 / 0.7))


def test_free_link_chain_modes():
    # two links: a V about the fixed centre of mass, each link turning about its own centre, w^2 = 2K/I
    m, a, K = 2.0, 0.3, 5.0
    inertia = m * a * a / 12.0
    w = mech.free_link_chain_bending_omegas(2, a, m, inertia, K)
    assert len(w) == 1 and w[0] == pytest.approx(math.sqrt(2.0 * K / inertia))
    # many short links approach the free-free Euler-Bernoulli beam (links of length l: K = EI / l)
    n, L, EI, rho_a = 60, 1.0, 2.0, 3.0
    l = L / n
    w = mech.free_link_chain_bending_omegas(n, l, rho_a * l, rho_a * l**3 / 12.0, EI / l)
    assert w[0] == pytest.approx(mech.free_beam_first_bending_omega(EI, rho_a, L), rel=2e-3)


def test_stiffness_proportional_damping():
    # zeta = (c/k) w / 2 on one spring-dashpot: its own critical damping 2 sqrt(k m) gives zeta 1
    k, m = 4.0, 0.25
    w = math.sqrt(k / m)
    assert mech.stiffness_proportional_damping(2 * math.sqrt(k * m) / k, 2 * math.pi / w) == pytest.approx(1.0)


def test_torsion_formulas():
    J = mech.polar_moment(D)
    assert mech.shaft_twist(1e-3, 0.19, 1e7, D) == pytest.approx(1e-3 * 0.19 / (1e7 * math.pi * D**4 / 32))
    # many small bodies approach the continuous fixed-free shaft
    n, L, rho, G = 400, 1.0, 1000.0, 1e6
    i = rho * J * L / n
    M, K = mech.torsion_chain_matrices([i] * n, [G * J / (L / n)] * n)
    assert mech.lowest_period(M, K) == pytest.approx(mech.shaft_torsion_period(G, rho, L), rel=2e-3)
