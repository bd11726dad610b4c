"""collect's statistics on summaries made by hand: unequal seeds per case, a failed run, and every
mean, _sd, _ci95 and paired interval against numbers worked out here from the t quantiles of a
table (not from the code's own helper)."""
import math

import pytest

from fibreflow import rundir as rd
from fibreflow.studies.collect import collect
from fibreflow.studies.pool import prepare
from fibreflow.studies.sweep import load_sweep

BASE = 'name = "b"\nscene = "pour"\nengine = "reference"\n[fibre]\naspect_ratio = 10.0\n[vessel]\n' \
       'diameter = 0.08\nheight = 1.0\n[pour]\ncount = 6\nfill = "layers"\n[run]\nmax_time = 6.0\n'
#: two-sided 95% t quantiles (a printed table, so the test does not share the code's scipy call)
T975 = {1: 12.7062, 2: 4.3027, 3: 3.1824, 4: 2.7764}


def _sweep(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    p = tmp_path / "s.toml"
    p.write_text('name = "st"\nbase = "base.toml"\nseeds = [1, 2, 3, 4]\n'
                 '[grid]\n"contact.friction" = [0.1, 0.3]\n')
    return load_sweep(p)


def _summary(d, scene, status, vf, s2, vf_bed=None):
    rd.write_json(d / rd.SUMMARY, {"status": status, "vf_sensor": vf, "vf_bed": vf_bed if vf_bed is not None else vf - 0.05,
                                   "vf_larger": vf - 0.01, "s2": s2, "resolved_scene": scene.to_dict(),
                                   "wall_time_s": 10.0, "fibre_steps": 1000})


def _sd(v):
    m = sum(v) / len(v)
    return math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1))


def test_means_deviations_intervals_and_paired_differences(tmp_path):
    sw = _sweep(tmp_path)
    out = tmp_path / "out"
    dirs = {(r.case, r.seed): (r, d) for r, d in prepare(sw, out)}
    lo, hi = sw.cases  # friction 0.1, then 0.3
    a = {1: 0.40, 2: 0.44, 3: 0.47, 4: 0.41}  # four seeds at rest
    b = {1: 0.35, 2: 0.36, 3: 0.40}  # three at rest; seed 4 failed
    for seed, vf in a.items():
        r, d = dirs[(lo, seed)]
        _summary(d, r.scene, "settled", vf, -0.40 + 0.01 * seed)
    for seed, vf in b.items():
        r, d = dirs[(hi, seed)]
        _summary(d, r.scene, "settled", vf, -0.30)
    r, d = dirs[(hi, 4)]
    _summary(d, r.scene, "failed", 0.99, 0.9)  # a failed run's numbers count nowhere
    runs, cases, pairs = collect(out / "st")
    ca, cb = cases
    va, vb = list(a.values()), list(b.values())
    assert (ca["settled"], cb["settled"], cb["failed"]) == (4, 3, 1)
    assert ca["vf_sensor"] == pytest.approx(sum(va) / 4)
    assert ca["vf_sensor_sd"] == pytest.approx(_sd(va))
    assert ca["vf_sensor_ci95"] == pytest.approx(T975[3] * _sd(va) / 2, rel=1e-4)
    assert cb["vf_sensor_ci95"] == pytest.approx(T975[2] * _sd(vb) / math.sqrt(3), rel=1e-4)
    assert cb["s2_sd"] == pytest.approx(0.0, abs=1e-12) and cb["s2_ci95"] == pytest.approx(0.0, abs=1e-12)
    assert ca["s2"] == pytest.approx(-0.40 + 0.025)
    (p,) = pairs  # the grid's one step: friction 0.1 -> 0.3, paired over the three seeds both settled
    d = [b[s] - a[s] for s in (1, 2, 3)]
    assert p["seeds"] == 3 and p["case_a"] == lo and p["case_b"] == hi
    assert p["diff_vf_sensor"] == pytest.approx(sum(d) / 3)
    assert p["diff_vf_sensor_ci95"] == pytest.approx(T975[2] * _sd(d) / math.sqrt(3), rel=1e-4)
    assert p["diff_s2"] == pytest.approx(sum(-0.30 - (-0.40 + 0.01 * s) for s in (1, 2, 3)) / 3)


def test_one_seed_has_a_mean_but_no_interval(tmp_path):
    sw = _sweep(tmp_path)
    out = tmp_path / "out"
    (r, d), *_ = prepare(sw, out)
    _summary(d, r.scene, "settled", 0.42, -0.4)
    _, cases, pairs = collect(out / "st")
    c = next(c for c in cases if c["case"] == r.case)
    assert c["vf_sensor"] == 0.42 and math.isnan(c["vf_sensor_sd"]) and math.isnan(c["vf_sensor_ci95"])
    assert all(p["seeds"] == 0 and math.isnan(p["diff_vf_sensor"]) for p in pairs)
