"""Collecting a sweep: every run's summary.json into one table per run and, per case, the mean,
standard deviation and 95% confidence interval over seeds of each measure with the case's
dimensionless groups; neighbouring cases' paired differences; all three as CSV and, with every
run's results.h5, in one HDF5 file."""
from __future__ import annotations

import csv
import math
import statistics
from pathlib import Path

import numpy as np

from .. import rundir as rd
from .beside import BESIDE_DIR, COMMAND, RESULT
from .peers import CALIBRATION, PEERS_DIR
from .pool import SWEEP_FILE, run_in, state_of
from .sweep import ci95_half, load_sweep

MEASURES = ("vf_sensor", "vf_larger", "vf_bed", "s2", "share_within_30_deg", "mean_angle_deg", "contacts_per_fibre",
            "joint_bend_mean_deg", "joint_bent_share", "impact_speed_median_m_s", "impact_tilt_median_deg",
            "max_overlap_over_d", "simulated_time", "fill_end_time", "wall_time_total_s",
            "integrated_fibre_steps_per_s")


def total_wall_time(s: dict) -> float | None:
    """A run's wall time over all its sittings: ``wall_time_total_s``; from a summary of an earlier
    fibreflow, ``wall_time_s`` if the run was never resumed, else None (only its last sitting is known)."""
    if "wall_time_total_s" in s:
        return s["wall_time_total_s"]
    return None if "resumed_from_step" in s else s.get("wall_time_s")


def _ratio(a, b) -> float | None:
    return a / b if _number(a) and _number(b) and b > 0 else None


def sittings(s: dict | None) -> int | None:
    """How many sittings a run took (None: not run, or a resumed run of an earlier fibreflow)."""
    if not s:
        return None
    return s.get("sittings", None if "resumed_from_step" in s else 1)


#: what a neighbouring pair of cases is compared by, seed by seed
PAIRED = ("vf_sensor", "vf_larger", "vf_bed", "s2")


def groups(scene) -> dict:
    """A case's dimensionless groups, so that a user can place a fibre of their own among the studied
    cases: aspect ratio, friction fibre-fibre and fibre-wall, vessel diameter over fibre length,
    elements per fibre (1: the model cannot bend) and the fibre's bending number
    B = rho g A L^3 / (E I), its weight against its bending stiffness."""
    from .. import mechanics as mech

    f, c = scene["fibre"], scene["contact"]
    d, L = f["diameter"], f["aspect_ratio"] * f["diameter"]
    return {"aspect_ratio": f["aspect_ratio"], "mu": c["friction"], "mu_wall": c["wall_friction"],
            "D_over_L": scene["vessel"]["diameter"] / L, "n_elem": 1 if f["model"] == "rigid" else f["n_elem"],
            "bending_number": f["density"] * mech.G_ACCEL * mech.area(d) * L ** 3
            / (f["young_modulus"] * mech.second_moment(d))}


def pairs(sweep, runs: list[dict]) -> list[dict]:
    """Every two neighbouring cases on one engine (one step apart on one axis of the sweep: its
    [[case]] list, its [zip] rows or one [grid] key) and their difference (the later minus the
    earlier) seed by seed over the seeds both settled: mean and 95% interval of each PAIRED measure."""
    first = {}
    for r in sweep.runs:
        first.setdefault((r.case, r.engine), r)
    settled = {(x["case"], x["engine"], x["seed"]): x for x in runs if x["status"] == "settled"}
    out = []
    keys = list(first)
    for i, ka in enumerate(keys):
        for kb in keys[i + 1:]:
            a, b = first[ka], first[kb]
            if a.engine != b.engine or a.coords.keys() != b.coords.keys():
                continue
            apart = [k for k in a.coords if a.coords[k] != b.coords[k]]
            if len(apart) != 1 or abs(a.coords[apart[0]] - b.coords[apart[0]]) != 1:
                continue
            lo, hi = (a, b) if a.coords[apart[0]] < b.coords[apart[0]] else (b, a)
            changes = [f"{k} {_text(lo.varied.get(k))} -> {_text(hi.varied.get(k))}"
                       for k in dict.fromkeys([*lo.varied, *hi.varied]) if lo.varied.get(k) != hi.varied.get(k)]
            seeds = [s for s in sweep.seeds if (lo.case, lo.engine, s) in settled and (hi.case, hi.engine, s) in settled]
            row = {"engine": lo.engine, "axis": apart[0], "case_a": lo.case, "case_b": hi.case,
                   "changes": "; ".join(changes), "seeds": len(seeds)}
            for m in PAIRED:
                d = [settled[(hi.case, hi.engine, s)][m] - settled[(lo.case, lo.engine, s)][m] for s in seeds
                     if _number(settled[(hi.case, hi.engine, s)][m]) and _number(settled[(lo.case, lo.engine, s)][m])]
                row["diff_" + m] = statistics.mean(d) if d else math.nan
                row["diff_" + m + "_ci95"] = ci95_half(d)
            out.append(row)
    return out


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _text(v) -> str:
    return "(base)" if v is None else str(v)


def collect(sweep_dir: Path) -> tuple[list[dict], list[dict], list[dict]]:
    """(rows per run, rows per case, neighbouring pairs of cases) of a sweep directory."""
    sweep_dir = Path(sweep_dir)
    sweep = load_sweep(sweep_dir / SWEEP_FILE) if (sweep_dir / SWEEP_FILE).exists() else None
    if sweep is None:
        raise FileNotFoundError(f"{sweep_dir}: no {SWEEP_FILE}; is it a sweep directory?")
    runs = []
    for r in sweep.runs:
        d = run_in(sweep_dir, r)
        s = rd.read_summary(d) if d.exists() else None
        row = {"case": r.case, "engine": r.engine, "seed": r.seed, "dir": d.name, "state": state_of(d),
               "status": (s or {}).get("status"), **{k: str(v) for k, v in r.varied.items()}}
        for m in MEASURES:
            row[m] = (s or {}).get(m)
        # the run's total, its last sitting's wall time and how many sittings it took; the throughput
        # of the whole run, comparable between engines: the fibre-steps it integrated per second
        total = total_wall_time(s or {})
        row.update(wall_time_total_s=total, wall_time_s=(s or {}).get("wall_time_s"), sittings=sittings(s),
                   integrated_fibre_steps_per_s=_ratio((s or {}).get("fibre_steps"), total))
        runs.append(row)
    cases = []
    for case, engine in sweep.case_engines:
        rows = [x for x in runs if x["case"] == case and x["engine"] == engine]
        ok = [x for x in rows if x["status"] == "settled"]
        scene = next(r.scene for r in sweep.runs if r.case == case and r.engine == engine)
        c = {"case": case, "engine": engine, "runs": len(rows), "settled": len(ok),
             "failed": sum(x["status"] == "failed" for x in rows), **groups(scene)}
        for m in MEASURES:
            vals = [x[m] for x in ok if _number(x[m])]
            c[m] = statistics.mean(vals) if vals else math.nan
            c[m + "_sd"] = statistics.stdev(vals) if len(vals) > 1 else math.nan
            c[m + "_ci95"] = ci95_half(vals)
            if m in ("wall_time_total_s", "integrated_fibre_steps_per_s"):
                c[m + "_n"] = len(vals)  # fewer than settled: resumed runs of an earlier fibreflow
        cases.append(c)
    return runs, cases, pairs(sweep, runs)


#: what ``write_collected`` writes into the sweep directory
RUNS_CSV, CASES_CSV, PAIRS_CSV, COLLECTED_H5 = "runs.csv", "cases.csv", "pairs.csv", "collected.h5"


def write_collected(sweep_dir: Path, runs: list[dict], cases: list[dict], pair_rows: list[dict]) -> list[Path]:
    """The three tables as CSV, and one HDF5 file with the same tables and every run's summary
    and results.h5 (docs/sweeps.md); returns the paths written."""
    sweep_dir = Path(sweep_dir)
    paths = []
    for name, rows in ((RUNS_CSV, runs), (CASES_CSV, cases), (PAIRS_CSV, pair_rows)):
        write_csv(sweep_dir / name, rows)
        paths.append(sweep_dir / name)
    write_h5(sweep_dir / COLLECTED_H5, sweep_dir, runs, {"runs": runs, "cases": cases, "pairs": pair_rows})
    return paths + [sweep_dir / COLLECTED_H5]


def write_h5(path: Path, sweep_dir: Path, runs: list[dict], tables: dict[str, list[dict]]) -> None:
    """``tables/<name>/<column>`` (numbers as float64 with NaN where a value is missing, else text)
    and ``runs/<run>``: the run's case, engine, seed, state and summary.json (as text) in attributes,
    and the groups of its results.h5 copied in, where it has one."""
    import h5py

    from .. import __version__

    tmp = Path(path).with_suffix(".tmp")
    with h5py.File(tmp, "w") as h5:
        from ..provenance import commit

        h5.attrs.update(fibreflow=__version__, fibreflow_commit=commit(), sweep_dir=Path(sweep_dir).name, units="SI")
        for name, rows in tables.items():
            g = h5.create_group(f"tables/{name}")
            for k in dict.fromkeys(k for r in rows for k in r):
                vals = [r.get(k) for r in rows]
                if all(v is None or _number(v) for v in vals):
                    g.create_dataset(k, data=np.array([math.nan if v is None else float(v) for v in vals]))
                else:
                    g.create_dataset(k, data=["" if v is None else str(v) for v in vals],
                                     dtype=h5py.string_dtype())
        for r in runs:
            d = Path(sweep_dir) / r["dir"]
            g = h5.create_group(f"runs/{r['dir']}")
            g.attrs.update(case=r["case"], engine=r["engine"], seed=r["seed"], state=str(r["state"]))
            if (d / rd.SUMMARY).is_file():
                g.attrs["summary_json"] = (d / rd.SUMMARY).read_text()
            try:
                with h5py.File(d / "results.h5", "r") as src:
                    for k in src:
                        src.copy(src[k], g, name=k)
                    g.attrs.update({f"results_{k}": v for k, v in src.attrs.items()})
            except OSError:
                pass  # not analysed, or a kept run (no results.h5)
    tmp.replace(path)


def write_csv(path: Path, rows: list[dict]) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    tmp = Path(path).with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


#: what of a sweep directory is kept with its results (small text and pictures; no dumps, restarts)
KEEP_TOP = ("sweep.toml", "base_scene.toml", "runs.csv", "cases.csv", "pairs.csv", "report.md",
            "bench.md", "bench.json", "sittings.json")  # a bench directory: a sweep directory with its own report
KEEP_RUN = ("scene.toml", "summary.json")
#: of a bench's peer (peers/<name>/): its scene and report; of each of its runs, also its sitting's
#: calibration and the deck's inputs by which the peer's script knows a finished run
KEEP_PEER = ("scene.toml", "report.md")
KEEP_PEER_RUN = (*KEEP_RUN, CALIBRATION, "in.liggghts", "params.json")
#: of a measurement beside a bench's points (beside/<name>/): all but its runs
KEEP_BESIDE = ("scene.toml", "report.md", RESULT, COMMAND, "log")
#: a kept run's orientation histogram (from results.h5, which is not kept): what compare's plots need
KEPT_HISTOGRAM = "orientation.csv"


def _sweep_name(d: Path) -> str | None:
    from .sweep import tomllib

    try:
        return str(tomllib.loads((d / SWEEP_FILE).read_text()).get("name"))
    except (OSError, ValueError):
        return None


def check_keep(sweep_dir: Path, dest: Path) -> None:
    """A kept study's directory belongs to one sweep, as a run directory to one scene: ``dest`` must be
    new, empty, hold only notes (``*.md``, a study's README), or be this sweep's kept directory. A
    ValueError names what is there, before anything is copied."""
    src, dst = sweep_dir.resolve(), dest.resolve()
    if dst == src or src in dst.parents:
        raise ValueError(f"--keep {dest}: inside the sweep directory {sweep_dir} itself; allowed: a directory "
                         "outside it, e.g. runs/results/NAME")
    if dest.exists() and not dest.is_dir():
        raise ValueError(f"--keep {dest}: a file, not a directory")
    if not dest.is_dir():
        return
    mine = _sweep_name(sweep_dir)
    if (dest / SWEEP_FILE).is_file():
        theirs = _sweep_name(dest)
        if theirs != mine:
            raise ValueError(f"--keep {dest}: holds the kept sweep {theirs!r}, not {mine!r}; allowed: a new "
                             f"directory, or {mine!r}'s own")
        return
    other = sorted(p.name for p in dest.iterdir() if not (p.is_file() and p.suffix == ".md"))
    if other:
        raise ValueError(f"--keep {dest}: holds {', '.join(other[:5])}{' ...' if len(other) > 5 else ''} and no "
                         f"{SWEEP_FILE}; allowed: a new or empty directory (one per sweep, e.g. runs/results/{mine})")


def keep(sweep_dir: Path, dest: Path) -> int:
    """Copy the light files of a collected sweep directory into ``dest`` (for runs/results/): its
    sweep file and base scene, the CSVs, the report and its figures, and each run's scene.toml and
    summary.json under the run's name. Returns the number of files copied."""
    import shutil

    sweep_dir, dest = Path(sweep_dir), Path(dest)
    check_keep(sweep_dir, dest)
    dest.mkdir(parents=True, exist_ok=True)
    n = 0
    for name in KEEP_TOP:
        if (sweep_dir / name).is_file():
            shutil.copyfile(sweep_dir / name, dest / name)
            n += 1
    for png in sorted(sweep_dir.glob("*.png")):
        shutil.copyfile(png, dest / png.name)
        n += 1
    # the runs that ended (a summary: done or failed); one not run or cut short has nothing to read
    for d in sorted(p for p in sweep_dir.iterdir() if p.is_dir() and (p / rd.SUMMARY).is_file()):
        n += _keep_run(d, dest / d.name, KEEP_RUN)
    # a bench's peers (studies/peers.py): each one's scene and report, and its runs with the files by
    # which its deck knows a finished run (so that a bench put back from dest does not rerun them)
    for pd in sorted(p for p in (sweep_dir / PEERS_DIR).glob("*") if p.is_dir()):
        n += _keep_files(pd, dest / PEERS_DIR / pd.name, KEEP_PEER)
        for d in sorted(p for p in pd.iterdir() if p.is_dir() and (p / rd.SUMMARY).is_file()):
            n += _keep_run(d, dest / PEERS_DIR / pd.name / d.name, KEEP_PEER_RUN)
    # a bench's measurements beside its points (studies/beside.py): scene, report, figures, command
    for md in sorted(p for p in (sweep_dir / BESIDE_DIR).glob("*") if p.is_dir()):
        n += _keep_files(md, dest / BESIDE_DIR / md.name, KEEP_BESIDE)
    return n


def _keep_files(src: Path, dest: Path, names: tuple[str, ...]) -> int:
    """Copy the files ``names`` that ``src`` has into ``dest``; how many."""
    import shutil

    n = 0
    for name in names:
        if (src / name).is_file():
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / name, dest / name)
            n += 1
    return n


def _keep_run(d: Path, dest: Path, names: tuple[str, ...]) -> int:
    """Copy a run's files ``names`` (those it has) and its orientation histogram into ``dest``."""
    n = _keep_files(d, dest, names)
    hist = read_histogram(d)
    if hist is not None and dest.is_dir():
        edges, density = hist
        rows = ["lower_deg,upper_deg,density_per_deg"] + [f"{a:.6g},{b:.6g},{h:.8g}" for a, b, h in
                                                            zip(edges[:-1], edges[1:], density)]
        rd.atomic_write(dest / KEPT_HISTOGRAM, "\n".join(rows) + "\n")
        n += 1
    return n


def read_histogram(run: Path):
    """(edges in deg, density in 1/deg) of a run's central-element orientation: from its results.h5,
    else from the KEPT_HISTOGRAM of a kept run; None if it has neither."""
    import h5py

    run = Path(run)
    try:
        with h5py.File(run / "results.h5", "r") as h5:
            return h5["orientation/hist_edges_deg"][()], h5["orientation/hist_density"][()]
    except (OSError, KeyError):
        pass
    try:
        a = np.loadtxt(run / KEPT_HISTOGRAM, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError):
        return None
    if a.shape[0] == 0 or a.shape[1] != 3:
        return None
    return np.append(a[:, 0], a[-1, 1]), a[:, 2]
