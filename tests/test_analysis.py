"""Analysis against exact geometry: volume shares, a lattice of cylinders, known orientations."""
import math
from pathlib import Path

import numpy as np
import pytest

from fibreflow.analysis.fibres import FibreFrame
from fibreflow.analysis.orientation import contacts_per_fibre, orientation
from fibreflow.analysis.packing import bed_fraction
from fibreflow.analysis.sampling import fraction_inside
from fibreflow.geometry import point_segment_distance, segment_segment_closest, spherocylinder_volume

D = 0.01


def chain(start, direction, length, n, fibre, elem=None):
    """Sphere centres of one straight fibre (n spheres over ``length`` of axis)."""
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    s = np.linspace(0.0, length, n)
    x = np.asarray(start, float) + s[:, None] * u
    e = np.ones(n, int) if elem is None else elem
    return x, np.full(n, fibre), e


def frame(chains, n_elem=1):
    x = np.vstack([c[0] for c in chains])
    f = np.concatenate([c[1] for c in chains])
    e = np.concatenate([c[2] for c in chains])
    return FibreFrame.from_arrays(np.arange(len(x)) + 1, f, e, x, np.ones(len(x)), D, n_elem)


def test_one_fibre_inside_the_cell_gives_its_exact_volume_share():
    # lambda = 10 fibre, horizontal, wholly inside a cylinder of radius 0.1, 0 < z < 0.1
    ff = frame([chain([-0.045, 0.0, 0.05], [1, 0, 0], 0.09, 19, 1)])
    a, b, _ = ff.segments()
    R, z0, z1, h = 0.1, 0.0, 0.1, 0.001
    vals = [fraction_inside(a, b, D / 2, R, z0, z1, h, off)[0]
            for off in np.random.default_rng(1).uniform(0, h, (6, 3))]
    exact = spherocylinder_volume(D / 2, 0.09) / (math.pi * R * R * (z1 - z0))
    assert np.mean(vals) == pytest.approx(exact, rel=0.01)


def test_parallel_cylinders_on_a_square_lattice_fill_pi_r2_over_a2():
    a_lat = 0.025
    chains = []
    k = 0
    for iy in range(-6, 7):
        for iz in range(1, 9):
            k += 1
            chains.append(chain([-0.3, iy * a_lat, iz * a_lat], [1, 0, 0], 0.6, 121, k))
    ff = frame(chains)
    a, b, _ = ff.segments()
    h = 0.001
    offs = np.random.default_rng(2).uniform(0, h, (8, 3))
    vals = np.array([fraction_inside(a, b, D / 2, 0.12, a_lat, 8 * a_lat, h, o)[0] for o in offs])
    exact = math.pi * (D / 2) ** 2 / a_lat**2
    err = vals.std(ddof=1) / math.sqrt(len(vals))
    # the cell spans whole lattice cells in z; across its round edge the sampling bias is small
    assert abs(vals.mean() - exact) < max(4 * err, 0.01 * exact), (vals.mean(), exact, err)


def test_grid_scatter_shrinks_with_the_spacing():
    rng = np.random.default_rng(3)
    chains = [chain(rng.uniform(-0.04, 0.04, 3) + [0, 0, 0.06], rng.normal(size=3), 0.09, 19, i + 1) for i in range(30)]
    ff = frame(chains)
    a, b, _ = ff.segments()
    spread = []
    for h in (0.004, 0.001):
        offs = rng.uniform(0, h, (10, 3))
        spread.append(np.std([fraction_inside(a, b, D / 2, 0.05, 0.02, 0.1, h, o)[0] for o in offs]))
    assert spread[1] < 0.5 * spread[0]


@pytest.mark.parametrize("deg", [0.0, 12.5, 45.0, 80.0, 90.0])
def test_known_angles_are_recovered(deg):
    t = math.radians(deg)
    ff = frame([chain([0, 0, 0.1], [math.cos(t), 0, math.sin(t)], 0.09, 19, 1)])
    o = orientation(ff)
    assert o["angles_deg"][0] == pytest.approx(deg, abs=1e-9)
    assert o["end_to_end_over_contour"][0] == pytest.approx(1.0)


def test_isotropic_orientations_give_s_near_zero_and_a_cosine_distribution():
    rng = np.random.default_rng(4)
    u = rng.normal(size=(20000, 3))
    ff = frame([chain([0, 0, 0], ui, 0.09, 3, i + 1) for i, ui in enumerate(u)])
    o = orientation(ff)
    assert abs(o["s2"]) < 0.02
    centres = 0.5 * (o["hist_edges_deg"][1:] + o["hist_edges_deg"][:-1])
    expected = np.cos(np.radians(centres)) * math.pi / 180  # density per degree of the angle to horizontal
    assert np.allclose(o["hist_density"], expected, atol=0.1 * expected.max())
    assert o["share_within_30_deg"] == pytest.approx(math.sin(math.radians(30)), abs=0.01)  # sin 30 = 1/2


def test_all_horizontal_gives_s_minus_one_half():
    rng = np.random.default_rng(5)
    ph = rng.uniform(0, 2 * math.pi, 50)
    ff = frame([chain([0, 0, 0.05], [math.cos(p), math.sin(p), 0], 0.09, 10, i + 1) for i, p in enumerate(ph)])
    o = orientation(ff)
    assert o["s2"] == pytest.approx(-0.5) and o["share_within_30_deg"] == 1.0
    assert np.allclose(np.diag(o["orientation_tensor"])[2], 0.0)


@pytest.mark.parametrize("mode", ["joints", "beam"])
def test_central_element_of_a_bent_fibre(mode):
    # three straight pieces at 0, 30 and 60 degrees to the horizontal; the middle one is 30
    pieces, start, x, elem = [0.0, 30.0, 60.0], np.zeros(3), [], []
    for k, deg in enumerate(pieces):
        t = math.radians(deg)
        u = np.array([math.cos(t), 0, math.sin(t)])
        n = 7
        pts = start + np.linspace(0, 0.03, n)[:, None] * u
        if mode == "beam" and k > 0:
            pts = pts[1:]  # beam chains share the sphere at a bend
        x.append(pts)
        elem.append(np.full(len(pts), k + 1))
        start = pts[-1] + (0.005 * u if mode == "joints" else 0)
    x = np.vstack(x)
    ff = FibreFrame.from_arrays(np.arange(len(x)) + 1, np.ones(len(x), int), np.concatenate(elem), x,
                                np.ones(len(x)), D, 3)
    o = orientation(ff)
    assert o["angles_deg"][0] == pytest.approx(30.0, abs=1e-9)
    assert o["end_to_end_over_contour"][0] < 1.0


def test_contacts_per_fibre_counts_touching_pairs():
    ff = frame([chain([0, 0, 0.05], [1, 0, 0], 0.09, 19, 1), chain([0.045, -0.04, 0.05 + D], [0, 1, 0], 0.09, 19, 2),
                chain([0, 0, 0.3], [1, 0, 0], 0.09, 19, 3)])
    assert contacts_per_fibre(ff, 0.02) == pytest.approx(2 / 3)


def test_whole_bed_fraction_counts_the_part_below_h():
    # one vertical fibre crossing H at its middle: half its cylinder and one cap count
    ff = frame([chain([0, 0, 0.0], [0, 0, 1], 0.2, 41, 1)])
    R, H = 0.1, 0.1
    got = bed_fraction(ff, R, H)
    want = (math.pi * (D / 2) ** 2 * 0.1 + 2 / 3 * math.pi * (D / 2) ** 3) / (math.pi * R * R * H)
    assert got == pytest.approx(want, rel=1e-9)


def test_geometry_against_brute_force_sampling():
    rng = np.random.default_rng(6)
    p1, q1, p2, q2 = (rng.normal(size=(300, 3)) for _ in range(4))
    q2[:50] = p2[:50] + (q1[:50] - p1[:50])  # parallel pairs
    _, _, _, _, dist = segment_segment_closest(p1, q1, p2, q2)
    s = np.linspace(0, 1, 301)
    for i in range(0, 300, 10):
        A = p1[i] + s[:, None] * (q1[i] - p1[i])
        B = p2[i] + s[:, None] * (q2[i] - p2[i])
        brute = np.linalg.norm(A[:, None] - B[None], axis=2).min()
        assert dist[i] <= brute + 1e-12 and dist[i] == pytest.approx(brute, abs=2e-2)
    d, t = point_segment_distance(np.array([0.5, 1.0, 0.0]), np.zeros(3), np.array([1.0, 0, 0]))
    assert d == pytest.approx(1.0) and t == pytest.approx(0.5)


def test_a_fibre_above_the_bed_does_not_raise_its_height():
    """Two fibres lying on the floor, one touching them on top, and one in flight far above: the bed
    is the three, its height the top one's centre."""
    from fibreflow.analysis.packing import bed_height, in_bed

    d = 0.01
    fibres = [chain([0, 0, d / 2], [1, 0, 0], 0.09, 10, 1), chain([0, 0.02, d / 2], [1, 0, 0], 0.09, 10, 2),
              chain([0.02, -0.01, 1.5 * d], [0, 1, 0], 0.09, 10, 3), chain([0, 0, 0.8], [1, 0, 0], 0.09, 10, 4)]
    ff = frame(fibres)
    assert list(in_bed(ff)) == [True, True, True, False]
    assert bed_height(ff) == pytest.approx(1.5 * d)


def test_the_analysis_reads_each_dump_frame_once(tmp_path, monkeypatch):
    """Reading a frame is most of an analysis (MDAnalysis parses the text dump line by line): the
    series takes each frame's step from the frame it measures, not from a second pass over the dump,
    and the steps are the dump's own."""
    from MDAnalysis.coordinates.LAMMPS import DumpReader

    from fibreflow.analysis.analyse import analyse
    from fibreflow.run import run_scene
    from fibreflow.scene import resolve

    from .conftest import pour_scene

    raw = pour_scene(count=6).to_dict()
    raw.update(engine="reference")
    raw["run"].update(max_time=0.7, allow_partial_fill=True)
    run_scene(resolve(raw), tmp_path)
    text = (tmp_path / "dump.lammpstrj").read_text().splitlines()
    steps = [int(text[i + 1]) for i, line in enumerate(text) if line == "ITEM: TIMESTEP"]
    assert len(steps) >= 3
    reads = []
    plain = DumpReader._read_next_timestep

    def counted(self, *a, **kw):
        reads.append(Path(self.filename).name)
        return plain(self, *a, **kw)

    monkeypatch.setattr(DumpReader, "_read_next_timestep", counted)
    analyse(tmp_path)
    # the Universe reads its first frame when it opens and again when the analysis rewinds to it,
    # then every frame once (a second pass for the steps read them all again: 10 reads of 3 frames)
    assert reads.count("dump.lammpstrj") <= len(steps) + 2, reads
    import h5py

    with h5py.File(tmp_path / "results.h5") as h5:
        assert h5["series/step"][()].tolist() == steps
