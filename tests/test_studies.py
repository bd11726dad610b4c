"""Sweeps (fibreflow.studies): expansion of a sweep file, its errors, a small sweep run on the
local pool (finished runs skipped, a failed one recorded without stopping the others), collected
statistics, and the Slurm array script."""
import csv
import json
import math
import subprocess
import sys

import pytest

from fibreflow.studies.sweep import SweepError, ci95_half, load_sweep, subset

# layered: six fibres in a vessel narrow enough that none rolls on the floor for long (the paper has
# no rolling friction: in a 0.21 m vessel one fibre of two seeds rolled until max_time); the sweep
# machinery is what these tests are about
BASE = 'name = "b"\nscene = "pour"\nengine = "reference"\n[fibre]\naspect_ratio = 10.0\n[vessel]\n' \
       'diameter = 0.08\nheight = 1.0\n[pour]\ncount = 6\nfill = "layers"\n[run]\nmax_time = 6.0\n'


SHIPPED = sorted((__import__("pathlib").Path(__file__).parents[1] / "runs" / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_sweep_file_expands(path):
    """Each sweep file in runs/sweeps/ loads, every run's scene resolves, and the run directories'
    names are distinct: a study shipped is a study that runs."""
    sw = load_sweep(path)
    assert sw.runs and sw.name == path.stem
    names = [r.dirname for r in sw.runs]
    assert len(set(names)) == len(names)


def sweep_file(tmp_path, body):
    (tmp_path / "base.toml").write_text(BASE)
    p = tmp_path / "s.toml"
    p.write_text('name = "sw"\nbase = "base.toml"\n' + body)
    return p


def test_grid_zip_cases_and_seeds_expand_with_readable_names(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[grid]\n"contact.friction" = [0.1, 0.3]\n'
                                         '[zip]\n"fibre.aspect_ratio" = [10.0, 12.0]\n"pour.count" = [6, 5]\n'
                                         '[[case]]\nlabel = "rigid"\n"fibre.model" = "rigid"\n[[case]]\nlabel = "flex"\n'))
    assert len(sw.runs) == 2 * 2 * 2 * 2 and len(sw.cases) == 8
    r = sw.runs[0]
    assert r.dirname == "rigid-aspect_ratio10_count6_friction0.1_s1" and r.scene["fibre"]["model"] == "rigid"
    assert {(x.scene["fibre"]["aspect_ratio"], x.scene["pour"]["count"]) for x in sw.runs} == {(10.0, 6), (12.0, 5)}
    # paired: every case has the same seeds
    assert all(sorted(x.seed for x in sw.runs if x.case == c) == [1, 2] for c in sw.cases)


def test_a_case_that_names_its_engine_runs_on_it_alone(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "base"\n'
                                         '[[case]]\nlabel = "beam"\nengine = "lammps"\n"fibre.flex_mode" = "beam"\n'))
    assert sw.engines == ["reference", "lammps"]
    assert sw.case_engines == [("base", "reference"), ("beam", "lammps")]
    assert [r.dirname for r in sw.runs] == ["base_reference_s1", "base_reference_s2", "beam_lammps_s1", "beam_lammps_s2"]
    assert all(r.scene["fibre"]["flex_mode"] == "beam" for r in sw.runs if r.case == "beam")
    with pytest.raises(SweepError, match="engine = 'gromacs'"):
        load_sweep(sweep_file(tmp_path, '[[case]]\nlabel = "x"\nengine = "gromacs"\n'))


def test_a_subset_of_engines_and_seeds_keeps_the_directory_names(tmp_path):
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\nengines = ["reference", "lammps"]\n'
                                         '[grid]\n"contact.friction" = [0.1, 0.3]\n'))
    part = subset(sw, ["reference"], [1, 3])
    assert [(r.engine, r.seed) for r in part.runs] == [("reference", 1), ("reference", 3)] * 2
    # the same directories as the whole sweep's, so the rest can be run into it later
    assert {r.dirname for r in part.runs} <= {r.dirname for r in sw.runs}
    assert all(r.dirname.endswith(f"_reference_s{r.seed}") for r in part.runs)
    assert len(subset(sw).runs) == len(sw.runs) == 12
    with pytest.raises(SweepError, match=r"--seeds 4: allowed: the sweep's seeds \(1, 2, 3\)"):
        subset(sw, None, [4])


def test_a_subset_of_cases_keeps_the_directory_names_and_refuses_an_unknown_label(tmp_path):
    """`--case LABEL`: a case added to a study later runs alone, into the same directories."""
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "finest"\n[[case]]\nlabel = "rigid coarse"\n'
                                         '"fibre.model" = "rigid"\n[[case]]\nlabel = "other"\n'))
    part = subset(sw, None, None, ["rigid coarse"])
    assert [(r.case, r.seed) for r in part.runs] == [("rigid coarse", 1), ("rigid coarse", 2)]
    assert {r.dirname for r in part.runs} <= {r.dirname for r in sw.runs}
    assert [r.seed for r in subset(sw, None, [2], ["finest", "other"]).runs] == [2, 2]
    with pytest.raises(SweepError, match=r"--case 'rigid': allowed: the sweep's case labels \(finest, rigid coarse, other\)"):
        subset(sw, None, None, ["rigid"])


def test_runs_go_seed_by_seed_and_the_costliest_first_within_a_seed(tmp_path):
    """Every case's first seed before any second seed; within a seed the run of more fibres first (a
    sweep spread over several sessions should start its long runs while the machine is there)."""
    from fibreflow.studies.pool import run_cost_s, run_order

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n[zip]\n"pour.count" = [5, 9]\n'))
    order = [(r.seed, r.scene["pour"]["count"]) for r, _ in run_order(sw, [(r, None) for r in sw.runs])]
    assert order == [(1, 9), (1, 5), (2, 9), (2, 5)]
    costs = {r.scene["pour"]["count"]: run_cost_s(r) for r in sw.runs}
    assert costs[9] == pytest.approx(costs[5] * 9 / 5)
    # a run under way (its checkpoint there) goes before all of them: it holds work done
    from fibreflow import rundir as rd
    from fibreflow.studies.pool import prepare

    todo = prepare(sw, tmp_path / "out")
    started = next(d for r, d in todo if r.seed == 2 and r.scene["pour"]["count"] == 5)
    (started / rd.CHECKPOINT).write_text("{}")
    order = [(r.seed, r.scene["pour"]["count"]) for r, _ in run_order(sw, todo)]
    assert order == [(2, 5), (1, 9), (1, 5), (2, 9)]


@pytest.mark.parametrize("body,fragment", [
    ('seeds = [1, 1]\n', "a seed is repeated"),
    ('[grid]\n"fibre.colour" = [1]\n', "'fibre.colour' is not a scene key"),
    ('[grid]\n"fibre.n_elem" = [4]\n', "fibre.n_elem = 4"),
    ('[zip]\n"fibre.n_elem" = [3, 5]\n"pour.count" = [6]\n', "lengths [1, 2]"),
    ('engines = ["gromacs"]\n', "engines = ['gromacs']"),
    ('speed = 3\n', "'speed' is not a sweep key"),
])
def test_a_bad_sweep_file_names_the_key(tmp_path, body, fragment):
    with pytest.raises(SweepError) as e:
        load_sweep(sweep_file(tmp_path, body))
    assert fragment in str(e.value), str(e.value)


def test_a_small_sweep_runs_skips_what_is_done_records_a_failure_and_collects(tmp_path):
    p = sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "ok"\n[[case]]\nlabel = "stops"\n'
                             '"run.max_overlap" = 0.0001\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    r = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "out"), "--jobs", "2"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 1 and "2 done, 2 failed" in r.stdout, r.stdout + r.stderr
    again = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "out")], capture_output=True, text=True,
                           timeout=600)
    assert "4 already finished or failed, 0 to run" in again.stdout
    d = tmp_path / "out" / "sw"
    assert json.loads((d / "stops_s1" / "summary.json").read_text())["reason"].startswith("overlap")
    kept = tmp_path / "kept"
    assert subprocess.run(cli + ["collect", str(d), "--keep", str(kept)], capture_output=True, text=True).returncode == 0
    # what a reader needs, small: the sweep, the CSVs, each run's scene and summary, no dumps
    assert {p.name for p in kept.iterdir()} >= {"sweep.toml", "base_scene.toml", "runs.csv", "cases.csv", "ok_s1"}
    assert {p.name for p in (kept / "ok_s1").iterdir()} == {"scene.toml", "summary.json", "orientation.csv"}
    # the kept histogram is the run's own, and it is what a later compare draws from
    from fibreflow.studies.collect import read_histogram
    import h5py
    import numpy as np
    with h5py.File(d / "ok_s1" / "results.h5") as h5:
        edges, dens = h5["orientation/hist_edges_deg"][()], h5["orientation/hist_density"][()]
    k_edges, k_dens = read_histogram(kept / "ok_s1")
    assert np.allclose(k_edges, edges, rtol=1e-6) and np.allclose(k_dens, dens, rtol=1e-7) and dens.sum() > 0
    cases = {c["case"]: c for c in csv.DictReader(open(d / "cases.csv"))}
    runs = [x for x in csv.DictReader(open(d / "runs.csv")) if x["case"] == "ok"]
    vf = [float(x["vf_sensor"]) for x in runs]
    assert cases["ok"]["settled"] == "2" and cases["stops"]["failed"] == "2"
    assert float(cases["ok"]["vf_sensor"]) == pytest.approx(sum(vf) / 2)
    r = subprocess.run(cli + ["compare", str(d)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    report = (d / "report.md").read_text()
    # the base scene is Table 3's lambda = 10 with 3 elements: the paper's 0.525, theory 2 ln 10 / 10
    row = next(l for l in report.splitlines() if l.startswith("| ok |"))
    assert f"| {sum(vf) / 2:.3f} ± " in row and "| 0.525 | table4 |" in row and "| 0.461 |" in row
    assert (d / "packing_vs_aspect_ratio.png").exists() and "whole bed packs looser" in report
    # the two [[case]]s are neighbours; the failed one has no seed to pair
    assert "| reference | ok | run.max_overlap (base) -> 0.0001 | 0 | - | - | - |" in report
    # on another machine (runs/out is not tracked): the kept runs copied back are done, not run again,
    # and the sweep collects and compares to the same table from them
    import shutil
    shutil.copytree(kept, tmp_path / "elsewhere" / "sw")
    again = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "elsewhere")], capture_output=True,
                           text=True, timeout=600)
    assert "4 already finished or failed, 0 to run" in again.stdout, again.stdout + again.stderr
    e = tmp_path / "elsewhere" / "sw"
    assert subprocess.run(cli + ["compare", str(e)], capture_output=True, text=True).returncode == 0
    assert next(l for l in (e / "report.md").read_text().splitlines() if l.startswith("| ok |")) == row
    assert next(csv.DictReader(open(e / "cases.csv")))["vf_sensor"] == next(csv.DictReader(open(d / "cases.csv")))["vf_sensor"]


def test_a_run_in_use_by_another_sweep_is_left_to_it_and_the_others_run(tmp_path):
    """Two sweeps over one directory (a second terminal, a requeued array task): a run the other
    holds is not started a second time; the pool says so and runs the rest."""
    from fibreflow import rundir as rd
    from fibreflow.studies.pool import prepare, run_dir, run_pool, state_of

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n'))
    out, lines = tmp_path / "out", []
    prepare(sw, out)
    held = run_dir(out, sw, sw.runs[0])
    with rd.Held(held):
        counts = run_pool(sw, out, jobs=1, log=lines.append)
    assert any(f"{held.name}: in use by another fibreflow run (pid " in x for x in lines), lines
    assert state_of(held) == "new" and state_of(run_dir(out, sw, sw.runs[1])) == "done"
    assert counts == {"new": 1, "done": 1}


def test_the_confidence_interval_of_known_values():
    # mean of 1, 2, 3: sd 1, t(0.975, 2) = 4.303
    assert ci95_half([1.0, 2.0, 3.0]) == pytest.approx(4.302653 / math.sqrt(3), rel=1e-6)
    assert math.isnan(ci95_half([1.0]))


def test_collect_counts_every_sitting_of_a_resumed_run_and_none_it_cannot_know(tmp_path):
    """Known summaries: a run of two sittings is counted by its total wall time; a run of an
    earlier fibreflow never resumed by its wall time; one resumed then (only its last sitting known)
    is left out of the case's wall time and throughput, and the count says so."""
    from fibreflow import rundir as rd
    from fibreflow.studies.collect import collect
    from fibreflow.studies.pool import prepare, run_dir

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n'))
    out = tmp_path / "out"
    prepare(sw, out)
    timing = {1: {"wall_time_s": 30.0, "wall_time_total_s": 100.0, "sittings": 2, "resumed_from_step": 50},
              2: {"wall_time_s": 60.0},  # an earlier fibreflow, one sitting
              3: {"wall_time_s": 5.0, "resumed_from_step": 90}}  # an earlier fibreflow, resumed
    for r in sw.runs:
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {
            "status": "settled", "resolved_scene": r.scene.to_dict(), "vf_sensor": 0.5, "fibre_steps": 6000,
            **timing[r.seed]})
    runs, cases, _ = collect(out / "sw")
    by = {x["seed"]: x for x in runs}
    assert [by[s]["wall_time_total_s"] for s in (1, 2, 3)] == [100.0, 60.0, None]
    assert [by[s]["sittings"] for s in (1, 2, 3)] == [2, 1, None]
    assert [by[s]["integrated_fibre_steps_per_s"] for s in (1, 2, 3)] == [60.0, 100.0, None]
    c = cases[0]
    assert c["settled"] == 3 and c["wall_time_total_s"] == 80.0 and c["wall_time_total_s_n"] == 2
    assert c["integrated_fibre_steps_per_s"] == 80.0 and c["integrated_fibre_steps_per_s_n"] == 2


def test_collect_gives_each_case_its_dimensionless_groups(tmp_path):
    """Exact values for the base scene (lambda 10, d 0.01 m, E 2.8e7 Pa, 2700 kg/m^3, 3 elements):
    B = rho g A L^3 / (E I) = 16 rho g L^3 / (E d^2), the fibre's own whatever its model (a rigid
    model has one element)."""
    from fibreflow.studies.collect import groups

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1]\n[[case]]\nlabel = "flex"\n[[case]]\nlabel = "rigid"\n'
                                         '"fibre.model" = "rigid"\n"contact.wall_friction" = 0.3\n'))
    flex, rigid = (groups(r.scene) for r in sw.runs)
    assert flex["bending_number"] == pytest.approx(16 * 2700 * 9.81 * 0.1 ** 3 / (2.8e7 * 0.01 ** 2), rel=1e-12)
    assert flex["D_over_L"] == pytest.approx(0.8) and flex["n_elem"] == 3 and flex["mu"] == 0.2
    assert rigid["bending_number"] == flex["bending_number"] and rigid["n_elem"] == 1 and rigid["mu_wall"] == 0.3


def test_collect_pairs_neighbouring_cases_seed_by_seed_and_writes_one_hdf5(tmp_path):
    """A grid of friction (3 values) with a zip of two aspect ratios: neighbours are one step apart
    on one axis (never 0.1 against 0.3, never two axes at once); the difference is taken seed by seed
    over the seeds both settled, so a common seed-to-seed offset cancels."""
    import h5py

    from fibreflow import rundir as rd
    from fibreflow.studies.collect import COLLECTED_H5, collect, write_collected
    from fibreflow.studies.pool import prepare, run_dir

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[grid]\n"contact.friction" = [0.1, 0.2, 0.3]\n'
                                         '[zip]\n"fibre.aspect_ratio" = [10.0, 12.0]\n"pour.count" = [6, 5]\n'))
    out = tmp_path / "out"
    prepare(sw, out)
    for r in sw.runs:
        mu, lam = r.scene["contact"]["friction"], r.scene["fibre"]["aspect_ratio"]
        vf = 0.6 - mu - 0.01 * lam + 0.05 * r.seed  # the seed's offset is common to every case
        status = "failed" if (mu, lam, r.seed) == (0.3, 10.0, 3) else "settled"
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {
            "status": status, "resolved_scene": r.scene.to_dict(), "vf_sensor": vf, "vf_larger": vf,
            "vf_bed": vf - 0.1, "s2": -0.4, "wall_time_s": 1.0})
    (run_dir(out, sw, sw.runs[0]) / "results.h5").unlink(missing_ok=True)
    with h5py.File(run_dir(out, sw, sw.runs[0]) / "results.h5", "w") as h5:
        h5["orientation/angles_deg"] = [1.0, 2.0]
        h5.attrs["engine"] = "reference"
    runs, cases, pairs = collect(out / "sw")
    got = {(p["axis"], p["case_a"], p["case_b"]): p for p in pairs}
    # 2 zip rows x 3 frictions: 2 x 2 friction steps and 3 aspect-ratio steps
    assert len(pairs) == 7 and all(p["engine"] == "reference" for p in pairs)
    step = got[("contact.friction", "aspect_ratio10_count6_friction0.1", "aspect_ratio10_count6_friction0.2")]
    assert step["diff_vf_sensor"] == pytest.approx(-0.1) and step["diff_vf_sensor_ci95"] == pytest.approx(0.0, abs=1e-12)
    assert step["seeds"] == 3 and step["changes"] == "contact.friction 0.1 -> 0.2"
    lam = got[("zip", "aspect_ratio10_count6_friction0.2", "aspect_ratio12_count5_friction0.2")]
    assert lam["diff_vf_bed"] == pytest.approx(-0.02) and "fibre.aspect_ratio 10.0 -> 12.0" in lam["changes"]
    assert got[("zip", "aspect_ratio10_count6_friction0.3", "aspect_ratio12_count5_friction0.3")]["seeds"] == 2
    assert not any(p["case_a"].endswith("friction0.1") and p["case_b"].endswith("friction0.3") for p in pairs)
    written = write_collected(out / "sw", runs, cases, pairs)
    assert [w.name for w in written] == ["runs.csv", "cases.csv", "pairs.csv", COLLECTED_H5]
    with h5py.File(out / "sw" / COLLECTED_H5, "r") as h5:
        assert list(h5["tables/cases/vf_sensor"][()]) == pytest.approx([c["vf_sensor"] for c in cases])
        assert h5["tables/pairs/axis"][0].decode() in ("contact.friction", "zip")
        first = h5[f"runs/{sw.runs[0].dirname}"]
        assert list(first["orientation/angles_deg"][()]) == [1.0, 2.0] and first.attrs["results_engine"] == "reference"
        assert json.loads(first.attrs["summary_json"])["vf_bed"] == runs[0]["vf_bed"]
        assert len(h5["runs"]) == len(sw.runs)


def test_the_slurm_array_runs_each_directory_once(tmp_path):
    from fibreflow.studies.pool import emit_slurm

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n'))
    path = emit_slurm(sw, tmp_path / "out", ranks=2, mem_mb=1000)
    text = path.read_text()
    assert "#SBATCH --array=0-2" in text and "#SBATCH --cpus-per-task=2" in text and "--mem=1000M" in text
    listed = (path.parent / "runs.list").read_text().split()
    assert len(listed) == 3 and all((tmp_path / "out" / "sw" / f"base_s{i}").resolve().as_posix() == listed[i - 1]
                                    for i in (1, 2, 3))
    assert subprocess.run(["bash", "-n", str(path)]).returncode == 0


@pytest.mark.slurm
def test_a_sweep_runs_as_a_slurm_job_array(tmp_path):
    """Against a real Slurm (tools/slurm_local.sh starts a one-node one): the emitted array is
    submitted, every task runs its directory, and the result collects as a local sweep does."""
    import shutil
    import time

    if not shutil.which("sbatch"):
        pytest.skip("no Slurm here: tools/slurm_local.sh installs and starts a one-node one")
    p = sweep_file(tmp_path, 'seeds = [1, 2]\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    r = subprocess.run(cli + ["sweep", str(p), "--out", str(tmp_path / "out"), "--emit", "slurm", "--hours", "0.2"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    script = tmp_path / "out" / "sw" / "slurm_array.sh"
    job = subprocess.run(["sbatch", "--parsable", str(script)], capture_output=True, text=True, check=True).stdout.strip()
    deadline = time.time() + 900
    while time.time() < deadline and subprocess.run(["squeue", "-h", "-j", job.split(";")[0]], capture_output=True,
                                                    text=True).stdout.strip():
        time.sleep(2)
    d = tmp_path / "out" / "sw"
    logs = "".join(f.read_text() for f in d.glob("slurm-*.out"))
    for s in (1, 2):
        summary = json.loads((d / f"base_s{s}" / "summary.json").read_text())
        assert summary["status"] in ("settled", "max_time"), logs
    kept = tmp_path / "kept"
    assert subprocess.run(cli + ["collect", str(d), "--keep", str(kept)], capture_output=True, text=True).returncode == 0
    # what a reader needs, small: the sweep, the CSVs, each run's scene and summary, no dumps
    assert {p.name for p in kept.iterdir()} >= {"sweep.toml", "base_scene.toml", "runs.csv", "cases.csv", "base_s1"}
    assert {p.name for p in (kept / "base_s1").iterdir()} == {"scene.toml", "summary.json", "orientation.csv"}
    assert len(list(csv.DictReader(open(d / "runs.csv")))) == 2


def test_keeping_a_bench_directory_keeps_its_report(tmp_path):
    """collect --keep of a bench directory keeps bench.md and bench.json beside the figure, as a
    sweep's report.md (they were left behind: a kept bench had its chart and no table)."""
    from fibreflow.studies.collect import keep

    d = tmp_path / "bench"
    d.mkdir()
    for name in ("sweep.toml", "bench.md", "bench.json", "bench.png", "runs.csv", "sittings.json"):
        (d / name).write_text(name)
    keep(d, tmp_path / "kept")
    assert {p.name for p in (tmp_path / "kept").iterdir()} == {"sweep.toml", "bench.md", "bench.json", "bench.png",
                                                              "runs.csv", "sittings.json"}


def test_a_trend_is_held_only_beyond_the_scatter_of_the_seeds():
    """n_elem 3 against 1 at one lambda: clearly denser is held, S the same within the seeds' scatter
    is said to be within it (not held nor held), and clearly the other way is not held."""
    from fibreflow.studies.compare import trends

    def case(n, vf, s2):
        return {"ident": {"model": "flexible", "n_elem": n, "aspect_ratio": 20.0, "varied": "none", "value": None},
                "engine": "reference", "values": {"vf_sensor": vf, "s2": s2, "vf_bed": vf, "share_within_30_deg": [0.9] * 3}}

    lines = trends([case(1, [0.30, 0.31, 0.29], [-0.40, -0.30, -0.35]),
                    case(3, [0.40, 0.41, 0.39], [-0.41, -0.29, -0.36])])
    denser = next(l for l in lines if "packs denser" in l)
    aligned = next(l for l in lines if "less aligned" in l)
    assert "**held**" in denser and "difference +0.100 ±" in denser
    assert "**within the scatter**" in aligned
    lines = trends([case(1, [0.40, 0.41, 0.39], [-0.4] * 3), case(3, [0.30, 0.31, 0.29], [-0.4] * 3)])
    assert "**not held**" in next(l for l in lines if "packs denser" in l)
    # the right way but inside the seeds' scatter is not held either way: +0.01 against ± 0.18
    lines = trends([case(1, [0.30, 0.31, 0.29], [-0.40, -0.30, -0.35]),
                    case(3, [0.40, 0.41, 0.39], [-0.39, -0.29, -0.34])])
    aligned = next(l for l in lines if "less aligned" in l)
    assert "**within the scatter**" in aligned and "difference +0.01 ± 0.18" in aligned
    # 5 elements against 3: the paper's "no clear trend" holds within the scatter, not beyond it
    same = trends([case(3, [0.30, 0.31, 0.29], [-0.4] * 3), case(5, [0.31, 0.30, 0.30], [-0.4] * 3)])
    assert "**held**" in next(l for l in same if "n_elem 5" in l)
    apart = trends([case(3, [0.30, 0.31, 0.29], [-0.4] * 3), case(5, [0.40, 0.41, 0.39], [-0.4] * 3)])
    assert "**not held**" in next(l for l in apart if "n_elem 5" in l)


def test_a_trend_on_a_single_seed_is_not_judged():
    """A case with one settled seed has no interval: its comparison is reported, not called held or
    not held, however large the difference."""
    from fibreflow.studies.compare import trends

    def case(n, vf):
        return {"ident": {"model": "flexible", "n_elem": n, "aspect_ratio": 20.0, "varied": "none", "value": None},
                "engine": "lammps", "values": {"vf_sensor": vf, "s2": [-0.4] * len(vf), "vf_bed": vf,
                                               "share_within_30_deg": [0.9] * len(vf)}}

    lines = trends([case(1, [0.22]), case(3, [0.30, 0.31]), case(5, [0.40])])
    denser = next(l for l in lines if "packs denser" in l)
    assert "**not judged**" in denser and "0.305 against 0.220; difference +0.085; 2 and 1 seed(s), in that order: no interval" in denser
    five = next(l for l in lines if "n_elem 5" in l)
    assert "**not judged**" in five and "0.400 against 0.305; difference +0.095; 1 and 2 seed(s), in that order" in five


def test_packing_falls_with_aspect_ratio_is_judged_step_by_step_against_the_intervals():
    """Each step from one aspect ratio to the next must fall beyond the two cases' 95% intervals
    combined to hold; a step that rises beyond them is not held; an unresolved step is within the
    scatter; a case of one seed leaves the trend not judged. Mean 0.40 ± 0.0248 over (0.39, 0.40, 0.41):
    the t-interval's half-width is t(0.975, 2) * 0.01 / sqrt(3) = 4.303 * 0.00577."""
    from fibreflow.studies.compare import trends

    def case(lam, vf):
        return {"ident": {"model": "flexible", "n_elem": 1, "aspect_ratio": lam, "varied": "none", "value": None},
                "engine": "lammps", "values": {"vf_sensor": vf, "s2": [-0.4] * len(vf), "vf_bed": vf,
                                               "share_within_30_deg": [0.9] * len(vf)}}

    def line(*cases):
        return next(l for l in trends(list(cases)) if l.startswith("- packing falls with aspect ratio"))

    spread = [-0.01, 0.0, 0.01]
    held = line(case(10, [0.40 + d for d in spread]), case(20, [0.30 + d for d in spread]),
                case(30, [0.20 + d for d in spread]))
    assert "**held**" in held and "lambda 10: 0.400 ± 0.025" in held and "steps -0.100 ± 0.035, -0.100 ± 0.035" in held
    close = line(case(10, [0.40 + d for d in spread]), case(20, [0.38 + d for d in spread]))
    assert "**within the scatter**" in close
    rises = line(case(10, [0.30 + d for d in spread]), case(20, [0.40 + d for d in spread]))
    assert "**not held**" in rises
    single = line(case(10, [0.40 + d for d in spread]), case(20, [0.30]))
    assert "**not judged**" in single and "lambda 20: 0.300 (1 seed)" in single


def test_the_vessel_width_and_larger_cell_trends_are_judged_from_the_seeds():
    """Fig. 11's cases (one rigid fibre, vessels of D/L 1.5 and 4): a whole bed that rises beyond the
    scatter while the sensor cell stays is held on both counts; the other way round, not. Table 5's
    larger cell: held where its seeds scatter less than the sensor cell's in most cases."""
    from fibreflow.studies.compare import trends

    def case(dl, cell, bed, larger=None):
        return {"ident": {"model": "rigid", "n_elem": 1, "aspect_ratio": 20.0, "varied": "none", "value": None, "dl": dl},
                "engine": "reference", "case": f"dl{dl}",
                "values": {"vf_sensor": cell, "vf_bed": bed, "vf_larger": larger or cell, "s2": [-0.4] * 3,
                           "share_within_30_deg": [0.9] * 3}}

    lines = trends([case(1.5, [0.22, 0.23, 0.24], [0.16, 0.17, 0.16]), case(4.0, [0.23, 0.22, 0.24], [0.20, 0.21, 0.20])])
    bed = next(l for l in lines if "whole bed packs denser in a wider vessel" in l)
    cell = next(l for l in lines if "sensor cell packs denser in a wider vessel" in l)
    more = next(l for l in lines if "depends on D/L more than the sensor cell" in l)
    assert "**held**" in bed and "difference +0.040" in bed and "D/L 1.50 to 4.00" in bed
    assert "**within the scatter**" in cell
    assert "**held**" in more and "whole bed +0.040, sensor cell +0.000" in more
    lines = trends([case(1.5, [0.20, 0.21, 0.20], [0.17, 0.17, 0.16]), case(4.0, [0.26, 0.27, 0.26], [0.17, 0.16, 0.17])])
    assert "**not held**" in next(l for l in lines if "depends on D/L more than" in l)
    # one vessel only (Table 4's cases, each lambda in its own vessel): no D/L trend at all
    assert not any("D/L" in l for l in trends([case(2.05, [0.22, 0.23, 0.24], [0.16, 0.17, 0.16])]))
    steady = [case(2.05, [0.20, 0.26, 0.23], [0.17] * 3, [0.22, 0.24, 0.23])]
    assert "**held**" in next(l for l in trends(steady) if "larger cell scatters less" in l)
    wild = [case(2.05, [0.22, 0.24, 0.23], [0.17] * 3, [0.20, 0.26, 0.23])]
    assert "**not held**" in next(l for l in trends(wild) if "larger cell scatters less" in l)


def test_the_bench_takes_each_points_error_seed_by_seed_against_the_finest(tmp_path):
    """Known summaries in a bench directory: the paired error, its interval, the scatter rule and the
    cheapest point within it."""
    from fibreflow import rundir as rd
    from fibreflow.studies.bench import cheapest, points, report
    from fibreflow.studies.pool import prepare, run_dir

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[[case]]\nlabel = "finest"\n'
                                         '[[case]]\nlabel = "coarse"\n[[case]]\nlabel = "wrong"\n'
                                         '[[case]]\nlabel = "loose bed"\n'))
    out = tmp_path / "out"
    prepare(sw, out)
    vf = {"finest": [0.50, 0.52, 0.54], "coarse": [0.51, 0.53, 0.55], "wrong": [0.60, 0.62, 0.64],
          "loose bed": [0.50, 0.52, 0.54]}
    wall = {"finest": 10.0, "coarse": 2.0, "wrong": 1.0, "loose bed": 0.5}
    bed_off = {"loose bed": -0.05}  # the sensor cell right, the whole bed 2.5 sd looser
    for r in sw.runs:
        v = vf[r.case][r.seed - 1]
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {
            "status": "settled", "resolved_scene": r.scene.to_dict(), "vf_sensor": v, "vf_bed": v - 0.1 + bed_off.get(r.case, 0.0),
            "s2": -0.4, "wall_time_s": wall[r.case] + r.seed, "steps": 100, "timestep": 1e-5,
            "atom_steps_per_s": 1e6, "fibre_steps_per_s": 3e5, "peak_memory_mb": 200.0})
    rows = {r["point"]: r for r in points(out / "sw")}
    assert rows["coarse"]["err_vf_sensor"] == pytest.approx(0.01) and rows["coarse"]["err_vf_sensor_ci95"] < 1e-9
    assert rows["wrong"]["err_vf_sensor"] == pytest.approx(0.10)
    # the finest's run-to-run sd is 0.02: 0.01 is within it, 0.10 is not
    assert rows["coarse"]["within_scatter"] and not rows["wrong"]["within_scatter"]
    assert rows["wrong"]["err_vf_bed"] == pytest.approx(0.10)
    assert rows["loose bed"]["err_vf_sensor"] == 0.0 and not rows["loose bed"]["within_scatter"]
    # every seed alike: the intervals are zero, so each nonzero error is resolved
    assert rows["loose bed"]["differs"] == ["vf_bed"] and rows["finest"]["differs"] == []
    assert rows["coarse"]["wall_time_s"] == 4.0  # the median of 3, 4, 5
    assert cheapest(list(rows.values()), "reference")["point"] == "coarse"
    text = report(out / "sw", (1.0, 1.1), "b.toml").read_text()
    assert "Cheapest reference point within the scatter (flexible): **coarse**, 4.0 s" in text
    assert (out / "sw" / "bench.png").exists() and (out / "sw" / "bench.json").exists()


def test_a_bench_point_is_judged_against_the_finest_of_its_own_angular_velocity_limit(tmp_path):
    """Two finest points, with the paper's limit and without: each point's error is taken against
    the finest with the same limit, so a point without the limit whose bed is the unlimited finest's
    has no error, though it differs from the limited finest by what the limit does; a point with a
    limit no finest has falls back to the first finest of its fibre model; a beam chain, on which no
    limit acts, is judged against the finest without one."""
    from fibreflow import rundir as rd
    from fibreflow.studies.bench import points
    from fibreflow.studies.pool import prepare, run_dir

    lim = '"run.omega_limit_fill" = 12.5\n"run.omega_limit_settle" = 0.6\n'
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[[case]]\nlabel = "finest"\n' + lim +
                                         '[[case]]\nlabel = "finest no limit"\n[[case]]\nlabel = "limited"\n' + lim +
                                         '[[case]]\nlabel = "no limit"\n[[case]]\nlabel = "other limit"\n'
                                         '"run.omega_limit_fill" = 3.0\n'
                                         '[[case]]\nlabel = "beam"\nengine = "lammps"\n"fibre.flex_mode" = "beam"\n' + lim))
    out = tmp_path / "out"
    prepare(sw, out)
    vf = {"finest": 0.50, "finest no limit": 0.53, "limited": 0.51, "no limit": 0.53, "other limit": 0.55,
          "beam": 0.52}
    for r in sw.runs:
        v = vf[r.case] + 0.01 * r.seed
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {
            "status": "settled", "resolved_scene": r.scene.to_dict(), "vf_sensor": v, "vf_bed": v - 0.1,
            "s2": -0.4, "wall_time_s": 1.0, "steps": 100, "timestep": 1e-5,
            "atom_steps_per_s": 1e6, "fibre_steps_per_s": 3e5, "peak_memory_mb": 200.0})
    rows = {r["point"]: r for r in points(out / "sw")}
    assert rows["limited"]["finest"] == "finest" and rows["limited"]["err_vf_sensor"] == pytest.approx(0.01)
    assert rows["no limit"]["finest"] == "finest no limit" and rows["no limit"]["err_vf_sensor"] == pytest.approx(0.0)
    assert rows["finest no limit"]["finest"] == "finest no limit" and rows["no limit"]["within_scatter"]
    assert rows["other limit"]["finest"] == "finest" and rows["other limit"]["err_vf_sensor"] == pytest.approx(0.05)
    # a beam chain has no rigid body for the limit to act on: it runs without one, whatever its scene says
    assert rows["beam"]["finest"] == "finest no limit" and rows["beam"]["err_vf_sensor"] == pytest.approx(-0.01)


def test_a_bench_runs_some_seeds_now_and_reports_on_what_has_finished(tmp_path, monkeypatch):
    """`bench --seeds 1`: only seed 1's runs of every point are run (the rest later, into the same
    directory); a seed the bench file lacks is refused before anything runs."""
    from fibreflow.studies import bench as B
    from fibreflow.studies.sweep import SweepError

    f = sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[[case]]\nlabel = "finest"\n[[case]]\nlabel = "coarse"\n')
    ran = []
    monkeypatch.setattr(B, "calibrate", lambda: 1.0)
    monkeypatch.setattr(B, "run_pool", lambda sw, out, **kw: ran.extend((r.case, r.seed) for r in sw.runs))
    monkeypatch.setattr(B, "report", lambda d, calib, file: d)
    B.bench(f, tmp_path / "out", seeds=[1], log=lambda *a: None)
    assert sorted(ran) == [("coarse", 1), ("finest", 1)]
    with pytest.raises(SweepError, match="--seeds 4: allowed"):
        B.bench(f, tmp_path / "out", seeds=[4], log=lambda *a: None)
    ran.clear()
    B.bench(f, tmp_path / "out", cases=["coarse"], log=lambda *a: None)  # a point added later, alone
    assert sorted(ran) == [("coarse", 1), ("coarse", 2), ("coarse", 3)]
    with pytest.raises(SweepError, match="--case 'fine': allowed"):
        B.bench(f, tmp_path / "out", cases=["fine"], log=lambda *a: None)


def test_a_bench_report_only_runs_nothing_and_says_its_calibration_is_of_now(tmp_path, monkeypatch):
    """`bench --report-only`: no run starts, the report is written over what has finished, and its
    calibration is said to be timed when the report was written (the runs are from earlier sittings);
    with no bench directory yet it says to run the bench first."""
    from fibreflow.studies import bench as B
    from fibreflow.studies.sweep import SweepError

    f = sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "finest"\n[[case]]\nlabel = "coarse"\n')
    monkeypatch.setattr(B, "calibrate", lambda: 0.8)
    monkeypatch.setattr(B, "run_pool", lambda *a, **k: pytest.fail("--report-only ran something"))
    with pytest.raises(SweepError, match="no bench directory to report on"):
        B.bench(f, tmp_path / "out", run=False, log=lambda *a: None)
    (tmp_path / "out" / "sw").mkdir(parents=True)
    (tmp_path / "out" / "sw" / "sweep.toml").write_text(f.read_text())  # as a sitting leaves it
    got = []
    monkeypatch.setattr(B, "report", lambda d, calib, file: got.append(calib) or d)
    B.bench(f, tmp_path / "out", run=False, log=lambda *a: None)
    assert got[0][0] == 0.8 and math.isnan(got[0][1])


def test_each_bench_run_is_timed_in_units_of_its_own_sittings_calibration(tmp_path):
    """Seeds run in two sittings on machines of different speed (calibration 1.0 s, then 2.0 s): each
    run's wall time is divided by its own sitting's calibration (the mean of before and after), so
    the slower sitting's doubled times come out equal; a run no sitting recorded takes the report's
    calibration and is counted and named in the report."""
    from fibreflow import rundir as rd
    from fibreflow.studies import bench as B
    from fibreflow.studies.pool import prepare, run_dir

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[[case]]\nlabel = "finest"\n'))
    out = tmp_path / "out"
    prepare(sw, out)
    speed = {1: 1.0, 2: 2.0, 3: 4.0}  # seed 3 on a machine four times slower, recorded by no sitting
    names = {}
    for r in sw.runs:
        d = run_dir(out, sw, r)
        names[r.seed] = d.name
        rd.write_json(d / rd.SUMMARY, {"status": "settled", "resolved_scene": r.scene.to_dict(), "vf_sensor": 0.5,
                                       "vf_bed": 0.4, "s2": -0.4, "wall_time_s": 10.0 * speed[r.seed], "steps": 100,
                                       "timestep": 1e-5, "atom_steps_per_s": 1e6, "fibre_steps_per_s": 3e5,
                                       "peak_memory_mb": 200.0})
    bench_dir = out / "sw"
    B.record_sitting(bench_dir, "2026-01-01T00:00:00Z", 0.9, 1.1, {names[1]})
    B.record_sitting(bench_dir, "2026-01-02T00:00:00Z", 2.0, math.nan, {names[2]})  # cut short: before only
    assert B.sitting_units(B.read_sittings(bench_dir)) == {names[1]: pytest.approx(1.0), names[2]: 2.0}
    row = B.points(bench_dir, unit=4.0)[0]
    assert row["wall_calibrated"] == pytest.approx(10.0) and row["runs_calibrated_now"] == 1
    assert row["wall_time_s"] == 20.0  # the raw median: 10, 20, 40
    text = B.report(bench_dir, (4.0, math.nan), "b.toml").read_text()
    assert "2 sitting(s)" in text and "1.00 to 2.00 s" in text and "1 run(s) that no sitting recorded" in text
    assert json.loads((bench_dir / "bench.json").read_text())["sittings"][1]["runs"] == [names[2]]


def test_an_interrupted_bench_sitting_still_records_the_runs_it_finished(tmp_path, monkeypatch):
    """Ctrl-C or kill during the points: sittings.json gets the sitting with the runs that finished in
    it (not those finished before) and its calibration before, the one after being NaN."""
    from fibreflow import rundir as rd
    from fibreflow.studies import bench as B
    from fibreflow.studies.pool import prepare, run_dir

    f = sweep_file(tmp_path, 'seeds = [1, 2]\n[[case]]\nlabel = "finest"\n')
    sw = load_sweep(f)
    prepare(sw, tmp_path / "out")
    first, second = (run_dir(tmp_path / "out", sw, r) for r in sw.runs)
    rd.write_json(first / rd.SUMMARY, {"status": "settled"})  # from an earlier sitting

    def pool(sw, out, **kw):
        rd.write_json(second / rd.SUMMARY, {"status": "settled"})
        raise KeyboardInterrupt

    monkeypatch.setattr(B, "calibrate", lambda: 0.7)
    monkeypatch.setattr(B, "run_pool", pool)
    with pytest.raises(KeyboardInterrupt):
        B.bench(f, tmp_path / "out", log=lambda *a: None)
    (s,) = B.read_sittings(first.parent)
    assert s["runs"] == [second.name] and s["calibration_s"]["before"] == 0.7
    assert math.isnan(s["calibration_s"]["after"])


def test_a_sweep_started_in_the_background_still_stops_its_runs_at_a_checkpoint(tmp_path):
    """`fibreflow sweep ... &` starts with SIGINT ignored, and its runs would inherit that: told to
    stop, they would run on until killed a minute later. fibreflow restores SIGINT's handling, so
    the run stops at once and says how to resume."""
    import signal
    import time

    p = sweep_file(tmp_path, 'seeds = [1]\n[set]\n"run.checkpoint_interval" = 0.02\n"run.max_time" = 60.0\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "fibreflow.cli", "sweep", str(p), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    first = out / "sw" / "base_s1"
    # the sweep's first run may start late: once, in CI's second pass, it began 2 min after the sweep
    deadline = time.time() + 300
    while time.time() < deadline and not (first / "checkpoint.json").exists():
        time.sleep(0.05)
    assert (first / "checkpoint.json").exists(), "the run wrote no checkpoint"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=90) == 130
    # the run itself said it was interrupted: it handled its SIGINT (a run killed after the minute
    # prints nothing), so no wall time need be asserted
    assert "interrupted; resume with" in (first / "run.out").read_text()


def test_the_resume_line_repeats_the_runs_workers_and_cores_chosen():
    """An interrupted sweep says how to go on: the same engines, seeds, workers and cores (a bare
    `fibreflow sweep FILE` would run other runs, with other resources)."""
    from fibreflow.cli import _sweep_command, build_parser

    a = build_parser().parse_args(["sweep", "runs/sweeps/table4.toml", "--engine", "lammps", "--seeds", "1,2,3",
                                   "--jobs", "2", "--out", "/tmp/x"])
    assert _sweep_command(a) == "fibreflow sweep runs/sweeps/table4.toml --out /tmp/x --engine lammps --seeds 1,2,3 --jobs 2"
    a = build_parser().parse_args(["sweep", "s.toml", "--np", "2"])
    assert _sweep_command(a) == "fibreflow sweep s.toml --np 2"


def test_an_interrupted_bench_says_how_to_go_on_not_a_traceback(monkeypatch, capsys):
    """Ctrl-C (or kill, which the pool turns into one) during `fibreflow bench`: exit code 130 and the
    command that resumes it, with the seeds, workers and cores chosen."""
    from fibreflow import cli
    from fibreflow.studies import bench as bench_mod

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(bench_mod, "bench", interrupted)
    a = cli.build_parser().parse_args(["bench", "--seeds", "2", "--jobs", "2", "--out", "/tmp/x"])
    assert cli._cmd_bench(a) == 130
    assert "the same command resumes the bench: `fibreflow bench --out /tmp/x --seeds 2 --jobs 2`" in capsys.readouterr().err
    a = cli.build_parser().parse_args(["bench", "--quick"])
    assert cli._bench_command(a) == "fibreflow bench --quick"
    a = cli.build_parser().parse_args(["bench", "--case", "reference rigid auto step", "--jobs", "2"])
    assert cli._bench_command(a) == "fibreflow bench --case 'reference rigid auto step' --jobs 2"


def test_a_killed_sweep_stops_its_runs_at_a_checkpoint_and_resumes(tmp_path):
    """kill (SIGTERM) of `fibreflow sweep`: no new run starts, the running one is stopped (its own
    session, so it must be told) and keeps its checkpoint, nothing is left running; the sweep run
    again finishes every run."""
    import signal
    import time

    p = sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[set]\n"run.checkpoint_interval" = 0.02\n')
    cli = [sys.executable, "-m", "fibreflow.cli"]
    out = tmp_path / "out"
    proc = subprocess.Popen(cli + ["sweep", str(p), "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    first = out / "sw" / "base_s1"
    # the sweep's first run may start late: once, in CI's second pass, it began 2 min after the sweep
    deadline = time.time() + 300
    while time.time() < deadline and not (first / "checkpoint.json").exists():
        time.sleep(0.05)
    assert (first / "checkpoint.json").exists(), "the first run wrote no checkpoint"
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=90)[1]
    # the interrupt's code and a line saying how to resume, not a traceback
    assert proc.returncode == 130 and "resumes the sweep" in err and "Traceback" not in err, err
    left = subprocess.run(["pgrep", "-f", f"fibreflow.cli run {out}"], capture_output=True, text=True).stdout
    assert not left.strip(), f"runs left running: {left}"
    from fibreflow.studies.pool import state_of

    assert state_of(first) in ("started", "done")
    assert state_of(out / "sw" / "base_s3") == "new" or not (out / "sw" / "base_s3" / "checkpoint.json").exists()
    again = subprocess.run(cli + ["sweep", str(p), "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "runs: 3 done" in again.stdout, again.stdout + again.stderr


def test_a_bench_files_peers_are_checked_before_anything_runs(tmp_path):
    """[[peer]] names a peer the bench knows and a case of the file whose fibres it can pour; anything
    else is refused with the key and what is allowed."""
    from fibreflow.studies.sweep import SweepError

    cases = ('[set]\n"pour.fill" = "stream"\n[[case]]\nlabel = "finest"\n[[case]]\nlabel = "rigid"\n"fibre.model" = "rigid"\n'
             '[[case]]\nlabel = "rigid layers"\n"fibre.model" = "rigid"\n"pour.fill" = "layers"\n')
    sw = load_sweep(sweep_file(tmp_path, cases + '[[peer]]\nname = "liggghts"\ncase = "rigid"\n'))
    assert sw.peers == [{"name": "liggghts", "case": "rigid"}]
    for peer, match in (('name = "ansys"\ncase = "rigid"', r"name = 'ansys': allowed: 'liggghts', 'yade'"),
                        ('name = "liggghts"\ncase = "fine"', r"case = 'fine': allowed: a case label of the file \('finest', 'rigid', 'rigid layers'\)"),
                        ('name = "liggghts"\ncase = "finest"', "case 'finest' has flexible fibres; allowed: a case of rigid"),
                        ('name = "yade"\ncase = "rigid"', "case 'rigid' has rigid fibres; allowed: a case of flexible"),
                        ('name = "yade"\ncase = "finest"\nseeds = [1]', "'seeds' is not a peer key; known: case, name"),
                        ('name = "liggghts"\ncase = "rigid layers"', "case 'rigid layers' has pour.fill = 'layers'; "
                                                                       "allowed: a case of pour.fill = 'stream'")):
        with pytest.raises(SweepError, match=match):
            load_sweep(sweep_file(tmp_path, cases + "[[peer]]\n" + peer + "\n"))
    with pytest.raises(SweepError, match="liggghts is given twice"):
        load_sweep(sweep_file(tmp_path, cases + '[[peer]]\nname = "liggghts"\ncase = "rigid"\n' * 2))


def _bench_with_a_peer(tmp_path):
    """A bench directory of rigid points (finest with the paper's limit and without, one coarse point)
    and a LIGGGHTS peer's three runs beside it (two settled, one stopped at max_time), known numbers."""
    from fibreflow import rundir as rd
    from fibreflow.studies.pool import prepare, run_dir

    lim = '"run.omega_limit_fill" = 12.5\n"run.omega_limit_settle" = 0.6\n'
    none = '"run.omega_limit_fill" = 0.0\n"run.omega_limit_settle" = 0.0\n'
    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n"set" = {"fibre.model" = "rigid", "pour.fill" = "stream"}\n'
                                         '[[case]]\nlabel = "finest rigid"\n' + lim +
                                         '[[case]]\nlabel = "finest rigid no limit"\n' + none +
                                         '[[case]]\nlabel = "coarse no limit"\nengine = "lammps"\n' + none +
                                         '[[peer]]\nname = "liggghts"\ncase = "coarse no limit"\n'))
    out = tmp_path / "out"
    prepare(sw, out)
    vf = {"finest rigid": 0.40, "finest rigid no limit": 0.30, "coarse no limit": 0.305}
    for r in sw.runs:
        v = vf[r.case] + 0.01 * r.seed
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {
            "status": "settled", "resolved_scene": r.scene.to_dict(), "vf_sensor": v, "vf_bed": v - 0.1,
            "s2": -0.4, "wall_time_s": 10.0 if r.case == "coarse no limit" else 100.0, "steps": 100,
            "timestep": 1e-5, "atom_steps_per_s": 1e6, "fibre_steps_per_s": 3e5, "peak_memory_mb": 200.0})
    bench_dir = out / "sw"
    from fibreflow.studies.bench import record_sitting
    record_sitting(bench_dir, "2026-01-01T00:00:00Z", 1.0, 1.0, {r.dirname for r in sw.runs})
    peer = bench_dir / "peers" / "liggghts"
    for seed, status, v, wall in ((1, "settled", 0.35, 40.0), (2, "settled", 0.37, 60.0), (3, "max_time", 0.5, 500.0)):
        d = peer / f"scene_n6_s{seed}"
        rd.write_json(d / rd.SUMMARY, {"status": status, "engine": "liggghts", "vf_sensor": v, "vf_bed": v - 0.1,
                                       "s2": -0.3, "wall_time_s": wall, "steps": 1000, "timestep": 2e-5,
                                       "n_fibres": 6})
        rd.write_json(d / "calibration.json", {"calibration_s": 2.0})
        (d / "in.liggghts").write_text("deck\n")
        (d / "results.h5").write_text("not kept\n")
    (peer / "scene.toml").write_text("x\n")
    return bench_dir


def test_a_peer_is_judged_beside_the_bench_against_its_finest_without_the_limit(tmp_path):
    """A peer's row: times over its runs that ended, packing over those that settled, its error a
    difference of means against the finest without the angular-velocity limit (no peer has one) with
    Welch's interval; beside each point of its fibre model, its time over the point's in calibrations."""
    from scipy import stats

    from fibreflow.studies.bench import points, report
    from fibreflow.studies.collect import keep

    bench_dir = _bench_with_a_peer(tmp_path)
    text = report(bench_dir, (1.0, 1.0), "b.toml").read_text()
    data = json.loads((bench_dir / "bench.json").read_text())
    p = data["peers"][0]
    assert (p["point"], p["engine"], p["model"], p["case"]) == ("LIGGGHTS", "liggghts", "rigid", "coarse no limit")
    assert (p["runs"], p["settled"], p["seeds"]) == (3, 2, [1, 2])
    assert p["wall_time_s"] == 60.0 and p["wall_calibrated"] == 30.0  # medians of 40, 60, 500 s over 2 s
    assert p["finest"] == "finest rigid no limit"
    # 0.36 - 0.32 over seeds (0.35, 0.37) and (0.31, 0.32, 0.33): Welch's t by hand
    a, b = 0.0002 / 2, 0.0001 / 3
    dof = (a + b) ** 2 / (a * a / 1 + b * b / 2)
    assert p["err_vf_sensor"] == pytest.approx(0.04)
    assert p["err_vf_sensor_ci95"] == pytest.approx(stats.t.ppf(0.975, dof) * math.sqrt(a + b))
    assert not p["within_scatter"]  # 0.04 is four times the finest's sd of 0.01
    v = {x["point"]: x for x in data["against_peers"]}
    assert set(v) == {"finest rigid", "finest rigid no limit", "coarse no limit"}
    assert v["coarse no limit"]["time_ratio_calibrated"] == pytest.approx(3.0)  # 30 over 10 calibrations
    assert v["coarse no limit"]["no_larger_error"] == ["vf_sensor", "vf_bed", "s2"]
    # each judged against its own finest: the limited finest has no error, the peer 0.10 in S
    assert v["finest rigid"]["no_larger_error"] == ["vf_sensor", "vf_bed", "s2"]
    assert "## Peers" in text and "| LIGGGHTS | liggghts | 2/3 |" in text
    eng = v["coarse no limit"]["engine"]
    assert f"| LIGGGHTS | coarse no limit | {eng} | 3.00 (6.00) | yes | vf sensor, vf bed, S |" in text
    assert "1 of its 3 runs stopped at max_time" in text
    assert points(bench_dir)[0]["limits"] == [12.5, 0.6]
    # kept with the bench: the peer's scene and each run's summary, calibration and deck, not its HDF5
    keep(bench_dir, tmp_path / "kept")
    k = tmp_path / "kept" / "peers" / "liggghts"
    assert (k / "scene.toml").is_file() and not (k / "scene_n6_s1" / "results.h5").exists()
    assert {f.name for f in (k / "scene_n6_s1").iterdir()} == {"summary.json", "calibration.json", "in.liggghts"}


def test_the_bench_runs_its_peers_after_the_points_when_installed(tmp_path, monkeypatch):
    """A bench runs each peer of its file on the scene of the case named and the bench's seeds, after
    the points; a peer not installed is said and skipped; `--case` alone runs none, `--peer` only
    those named, and a peer the file does not declare is refused before anything runs."""
    from fibreflow.studies import bench as B
    from fibreflow.studies import peers as P
    from fibreflow.studies.sweep import SweepError

    f = sweep_file(tmp_path, 'seeds = [1, 2]\n[set]\n"pour.fill" = "stream"\n[[case]]\nlabel = "finest"\n[[case]]\nlabel = "rigid"\n'
                             '"fibre.model" = "rigid"\n"pour.count" = 5\n[[peer]]\nname = "liggghts"\ncase = "rigid"\n'
                             '[[peer]]\nname = "yade"\ncase = "finest"\n')
    ran, said = [], []
    monkeypatch.setattr(B, "calibrate", lambda: 1.0)
    monkeypatch.setattr(B, "run_pool", lambda sw, out, **kw: ran.append("points"))
    monkeypatch.setattr(B, "report", lambda d, calib, file: d)
    monkeypatch.setattr(P, "missing", lambda peer: None if peer.name == "liggghts" else "not installed (`apt`)")
    monkeypatch.setattr(P, "run_peer", lambda peer, scene, seeds, bench_dir, jobs, log: ran.append(
        (peer.name, scene["fibre"]["model"], scene["pour"]["count"], list(seeds))))
    B.bench(f, tmp_path / "out", log=said.append)
    assert ran == ["points", ("liggghts", "rigid", 5, [1, 2])]
    assert "peer yade: not run: not installed (`apt`)" in said
    # no point finished in that sitting: none is recorded (its calibration would time nothing of the table)
    assert B.read_sittings(tmp_path / "out" / "sw") == []
    ran.clear()
    B.bench(f, tmp_path / "out", cases=["finest"], seeds=[2], log=said.append)
    assert ran == ["points"]
    ran.clear()
    B.bench(f, tmp_path / "out", cases=["finest"], seeds=[2], peers=["liggghts"], log=said.append)
    assert ran == ["points", ("liggghts", "rigid", 5, [2])]
    with pytest.raises(SweepError, match=r"--peer lammps: allowed: the bench file's peers \(liggghts, yade\)"):
        B.bench(f, tmp_path / "out", peers=["lammps"], log=said.append)


def test_a_sittings_second_calibration_is_timed_when_its_points_end(tmp_path, monkeypatch):
    """The points' times are given in units of the calibration timed before and after them: the
    second is timed when the points end, before the peers and the measurements beside, which can
    outlast the points (a LIGGGHTS seed to max_time; 1 core against 2 on the base case)."""
    from fibreflow.studies import bench as B
    from fibreflow.studies import peers as P

    f = sweep_file(tmp_path, 'seeds = [1]\n[set]\n"pour.fill" = "stream"\n[[case]]\nlabel = "finest"\n[[case]]\n'
                             'label = "rigid"\n"fibre.model" = "rigid"\n[[peer]]\nname = "liggghts"\ncase = "rigid"\n')
    events, times = [], iter([1.0, 2.0, 3.0])

    def points(sw, out, **kw):
        (tmp_path / "out" / "sw").mkdir(parents=True, exist_ok=True)
        events.append("points")

    monkeypatch.setattr(B, "calibrate", lambda: (events.append("calibrate"), next(times))[1])
    monkeypatch.setattr(B, "run_pool", points)
    monkeypatch.setattr(B, "finished_runs", lambda d: {"finest_reference_s1"} if "points" in events else set())
    monkeypatch.setattr(B, "report", lambda d, calib, file: events.append(("report", calib)))
    monkeypatch.setattr(P, "missing", lambda peer: None)
    monkeypatch.setattr(P, "run_peer", lambda *a, **kw: events.append("peer"))
    B.bench(f, tmp_path / "out", log=lambda m: None)
    assert events == ["calibrate", "points", "calibrate", "peer", ("report", (1.0, 2.0))]
    (sitting,) = B.read_sittings(tmp_path / "out" / "sw")
    assert sitting["calibration_s"] == {"before": 1.0, "after": 2.0} and sitting["runs"] == ["finest_reference_s1"]


def test_a_bench_files_measurements_beside_its_points_are_checked_before_anything_runs(tmp_path):
    """[[beside]] names a measurement the bench knows, a case of the file on an engine it can take, and
    only its own options, typed and in range: a bench file runs only these scripts with these options."""
    from fibreflow.studies.sweep import SweepError

    cases = ('[[case]]\nlabel = "finest"\nengine = "reference"\n[[case]]\nlabel = "chain"\nengine = "lammps"\n')
    sw = load_sweep(sweep_file(tmp_path, cases + '[[beside]]\nname = "cores"\ncase = "chain"\ncount = 40\n'
                                                  'max_time = 1\n[[beside]]\nname = "driver_overhead"\ncase = "chain"\n'))
    assert sw.beside == [{"name": "cores", "case": "chain", "options": {"count": 40, "max_time": 1.0}},
                         {"name": "driver_overhead", "case": "chain", "options": {}}]
    for body, match in (('name = "bash"\ncase = "chain"', "name = 'bash': allowed: 'cores', 'driver_overhead'"),
                        ('name = "cores"\ncase = "x"', r"case = 'x': allowed: a case label of the file \('finest', 'chain'\)"),
                        ('name = "driver_overhead"\ncase = "finest"', "case 'finest' runs on reference; allowed: a case on lammps"),
                        ('name = "cores"\ncase = "chain"\nargs = ["-c"]', "'args' is not one of its keys; known: case, name, count"),
                        ('name = "cores"\ncase = "chain"\ncount = 0', r"count = 0: allowed: an integer in \[1, 100000\]"),
                        ('name = "cores"\ncase = "chain"\ncount = 2.5', r"count = 2.5: allowed: an integer"),
                        ('name = "cores"\ncase = "chain"\nmax_time = "1"', "max_time = '1': allowed: a number")):
        with pytest.raises(SweepError, match=match):
            load_sweep(sweep_file(tmp_path, cases + "[[beside]]\n" + body + "\n"))
    with pytest.raises(SweepError, match="cores is given twice"):
        load_sweep(sweep_file(tmp_path, cases + '[[beside]]\nname = "cores"\ncase = "chain"\n' * 2))


def test_a_measurement_beside_the_bench_runs_its_script_with_its_options_and_is_kept(tmp_path, monkeypatch):
    """run_measure gives the script the case's scene and the typed options (cores: the case's engine
    too), keeps beside/<name>/ with the script's figures, and does not make it again for the same
    command; another option makes it anew; a script that fails names its log."""
    from fibreflow.studies import beside as S
    from fibreflow.scene import resolve

    script = tmp_path / "top" / "benchmarks" / "cores.py"
    script.parent.mkdir(parents=True)
    script.write_text("import json, sys\nargs = sys.argv[1:]\n"
                      "open(args[args.index('--json') + 1], 'w').write(json.dumps({'argv': args}))\n"
                      "open(%r, 'a').write('ran\\n')\n" % str(tmp_path / "ran.txt"))
    monkeypatch.setattr(S, "checkout_file", lambda rel: script if rel == "benchmarks/cores.py" else None)
    scene = resolve({"name": "b", "scene": "pour", "engine": "lammps", "pour": {"count": 6}})
    spec = {"name": "cores", "case": "chain", "options": {"count": 40, "max_time": 1.0}}
    S.run_measure(S.KNOWN["cores"], spec, scene, tmp_path / "bench", log=lambda *a: None)
    got = S.results(tmp_path / "bench")["cores"]["argv"]
    assert got[got.index("--count") + 1] == "40" and got[got.index("--max-time") + 1] == "1.0"
    assert got[got.index("--engine") + 1] == "lammps"
    assert (tmp_path / "bench" / "beside" / "cores" / "scene.toml").read_text() == scene.to_toml()
    S.run_measure(S.KNOWN["cores"], spec, scene, tmp_path / "bench", log=lambda *a: None)  # the same: kept
    assert (tmp_path / "ran.txt").read_text() == "ran\n"
    S.run_measure(S.KNOWN["cores"], {**spec, "options": {"count": 41}}, scene, tmp_path / "bench", log=lambda *a: None)
    assert (tmp_path / "ran.txt").read_text() == "ran\nran\n"
    script.write_text("import sys\nsys.exit(3)\n")
    with pytest.raises(RuntimeError, match="beside cores: exit 3; see .*beside/cores/log"):
        S.run_measure(S.KNOWN["cores"], {**spec, "options": {}}, scene, tmp_path / "bench", log=lambda *a: None)
    assert "cores" not in S.results(tmp_path / "bench")  # no figures left from an older command


def test_the_bench_reports_its_measurements_beside_the_points_and_keeps_them(tmp_path, monkeypatch):
    """The bench makes its [[beside]] measurements after the points and peers (none with --case alone,
    only those of --beside), and bench.md and bench.json carry their figures; collect --keep keeps them."""
    from fibreflow.studies import bench as B
    from fibreflow.studies import beside as S
    from fibreflow.studies.collect import keep
    from fibreflow.studies.sweep import SweepError

    bench_dir = _bench_with_a_peer(tmp_path)
    f = tmp_path / "s.toml"
    f.write_text(f.read_text() + '[[beside]]\nname = "cores"\ncase = "coarse no limit"\ncount = 12\n'
                                 '[[beside]]\nname = "driver_overhead"\ncase = "coarse no limit"\n')
    made = []
    monkeypatch.setattr(B, "calibrate", lambda: 1.0)
    monkeypatch.setattr(B, "run_pool", lambda sw, out, **kw: made.append("points"))
    monkeypatch.setattr(B, "report", lambda d, calib, file: d)
    monkeypatch.setattr("fibreflow.studies.peers.missing", lambda peer: None)
    monkeypatch.setattr("fibreflow.studies.peers.run_peer", lambda *a, **k: made.append("peer"))
    monkeypatch.setattr(S, "missing", lambda m: None)
    monkeypatch.setattr(S, "run_measure", lambda m, spec, scene, d, log: made.append((m.name, spec["options"])))
    B.bench(f, tmp_path / "out", log=lambda *a: None)
    assert made == ["points", "peer", ("cores", {"count": 12}), ("driver_overhead", {})]
    made.clear()
    B.bench(f, tmp_path / "out", cases=["coarse no limit"], log=lambda *a: None)
    assert made == ["points"]
    made.clear()
    B.bench(f, tmp_path / "out", cases=["coarse no limit"], beside=["driver_overhead"], log=lambda *a: None)
    assert made == ["points", ("driver_overhead", {})]
    with pytest.raises(SweepError, match=r"--beside cores2: allowed: the bench file's measurements"):
        B.bench(f, tmp_path / "out", beside=["cores2"], log=lambda *a: None)
    monkeypatch.undo()
    # figures as the scripts write them (--json)
    d = bench_dir / "beside"
    (d / "cores").mkdir(parents=True)
    (d / "cores" / "result.json").write_text(json.dumps({"scene": "12 flexible fibres", "repeats": 1, "engines": {
        "lammps": {"cores_as": "MPI ranks", "median_1_s": 90.0, "median_2_s": 60.0, "speedup": 1.5, "steps": [7, 7],
                   "same_final_state": False, "wall_1_s": [90.0], "wall_2_s": [60.0]}}}))
    (d / "cores" / "report.md").write_text("# cores\n")
    (tmp_path / "out" / "sw" / "sweep.toml").write_text(f.read_text().replace('base = "base.toml"', 'base = "base_scene.toml"'))
    text = B.report(bench_dir, (1.0, 1.0), "s.toml").read_text()
    assert "## Beside the points" in text and "| lammps | MPI ranks | 90.0 | 60.0 | 1.50x | 7 / 7 | no |" in text
    assert "- the Python driver's overhead (`driver_overhead`, the scene of 'coarse no limit'): not made here" in text
    assert json.loads((bench_dir / "bench.json").read_text())["beside"]["cores"]["engines"]["lammps"]["speedup"] == 1.5
    keep(bench_dir, tmp_path / "kept")
    assert {p.name for p in (tmp_path / "kept" / "beside" / "cores").iterdir()} == {"result.json", "report.md"}


def test_kept_runs_made_before_a_scene_key_was_added_count_as_done(tmp_path):
    """A bench or sweep put back from runs/results (scene.toml and summary.json only) whose scenes were
    written before a key was added (here fibre.mode_damping, added 2026-12-23) counts as finished:
    read by this fibreflow it is the sweep's scene. One whose scene differs in a value is still refused,
    and a run under way with an older scene is claimed as before."""
    import re

    from fibreflow import rundir as rd
    from fibreflow.errors import RunFileError
    from fibreflow.studies.pool import prepare, run_dir, state_of

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[[case]]\nlabel = "a"\n'))
    out = tmp_path / "out"
    for r in sw.runs:
        d = run_dir(out, sw, r)
        d.mkdir(parents=True)
        old = re.sub(r"(?m)^mode_damping = .*\n", "", r.scene.to_toml())
        assert old != r.scene.to_toml()
        (d / rd.SCENE).write_text(old)
        if r.seed != 3:
            rd.write_json(d / rd.SUMMARY, {"status": "settled", "vf_sensor": 0.5})
        else:  # under way: a checkpoint, no summary
            rd.write_json(d / rd.CHECKPOINT, {"step": 10})
    dirs = {r.seed: run_dir(out, sw, r) for r in sw.runs}
    with pytest.raises(RunFileError, match="holds files fibreflow did not write for this scene"):
        prepare(sw, out)  # seed 3: not finished, its older scene is not taken as this one
    assert not (dirs[1] / rd.OWNER).exists()  # the finished ones were left as they are
    for name in (rd.SCENE, rd.CHECKPOINT):
        (dirs[3] / name).unlink()
    got = prepare(sw, out)
    assert [state_of(d) for _, d in got] == ["done", "done", "new"]
    text = (dirs[2] / rd.SCENE).read_text()
    (dirs[2] / rd.SCENE).write_text(text.replace("friction = 0.2\n", "friction = 0.3\n", 1))
    with pytest.raises(RunFileError, match=str(dirs[2].name)):
        prepare(sw, out)


def test_benchmark_scripts_are_given_paths_under_the_checkout_relative_to_it(tmp_path, monkeypatch):
    """The bench runs its scripts in the checkout's top, and their reports name their inputs as given:
    a path under that top goes relative (a committed report reads the same on any machine), any
    other stays absolute."""
    from fibreflow.studies import beside as S
    from fibreflow.studies.peers import script_arg
    from fibreflow.scene import resolve

    top = tmp_path / "top"
    (top / "runs" / "out").mkdir(parents=True)
    assert script_arg(top / "runs" / "out" / "scene.toml", top) == "runs/out/scene.toml"
    assert script_arg(tmp_path / "elsewhere" / "scene.toml", top) == str((tmp_path / "elsewhere" / "scene.toml").resolve())
    # run_measure hands the script its files that way, with the checkout's top as its working directory
    script = top / "benchmarks" / "cores.py"
    script.parent.mkdir()
    script.write_text("")
    seen = {}

    def fake_run(argv, cwd, **kw):
        seen.update(argv=argv, cwd=cwd)
        S.rd.write_json(top / "runs" / "out" / "bench" / S.BESIDE_DIR / "cores" / S.RESULT, {})
        return subprocess.CompletedProcess(argv, 0)

    monkeypatch.setattr(S, "checkout_file", lambda rel: script)
    monkeypatch.setattr(S.subprocess, "run", fake_run)
    m = S.KNOWN["cores"]
    S.run_measure(m, {"name": "cores", "case": "c", "options": {}}, resolve({"name": "c"}), top / "runs" / "out" / "bench",
                  log=lambda *a: None)
    assert seen["cwd"] == top
    assert seen["argv"][2:4] == ["--scene", "runs/out/bench/beside/cores/scene.toml"]
    assert "--report" in seen["argv"] and seen["argv"][seen["argv"].index("--report") + 1] == "runs/out/bench/beside/cores/report.md"
