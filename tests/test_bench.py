"""The bench (fibreflow.studies.bench, peers, beside): each point's error against the finest,
sittings and their calibrations, interruptions, peers and the measurements beside the points."""
import csv
import json
import math
import subprocess
import sys

import pytest

from fibreflow.studies.sweep import SweepError, ci95_half, load_sweep, subset

from .conftest import SWEEP_BASE as BASE, sweep_file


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


def test_a_sleeping_point_is_judged_against_the_same_point_awake(tmp_path):
    """A point with run.sleep is paired with the point whose scene is the same but for the sleep keys
    (not with another that differs elsewhere): its differences seed by seed, the rule (each within the
    awake point's run-to-run sd), the time ratio and the share slept, in bench.md and bench.json."""
    from fibreflow import rundir as rd
    from fibreflow.studies.bench import points, report, sleep_against_awake
    from fibreflow.studies.pool import prepare, run_dir

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2, 3]\n[[case]]\nlabel = "finest"\n"run.timestep" = 2e-6\n'
                                         '[[case]]\nlabel = "awake"\n[[case]]\nlabel = "sleep"\n"run.sleep" = true\n'
                                         '[[case]]\nlabel = "sleep loose"\n"run.sleep" = true\n"run.sleep_speed" = 0.05\n'
                                         '[[case]]\nlabel = "lammps"\nengine = "lammps"\n"pour.fill" = "stream"\n'
                                         '[[case]]\nlabel = "lammps sleep"\nengine = "lammps"\n"pour.fill" = "stream"\n'
                                         '"run.sleep" = true\n"run.sleep_wake_push" = 2.0\n'))
    out = tmp_path / "out"
    prepare(sw, out)
    vf = {"finest": 0.50, "awake": 0.50, "sleep": 0.505, "sleep loose": 0.53, "lammps": 0.49, "lammps sleep": 0.49}
    wall = {"finest": 10.0, "awake": 4.0, "sleep": 2.0, "sleep loose": 1.0, "lammps": 3.0, "lammps sleep": 3.0}
    for r in sw.runs:
        v = vf[r.case] + 0.02 * r.seed  # the awake point's sd over its seeds: 0.02
        extra = {"sleep_share": 0.4, "wakes": 7} if "sleep" in r.case else {}
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {
            "status": "settled", "resolved_scene": r.scene.to_dict(), "vf_sensor": v, "vf_bed": v - 0.1,
            "s2": -0.4, "wall_time_s": wall[r.case], "steps": 100, "timestep": 1e-5,
            "atom_steps_per_s": 1e6, "fibre_steps_per_s": 3e5, "peak_memory_mb": 200.0, **extra})
    rows = points(out / "sw")
    # a LAMMPS sleeping point with its own wake key is the LAMMPS point's twin
    assert {r["point"]: r["awake_twin"] for r in rows} == {"finest": None, "awake": None, "sleep": "awake",
                                                           "sleep loose": "awake", "lammps": None,
                                                           "lammps sleep": "lammps"}
    twins = {v["point"]: v for v in sleep_against_awake(rows)}
    assert twins["sleep"]["diff_vf_sensor"] == pytest.approx(0.005) and twins["sleep"]["within_awake_scatter"]
    assert twins["sleep loose"]["diff_vf_bed"] == pytest.approx(0.03) and not twins["sleep loose"]["within_awake_scatter"]
    assert twins["sleep"]["time_ratio_s"] == pytest.approx(0.5) and twins["sleep"]["sleep_share"] == 0.4
    text = report(out / "sw", (1.0, 1.0), "b.toml").read_text()
    assert "| sleep | awake | 3 | 40.0% | 7 | 0.50 (0.50) | 0.005 ± 0.000 | 0.005 ± 0.000 | 0.00 ± 0.00 | yes |" in text
    assert json.loads((out / "sw" / "bench.json").read_text())["sleep_against_awake"][1]["point"] == "sleep loose"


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
