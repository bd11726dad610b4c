"""Export for ParaView: the files read back with VTK's own reader give one polyline per fibre
through exactly the dump's axis points, the arrays named in docs/files.md, the central element's
angle the analysis measured, a time series of every dump frame, and the vessel's surface; both
engines' dumps (element rows and sphere rows)."""
import math
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from fibreflow import dumps
from fibreflow.cli import main
from fibreflow.run import run_scene
from fibreflow.scene import resolve

from .conftest import NEEDS_LAMMPS

vtk = pytest.importorskip("vtk")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402


def _pour(tmp_path_factory, engine):
    out = tmp_path_factory.mktemp(engine)
    s = resolve({"name": "exp", "scene": "pour", "engine": engine, "seed": 3, "fibre": {"aspect_ratio": 10.0},
                 "vessel": {"diameter": 0.21, "height": 1.0}, "pour": {"count": 15},
                 "run": {"max_time": 2.0, "omega_limit_fill": 4 * math.pi, "omega_limit_settle": 4 * math.pi,
                         "dump_interval": 0.2}})
    run_scene(s, out)
    return out


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    return _pour(tmp_path_factory, "reference")


def _read(path):
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    return r.GetOutput()


def _check(run, capsys):
    assert main(["export", str(run), "--vtk"]) == 0
    assert "fibres.pvd" in capsys.readouterr().out
    g = _read(run / "vtk" / "fibres_final.vtu")
    cols, data = dumps.read_frame(run / "final.dump")
    assert g.GetNumberOfCells() == 15 and all(g.GetCellType(i) == vtk.VTK_POLY_LINE for i in range(15))
    pts = vtk_to_numpy(g.GetPoints().GetData())
    c = {k: data[:, i] for i, k in enumerate(cols)}
    if "ax" in c:  # every element's two ends, the first element's a first
        order = np.lexsort((c["id"], c["mol"]))
        first = np.column_stack([c["ax"], c["ay"], c["az"]])[order][0]
        assert len(pts) == 2 * len(data)
    else:
        order = np.lexsort((c["id"], c["mol"]))
        first = np.column_stack([c["x"], c["y"], c["z"]])[order][0]
        assert len(pts) == len(data)
    assert np.array_equal(pts[0], first)  # float64 written as such: the dump's own numbers
    names = {g.GetPointData().GetArrayName(i) for i in range(g.GetPointData().GetNumberOfArrays())}
    assert names == {"radius", "fibre", "element", "velocity", "axis_direction"}
    assert np.allclose(vtk_to_numpy(g.GetPointData().GetArray("radius")), 0.005)
    ang = vtk_to_numpy(g.GetCellData().GetArray("central_angle_to_horizontal_deg"))
    with h5py.File(run / "results.h5") as h5:
        # the analysis's own angle (it reads LAMMPS positions through MDAnalysis, as float32)
        assert np.allclose(ang, h5["orientation/angles_deg"][()], atol=1e-3)
    tree = ET.parse(run / "vtk" / "fibres.pvd")
    sets = tree.getroot().findall("./Collection/DataSet")
    assert len(sets) == len(dumps.index(run / "dump.lammpstrj")) >= 2
    times = [float(s.get("timestep")) for s in sets]
    assert times == sorted(times) and all((run / "vtk" / s.get("file")).is_file() for s in sets)
    vessel = _read(run / "vtk" / "vessel.vtu")
    assert vessel.GetNumberOfCells() == 97 and vessel.GetBounds()[1] == pytest.approx(0.105)


def test_a_reference_engine_bed_exports_as_fibres(reference_run, capsys):
    _check(reference_run, capsys)


@NEEDS_LAMMPS
def test_a_lammps_bed_exports_as_fibres(tmp_path_factory, capsys):
    _check(_pour(tmp_path_factory, "lammps"), capsys)


def test_export_names_a_directory_that_is_not_a_run(tmp_path, capsys):
    assert main(["export", str(tmp_path / "nope")]) == 2
    assert "no such run directory" in capsys.readouterr().err
