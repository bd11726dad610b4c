"""The sphere chain of one fibre: geometry, mass shares and rigid-body inertia."""
import numpy as np
import pytest

from fibreflow.engines.lammps.model import fibre_model
from fibreflow.engines.lammps.system import place_fibres, rigid_infile_text
from fibreflow.engines.lammps.chain import chain_layout
from fibreflow.plan.fibre import element_body, fibre_body, fibre_spec

from .conftest import make_scene


@pytest.mark.parametrize("lam", [10, 20, 30])
@pytest.mark.parametrize("spacing", [0.25, 0.5, 1.0])
def test_beam_chain_ends_at_fibre_ends_and_spacing_near_target(lam, spacing):
    s = make_scene(fibre={"aspect_ratio": lam, "flex_mode": "beam", "sphere_spacing": spacing})
    lay = chain_layout(fibre_spec(s), s["fibre"]["sphere_spacing"])
    d = 0.01
    assert lay.s[0] == 0.0 and lay.s[-1] == pytest.approx((lam - 1) * d)
    assert np.allclose(np.diff(lay.s), lay.spacing)
    assert lay.spacing <= d * (1 + 1e-9)
    # the nearest achievable spacing: one sphere more or fewer would be further from the target
    n = lay.n_spheres
    a = (lam - 1) * d
    for other in (n - 1, n + 1):
        if other > 1 and a / (other - 1) <= d:
            assert abs(a / (other - 1) - spacing * d) >= abs(lay.spacing - spacing * d) - 1e-12


@pytest.mark.parametrize("lam", [10, 20, 30])
@pytest.mark.parametrize("n_elem", [3, 5])
@pytest.mark.parametrize("spacing", [0.25, 0.5, 1.0])
def test_joints_chain_has_its_joints_at_the_element_ends(lam, n_elem, spacing):
    """Appendix A's joints at k L_e: the facing spheres of two elements a bond length L_e / m apart
    on either side of it, the middle elements' spheres that far apart too, the end elements reaching
    the fibre's ends; no gap wider than d; the bond length the nearest to the target."""
    s = make_scene(fibre={"aspect_ratio": lam, "n_elem": n_elem, "sphere_spacing": spacing})
    lay = chain_layout(fibre_spec(s), s["fibre"]["sphere_spacing"])
    d, a = 0.01, (lam - 1) * 0.01
    L_e, m, g = a / n_elem, lay.per_elem, lay.spacing
    assert lay.s[0] == 0.0 and lay.s[-1] == pytest.approx(a)
    assert np.allclose(lay.joint_s, np.arange(1, n_elem) * L_e)
    assert g == pytest.approx(L_e / m)
    assert np.diff(lay.s).max() <= d * (1 + 1e-9)
    for k, (i, j) in enumerate(lay.bonds, start=1):
        assert lay.s[j] - lay.s[i] == pytest.approx(g)
        assert 0.5 * (lay.s[i] + lay.s[j]) == pytest.approx(k * L_e)
    for e in range(1, n_elem - 1):
        assert np.allclose(np.diff(lay.s[e * m:(e + 1) * m]), g)
    end = (L_e - g / 2) / (m - 1)
    for other in (m - 1, m + 1):
        if other > 1 and (L_e - L_e / other / 2) / (other - 1) <= d:
            assert abs(L_e / other - spacing * d) >= abs(g - spacing * d) - 1e-12
    assert end <= d * (1 + 1e-9)


def test_joint_bonds_join_facing_end_spheres():
    lay = chain_layout(fibre_spec(make_scene(fibre={"n_elem": 5})), 0.5)
    assert lay.per_elem * 5 == lay.n_spheres
    for (i, j), xj in zip(lay.bonds, lay.joint_s):
        assert lay.elem[j] == lay.elem[i] + 1
        assert j == i + 1
        assert xj == pytest.approx(0.5 * (lay.s[i] + lay.s[j]))


def spherocylinder_by_hand(d=0.01, lam=20.0, rho=2700.0):
    """(mass, axial, transverse inertia) of the real fibre, written out here: a cylinder of length
    a = (lam - 1) d and two hemispheres (a sphere split in two, each half's centre 3r/8 from the
    cylinder's end face)."""
    r, a = d / 2, (lam - 1) * d
    mc, ms = rho * np.pi * r * r * a, rho * 4 / 3 * np.pi * r**3
    i_ax = mc * r * r / 2 + ms * 2 * r * r / 5
    # each hemisphere about its own centre of mass: 83/320 m r^2 transverse, at a/2 + 3r/8
    i_tr = mc * (a * a / 12 + r * r / 4) + ms * (83 / 320 * r * r + (a / 2 + 3 * r / 8) ** 2)
    return mc + ms, i_ax, i_tr


@pytest.mark.parametrize("mode", ["joints", "beam"])
def test_mass_is_the_real_spherocylinders(mode):
    m = fibre_model(make_scene(fibre={"flex_mode": mode}))
    assert m.mass.sum() == pytest.approx(spherocylinder_by_hand()[0], rel=1e-12)


def test_element_spheres_carry_exact_transverse_inertia():
    s = make_scene()
    m = fibre_model(s)
    lay = m.layout
    e = element_body(s["fibre"])
    for k in range(3):  # the end elements' spheres sit off-centre, the middle one's not
        idx = slice(k * lay.per_elem, (k + 1) * lay.per_elem)
        # centre of mass at the element's own centre, exact transverse inertia about it
        assert np.average(lay.s[idx], weights=m.mass[idx]) == pytest.approx((k + 0.5) * lay.L_e, rel=1e-12)
        sl = lay.s[idx] - (k + 0.5) * lay.L_e
        got = np.sum(m.mass[idx] * sl**2) + 0.4 * e.mass * 0.005**2
        assert got == pytest.approx(e.i_transverse, rel=1e-9)
        assert m.mass[idx].sum() == pytest.approx(e.mass, rel=1e-12)
    assert e.mass == pytest.approx(fibre_body(s["fibre"]).mass / 3)


def test_rigid_infile_has_exact_inertia_for_any_axis():
    s = make_scene(scene="pour", fibre={"model": "rigid"})
    m = fibre_model(s)
    u = np.array([[0.0, 0.6, 0.8]])
    sys_ = place_fibres(m, [[0.1, 0.2, 0.3]], u, np.array([[-1, 1]] * 3))
    line = rigid_infile_text(sys_).splitlines()[2].split()
    vals = list(map(float, line[1:]))
    assert line[-3:] == ["0", "0", "0"]
    assert vals[0] == pytest.approx(m.body.mass)
    c = np.array([0.1, 0.2, 0.3]) + u[0] * m.layout.axis_length / 2
    assert vals[1:4] == pytest.approx(list(c))
    I = np.array([[vals[4], vals[7], vals[8]], [vals[7], vals[5], vals[9]], [vals[8], vals[9], vals[6]]])
    mass, i_ax, i_tr = spherocylinder_by_hand()
    assert vals[0] == pytest.approx(mass, rel=1e-12)
    # symmetric top: i_tr across the axis, i_ax along it
    expect = i_tr * np.eye(3) + (i_ax - i_tr) * np.outer(u[0], u[0])
    assert np.allclose(I, expect, rtol=1e-10, atol=0)


def test_elements_of_two_spheres_keep_the_element_mass_and_centre():
    """n_elem 9 at lambda = 10: elements d long hold two spheres, which cannot also carry the
    element's inertia; their masses still sum to the element's and balance at its centre."""
    from fibreflow.engines.lammps.chain import element_sphere_masses

    s = make_scene(fibre={"aspect_ratio": 10, "n_elem": 9})
    spec = fibre_spec(s)
    lay = chain_layout(spec, s["fibre"]["sphere_spacing"])
    assert lay.per_elem == 2
    for e in (0, 4, 8):
        pos = lay.s[e * 2:(e + 1) * 2]
        centre = (e + 0.5) * lay.L_e
        m, err = element_sphere_masses(pos, centre, spec.element, 0.005)
        assert m.sum() == pytest.approx(spec.element.mass, rel=1e-12) and np.all(m > 0)
        assert (m * (pos - centre)).sum() == pytest.approx(0.0, abs=1e-15)
        assert np.isfinite(err)
