"""Export for OVITO (fibreflow export DIR --ovito; docs/files.md, "Export"): one spherocylinder per
element, its orientation quaternion taking the local z axis exactly onto the element's axis and its
shape the radius and the cylinder's length, frames headed by their units and simulated time, read
back by fibreflow's own dump index and MDAnalysis reader; both engines' dumps."""
import json
import math

import numpy as np
import pytest

from fibreflow import dumps
from fibreflow.analysis.analyse import universe
from fibreflow.cli import main
from fibreflow.export import axis_quaternion
from fibreflow.run import run_scene
from fibreflow.scene import resolve

from .conftest import NEEDS_LAMMPS


def _rotate_z(q):
    """The local z axis turned by each unit quaternion (w, i, j, k): the third column of its matrix."""
    w, x, y, z = q.T
    return np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def test_the_quaternion_takes_z_onto_the_axis_or_its_opposite():
    rng = np.random.default_rng(5)
    u = rng.normal(size=(500, 3))
    u = np.vstack([u, [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1e-12, -1]]])
    u /= np.linalg.norm(u, axis=1)[:, None]
    q = axis_quaternion(u)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    z = _rotate_z(q)
    # the same line: z is u or -u (a spherocylinder has no head), and always turned upward
    assert np.allclose(np.abs(np.sum(z * u, axis=1)), 1.0, atol=1e-12) and np.all(z[:, 2] >= -1e-15)


def _pour(tmp_path_factory, engine):
    out = tmp_path_factory.mktemp(engine)
    s = resolve({"name": "ovi", "scene": "pour", "engine": engine, "seed": 3, "fibre": {"aspect_ratio": 10.0},
                 "vessel": {"diameter": 0.21, "height": 1.0}, "pour": {"count": 12},
                 "run": {"max_time": 0.6, "allow_partial_fill": True, "omega_limit_fill": 4 * math.pi,
                         "omega_limit_settle": 4 * math.pi, "dump_interval": 0.2}})
    run_scene(s, out)
    return out


def _elements_of(cols, data):
    """(a, b) of every element, in fibre then element order, worked out from the run's own dump."""
    c = {k: data[:, i] for i, k in enumerate(cols)}
    if "ax" in c:
        o = np.lexsort((c["elem"], c["mol"]))
        return (np.column_stack([c["ax"], c["ay"], c["az"]])[o], np.column_stack([c["bx"], c["by"], c["bz"]])[o])
    a, b = [], []
    for m in np.unique(c["mol"]):
        for e in np.unique(c["elem"][c["mol"] == m]):
            rows = np.flatnonzero((c["mol"] == m) & (c["elem"] == e))
            rows = rows[np.argsort(c["id"][rows])]
            a.append([c["x"][rows[0]], c["y"][rows[0]], c["z"][rows[0]]])
            b.append([c["x"][rows[-1]], c["y"][rows[-1]], c["z"][rows[-1]]])
    return np.array(a), np.array(b)


def _check(run, capsys):
    assert main(["export", str(run), "--ovito"]) == 0
    assert "Spherocylinder" in capsys.readouterr().out
    s = json.loads((run / "summary.json").read_text())
    fibre = s["resolved_scene"]["fibre"]
    n_elem = 1 if fibre["model"] == "rigid" else fibre["n_elem"]
    for src, name in (("final.dump", "fibres_final.dump"), ("dump.lammpstrj", "fibres.dump")):
        ours, theirs = dumps.index(run / "ovito" / name), dumps.index(run / src)
        assert [f.step for f in ours] == [f.step for f in theirs]
        assert all(f.units == "si" and f.time == pytest.approx(f.step * s["timestep"], rel=1e-12) for f in ours)
    cols, data = dumps.read_frame(run / "ovito" / "fibres_final.dump")
    assert " ".join(cols) == "id mol type elem x y z quatw quati quatj quatk shapex shapey shapez vx vy vz radius released"
    assert len(data) == s["n_fibres"] * n_elem
    c = {k: data[:, i] for i, k in enumerate(cols)}
    a, b = _elements_of(*dumps.read_frame(run / "final.dump"))
    axis = b - a
    length = np.linalg.norm(axis, axis=1)
    assert np.allclose(np.column_stack([c["x"], c["y"], c["z"]]), 0.5 * (a + b), rtol=0, atol=1e-15)
    assert np.allclose(c["shapez"], length, rtol=1e-14) and np.all(c["shapex"] == 0.005) and np.all(c["shapey"] == 0.005)
    z = _rotate_z(np.column_stack([c["quatw"], c["quati"], c["quatj"], c["quatk"]]))
    assert np.allclose(np.abs(np.sum(z * axis / length[:, None], axis=1)), 1.0, atol=1e-12)
    # fibreflow's MDAnalysis reader takes the export too: its time is the frame's TIME item
    u = universe(run / "ovito" / "fibres.dump", s["timestep"])
    last = dumps.index(run / "ovito" / "fibres.dump")[-1]
    u.trajectory[-1]
    assert u.trajectory.ts.data["time"] == last.time and len(u.atoms) == len(data)


def test_a_reference_engine_bed_exports_as_spherocylinders_for_ovito(tmp_path_factory, capsys):
    _check(_pour(tmp_path_factory, "reference"), capsys)


@NEEDS_LAMMPS
def test_a_lammps_bed_exports_as_spherocylinders_for_ovito(tmp_path_factory, capsys):
    _check(_pour(tmp_path_factory, "lammps"), capsys)


def test_a_dump_with_units_and_time_items_reads_as_one_without(tmp_path):
    """LAMMPS's `dump_modify time yes units yes` (UNITS in a dump command's first frame, TIME in every
    one), as a user's own dump or the export has them: index, truncate and the reader pass over them."""
    box = np.array([[0.0, 1.0]] * 3)
    ids = np.arange(1, 4)
    z = np.zeros((3, 3))

    def frame(step, t):
        plain = dumps.frame_text(step, box, ids, ids, ids, z + step, z, z + 1, z, 0.005, np.ones(3))
        return f"ITEM: TIME\n{t!r}\n" + plain

    text = "ITEM: UNITS\nsi\n" + frame(0, 0.0) + frame(10, 0.1) + "ITEM: UNITS\nsi\n" + frame(20, 0.2) + \
        dumps.frame_text(30, box, ids, ids, ids, z + 30, z, z + 1, z, 0.005, np.ones(3))
    p = tmp_path / "d.dump"
    p.write_text(text)
    fr = dumps.index(p)
    assert [(f.step, f.time, f.units) for f in fr] == [(0, 0.0, "si"), (10, 0.1, "si"), (20, 0.2, "si"), (30, None, "si")]
    assert all(np.array_equal(dumps.rows(p.read_bytes(), f)[:, 4], np.full(3, f.step)) for f in fr)
    assert dumps.truncate(p, 20) == 2
    assert [f.step for f in dumps.index(p)] == [0, 10] and p.read_text().startswith("ITEM: UNITS\nsi\nITEM: TIME\n")
