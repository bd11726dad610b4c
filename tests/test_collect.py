"""fibreflow.studies.collect: what a sweep's runs add up to (sittings, dimensionless groups,
neighbouring pairs, the HDF5 file) and the kept copy of a study."""
import csv
import json
import math
import subprocess
import sys

import pytest

from fibreflow.studies.sweep import SweepError, ci95_half, load_sweep, subset

from .conftest import SWEEP_BASE as BASE, sweep_file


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


def test_a_sweep_directory_named_otherwise_than_its_sweep_is_collected_from_its_own_runs(tmp_path):
    """A kept copy under another name (runs/results/X holding sweep NAME's runs) beside a
    directory of the sweep's own name: collect, and the reports built on the same lookup, read the
    copy's runs (they read the other directory's before)."""
    import shutil

    from fibreflow import rundir as rd
    from fibreflow.studies.collect import collect
    from fibreflow.studies.compare import gather
    from fibreflow.studies.pool import prepare, run_dir, run_in

    sw = load_sweep(sweep_file(tmp_path, 'seeds = [1, 2]\n'))
    out = tmp_path / "out"
    prepare(sw, out)
    for r in sw.runs:
        rd.write_json(run_dir(out, sw, r) / rd.SUMMARY, {"status": "settled", "resolved_scene": r.scene.to_dict(),
                                                          "vf_sensor": 0.5, "fibre_steps": 6000})
    shutil.copytree(out / "sw", out / "kept")
    for r in sw.runs:
        s = rd.read_summary(run_in(out / "kept", r))
        rd.write_json(run_in(out / "kept", r) / rd.SUMMARY, {**s, "vf_sensor": 0.25})
    runs, cases, _ = collect(out / "kept")
    assert [x["vf_sensor"] for x in runs] == [0.25, 0.25] and cases[0]["vf_sensor"] == 0.25
    assert gather(out / "kept")[0]["values"]["vf_sensor"] == [0.25, 0.25]
    assert [x["vf_sensor"] for x in collect(out / "sw")[0]] == [0.5, 0.5]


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
