"""``fibreflow analyse DIR``: every analysis of a run directory into results.h5 (docs/results.md),
and the headline numbers into summary.json."""
from __future__ import annotations

import contextlib
import math
import os
import warnings
from pathlib import Path

import numpy as np

from .. import __version__, dumps, rundir as rd
from ..plan.fibre import fibre_spec
from ..scene import load_scene
from .fibres import FibreFrame
from .flexure import BENT_DEG, flexure
from .orientation import contacts_per_fibre, orientation
from .packing import PackingFraction, bed_height, box_lower, frame_fibres, profiles, worker_pool_backend

RESULTS = "results.h5"
LARGER_CELL = (0.125, 0.875)


def universe(path: Path, dt: float, n_atoms: int | None = None):
    """A Universe over a fibreflow dump: mol is the residue (fibre), elem and released extra
    columns. Its units are not MDAnalysis's: positions are metres, time steps of ``dt`` seconds.
    Every frame is checked whole (and, if given, of ``n_atoms`` rows) as it opens: a RunFileError."""
    import MDAnalysis as mda

    from .reader import FibreDumpParser, FibreDumpReader

    frames = dumps.index(path, n_atoms)  # read once: checked here, then the reader's map of the file
    extra = ["elem", "released"] + [c for c in dumps.ENDS if c in frames[0].columns]
    with warnings.catch_warnings():  # masses are guessed as 1: fibreflow never uses them
        warnings.simplefilter("ignore")
        return mda.Universe(str(path), topology_format=FibreDumpParser, format=FibreDumpReader,
                            additional_columns=extra, dt=dt, frames=frames)


@contextlib.contextmanager
def _os_errors_of_hdf5():
    """A system error inside HDF5 as the OSError it is: some HDF5 releases (1.14) report a write
    that failed when the file is closed (a full disk) as a RuntimeError carrying the errno."""
    try:
        yield
    except RuntimeError as e:
        if "errno =" in str(e):
            raise OSError(str(e)) from None
        raise


def final_bed_height(rundir: Path) -> float:
    """Bed height of the final state (final.dump), with the analysis's definition."""
    return bed_height(FibreFrame.from_table(*dumps.read_frame(Path(rundir) / rd.FINAL_DUMP)))


def shallow_bed_warning(H: float, L: float, cell_z: tuple, vf_bed: float, R: float, fibre_volume: float) -> list[str]:
    """A bed whose sensor cell is shorter than one fibre length has no cell clear of the floor's and
    the top's ordering (the paper's cell is half a bed several fibre lengths deep): say so, and how
    deep the bed must be (and about how many fibres that takes at this bed's packing)."""
    tall = (cell_z[1] - cell_z[0]) * H
    if tall >= L:
        return []
    need = L / (cell_z[1] - cell_z[0])
    count = vf_bed * math.pi * R * R * need / fibre_volume if vf_bed > 0 else float("nan")
    more = f" (about {count:.0f} fibres at this bed's packing)" if math.isfinite(count) else ""
    return [f"the bed is {H:.3g} m deep, so its sensor cell is {tall:.3g} m tall, less than one fibre length "
            f"({L:.3g} m): too shallow for a cell clear of the floor and the top; the sensor cell needs a bed at "
            f"least {need:.3g} m deep{more}"]


def analyse(rundir: Path, every_frame: bool = True, workers: int = 1) -> dict:
    """Every analysis of a run directory (docs/results.md); the frames of the series split over
    ``workers`` processes (the same results: frames are independent)."""
    rundir = Path(rundir)
    scene = load_scene(rundir / rd.SCENE)
    if scene.kind != "pour":
        raise ValueError(f"{rundir}: analysis is for pour runs; this is a {scene.kind} run")
    if not (rundir / rd.FINAL_DUMP).exists():
        raise FileNotFoundError(f"{rundir}: no {rd.FINAL_DUMP}; run the scene first")
    an, spec = scene["analysis"], fibre_spec(scene)
    d, L = spec.d, spec.length
    R = scene["vessel"]["diameter"] / 2.0
    n_elem = 1 if spec.kind == "rigid" else spec.n_elem  # a rigid fibre's central element is itself
    opts = dict(d=d, n_elem=n_elem, R=R, spacing=an["grid_spacing"] * L,
                cell_radius_fraction=an["cell_radius_fraction"], cell_z=tuple(an["cell_z_fractions"]),
                grids=an["grids"], seed=scene.data[""]["seed"])
    summary = rd.read_summary(rundir) or {}
    dt = summary.get("timestep", 1.0)
    n = summary.get("n_atoms")
    # both dumps opened (so checked whole, every frame of n rows) before anything is measured
    last_u = universe(rundir / rd.FINAL_DUMP, dt, n)
    su = None
    if every_frame and (rundir / rd.DUMP).exists() and (rundir / rd.DUMP).stat().st_size:
        su = universe(rundir / rd.DUMP, dt, n)

    opts["lower"] = box_lower(rundir / rd.FINAL_DUMP)
    last = PackingFraction(last_u, **opts).run()
    # the paper's "larger cell" (Table 5): as tall as fits a quarter of its height clear of floor
    # and top, 1.5 times the sensor cell
    larger = PackingFraction(last_u, **{**opts, "cell_z": LARGER_CELL}).run()
    ff = frame_fibres(last_u.atoms, last_u.trajectory.ts, d, n_elem, opts["lower"])
    H = bed_height(ff)
    prof = profiles(ff, R, H, 2 * opts["spacing"], an["profile_bins"], last.offsets[0])
    ori = orientation(ff)
    flex = flexure(ff)
    notes = shallow_bed_warning(H, L, opts["cell_z"], float(last.results.vf_bed[0]), R, spec.body.volume)
    cpf = contacts_per_fibre(ff, an["contact_gap"])

    series = None
    if su is not None:
        n_workers = max(1, min(int(workers), su.trajectory.n_frames))
        series = PackingFraction(su, **opts).run(
            **({"backend": worker_pool_backend(n_workers), "unsupported_backend": True} if n_workers > 1 else {}))
        steps = series.results.steps

    import h5py

    tmp = rundir / (RESULTS + ".tmp")
    with _os_errors_of_hdf5(), h5py.File(tmp, "w") as h5:
        from ..provenance import commit

        made_by = summary.get("versions", {})
        h5.attrs.update({"fibreflow": __version__, "fibreflow_commit": commit(),
                         "run_fibreflow_commit": made_by.get("fibreflow_commit") or "", "lammps": made_by.get("lammps") or "",
                         "engine": summary.get("engine", "lammps"),
                         "scene_toml": (rundir / rd.SCENE).read_text(), "units": "SI",
                         "warnings": "\n".join(notes)})
        g = h5.create_group("final")
        for k, unit in (("bed_height", "m"), ("vf_bed", "1"), ("vf_sensor", "1"), ("vf_sensor_err", "1")):
            g.attrs[k] = float(last.results[k][0])
            g.attrs[k + "_unit"] = unit
        g.create_dataset("vf_sensor_grids", data=last.results.vf_sensor_grids[0])
        g.attrs.update({"vf_larger": float(larger.results.vf_sensor[0]), "vf_larger_unit": "1",
                        "vf_larger_err": float(larger.results.vf_sensor_err[0]), "larger_cell_z_fractions": list(LARGER_CELL)})
        g.attrs.update({"n_points_per_grid": last.results.n_points, "grid_spacing_m": opts["spacing"],
                        "cell_radius_m": opts["cell_radius_fraction"] * R,
                        "cell_z_fractions": list(opts["cell_z"]), "grids": opts["grids"]})
        if series is not None:
            t = h5.create_group("series")
            t.create_dataset("step", data=steps)
            t.create_dataset("time", data=steps * dt).attrs["unit"] = "s"
            for k in ("bed_height", "vf_bed", "vf_sensor", "vf_sensor_err"):
                t.create_dataset(k, data=series.results[k]).attrs["unit"] = "m" if k == "bed_height" else "1"
        p = h5.create_group("profiles")
        for k, unit in (("z_edges", "m"), ("vf_z", "1"), ("r_edges", "m"), ("vf_r", "1")):
            p.create_dataset(k, data=prof[k]).attrs["unit"] = unit
        p.attrs["n_points"] = prof["n_points"]
        o = h5.create_group("orientation")
        for k, unit in (("angles_deg", "deg"), ("hist_edges_deg", "deg"), ("hist_density", "1/deg"),
                        ("orientation_tensor", "1"), ("end_to_end_over_contour", "1")):
            o.create_dataset(k, data=ori[k]).attrs["unit"] = unit
        o.attrs.update({"s2": ori["s2"], "mean_angle_deg": ori["mean_angle_deg"],
                        "share_within_30_deg": ori["share_within_30_deg"],
                        "contacts_per_fibre": cpf})
        fx = h5.create_group("flexure")
        for k, unit in (("bend_deg", "deg"), ("hist_edges_deg", "deg"), ("hist_density", "1/deg")):
            fx.create_dataset(k, data=flex[k]).attrs["unit"] = unit
        fx.attrs.update({"mean_bend_deg": flex["mean_bend_deg"], "share_bent": flex["share_bent"],
                         "bent_deg": BENT_DEG, "n_joints": flex["n_joints"]})
        if (rundir / rd.IMPACTS).exists():  # the engine's record of how each fibre met the bed
            from ..plan.impact import read_csv, summarise

            imp = read_csv(rundir / rd.IMPACTS)
            ig = h5.create_group("impact")
            for k, unit in (("fibre", "1"), ("time_s", "s"), ("speed_m_s", "m/s"), ("vz_m_s", "m/s"),
                            ("tilt_deg", "deg")):
                ig.create_dataset(k, data=imp[k]).attrs["unit"] = unit
            med = summarise(imp)
            ig.attrs.update({"speed_median_m_s": med["impact_speed_median_m_s"],
                             "tilt_median_deg": med["impact_tilt_median_deg"]})
        perf = h5.create_group("performance")
        for k in ("wall_time_s", "wall_time_total_s", "sittings", "atom_steps_per_s", "steps", "timestep",
                  "simulated_time", "ranks", "n_atoms", "n_fibres", "status"):
            if summary.get(k) is not None:  # a resumed run of an earlier fibreflow: its total unknown
                perf.attrs[k] = summary[k]
    os.replace(tmp, rundir / RESULTS)

    headline = {"vf_sensor": float(last.results.vf_sensor[0]), "vf_sensor_err": float(last.results.vf_sensor_err[0]),
                "vf_bed": float(last.results.vf_bed[0]), "vf_larger": float(larger.results.vf_sensor[0]),
                "bed_height": H, "s2": ori["s2"],
                "mean_angle_deg": ori["mean_angle_deg"], "share_within_30_deg": ori["share_within_30_deg"],
                "contacts_per_fibre": cpf,
                "joint_bend_mean_deg": flex["mean_bend_deg"], "joint_bent_share": flex["share_bent"],
                "analysis_warnings": notes}
    if summary:
        summary.update(headline)
        rd.write_json(rundir / rd.SUMMARY, summary)
    return headline
