"""The measures the paper's comparison rests on, through analyse() on synthetic beds whose answers
are known: a square lattice of touching horizontal rods (packing pi/4 away from its edges), and a
bed with nothing inside the paper's cell. The cell's bounds are pinned by value: r < R/2,
H/4 <= z < 3H/4 (the paper's, 1/8 of the bed) and the larger cell 0.125 H to 0.875 H."""
import math

import numpy as np
import pytest

from fibreflow import dumps
from fibreflow import rundir as rd
from fibreflow.analysis.analyse import LARGER_CELL, analyse
from fibreflow.geometry import spherocylinder_volume
from fibreflow.scene import SCHEMA, dumps_toml, resolve

D = 0.01
R = 0.105


def test_the_cells_defaults_are_the_papers():
    an = SCHEMA["analysis"]
    assert an["cell_radius_fraction"].default == 0.5  # half the vessel's radius
    assert list(an["cell_z_fractions"].default) == [0.25, 0.75]  # the middle half of the bed: 1/8 of it
    assert LARGER_CELL == (0.125, 0.875)
    assert an["grid_spacing"].default == 0.01  # "about 0.01 L"


def _bed(tmp_path, keep):
    """A run directory whose final state is rods along x on a square lattice of pitch d (touching:
    one bed), 21 layers on the floor, each rod as long as the vessel's chord allows; ``keep(y, z)``
    says which lattice sites hold a rod. Returns (the directory, the rods' (y, z, half length))."""
    scene = resolve({"name": "lattice", "scene": "pour", "engine": "reference", "fibre": {"model": "rigid",
                     "aspect_ratio": 20.0, "diameter": D}, "vessel": {"diameter": 2 * R, "height": 1.0},
                     "pour": {"count": 10}})
    d = tmp_path / "bed"
    d.mkdir()
    (d / rd.SCENE).write_text(dumps_toml(scene.to_dict()))
    rods = []
    ys = np.arange(-10, 11) * D
    for k in range(21):
        z = D / 2 + k * D
        for y in ys:
            half = math.sqrt(max(0.0, (R - D / 2) ** 2 - y * y)) - D / 2  # the cap's far side at the wall
            if half > D and keep(y, z):
                rods.append((y, z, half))
    n = len(rods)
    a = np.array([[-h, y, z] for y, z, h in rods])
    b = np.array([[h, y, z] for y, z, h in rods])
    text = dumps.frame_text(0, np.array([[-R, R], [-R, R], [0.0, 1.0]]), np.arange(1, n + 1), np.arange(1, n + 1),
                            np.ones(n), 0.5 * (a + b), a, b, np.zeros((n, 3)), D / 2, np.ones(n))
    (d / rd.FINAL_DUMP).write_text(text)
    rd.write_json(d / rd.SUMMARY, {"status": "settled", "timestep": 1e-4, "n_atoms": n})
    return d, rods


def test_a_lattice_bed_gives_pi_over_4_in_both_cells_and_its_exact_whole_bed(tmp_path):
    d, rods = _bed(tmp_path, lambda y, z: True)
    out = analyse(d, every_frame=False)
    H = max(z for _, z, _ in rods)
    assert out["bed_height"] == pytest.approx(H)  # the highest centre of a fibre in the bed
    # away from the lattice's edges every cross-section is pi (d/2)^2 in d^2: pi/4, sampled
    assert out["vf_sensor"] == pytest.approx(math.pi / 4, rel=0.02)
    assert out["vf_larger"] == pytest.approx(math.pi / 4, rel=0.02)
    # whole bed: every rod below H whole, the top layer's (axis at H) at least its caps' halves
    below = sum(spherocylinder_volume(D / 2, 2 * h) for _, z, h in rods if z < H - 1e-9)
    top = sum(spherocylinder_volume(D / 2, 2 * h) for _, z, h in rods if z >= H - 1e-9)
    area = math.pi * R * R
    assert below / (area * H) - 0.005 < out["vf_bed"] < (below + top) / (area * H) + 0.005
    import h5py

    with h5py.File(d / "results.h5") as h5:  # the radial profile inside the cell's radius: pi/4
        r_edges, vf_r = h5["profiles/r_edges"][()], h5["profiles/vf_r"][()]
    inner = 0.5 * (r_edges[1:] + r_edges[:-1]) < R / 2
    # one grid of twice the cell's spacing: each bin aliases against the lattice, their mean does not
    assert np.mean(vf_r[inner]) == pytest.approx(math.pi / 4, rel=0.05)


def test_nothing_inside_the_cells_radius_reads_zero_there_whatever_the_bed_holds(tmp_path):
    """Two slabs of rods at |y| > R/2 (every rod wholly outside r < R/2): both cells read 0 while the
    whole bed holds their volume. A cell wider than R/2 would see them."""
    d, rods = _bed(tmp_path, lambda y, z: abs(y) > R / 2 + D / 2)
    out = analyse(d, every_frame=False)
    assert out["vf_sensor"] == 0.0 and out["vf_larger"] == 0.0
    assert out["vf_bed"] > 0.1
    H = max(z for _, z, _ in rods)
    assert out["bed_height"] == pytest.approx(H)


def test_a_bed_dense_only_in_the_cells_height_has_the_cells_height_right(tmp_path):
    """Rods everywhere below 3H/4 and beside the cell above it (so H stays the top layer): the
    sensor cell (H/4 to 3H/4) sees only the dense part, pi/4; the larger cell (to 0.875 H) reaches
    into the empty part above and reads less, by the share of its height that is empty."""
    H = D / 2 + 20 * D
    d, rods = _bed(tmp_path, lambda y, z: z < 0.75 * H - D / 2 or abs(y) > R / 2 + D / 2)
    out = analyse(d, every_frame=False)
    assert out["bed_height"] == pytest.approx(H)
    top = max(z for y, z, _ in rods if abs(y) < R / 2) + D / 2  # the dense part's top surface
    # each cell is pi/4 dense up to ``top`` and empty above: pi/4 times the share of its height below
    for key, (lo, hi) in (("vf_sensor", (0.25, 0.75)), ("vf_larger", (0.125, 0.875))):
        share = (top - lo * H) / ((hi - lo) * H)
        assert out[key] == pytest.approx(math.pi / 4 * share, rel=0.03), key
    assert out["vf_larger"] < out["vf_sensor"] - 0.05
