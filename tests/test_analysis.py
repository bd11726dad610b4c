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


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A reference-engine pour of 6 fibres cut at 0.7 s: a dump of a few frames."""
    from fibreflow.run import run_scene
    from fibreflow.scene import resolve

    from .conftest import pour_scene

    out = tmp_path_factory.mktemp("small_run")
    raw = pour_scene(count=6).to_dict()
    raw.update(engine="reference")
    raw["run"].update(max_time=0.7, allow_partial_fill=True)
    run_scene(resolve(raw), out)
    return out


def _copy_run(src, dst):
    """The files an analysis reads, copied to dst (each test writes its own results)."""
    import shutil

    for f in ("scene.toml", "summary.json", "final.dump", "dump.lammpstrj"):
        shutil.copy(src / f, dst / f)
    return dst


def test_the_analysis_reads_each_dump_frame_once(small_run, tmp_path, monkeypatch):
    """Reading a frame is most of an analysis: the series takes each frame's step from the frame it
    measures, not from a second pass over the dump, and the steps are the dump's own."""
    from fibreflow.analysis.analyse import analyse
    from fibreflow.analysis.reader import FibreDumpReader

    run = _copy_run(small_run, tmp_path)
    text = (run / "dump.lammpstrj").read_text().splitlines()
    steps = [int(text[i + 1]) for i, line in enumerate(text) if line == "ITEM: TIMESTEP"]
    assert len(steps) >= 3
    reads = []
    plain = FibreDumpReader._read_next_timestep

    def counted(self, *a, **kw):
        reads.append(Path(self.filename).name)
        return plain(self, *a, **kw)

    monkeypatch.setattr(FibreDumpReader, "_read_next_timestep", counted)
    analyse(run)
    # the Universe reads its first frame when it opens and again when the analysis rewinds to it,
    # then every frame once (a second pass for the steps read them all again: 10 reads of 3 frames)
    assert len(steps) <= reads.count("dump.lammpstrj") <= len(steps) + 2, reads
    import h5py

    with h5py.File(run / "results.h5") as h5:
        assert h5["series/step"][()].tolist() == steps


def _shuffled_dump(path, frames=3, n=40, seed=0):
    """A sphere dump of fibreflow's columns with its rows out of id order, as LAMMPS writes them
    from several ranks."""
    rng = np.random.default_rng(seed)
    with open(path, "w") as fh:
        for k in range(frames):
            fh.write(f"ITEM: TIMESTEP\n{100 * k}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff\n"
                     f"-0.215 0.215\n-0.215 0.215\n-0.02 {1.5 + 0.1 * k!r}\n"
                     "ITEM: ATOMS id mol type elem x y z vx vy vz radius released\n")
            for i in rng.permutation(n) + 1:
                x = rng.uniform(-0.2, 0.2, 3)
                v = rng.normal(0.0, 1e-3, 3)
                fh.write(f"{i} {(i - 1) // 8 + 1} 1 {(i - 1) % 8 // 3 + 1} {x[0]:g} {x[1]:g} {x[2]:g} "
                         f"{v[0]:g} {v[1]:g} {v[2]:g} 0.005 {int(rng.uniform() < 0.7)}\n")


def test_fibreflow_s_dump_reader_gives_mdanalysis_s_own_timesteps(tmp_path):
    """The C-parsed reader against MDAnalysis's line-by-line LAMMPSDUMP reader, frame by frame and
    bit for bit: positions (moved to the box origin), velocities, box, step, the extra columns, all
    in id order."""
    import MDAnalysis as mda

    from fibreflow.analysis.reader import FibreDumpReader

    p = tmp_path / "d.lammpstrj"
    _shuffled_dump(p)
    cols = ["elem", "released"]
    ours = mda.Universe(str(p), topology_format="LAMMPSDUMP", format=FibreDumpReader, additional_columns=cols, dt=1e-5)
    theirs = mda.Universe(str(p), format="LAMMPSDUMP", additional_columns=cols, dt=1e-5)
    assert ours.trajectory.n_frames == theirs.trajectory.n_frames == 3
    for a, b in zip(ours.trajectory, theirs.trajectory):
        assert a.frame == b.frame and a.data["step"] == b.data["step"] and a.data["time"] == b.data["time"]
        assert np.array_equal(a.positions, b.positions) and a.positions.dtype == b.positions.dtype
        assert np.array_equal(a.velocities, b.velocities)
        assert np.array_equal(a.dimensions, b.dimensions)
        for c in cols:
            assert np.array_equal(a.data[c], b.data[c])
    assert np.array_equal(ours.atoms.ids, theirs.atoms.ids)
    ours.trajectory[1]  # random access
    theirs.trajectory[1]
    assert np.array_equal(ours.atoms.positions, theirs.atoms.positions)


def _parent_pid(_):
    import os

    return os.getppid()


def test_the_analysis_pool_is_not_forked_from_the_running_process():
    """The series' worker processes come from a fork server, not a fork of this process (whose
    numba threads may hold a lock at the moment of a fork: a pour on 2 threads once hung in its
    analysis that way)."""
    import os

    from fibreflow.analysis.packing import worker_pool_backend

    parents = worker_pool_backend(2).apply(_parent_pid, [0, 1, 2, 3])
    assert len(parents) == 4 and os.getpid() not in parents


def test_the_series_split_over_two_processes_gives_the_same_results(small_run, tmp_path):
    """Frames are independent: the multiprocessing backend's series equals the serial one exactly,
    and so does every dataset of results.h5."""
    import h5py

    from fibreflow.analysis.analyse import analyse, universe
    from fibreflow.analysis.packing import PackingFraction

    opts = dict(d=D, n_elem=1, R=0.105, spacing=0.1 * 0.1, grids=5, seed=3)
    serial = PackingFraction(universe(small_run / "dump.lammpstrj", 1e-5), **opts).run()
    split = PackingFraction(universe(small_run / "dump.lammpstrj", 1e-5), **opts).run(
        backend="multiprocessing", n_workers=2)
    assert len(serial.results.steps) >= 3
    for k in ("steps", "bed_height", "vf_bed", "vf_sensor", "vf_sensor_err", "vf_sensor_grids"):
        assert np.array_equal(serial.results[k], split.results[k], equal_nan=k != "steps"), k
    assert serial.results.n_points == split.results.n_points > 0
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    one, two = _copy_run(small_run, tmp_path / "one"), _copy_run(small_run, tmp_path / "two")
    assert analyse(one, workers=1) == analyse(two, workers=2)

    def datasets(path):
        out = {}
        with h5py.File(path) as h5:
            h5.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        return out

    a, b = datasets(one / "results.h5"), datasets(two / "results.h5")
    assert a.keys() == b.keys() and "series/vf_sensor" in a
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k
