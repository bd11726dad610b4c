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
        ax.set(xlabel="angle of central element to horizontal (deg)", ylabel="probability density (1/deg)",
               title=f"{scene.name}: S = {h5['orientation'].attrs['s2']:+.2f}")
        ax.legend()
        out.append(_save(fig, rundir / "orientation.png"))

        if "series" in h5:
            fig, ax = plt.subplots(figsize=(5, 3.5))
            t = h5["series/time"][()]
            ax.errorbar(t, h5["series/vf_sensor"][()], yerr=h5["series/vf_sensor_err"][()], marker="o", label="sensor cell")
            ax.plot(t, h5["series/vf_bed"][()], marker="s", label="whole bed")
            ax.set(xlabel="time (s)", ylabel="packing fraction", title=scene.name)
            ax.legend()
            out.append(_save(fig, rundir / "packing_vs_time.png"))

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.5))
        z = h5["profiles/z_edges"][()]
        a1.stairs(h5["profiles/vf_z"][()], z, orientation="horizontal")
        a1.set(xlabel="packing fraction", ylabel="z (m)", title="vertical profile")
        r = h5["profiles/r_edges"][()]
        a2.stairs(h5["profiles/vf_r"][()], r)
        a2.set(xlabel="r (m)", ylabel="packing fraction", title="radial profile (H/4 < z < 3H/4)")
        out.append(_save(fig, rundir / "profiles.png"))

    cols, data = read_frame(rundir / rd.FINAL_DUMP)
    # read_frame gives the file's own coordinates (fibreflow's frame), unlike MDAnalysis
    keep = data[:, cols.index("released")] > 0.5 if "released" in cols else slice(None)
    x, z, mol = data[keep, cols.index("x")], data[keep, cols.index("z")], data[keep, cols.index("mol")]
    R = scene["vessel"]["diameter"] / 2
    H = fin["bed_height"]
    an = scene["analysis"]
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.scatter(x, z, s=2, c=mol % 20, cmap="tab20", linewidths=0)
    rc = an["cell_radius_fraction"] * R
    z0, z1 = (f * H for f in an["cell_z_fractions"])
    ax.add_patch(plt.Rectangle((-rc, z0), 2 * rc, z1 - z0, fill=False, ec="k", lw=1.5, label="sensor cell"))
    ax.axhline(H, color="grey", ls=":", label="bed height H")
    ax.axvline(-R, color="k", lw=0.8)
    ax.axvline(R, color="k", lw=0.8)
    ax.set(xlabel="x (m)", ylabel="z (m)", aspect="equal", title=f"vf sensor {fin['vf_sensor']:.3f}, bed {fin['vf_bed']:.3f}")
    ax.legend(loc="upper right", fontsize=8)
    out.append(_save(fig, rundir / "bed_side.png"))
    return out


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)
    return path
