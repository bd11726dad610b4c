"""The study scripts of benchmarks/ read their sweep file's runs: given known summaries in the
sweep's directory (every run done, so nothing is simulated), each prints the table they imply."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]
if not (ROOT / "benchmarks").is_dir():  # an installed wheel's tests: the scripts are the repository's
    pytest.skip("benchmarks/ is not beside the tests (installed package)", allow_module_level=True)


def _done(sweep_file: Path, out: Path, summary) -> list:
    """Every run of the sweep prepared under ``out`` with the summary ``summary(run)``."""
    from fibreflow import rundir as rd
    from fibreflow.studies.pool import prepare, run_dir
    from fibreflow.studies.sweep import load_sweep

    sw = load_sweep(sweep_file)
    prepare(sw, out)
    for r in sw.runs:
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {"status": "settled", **summary(r)})
    return sw.runs


def _script(name: str, out: Path, *extra: str) -> str:
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / name), "--out", str(out), *extra],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    return p.stdout


def _row(text: str, first: str) -> list[str]:
    line = next(x for x in text.splitlines() if x.startswith(f"| {first} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_engines_prints_each_engine_and_model_and_the_speed_ratio_of_its_runs(tmp_path):
    """Known speeds: the LAMMPS chain 1000 steps of 100 fibres in 10 s (over two sittings), the
    reference engine in 2 s: 5.0x. The sensor cell over seeds 1-5, 0.40 ... 0.48: 0.440 ± t(0.975, 4)
    sd / sqrt(5) = 0.039."""
    def summary(r):
        wall = 10.0 if r.engine == "lammps" else 2.0
        return {"vf_sensor": 0.38 + 0.02 * r.seed, "vf_bed": 0.3, "s2": -0.4, "steps": 1000, "n_fibres": 100,
                "n_atoms": 1800 if r.engine == "lammps" else 300, "timestep": 5e-5, "wall_time_s": 4.0,
                "wall_time_total_s": wall, "sittings": 2}

    _done(ROOT / "runs" / "sweeps" / "engines_l10_100.toml", tmp_path, summary)
    text = _script("engines.py", tmp_path)
    row = _row(text, "lammps flexible")
    assert row[1] == "5/5" and row[2] == "0.440 ± 0.039" and row[5] == "18" and row[7] == "10.0"
    assert row[8] == "1e+04"
    assert _row(text, "reference rigid")[8] == "5e+04"
    assert "flexible: the reference engine does 5.0x" in text and "rigid: the reference engine does 5.0x" in text


def test_simplifications_prints_what_each_case_sets_with_its_mean_and_scatter(tmp_path):
    sweep = ROOT / "runs" / "sweeps" / "simplifications.toml"
    runs = _done(sweep, tmp_path, lambda r: {"vf_sensor": 0.5 + 0.01 * r.seed, "vf_bed": 0.4, "s2": 0.1,
                                             "wall_time_total_s": 60.0 + r.seed})
    text = _script("simplifications.py", tmp_path, "--cases", "shipped", "no_limit")
    row = _row(text, "no_limit")
    assert row[1] == "run.omega_limit_fill = 0.0, run.omega_limit_settle = 0.0"
    assert row[2] == "3/3" and row[3] == "0.520 ± 0.010" and row[6] == "62"
    assert _row(text, "shipped")[1] == "the sweep's base"
    assert "tall_5L" not in text and len({r.case for r in runs}) == 9


def test_release_height_prints_the_impact_speed_of_each_height(tmp_path):
    """The impact speed is sqrt(u0^2 + 2 g h L) for the sweep's own scene."""
    runs = _done(ROOT / "runs" / "sweeps" / "release_height.toml", tmp_path,
                 lambda r: {"vf_sensor": 0.5, "vf_bed": 0.4, "s2": 0.1, "mean_angle_deg": 50.0,
                            "wall_time_total_s": 20.0, "max_overlap_over_d": 0.05})
    text = _script("release_height.py", tmp_path, "--seeds", "1", "2")
    sc = next(r.scene for r in runs if r.scene["pour"]["drop_height"] == 5.0)
    L = sc["fibre"]["aspect_ratio"] * sc["fibre"]["diameter"]
    v = math.sqrt(sc["pour"]["initial_speed"] ** 2 + 2 * 9.81 * 5.0 * L)
    row = _row(text, "5 L")
    assert row[1] == f"{v:.2f}" and row[2] == "2/2" and row[7] == "20.0" and row[8] == "0.050"
    assert "seeds 1 2;" in text and "reference engine" in text


SCRIPTS = sorted(p for p in (ROOT / "benchmarks").glob("*.py"))
ARGV_ONLY = {"rebuild_cost.py", "step_threads.py"}  # take a restart file as their only argument


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_every_benchmark_script_says_what_it_is_and_answers_help(script):
    import ast

    assert ast.get_docstring(ast.parse(script.read_text())), f"{script.name}: no docstring"
    if script.name not in ARGV_ONLY and not script.name.startswith("_"):  # _study.py: a helper module
        p = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, cwd=ROOT,
                           timeout=120)
        assert p.returncode == 0 and "usage" in p.stdout.lower(), p.stderr


def test_joint_stiffness_finds_the_factor_that_meets_the_paper_and_the_common_one():
    """Cells whose packing falls linearly in log10 of the joints' factor, by construction meeting
    the paper's value at a known factor: the per-cell interpolation returns it, and the common fit
    the factor they share."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import joint_stiffness as js
    finally:
        sys.path.pop(0)
    meets = 0.07
    means = {c: {f: js.PAPER[c] - 0.05 * (math.log10(f) - math.log10(meets)) for f in js.FACTORS} for c in js.CELLS}
    for c in js.CELLS:
        assert js.interpolate(means[c], js.PAPER[c]) == pytest.approx(meets, rel=1e-9)
        assert js.curve(means[c], meets) == pytest.approx(js.PAPER[c])
    factor, sse = js.common_factor(means)
    assert factor == pytest.approx(meets, rel=0.02) and sse == pytest.approx(0.0, abs=1e-5)
    assert math.isnan(js.interpolate(means[js.CELLS[0]], js.PAPER[js.CELLS[0]] + 1.0))  # beyond the range: none


def test_fill_energy_reports_each_fill_with_its_seeds_interval_or_the_borrowed_scatter(tmp_path):
    """Hand-made summaries: a fill with two seeds gets their t interval, a fill with one seed the
    cell's own scatter (Table 1's and 4's sd) times 1.96, marked; flexible minus rigid beside it."""
    import json

    from scipy import stats

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import fill_energy as fe
    finally:
        sys.path.pop(0)
    sweep = tmp_path / "fill_energy"
    sweep.mkdir()
    (sweep / "sweep.toml").write_text('name = "fill_energy"\n[[case]]\nlabel = "flex up 1 L"\n[[case]]\n'
                                      'label = "rigid up 1 L"\n')
    runs = {"flex-up-1-L_s1": (0.36, -0.1), "flex-up-1-L_s2": (0.38, 0.1), "rigid-up-1-L_s1": (0.25, -0.3)}
    for name, (vf, s2) in runs.items():
        (sweep / name).mkdir()
        (sweep / name / "summary.json").write_text(json.dumps(
            {"status": "settled", "vf_sensor": vf, "vf_bed": vf - 0.05, "s2": s2, "share_within_30_deg": 0.5,
             "impact_speed_median_m_s": 2.0, "impact_tilt_median_deg": 86.0, "max_overlap_over_d": 0.08,
             "wall_time_total_s": 100.0}))
    head = "case,engine,settled,vf_sensor_sd,vf_bed_sd,s2_sd,share_within_30_deg_sd\n"
    for table, case, sd in (("table4", "aspect_ratio20_diameter0.41_count1000_n_elem3", 0.01),
                            ("table1_rigid", "aspect_ratio20_diameter0.41_count700", 0.02)):
        (tmp_path / table).mkdir()
        (tmp_path / table / "cases.csv").write_text(head + f"{case},reference,5,{sd},{sd},{sd},{sd}\n")
    text = fe.report(sweep, tmp_path)
    h = stats.t.ppf(0.975, 1) * (0.02 / math.sqrt(2)) / math.sqrt(2)  # sd of (0.36, 0.38) is 0.02 / sqrt 2
    flex = _row(text, "up 1 L")
    assert flex[1] == "flex" and flex[2] == "2" and flex[3] == f"0.370 ± {h:.3f}"
    rigid = next(l for l in text.splitlines() if l.startswith("| up 1 L | rigid"))
    assert f"0.250 ± {1.96 * 0.02:.3f}*" in rigid
    versus = [l for l in text.splitlines() if l.startswith("| up 1 L |")][-1]
    assert f"+0.120 ± {math.hypot(h, 1.96 * 0.02):.3f}" in versus and "+0.009" in versus and "+0.012" in versus


def test_flexible_gap_gives_each_levers_change_its_interval_and_share_of_the_gap(tmp_path):
    """Hand-made kept studies: the base case's default stream (5 seeds) with a lever of 3 seeds gets
    Welch's interval and its share of the gap to the paper; a one-seed lever the default seeds'
    scatter, marked; a lever not kept yet says so; a seed in two studies counts once; flexible minus
    rigid S at the same fill."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import flexible_gap as fg
    finally:
        sys.path.pop(0)
    from scipy import stats

    def kept(study, rows):
        (tmp_path / study).mkdir(exist_ok=True)
        with open(tmp_path / study / "runs.csv", "a") as fh:
            if fh.tell() == 0:
                fh.write("case,engine,seed,status,vf_sensor,vf_bed,s2,share_within_30_deg\n")
            for case, seed, vf, s2 in rows:
                fh.write(f"{case},reference,{seed},settled,{vf},{vf - 0.05},{s2},0.9\n")

    base = [0.290, 0.292, 0.294, 0.296, 0.298]
    kept("table4", [(fg.DEFAULT["flex"][1][0], i + 1, v, -0.40) for i, v in enumerate(base)])
    kept("table1_rigid", [(fg.DEFAULT["rigid"][1][0], i + 1, v - 0.08, -0.35) for i, v in enumerate(base)])
    kept("fill_energy", [("flex every 3 L", 1, 0.320, -0.41), ("rigid every 3 L", 1, 0.230, -0.30)])
    kept("fill_energy", [("flex every 10 L", 1, 0.340, -0.42)])
    kept("fill_candidate", [("n3 l20", 1, 0.340, -0.42), ("n3 l20", 2, 0.344, -0.42), ("n3 l20", 3, 0.348, -0.42)])
    kept("joint_stiffness", [("l20_n3_E1", 1, 0.284, -0.39), ("l20_n3_E1", 2, 0.286, -0.39)])
    text = fg.report(tmp_path)
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines() if line.startswith("|")]
    cand = next(r for r in rows if r[0] == "fill energy" and "the candidate fill" in r[1])
    va, vb = np.var([0.340, 0.344, 0.348], ddof=1) / 3, np.var(base, ddof=1) / 5
    df = (va + vb) ** 2 / (va ** 2 / 2 + vb ** 2 / 4)
    h = stats.t.ppf(0.975, df) * math.sqrt(va + vb)
    assert cand[2] == "3" and cand[8] == f"+0.050 ± {h:.3f}" and cand[9] == f"{0.050 / 0.067:.0%}"
    one = next(r for r in rows if r[1] == "every direction, 3 L (3.5 m/s)")
    borrowed = stats.t.ppf(0.975, 4) * np.std(base, ddof=1) * math.sqrt(1 + 1 / 5)
    assert one[8] == f"+0.026 ± {borrowed:.3f}*"
    assert next(r for r in rows if r[1] == "E, G x0.3 (default fill)")[3] == "not run yet"
    same = next(r for r in rows if r[0] == "every direction, 3 L")
    assert same[1] == "1 / 1" and same[4].startswith("-0.11 ±")  # -0.41 against -0.30


def test_fill_candidate_reports_its_cost_and_the_lammps_pairs(tmp_path):
    """Hand-made runs: the candidate's steps against the default stream's (medians and their
    ratio), and the LAMMPS chain against the reference engine on the same seeds (the paired
    difference's mean and its 95% half-width from scipy's t, one pair without one)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import fill_candidate as fc
    finally:
        sys.path.pop(0)
    from scipy import stats

    def summary(path, seed, vf, steps, overlap=0.05, s2=-0.4):
        path.mkdir(parents=True)
        path.joinpath("summary.json").write_text(json.dumps({
            "status": "settled", "vf_sensor": vf, "s2": s2, "steps": steps, "max_overlap_over_d": overlap,
            "share_within_30_deg": 0.9, "resolved_scene": {"seed": seed}}))

    cand, lam, tables = tmp_path / "cand", tmp_path / "lammps", tmp_path / "tables"
    table, case = fc.DEFAULT_ROWS[("n3", 10)]
    for seed, steps in ((1, 100), (2, 300), (3, 200)):
        summary(tables / table / f"{case}_reference_s{seed}", seed, 0.44, steps, overlap=0.1 + seed / 100)
    for seed, vf, steps in ((1, 0.50, 600), (2, 0.51, 650), (3, 0.49, 700)):
        summary(cand / f"n3-l10_s{seed}", seed, vf, steps, overlap=0.07)
    for seed, vf in ((1, 0.52), (2, 0.52), (3, 0.50)):
        summary(lam / f"n3-l10_s{seed}", seed, vf, 1300, overlap=0.08)
    summary(lam / "n5-l10_s1", 1, 0.5, 1000)  # no reference run of it: left out
    rs = fc.runs(cand, None)
    cost = next(l for l in fc.cost_lines(rs, fc.default_runs(tables)) if l.startswith("| 3 elements λ 10"))
    assert cost == "| 3 elements λ 10 | 200 | 650 | 3.2x | 0.130 | 0.070 |"
    rows = [l for l in fc.lammps_lines(rs, lam) if l.startswith("| ")][1:]
    assert len(rows) == 1
    d = np.array([0.02, 0.01, 0.01])
    h = stats.t.ppf(0.975, 2) * d.std(ddof=1) / math.sqrt(3)
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[:2] == ["3 elements λ 10", "3"] and cells[4] == f"+{d.mean():.3f} ± {h:.3f}"
    assert cells[7] == "0.080" and cells[8] == f"{np.median([1300 / 600, 1300 / 650, 1300 / 700]):.2f}"


def test_sleep_report_pairs_each_sleeping_case_with_its_awake_twin_and_times_the_steps(tmp_path):
    """Known summaries of runs/sweeps/sleep_bench.toml: the sleeping flexible runs' sensor cell (at
    each wake force) 0.004 above the awake ones' seed by seed (the awake sd over seeds 1-5, 0.01
    apart: 0.0158), so within; the rigid ones 0.03 above, so not; the steps' time half the awake
    one's on every seed; the awake twin listed once."""
    def summary(r):
        sleeps = "sleep" in r.case
        up = (0.03 if "rigid" in r.case else 0.004) if sleeps else 0.0
        return {"resolved_scene": r.scene.to_dict(), "vf_sensor": 0.25 + 0.01 * r.seed + up, "vf_bed": 0.2,
                "s2": -0.4, "steps": 1000, "timestep": 5e-5, "wall_time_s": 20.0 if sleeps else 30.0,
                "wall_parts_s": {"steps": (5.0 if sleeps else 10.0) * r.seed}, "atom_steps_per_s": 1e6,
                "fibre_steps_per_s": 3e5, "peak_memory_mb": 100.0, **({"sleep_share": 0.3, "wakes": 4} if sleeps else {})}

    _done(ROOT / "runs" / "sweeps" / "sleep_bench.toml", tmp_path, summary)
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sleep_report.py"), str(tmp_path / "sleep_bench")],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    flex, rigid = _row(p.stdout, "sleep wake 0.3"), _row(p.stdout, "rigid sleep wake 0.3")
    assert flex[1] == "awake" and flex[2] == "5" and flex[3] == "30.0%" and flex[5] == "- (0.67)"
    assert flex[6] == "0.004 ± 0.000" and flex[9] == "yes"
    assert rigid[1] == "rigid awake" and rigid[6] == "0.030 ± 0.000" and rigid[9] == "no"
    sleeping = [r for r in p.stdout.splitlines() if r.startswith("| sleep wake 0.3 | 5 |")][0]
    assert sleeping.rstrip(" |").endswith("0.50")
    # an awake twin of several sleeping cases is listed once in the table of means
    assert sum(r.startswith("| awake | 5 |") for r in p.stdout.splitlines()) == 1


def test_sleep_late_drop_sets_each_sleeping_cases_strike_beside_its_awake_twins(tmp_path):
    """Known summaries of runs/sweeps/sleep_late_drop_lammps.toml and its kept strike.csv (no dumps):
    the awake runs move 80 fibres past 0.01 m/s, those at the default push 40 and at 0.3 of a weight
    80, seed by seed, so the ratios are 0.50 and 1.00; a woken fibre not linked to the strike is
    counted; the beds at rest follow, paired as sleep_report.py pairs them."""
    import csv

    def summary(r):
        sleeps = "sleep" in r.case
        return {"resolved_scene": r.scene.to_dict(), "vf_sensor": 0.40 + 0.01 * r.seed, "vf_bed": 0.34, "s2": -0.4,
                "steps": 1000, "timestep": 5e-5, "wall_time_s": 20.0, "wall_parts_s": {"steps": 10.0},
                "atom_steps_per_s": 1e6, "fibre_steps_per_s": 3e5, "peak_memory_mb": 100.0,
                **({"sleep_share": 0.5, "wakes": 40} if sleeps else {})}

    runs = _done(ROOT / "runs" / "sweeps" / "sleep_late_drop_lammps.toml", tmp_path, summary)
    moved = {"awake": 80, "sleep": 40, "sleep push 0.3": 80}
    with (tmp_path / "sleep_late_drop_lammps" / "strike.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "seed", "bed_fibres", "asleep_before", "woken", "unreached", "moved_0.005", "moved_0.01",
                    "moved_0.05", "shifted_0.01", "shifted_0.1"])
        for r in runs:
            sleeps = "sleep" in r.case
            w.writerow([r.case, r.seed, 199, 199 if sleeps else 0, moved[r.case] if sleeps else 0,
                        int(r.case == "sleep" and r.seed == 2), 100, moved[r.case], 10, 50, 10])
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sleep_late_drop.py"),
                        str(tmp_path / "sleep_late_drop_lammps")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    rows = [r for r in p.stdout.splitlines() if r.startswith("| sleep | 3 |")]
    assert _row(rows[0], "sleep")[5] == "1"  # the one woken fibre not linked to the strike
    ratio, ratio_03 = _row(rows[1], "sleep"), _row(p.stdout.split("over its awake twin")[1], "sleep push 0.3")
    assert ratio[3] == "0.50 ± 0.00" and ratio_03[3] == "1.00 ± 0.00" and ratio[2] == "1.00 ± 0.00"
    assert "| sleep | awake | 3 |" in p.stdout and "| sleep push 0.3 | awake | 3 |" in p.stdout
