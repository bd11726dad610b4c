"""What a sweep or a collect refuses, it refuses before writing anything: another study's kept
directory, a sweep file edited under an existing sweep directory, sweep keys the sweep sets itself,
Slurm options out of range, an analysis grid that cannot fit in memory."""
import pytest

from fibreflow import rundir as rd
from fibreflow.cli import main
from fibreflow.errors import RunFileError
from fibreflow.studies.collect import check_keep, keep
from fibreflow.studies.pool import SWEEP_FILE, prepare
from fibreflow.studies.sweep import SweepError, load_sweep

BASE = 'name = "b"\nscene = "pour"\nengine = "reference"\n[fibre]\naspect_ratio = 10.0\n[vessel]\n' \
       'diameter = 0.08\nheight = 1.0\n[pour]\ncount = 6\nfill = "layers"\n[run]\nmax_time = 6.0\n'


def _sweep(tmp_path, name="sw", body='seeds = [1]\n'):
    (tmp_path / "base.toml").write_text(BASE)
    p = tmp_path / f"{name}.toml"
    p.write_text(f'name = "{name}"\nbase = "base.toml"\n' + body)
    return p


def _swept_dir(tmp_path, name):
    d = tmp_path / "out" / name
    d.mkdir(parents=True)
    (d / SWEEP_FILE).write_text(f'name = "{name}"\nbase = "base_scene.toml"\n')
    return d


def test_a_kept_study_belongs_to_one_sweep(tmp_path):
    a, b = _swept_dir(tmp_path, "a"), _swept_dir(tmp_path, "b")
    kept = tmp_path / "results" / "K"
    keep(a, kept)
    keep(a, kept)  # the same sweep again: its kept files brought up to date
    with pytest.raises(ValueError, match="holds the kept sweep 'a', not 'b'"):
        keep(b, kept)
    assert (kept / SWEEP_FILE).read_text().startswith('name = "a"')  # untouched


def test_keep_refuses_a_folder_of_other_things_and_the_sweep_itself(tmp_path):
    a = _swept_dir(tmp_path, "a")
    results = tmp_path / "results"
    (results / "table4").mkdir(parents=True)  # runs/results itself, NAME forgotten
    with pytest.raises(ValueError, match="holds table4 and no sweep.toml"):
        check_keep(a, results)
    with pytest.raises(ValueError, match="inside the sweep directory"):
        check_keep(a, a / "kept")
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "README.md").write_text("a study's notes, written first")
    check_keep(a, notes)  # a study's own README may come before its results


def test_collect_keep_refused_before_anything_is_written(tmp_path, capsys):
    a, b = _swept_dir(tmp_path, "a"), _swept_dir(tmp_path, "b")
    keep(a, tmp_path / "K")
    (b / SWEEP_FILE).write_text(_sweep(tmp_path, "b").read_text().replace('"base.toml"', '"base_scene.toml"'))
    (b / "base_scene.toml").write_text(BASE)
    assert main(["collect", str(b), "--keep", str(tmp_path / "K")]) == 2
    assert "holds the kept sweep 'a'" in capsys.readouterr().err
    assert not (b / "runs.csv").exists()


def test_an_edited_sweep_file_is_refused_before_it_overwrites_the_sweep_directory(tmp_path):
    first = load_sweep(_sweep(tmp_path))
    out = tmp_path / "out"
    (r, d), = prepare(first, out)
    rd.write_json(d / rd.CHECKPOINT, {"step": 10})  # under way: its scene is claimed
    before = (out / "sw" / SWEEP_FILE).read_text()
    edited = load_sweep(_sweep(tmp_path, body='seeds = [1]\n[set]\n"contact.friction" = 0.3\n'))
    with pytest.raises(RunFileError, match="another scene"):
        prepare(edited, out)
    assert (out / "sw" / SWEEP_FILE).read_text() == before


@pytest.mark.parametrize("body, what", [
    ('seeds = [1]\n[set]\n"engine" = "lammps"\n', r'\[set\] "engine"'),
    ('seeds = [1]\n[set]\n"seed" = 7\n', r'\[set\] "seed"'),
    ('seeds = [1]\n[grid]\n"seed" = [7, 8]\n', r'\[grid\] "seed"'),
    ('seeds = [1]\n[[case]]\nlabel = "x"\n"seed" = 7\n', r"case 'x': \"seed\""),
])
def test_keys_the_sweep_sets_itself_are_refused_not_dropped(tmp_path, body, what):
    with pytest.raises(SweepError, match=what):
        load_sweep(_sweep(tmp_path, body=body))


@pytest.mark.parametrize("opt, value", [("--mem-mb", "-5"), ("--mem-mb", "0"), ("--hours", "-1"), ("--hours", "0"),
                                        ("--hours", "1e9"), ("--hours", "nan"), ("--hours", "inf")])
def test_slurm_options_out_of_range_are_refused_before_anything_is_written(tmp_path, capsys, opt, value):
    p = _sweep(tmp_path)
    assert main(["sweep", str(p), "--out", str(tmp_path / "out"), "--emit", "slurm", opt, value]) == 2
    err = capsys.readouterr().err
    assert f"{opt} = " in err and "allowed" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_sampling_grid_too_fine_for_the_memory_is_refused_with_its_estimate(tmp_path, capsys, monkeypatch):
    from fibreflow.analysis.budget import analysis_bytes
    from fibreflow.scene import load_scene

    good = tmp_path / "g.toml"
    good.write_text(BASE)
    fine = tmp_path / "fine.toml"
    fine.write_text(BASE + "[analysis]\ngrid_spacing = 0.0001\n")
    assert main(["validate", str(good)]) == 0
    ratio = analysis_bytes(load_scene(fine), 1.0) / analysis_bytes(load_scene(good), 1.0)
    assert ratio == pytest.approx(100.0 ** 3)  # points go as the spacing's inverse cube
    from fibreflow.analysis import budget

    monkeypatch.setattr(budget, "memory_bytes", lambda: 2**16)  # 64 KiB: even 6 fibres' default grid is too fine
    assert main(["validate", str(good)]) == 2
    err = capsys.readouterr().err
    assert "analysis.grid_spacing = 0.01" in err and "GiB" in err and "allowed here: grid_spacing >=" in err
