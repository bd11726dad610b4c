"""``fibreflow plot DIR``: PNG figures of a run's results.h5 (matplotlib, no screen needed)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def plot(rundir: Path) -> list[Path]:
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import rundir as rd
    from .analysis.analyse import RESULTS
    from .dumps import read_frame
    from .scene import loads_scene

    rundir = Path(rundir)
    out = []
    try:
        h5file = h5py.File(rundir / RESULTS, "r")
    except OSError as e:
        from .errors import RunFileError

        raise RunFileError(f"{rundir / RESULTS}: cannot be read ({e}); `fibreflow analyse {rundir}` writes it "
                           "anew") from None
    with h5file as h5:
        scene = loads_scene(h5.attrs["scene_toml"])
        fin = dict(h5["final"].attrs)

        fig, ax = plt.subplots(figsize=(5, 3.5))
        e = h5["orientation/hist_edges_deg"][()]
        ax.stairs(h5["orientation/hist_density"][()], e, fill=True, alpha=0.6)
        c = 0.5 * (e[1:] + e[:-1])
        ax.plot(c, np.cos(np.radians(c)) * np.pi / 180, "k--", lw=1, label="isotropic")
        o = h5["orientation"].attrs
        status = h5["performance"].attrs.get("status", "")
        state = "" if status in ("settled", "") else f" (NOT AT REST: {status})"
        ax.set(xlabel="angle of central element to horizontal (deg)", ylabel="probability density (1/deg)",
               title=f"{scene.name}{state}\nS = {o['s2']:+.2f}, {o.get('share_within_30_deg', float('nan')):.0%} "
                     "within 30 deg of horizontal", xlim=(0, 90))
        ax.legend()
        out.append(_save(fig, rundir / "orientation.png"))

        if "series" in h5:
            fig, ax = plt.subplots(figsize=(5, 3.5))
            t = h5["series/time"][()]
            ax.errorbar(t, h5["series/vf_sensor"][()], yerr=h5["series/vf_sensor_err"][()], marker="o", label="sensor cell")
            ax.plot(t, h5["series/vf_bed"][()], marker="s", label="whole bed")
            ax.set(xlabel="time (s)", ylabel="packing fraction", title=f"{scene.name}: packing during the pour")
            ax.legend()
            out.append(_save(fig, rundir / "packing_vs_time.png"))

        R = scene["vessel"]["diameter"] / 2
        H = fin["bed_height"]
        an = scene["analysis"]
        rc = an["cell_radius_fraction"] * R
        z0, z1 = (f * H for f in an["cell_z_fractions"])
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.8))
        z = h5["profiles/z_edges"][()]
        a1.stairs(h5["profiles/vf_z"][()], z, orientation="horizontal")
        a1.axhline(H, color="grey", ls=":", label=f"bed height H = {H:.3g} m")
        a1.axhspan(z0, z1, color="C1", alpha=0.15, label="sensor cell's height")
        a1.set(xlabel="packing fraction", ylabel="z (m)", title="vertical profile (whole cross-section)")
        a1.legend(fontsize=7, loc="lower right")
        r = h5["profiles/r_edges"][()]
        a2.stairs(h5["profiles/vf_r"][()], r)
        a2.axvspan(0.0, rc, color="C1", alpha=0.15, label=f"sensor cell's radius, {rc:.3g} m")
        a2.axvline(R, color="k", lw=0.8, label=f"wall, R = {R:.3g} m")
        a2.set(xlabel="r (m)", ylabel="packing fraction",
               title=f"radial profile ({an['cell_z_fractions'][0]:g} H < z < {an['cell_z_fractions'][1]:g} H)")
        a2.legend(fontsize=7, loc="lower left")
        fig.suptitle(f"{scene.name}: packing profiles of the final bed")
        out.append(_save(fig, rundir / "profiles.png"))

    from .analysis.fibres import FibreFrame

    ff = FibreFrame.from_table(*read_frame(rundir / rd.FINAL_DUMP))  # parked fibres left out
    a, b, fib = ff.segments()
    top = max(H, float(np.max(np.maximum(a[:, 2], b[:, 2]))) if len(a) else H) + ff.d
    width_in = 5.0
    fig, ax = plt.subplots(figsize=(width_in, min(12.0, max(3.0, width_in * top / (2.2 * R)) + 0.8)))
    ax.set_xlim(-1.05 * R, 1.05 * R)
    ax.set_ylim(-0.02 * top, 1.04 * top)
    ax.set_aspect("equal")
    order = np.argsort(a[:, 1])  # far ones first: nearer fibres drawn over them
    _fibre_lines(fig, ax, a[order][:, [0, 2]], b[order][:, [0, 2]], ff.d, 2.1 * R,
                 plt.get_cmap("tab20")(fib[order] % 20))
    ax.add_patch(plt.Rectangle((-rc, z0), 2 * rc, z1 - z0, fill=False, ec="k", lw=2.0, ls="--", zorder=5,
                               label="sensor cell"))
    ax.axhline(H, color="k", ls=":", lw=1.5, zorder=5, label="bed height H")
    ax.plot([-R, -R, R, R], [top, 0.0, 0.0, top], color="k", lw=1.2)
    ax.xaxis.set_major_locator(plt.MaxNLocator(5))
    ax.set(xlabel="x (m)", ylabel="z (m)",
           title=f"{scene.name}: side view\nsensor cell {fin['vf_sensor']:.3f}, whole bed {fin['vf_bed']:.3f}")
    ax.legend(loc="upper right", fontsize=8)
    out.append(_save(fig, rundir / "bed_side.png"))
    return out


def _fibre_lines(fig, axis, a2: np.ndarray, b2: np.ndarray, d: float, span_m: float, colors) -> None:
    """Segments a2-b2 (two coordinates each) drawn as lines as wide as the fibre, d, on ``axis``
    whose x range spans ``span_m`` metres."""
    from matplotlib.collections import LineCollection

    fig.canvas.draw()
    pts_per_m = axis.get_window_extent().width / span_m * 72.0 / fig.dpi
    axis.add_collection(LineCollection(np.stack([a2, b2], axis=1), colors=colors,
                                       linewidths=max(0.3, d * pts_per_m), capstyle="round"))


def snapshot(rundir: Path, status: str, t: float) -> Path:
    """The settled bed as a reader compares it with the paper's pictures: a side view (x, z) and a
    view from above (x, y), framed on the vessel (its wall and floor drawn), each fibre's segments as
    lines as thick as the fibre, coloured by the angle of the segment to the horizontal, a scale bar,
    and the run's state in the title (a bed not at rest, or a fill still running, says so)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from . import rundir as rd
    from .analysis.fibres import FibreFrame
    from .dumps import read_frame
    from .scene import load_scene

    rundir = Path(rundir)
    scene = load_scene(rundir / rd.SCENE)
    ff = FibreFrame.from_table(*read_frame(rundir / rd.FINAL_DUMP))
    a, b, _ = ff.segments()
    R, d = scene["vessel"]["diameter"] / 2, ff.d
    top = max(float(np.max(np.maximum(a[:, 2], b[:, 2]))) + d if len(a) else 0.0, R)
    ang = np.degrees(np.arctan2(np.abs(b[:, 2] - a[:, 2]), np.hypot(*(b - a)[:, :2].T)))
    cmap = plt.get_cmap("viridis")
    height_in = 6.0
    fig, (side, above) = plt.subplots(1, 2, figsize=(2 * R / top * height_in + height_in * 1.25, height_in),
                                      gridspec_kw={"width_ratios": [2 * R / top, 1.0]})
    for axis, (i, j), extent in ((side, (0, 2), (-R, R, 0.0, top)), (above, (0, 1), (-R, R, -R, R))):
        axis.set_xlim(-1.04 * R, 1.04 * R)
        axis.set_ylim(extent[2] - 0.02 * R, extent[3] * (1.06 if axis is side else 1.0) + 0.02 * R)
        axis.set_aspect("equal")
        order = np.argsort(a[:, 1] if axis is side else -np.minimum(a[:, 2], b[:, 2]))  # far ones first
        _fibre_lines(fig, axis, a[order][:, [i, j]], b[order][:, [i, j]], d, 2.08 * R, cmap(ang[order] / 90.0))
        axis.set_xticks([])
        axis.set_yticks([])
        for sp in axis.spines.values():
            sp.set_visible(False)
    side.plot([-R, -R, R, R], [top, 0.0, 0.0, top], color="k", lw=1.5)  # wall and floor
    above.add_patch(plt.Circle((0, 0), R, fill=False, color="k", lw=1.5))
    bar = 10 ** np.floor(np.log10(R))  # a round length about the vessel's radius
    side.plot([R - bar, R], [top * 1.01] * 2, color="k", lw=3)
    side.text(R - bar / 2, top * 1.015, f"{bar:g} m", ha="center", va="bottom", fontsize=9)
    side.set_title("side view")
    above.set_title("from above")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 90))
    fig.colorbar(sm, ax=above, fraction=0.05, label="segment angle to horizontal (deg)")
    note = {"settled": f"at rest after {t:.3g} s", "max_time": f"NOT AT REST at max_time {t:.3g} s",
            "incomplete": f"FILL STILL RUNNING at max_time {t:.3g} s", "failed": f"FAILED at {t:.3g} s"}
    fig.suptitle(f"{scene.name}: {len(ff.fibre_ids)} fibres, {note.get(status, status)}")
    return _save(fig, rundir / rd.SNAPSHOT)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)
    return path
