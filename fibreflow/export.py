"""``fibreflow export DIR --vtk`` (and ``--ovito``): a run's beds for ParaView, as VTK XML files written with numpy
(no VTK needed to write them): one polyline per fibre through its axis points (a LAMMPS chain's
sphere centres, a spherocylinder element's two ends), with its radius, fibre id, element, velocity
and axis direction as point data and its fibre id and central element's angle to the horizontal as
cell data; one file per dump frame and the final state, gathered in a ``.pvd`` time series that
ParaView opens as one dataset; the vessel's wall and floor as a surface. For OVITO, one row per
element as a spherocylinder (orientation quaternion and aspherical shape) in LAMMPS dump text,
each frame headed by its units and simulated time (docs/files.md, "Export")."""
from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from . import dumps
from . import rundir as rd

VTK_POLY_LINE, VTK_QUAD, VTK_POLYGON = 4, 9, 7
WALL_SEGMENTS = 96


def fibre_points(cols: list[str], data: np.ndarray) -> dict:
    """A frame's released fibres as polylines: points in fibre order (within a fibre in id order, a
    reference element's end a before b), and per point its fibre, element, velocity and radius; the
    offsets where each fibre's points end."""
    col = {c: data[:, i] for i, c in enumerate(cols)}
    keep = col["released"] > 0.5 if "released" in col else np.ones(len(data), bool)
    ids, mol, elem = col["id"][keep], col["mol"][keep].astype(np.int64), col["elem"][keep].astype(np.int64)
    v = np.column_stack([col[c][keep] for c in ("vx", "vy", "vz")])
    r = col["radius"][keep]
    order = np.lexsort((ids, mol))
    mol, elem, v, r = mol[order], elem[order], v[order], r[order]
    if "ax" in col:  # element rows: each element's two axis ends, a then b
        a = np.column_stack([col[c][keep] for c in ("ax", "ay", "az")])[order]
        b = np.column_stack([col[c][keep] for c in ("bx", "by", "bz")])[order]
        x = np.stack([a, b], axis=1).reshape(-1, 3)
        two = lambda q: np.repeat(q, 2, axis=0)  # noqa: E731
        mol, elem, v, r = two(mol), two(elem), two(v), two(r)
    else:
        x = np.column_stack([col[c][keep] for c in ("x", "y", "z")])[order]
    ends = np.flatnonzero(np.r_[mol[1:] != mol[:-1], True]) + 1 if len(mol) else np.zeros(0, np.int64)
    # each point's axis direction: along its own segment (the last point of a fibre: the one before)
    t = np.zeros_like(x)
    if len(x) > 1:
        seg = x[1:] - x[:-1]
        same = mol[1:] == mol[:-1]
        t[:-1][same] = seg[same]
        last = np.r_[~same, True]
        prev = np.r_[False, same]
        t[last & prev] = np.r_[np.zeros((1, 3)), seg][last & prev]
        n = np.linalg.norm(t, axis=1, keepdims=True)
        t = np.divide(t, n, out=np.zeros_like(t), where=n > 0)
    return {"x": x, "fibre": mol, "elem": elem, "v": v, "radius": r, "tangent": t, "ends": ends}


def central_angles(cols: list[str], data: np.ndarray, n_elem: int) -> np.ndarray:
    """Per fibre (in fibre-id order), the angle in degrees of its central element's axis to the
    horizontal: the analysis's own orientation angle (FibreFrame.central_axes)."""
    from .analysis.fibres import FibreFrame
    from .geometry import angle_to_horizontal

    ff = FibreFrame.from_table(cols, data, n_elem)
    if not len(ff.x):  # a frame before any fibre is let in
        return np.zeros(0)
    return np.degrees(angle_to_horizontal(ff.central_axes()))


def _array(name: str, a: np.ndarray, components: int = 1) -> str:
    """A DataArray in VTK's inline binary form: base64 of a UInt32 byte count, then the values."""
    kind = {"f": ("Float64", np.float64), "i": ("Int64", np.int64), "u": ("UInt8", np.uint8)}[a.dtype.kind]
    raw = np.ascontiguousarray(a, dtype=kind[1]).tobytes()
    blob = base64.b64encode(np.uint32(len(raw)).tobytes() + raw).decode("ascii")
    comp = f' NumberOfComponents="{components}"' if components > 1 else ""
    name_attr = f' Name="{name}"' if name else ""
    return f'<DataArray type="{kind[0]}"{name_attr}{comp} format="binary">{blob}</DataArray>'


def _grid(points: np.ndarray, conn: np.ndarray, offsets: np.ndarray, types: np.ndarray,
          point_data: dict, cell_data: dict) -> str:
    pd = "".join(_array(k, v, v.shape[1] if v.ndim == 2 else 1) for k, v in point_data.items())
    cd = "".join(_array(k, v, v.shape[1] if v.ndim == 2 else 1) for k, v in cell_data.items())
    return ('<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
            'header_type="UInt32">\n<UnstructuredGrid>\n'
            f'<Piece NumberOfPoints="{len(points)}" NumberOfCells="{len(offsets)}">\n'
            f"<PointData>{pd}</PointData>\n<CellData>{cd}</CellData>\n"
            f"<Points>{_array('', points.astype(np.float64), 3)}</Points>\n"
            f"<Cells>{_array('connectivity', conn.astype(np.int64))}{_array('offsets', offsets.astype(np.int64))}"
            f"{_array('types', types.astype(np.uint8))}</Cells>\n"
            "</Piece>\n</UnstructuredGrid>\n</VTKFile>\n")


def fibres_vtu(cols: list[str], data: np.ndarray, n_elem: int) -> str:
    p = fibre_points(cols, data)
    n = len(p["ends"])
    ids = p["fibre"][np.r_[0, p["ends"][:-1]]] if n else np.zeros(0, np.int64)
    return _grid(p["x"], np.arange(len(p["x"])), p["ends"], np.full(n, VTK_POLY_LINE),
                 {"radius": p["radius"], "fibre": p["fibre"], "element": p["elem"], "velocity": p["v"],
                  "axis_direction": p["tangent"]},
                 {"fibre": ids, "central_angle_to_horizontal_deg": central_angles(cols, data, n_elem)})


def vessel_vtu(R: float, top: float) -> str:
    """The wall (quads from the floor to ``top``) and the floor (one polygon), as one surface."""
    th = np.linspace(0.0, 2 * np.pi, WALL_SEGMENTS, endpoint=False)
    ring = np.column_stack([R * np.cos(th), R * np.sin(th), np.zeros_like(th)])
    pts = np.vstack([ring, ring + [0.0, 0.0, top]])
    k = np.arange(WALL_SEGMENTS)
    quads = np.column_stack([k, (k + 1) % WALL_SEGMENTS, (k + 1) % WALL_SEGMENTS + WALL_SEGMENTS, k + WALL_SEGMENTS])
    conn = np.r_[quads.ravel(), k]
    offsets = np.r_[4 * (k + 1), 4 * WALL_SEGMENTS + WALL_SEGMENTS]
    types = np.r_[np.full(WALL_SEGMENTS, VTK_QUAD), VTK_POLYGON]
    return _grid(pts, conn, offsets, types, {}, {"part": np.r_[np.zeros(WALL_SEGMENTS, np.int64), 1]})


def _pour_run(rundir: Path):
    """(scene, time step) of a pour's run directory with dumps to export; ValueError or
    FileNotFoundError saying why not."""
    from .scene import load_scene

    scene = load_scene(rundir / rd.SCENE)
    if scene.kind != "pour":
        raise ValueError(f"{rundir}: export is for pour runs; this is a {scene.kind} run")
    if not (rundir / rd.FINAL_DUMP).exists() and not (rundir / rd.DUMP).exists():
        raise FileNotFoundError(f"{rundir}: no dumps; run the scene first")
    return scene, (rd.read_summary(rundir) or {}).get("timestep", 1.0)


def export_vtk(rundir: Path, out: Path | None = None) -> list[Path]:
    """Write DIR/vtk/ (or ``out``): fibres_NNNN.vtu for each frame of dump.lammpstrj, fibres_final.vtu
    for final.dump, fibres.pvd (the frames as a time series, in seconds), vessel.vtu. Returns them."""
    from .plan.fibre import fibre_spec

    rundir = Path(rundir)
    scene, dt = _pour_run(rundir)
    spec = fibre_spec(scene)
    n_elem = 1 if spec.kind == "rigid" else spec.n_elem
    out = Path(out) if out else rundir / "vtk"
    out.mkdir(parents=True, exist_ok=True)
    written, series, top = [], [], 0.0
    sources = [(rundir / rd.DUMP, "fibres_{:04d}.vtu")] if (rundir / rd.DUMP).exists() else []
    sources.append((rundir / rd.FINAL_DUMP, "fibres_final.vtu"))
    for path, pattern in sources:
        if not path.exists():
            continue
        buf = path.read_bytes()
        for i, fr in enumerate(dumps.index(path)):
            data = dumps.rows(buf, fr)
            name = pattern.format(i)
            rd.atomic_write(out / name, fibres_vtu(fr.columns, data, n_elem))
            written.append(out / name)
            if path.name == rd.DUMP:
                series.append((fr.step * dt, name))
            col = {c: k for k, c in enumerate(fr.columns)}
            zs = [col[c] for c in ("z", "az", "bz") if c in col]
            if len(data) and path.name == rd.FINAL_DUMP:
                top = max(top, float(np.max(data[:, zs])))
    if not series:  # no series dumped: the final state alone
        series = [(0.0, "fibres_final.vtu")]
    pvd = "".join(f'<DataSet timestep="{t!r}" group="" part="0" file="{f}"/>\n' for t, f in series)
    rd.atomic_write(out / "fibres.pvd", '<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0">\n'
                    f"<Collection>\n{pvd}</Collection>\n</VTKFile>\n")
    R = scene["vessel"]["diameter"] / 2
    # the wall up to 1.5 times the bed's highest point (the vessel itself is tall, mostly empty)
    rd.atomic_write(out / "vessel.vtu", vessel_vtu(R, min(scene["vessel"]["height"], 1.5 * top if top > 0 else R)))
    return written + [out / "fibres.pvd", out / "vessel.vtu"]


OVITO_COLUMNS = "id mol type elem x y z quatw quati quatj quatk shapex shapey shapez vx vy vz radius released"


def axis_quaternion(u: np.ndarray) -> np.ndarray:
    """(w, i, j, k) of the rotation taking the z axis onto each unit axis u (n x 3), the shortest
    one; u and -u are the same spherocylinder, so u is taken with u_z >= 0 (no singular turn)."""
    u = np.where(u[:, 2:3] < 0, -u, u)
    q = np.column_stack([1.0 + u[:, 2], -u[:, 1], u[:, 0], np.zeros(len(u))])
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def element_rows(cols: list[str], data: np.ndarray) -> dict:
    """Every element of a frame (parked fibres' too, so that each frame has the same rows), in
    fibre then element order: its centre, axis ends a and b, velocity, radius, released. A LAMMPS
    chain's element runs from its first to its last sphere (by id); a rigid fibre is one element."""
    col = {c: data[:, i] for i, c in enumerate(cols)}
    mol, elem = col["mol"].astype(np.int64), col["elem"].astype(np.int64)
    released = col["released"] if "released" in col else np.ones(len(data))
    v = np.column_stack([col[c] for c in ("vx", "vy", "vz")])
    if "ax" in col:  # the reference engine's rows are elements already
        order = np.lexsort((elem, mol))
        a = np.column_stack([col[c] for c in ("ax", "ay", "az")])[order]
        b = np.column_stack([col[c] for c in ("bx", "by", "bz")])[order]
        return {"mol": mol[order], "elem": elem[order], "a": a, "b": b, "x": 0.5 * (a + b), "v": v[order],
                "radius": col["radius"][order], "released": released[order]}
    order = np.lexsort((col["id"], elem, mol))
    mol, elem, v, released = mol[order], elem[order], v[order], released[order]
    x = np.column_stack([col[c] for c in ("x", "y", "z")])[order]
    start = np.flatnonzero(np.r_[True, (mol[1:] != mol[:-1]) | (elem[1:] != elem[:-1])])
    last = np.r_[start[1:], len(mol)] - 1
    count = (last - start + 1)[:, None]
    a, b = x[start], x[last]
    return {"mol": mol[start], "elem": elem[start], "a": a, "b": b, "x": 0.5 * (a + b),
            "v": np.add.reduceat(v, start, axis=0) / count, "radius": col["radius"][order][start],
            "released": released[start]}


def ovito_frame(step: int, time: float, box: np.ndarray, cols: list[str], data: np.ndarray) -> str:
    """One frame of element rows as OVITO draws spherocylinders: LAMMPS's quatw quati quatj quatk
    (the rotation of the local z axis onto the element's axis) and shapex shapey shapez (radius,
    radius, the length of the cylindrical part), which OVITO maps to Orientation and Aspherical
    Shape on import, under ITEM: UNITS and ITEM: TIME."""
    e = element_rows(cols, data)
    axis = e["b"] - e["a"]
    length = np.linalg.norm(axis, axis=1)
    u = np.divide(axis, length[:, None], out=np.tile([0.0, 0.0, 1.0], (len(axis), 1)), where=length[:, None] > 0)
    n = len(length)
    table = np.column_stack([np.arange(1, n + 1), e["mol"], np.ones(n), e["elem"], e["x"], axis_quaternion(u),
                             e["radius"], e["radius"], length, e["v"], e["radius"], e["released"]])
    return dumps.table_frame(step, box, OVITO_COLUMNS, table, time)


def export_ovito(rundir: Path, out: Path | None = None) -> list[Path]:
    """Write DIR/ovito/ (or ``out``): fibres.dump (every frame of dump.lammpstrj) and
    fibres_final.dump (final.dump), one row per element (ovito_frame). Returns them."""
    rundir = Path(rundir)
    _, dt = _pour_run(rundir)
    out = Path(out) if out else rundir / "ovito"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for src, name in ((rundir / rd.DUMP, "fibres.dump"), (rundir / rd.FINAL_DUMP, "fibres_final.dump")):
        if not src.exists():
            continue
        buf = src.read_bytes()
        text = "".join(ovito_frame(fr.step, fr.time if fr.time is not None else fr.step * dt, fr.box, fr.columns,
                                   dumps.rows(buf, fr)) for fr in dumps.index(src))
        rd.atomic_write(out / name, text)
        written.append(out / name)
    return written
